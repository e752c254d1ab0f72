"""The extension: manifest, enabling and disabling through a local repository."""

import sys
import tomllib
from pathlib import Path

import pytest

try:
    import bpy
except Exception as exc:  # not installed, or its libraries fail to load
    pytest.skip(f"the add-on tests need Blender's Python module 'bpy' (pip install bpy==5.0.1): "
                f"{exc}", allow_module_level=True)
import conftest  # noqa: E402  (after the skip)
from addon_helpers import datablock_counts  # noqa: E402

ADDON = Path(__file__).resolve().parents[2] / "addon"


def test_manifest():
    m = tomllib.loads((ADDON / "blender_manifest.toml").read_text())
    assert m["schema_version"] == "1.0.0"
    assert m["id"] == "virtual_ray_caster"
    assert m["type"] == "add-on"
    assert m["blender_version_min"] == "4.2.0"
    assert m["license"] == ["SPDX:GPL-3.0-or-later"]
    assert m["tagline"] and len(m["tagline"]) <= 64 and not m["tagline"].endswith(".")
    assert m["maintainer"]


def test_package_is_a_real_copy_with_the_core(ext):
    pkg = Path(ext.package.__file__).parent
    assert pkg.name == "virtual_ray_caster" and not pkg.is_symlink()
    assert (pkg / "raycast_core" / "__init__.py").is_file()
    assert ext.package.__package__ == conftest.PACKAGE
    assert ext.rc.__name__ == conftest.PACKAGE + ".raycast_core"


def _registered():
    classes = sys.modules[conftest.PACKAGE].classes
    return {
        "prop": hasattr(bpy.types.Scene, "raycast"),
        "ops": [hasattr(bpy.types, n) for n in ("RAYCAST_OT_setup_scene",
                                                 "RAYCAST_OT_select_pixel", "RAYCAST_OT_update")],
        "groups": [cls.is_registered for cls in classes],
        "handlers": [h for lst in (bpy.app.handlers.depsgraph_update_post,
                                   bpy.app.handlers.load_post, bpy.app.handlers.undo_post,
                                   bpy.app.handlers.redo_post)
                     for h in lst if getattr(h, "__module__", "").startswith(conftest.PACKAGE)],
    }


def test_enable_disable_leaves_nothing_behind(ext, ext_dir, empty_scene):
    assert _registered()["prop"] and all(_registered()["ops"]) and all(_registered()["groups"])
    assert len(_registered()["handlers"]) == 4
    before = datablock_counts()
    conftest.disable_extension()
    try:
        r = _registered()
        assert not r["prop"] and not any(r["ops"]) and not any(r["groups"]) and not r["handlers"]
        assert datablock_counts() == before
        # register() touches no scene data
        conftest.enable_extension(ext_dir)
        assert datablock_counts() == before
        assert not any(ob.get("raycast_role") for ob in bpy.data.objects)
    finally:
        if not hasattr(bpy.types.Scene, "raycast"):
            conftest.enable_extension(ext_dir)
    assert len(_registered()["handlers"]) == 4  # not doubled by enabling again


def test_disable_after_setup_then_enable_again(ext, ext_dir, scene):
    scene.raycast.sample_distance = 0.2
    conftest.disable_extension()
    try:
        assert not hasattr(bpy.types.Scene, "raycast")
        # the scene's objects stay (they are the user's now); moving them does nothing
        bpy.data.objects[0].location.x += 1.0
        bpy.context.view_layer.update()
    finally:
        conftest.enable_extension(ext_dir)
    # the settings were stored in the scene and come back
    assert scene.raycast.sample_distance == pytest.approx(0.2)
    modules = [m for m in sys.modules if m.startswith(conftest.PACKAGE)]
    assert conftest.PACKAGE + ".raycast_core" in modules

