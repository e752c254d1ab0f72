"""The optional Volume object: the voxel grid itself, written to OpenVDB and shown by Blender.

The core writes the grid's densities to a ``.vdb`` whose transform maps voxels
into the grid frame (``raycast_core.io.save_vdb``); the Blender Volume object
is parented to the grid box with an identity local transform, so it lines up
with the box and follows it. Its material maps density through a Color Ramp
built from the transfer function table (colours linearised, as Blender's
materials take them).
"""

import os
import tempfile
import zlib

import bpy
import numpy as np
from mathutils import Matrix

from . import nodes
from .scene import find_collection, find_object

__all__ = ["sync_volume", "vdb_path", "update_ramp"]

_WRITTEN = {}  # id(volume) -> path of its .vdb, for this session


def _cache_dir():
    base = bpy.app.tempdir or tempfile.gettempdir()
    path = os.path.join(base, "virtual_ray_caster")
    os.makedirs(path, exist_ok=True)
    return path


def vdb_path(volume):
    """Where a volume's .vdb goes: the session's temp folder, named after its content."""
    data = np.ascontiguousarray(volume.data)
    digest = zlib.crc32(memoryview(data).cast("B"))
    digest = zlib.crc32(repr((volume.shape, str(volume.dtype), volume.value_range,
                              volume.spacing.tolist())).encode(), digest)
    name = "".join(c if c.isalnum() else "_" for c in (volume.name or "volume"))
    return os.path.join(_cache_dir(), f"{name}_{digest:08x}.vdb")


def _ensure_vdb(volume):
    path = _WRITTEN.get(id(volume))
    if path is None or not os.path.exists(path):
        path = vdb_path(volume)
        if not os.path.exists(path):
            from .raycast_core.io import save_vdb
            save_vdb(volume, path)
        _WRITTEN[id(volume)] = path
    return path


def update_ramp(material, tf):
    """Make the volume material's Color Ramp show the transfer function (if it changed).

    The stops get the table's colours linearised (:func:`.nodes.set_color_ramp`): the
    material works in scene-linear colours. Between stops a Color Ramp interpolates the
    linear colours, the core the display ones: the colours between two rows of very
    different colour differ slightly (the Volume object is a look at the grid, not the
    core's image).
    """
    node = material.node_tree.nodes.get("Transfer Function")
    if node is None:
        return
    # a rebuilt ramp recompiles the shader: only when the table really changed
    # "linear": stops hold linearised colours (ramps of older files held the raw values)
    key = f"linear {zlib.crc32(repr(tf.rows).encode()):08x}"  # ID properties hold 32-bit ints
    if material.get("raycast_table") == key and len(node.color_ramp.elements) == min(
            len(tf), nodes.MAX_RAMP_STOPS):
        return
    material["raycast_table"] = key
    keys, colors = tf.keys, tf.colors
    if len(keys) > nodes.MAX_RAMP_STOPS:  # resample long tables
        keys = np.linspace(0.0, 1.0, nodes.MAX_RAMP_STOPS, dtype=np.float32)
        colors = tf(keys)
    nodes.set_color_ramp(node.color_ramp, keys, colors)


def sync_volume(scene, show, volume, tf):
    """Create, update or hide the Volume object. Returns it (or None when never made)."""
    ob = find_object(scene, "volume")
    if not show:
        if ob is not None and not (ob.hide_viewport and ob.hide_render):
            ob.hide_viewport = ob.hide_render = True
        return ob
    grid = find_object(scene, "grid")
    path = _ensure_vdb(volume)
    mat = nodes.ensure_material("volume")
    if ob is None:
        data = bpy.data.volumes.new("Voxel Grid")
        data.materials.append(mat)
        ob = bpy.data.objects.new("Volume", data)
        ob["raycast_role"] = "volume"
        (find_collection(scene) or scene.collection).objects.link(ob)
        ob.hide_select = True  # move the grid box instead
    data = ob.data
    if bpy.path.abspath(data.filepath) != path:
        data.filepath = path
        data.grids.load()
    elif not data.grids.is_loaded or data.grids.error_message:
        data.grids.unload()  # the file was missing when the .blend was opened: read it now
        data.grids.load()
    if not data.materials:
        data.materials.append(mat)
    elif data.materials[0] is not mat:
        data.materials[0] = mat
    if grid is not None and ob.parent is not grid:
        ob.parent = grid
    ident = Matrix.Identity(4)
    if ob.matrix_parent_inverse != ident:
        ob.matrix_parent_inverse = ident
    if ob.matrix_basis != ident:
        ob.matrix_basis = ident
    if ob.hide_viewport or ob.hide_render:
        ob.hide_viewport = ob.hide_render = False
    update_ramp(mat, tf)
    return ob


def clear_cache():
    _WRITTEN.clear()
