"""Assemble the Blender extension package: addon/ plus the core, copied into one folder.

    python blend/assemble_extension.py DEST      # makes DEST/virtual_ray_caster/

The add-on imports the core relatively (``from . import raycast_core``), so the
package Blender loads must hold a real copy of ``raycast_core/`` next to the
add-on's modules. Tests, the benchmark and the extension build all use this.
"""

import shutil
import sys
from pathlib import Path

__all__ = ["assemble", "REPO", "PACKAGE"]

REPO = Path(__file__).resolve().parents[1]
PACKAGE = "virtual_ray_caster"
_IGNORE = shutil.ignore_patterns("__pycache__", "*.pyc", "tests", ".pytest_cache")


def assemble(dest, repo=REPO):
    """Copy ``addon/`` and ``raycast_core/`` into ``dest/virtual_ray_caster`` (replaced if present).

    Returns the package folder.
    """
    repo = Path(repo)
    pkg = Path(dest) / PACKAGE
    for part in ("addon/__init__.py", "addon/blender_manifest.toml", "raycast_core/__init__.py"):
        if not (repo / part).is_file():
            raise FileNotFoundError(f"{repo / part} is missing: not a Virtual Ray Caster checkout?")
    if pkg.exists():
        shutil.rmtree(pkg)
    shutil.copytree(repo / "addon", pkg, ignore=_IGNORE)
    shutil.copytree(repo / "raycast_core", pkg / "raycast_core", ignore=_IGNORE)
    return pkg


if __name__ == "__main__":
    if len(sys.argv) != 2 or sys.argv[1].startswith("-"):
        sys.exit(__doc__)
    print(assemble(sys.argv[1]))
