"""Shared start-up for the scripts in blend/: arguments, the core, and the add-on in bpy.

The scripts run both as ``python blend/X.py ...`` (with the ``bpy`` module) and as
``blender -b -P blend/X.py -- ...``; in the second form Blender's own arguments
come before ``--``.
"""

import os
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
REPO_MODULE = "raycast_scripts"
PACKAGE = f"bl_ext.{REPO_MODULE}.virtual_ray_caster"

if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))  # the core, when run from a clone without installing


def script_argv():
    """The script's own arguments: after ``--`` under Blender, else ``sys.argv[1:]``."""
    if "--" in sys.argv:
        return sys.argv[sys.argv.index("--") + 1:]
    if Path(sys.argv[0]).name in ("blender", "blender.exe") or "-P" in sys.argv:
        return []
    return sys.argv[1:]


def import_bpy():
    """``bpy``, or None when neither Blender nor the bpy module is at hand."""
    try:
        import bpy
    except ImportError:
        return None
    return bpy


def enable_addon():
    """Enable Virtual Ray Caster from a fresh copy of this checkout; returns its package name.

    Uses an extension repository in a temporary folder, so ``__package__``
    resolves as it does for users and the user's own add-ons are untouched. An
    already enabled Virtual Ray Caster (installed by the user) is used as it is.
    """
    import addon_utils
    import bpy

    for name in bpy.context.preferences.addons.keys():
        if name.endswith(".virtual_ray_caster"):
            return name
    sys.path.insert(0, str(REPO / "blend"))
    from assemble_extension import assemble

    folder = Path(tempfile.mkdtemp(prefix="raycast_ext_"))
    assemble(folder)
    repos = bpy.context.preferences.extensions.repos
    if not any(r.module == REPO_MODULE for r in repos):
        repos.new(name="Virtual Ray Caster (scripts)", module=REPO_MODULE,
                  custom_directory=str(folder), source="USER")

    def fail(exc):
        raise exc

    addon_utils.enable(PACKAGE, default_set=True, handle_error=fail)
    return PACKAGE


def finish(code):
    """End the script with exit status ``code`` (0: return normally).

    The ``bpy`` module of Blender 4.2 and 4.3 (not Blender itself) crashes while Python shuts
    down once an add-on has registered a property with an update callback: status 139 after
    the work is done. There the process ends here, its output flushed.
    """
    bpy = sys.modules.get("bpy")
    if (bpy is not None and not bpy.app.binary_path and bpy.app.version < (4, 4)
            and any(name.endswith(".virtual_ray_caster")
                    for name in bpy.context.preferences.addons.keys())):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    if code:
        sys.exit(code)
