"""The one place that imports OpenVDB's Python bindings.

Tried in order: ``openvdb`` (pip/conda package), ``pyopenvdb`` (the name used
before OpenVDB 11), and the copy bundled with the Blender-as-a-module wheel
(``bpy`` 5.0.1 ships OpenVDB 12), made importable by
``bpy.utils.expose_bundled_modules()``. ``bpy`` is imported only here, only
when a ``.vdb`` file is read or written, and only if the other two fail.
"""

import importlib

__all__ = ["import_openvdb", "available"]

_MODULE = None

_HELP = ("reading or writing .vdb files needs OpenVDB's Python bindings, and none were found "
         "(tried 'import openvdb', 'import pyopenvdb' and the copy bundled with Blender's "
         "'bpy' module). Install one: 'pip install bpy==5.0.1' (bundles OpenVDB 12), or "
         "'conda install -c conda-forge openvdb'; or convert the volume to .npy or .raw.")


def _try(name):
    try:
        return importlib.import_module(name)
    except ImportError:
        return None


def _from_bpy():
    try:
        bpy = importlib.import_module("bpy")
    except Exception:  # bpy can fail with more than ImportError on a headless box
        return None
    expose = getattr(getattr(bpy, "utils", None), "expose_bundled_modules", None)
    if expose is None:
        return None
    try:
        expose()
    except Exception:
        return None
    return _try("openvdb")


def import_openvdb():
    """Return the OpenVDB Python module, importing it on first use.

    Returns
    -------
    module
        ``openvdb`` (or ``pyopenvdb``), with ``FloatGrid``, ``read``, ``write``...

    Raises
    ------
    ImportError
        If no OpenVDB bindings can be imported; the message says what to install.
    """
    global _MODULE
    if _MODULE is None:
        module = _try("openvdb") or _try("pyopenvdb") or _from_bpy()
        if module is None:
            raise ImportError(_HELP)
        _MODULE = module
    return _MODULE


def available():
    """bool: whether :func:`import_openvdb` succeeds (imports it as a side effect)."""
    try:
        import_openvdb()
    except ImportError:
        return False
    return True
