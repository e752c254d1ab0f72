"""Writing NumPy arrays into Blender meshes and curves, in place.

Every write goes through :func:`write_attribute`, which checks the array's size
against the attribute's domain before touching anything, so a bug upstream gives
a clear error instead of garbage geometry. Attributes are written through
``attributes[...].data.foreach_set`` as float32/int32 (far faster than
``vertices.foreach_set("co")``).
"""

import bpy
import numpy as np

__all__ = ["write_attribute", "read_attribute", "set_mesh_points", "set_mesh_lines",
           "set_mesh_grid",
           "set_mesh_box", "resize_curves", "curves_supported", "can_remove_curves",
           "set_active_color"]

# attribute data_type -> (foreach field, components, numpy dtype)
_FIELDS = {
    "FLOAT": ("value", 1, np.float32),
    "INT": ("value", 1, np.int32),
    "BOOLEAN": ("value", 1, bool),
    "FLOAT_VECTOR": ("vector", 3, np.float32),
    "FLOAT_COLOR": ("color", 4, np.float32),
}


def _domain_size(data, domain):
    if isinstance(data, bpy.types.Mesh):
        return {"POINT": len(data.vertices), "EDGE": len(data.edges),
                "FACE": len(data.polygons), "CORNER": len(data.loops)}[domain]
    if isinstance(data, bpy.types.Curves):
        return {"POINT": len(data.points), "CURVE": len(data.curves)}[domain]
    raise TypeError(f"cannot write attributes into {type(data).__name__}")


def write_attribute(data, name, values, domain="POINT", data_type="FLOAT"):
    """Write ``values`` into attribute ``name`` of a mesh or curves datablock.

    The attribute is created (or re-created if its domain or type differ). The
    array must hold exactly one value (or one row of 3 or 4) per element of the
    domain; otherwise ``ValueError`` is raised and nothing is written.
    """
    field, width, dtype = _FIELDS[data_type]
    arr = np.ascontiguousarray(values, dtype=dtype)
    n = _domain_size(data, domain)
    if arr.size != n * width or (width > 1 and arr.ndim > 1 and arr.shape[-1] != width):
        raise ValueError(f"attribute {name!r} of {data.name!r}: expected {n} x {width} values "
                         f"for the {domain} domain, got an array of shape {arr.shape}")
    attr = data.attributes.get(name)
    if attr is not None and (attr.domain != domain or attr.data_type != data_type):
        data.attributes.remove(attr)
        attr = None
    if attr is None:
        attr = data.attributes.new(name, data_type, domain)
    if n:
        attr.data.foreach_set(field, arr.ravel())
    return attr


def read_attribute(data, name):
    """The attribute ``name`` as a NumPy array (rows of 3 or 4 for vectors and colours)."""
    attr = data.attributes.get(name)
    if attr is None:
        raise KeyError(f"{data.name!r} has no attribute {name!r}")
    field, width, dtype = _FIELDS[attr.data_type]
    out = np.empty(len(attr.data) * width, dtype=dtype)
    if len(out):
        attr.data.foreach_get(field, out)
    return out.reshape(-1, width) if width > 1 else out


def set_active_color(mesh, name):
    """Make a colour attribute the one the viewport's Attribute colour mode shows."""
    attr = mesh.color_attributes.get(name)
    if attr is None:
        return
    ca = mesh.color_attributes
    if ca.active_color_name != name:
        ca.active_color = attr
    if hasattr(ca, "render_color_index") and ca.render_color_index != ca.active_color_index:
        ca.render_color_index = ca.active_color_index


def set_mesh_points(mesh, positions):
    """Make ``mesh`` a cloud of loose vertices at ``positions`` (N, 3).

    The topology is rebuilt only when the count changes, then positions are
    written in place.
    """
    pos = np.asarray(positions, dtype=np.float32).reshape(-1, 3)
    if len(mesh.vertices) != len(pos) or len(mesh.edges) or len(mesh.polygons):
        mesh.clear_geometry()
        if len(pos):
            mesh.vertices.add(len(pos))
    write_attribute(mesh, "position", pos, "POINT", "FLOAT_VECTOR")
    mesh.update()


def set_mesh_lines(mesh, positions, edges):
    """Make ``mesh`` vertices at ``positions`` (N, 3) joined by ``edges`` (E, 2) (vertex
    indices); vertices in no edge stay loose. Rebuilt only when the topology changes."""
    pos = np.asarray(positions, dtype=np.float32).reshape(-1, 3)
    e = np.asarray(edges, dtype=np.int32).reshape(-1, 2)
    if len(e) and (e.min() < 0 or e.max() >= len(pos)):
        raise ValueError(f"edges of {mesh.name!r} must index its {len(pos)} vertices; "
                         f"got indices {int(e.min())} to {int(e.max())}")
    same = len(mesh.vertices) == len(pos) and len(mesh.edges) == len(e) and not len(mesh.polygons)
    if same and len(e):
        cur = np.empty(2 * len(e), np.int32)
        mesh.edges.foreach_get("vertices", cur)
        same = np.array_equal(cur, e.ravel())
    if not same:
        mesh.clear_geometry()
        if len(pos):
            mesh.vertices.add(len(pos))
        if len(e):
            mesh.edges.add(len(e))
            mesh.edges.foreach_set("vertices", e.ravel())
    write_attribute(mesh, "position", pos, "POINT", "FLOAT_VECTOR")
    mesh.update()


def set_mesh_grid(mesh, corners, rows, cols):
    """Make ``mesh`` a grid of ``rows`` x ``cols`` quads.

    ``corners`` (rows + 1, cols + 1, 3) are the quad corners, row 0 at the top.
    Face ``r * cols + c`` is quad (r, c), so face attributes are written in
    row-major pixel order.
    """
    corners = np.asarray(corners, dtype=np.float32)
    if corners.shape != (rows + 1, cols + 1, 3):
        raise ValueError(f"grid corners must have shape {(rows + 1, cols + 1, 3)}; "
                         f"got {corners.shape}")
    if len(mesh.polygons) != rows * cols or len(mesh.vertices) != (rows + 1) * (cols + 1):
        mesh.clear_geometry()
        r, c = np.mgrid[0:rows, 0:cols]
        v = r * (cols + 1) + c
        # counter-clockwise seen from the camera (rows go down the screen)
        quads = np.stack([v, v + cols + 1, v + cols + 2, v + 1], axis=-1).reshape(-1)
        mesh.vertices.add((rows + 1) * (cols + 1))
        mesh.loops.add(4 * rows * cols)
        mesh.polygons.add(rows * cols)
        mesh.loops.foreach_set("vertex_index", quads.astype(np.int32))
        mesh.polygons.foreach_set("loop_start", np.arange(0, 4 * rows * cols, 4, dtype=np.int32))
        write_attribute(mesh, "position", corners.reshape(-1, 3), "POINT", "FLOAT_VECTOR")
        mesh.update(calc_edges=True)
    else:
        write_attribute(mesh, "position", corners.reshape(-1, 3), "POINT", "FLOAT_VECTOR")
        mesh.update()


_BOX_FACES = np.array([[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1],
                       [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]], dtype=np.int32)


def set_mesh_box(mesh, half_extent):
    """Make ``mesh`` the box [-h, h] (6 quads, outward normals)."""
    h = np.asarray(half_extent, dtype=np.float32).reshape(3)
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)],
                       dtype=np.float32) * h
    if len(mesh.vertices) != 8 or len(mesh.polygons) != 6:
        mesh.clear_geometry()
        mesh.vertices.add(8)
        mesh.loops.add(24)
        mesh.polygons.add(6)
        mesh.loops.foreach_set("vertex_index", _BOX_FACES.ravel())
        mesh.polygons.foreach_set("loop_start", np.arange(0, 24, 4, dtype=np.int32))
        write_attribute(mesh, "position", corners, "POINT", "FLOAT_VECTOR")
        mesh.update(calc_edges=True)
    else:
        write_attribute(mesh, "position", corners, "POINT", "FLOAT_VECTOR")
        mesh.update()


def curves_supported():
    """Whether this Blender can build ``Curves`` datablocks from Python (``add_curves``)."""
    return "add_curves" in bpy.types.Curves.bl_rna.functions


def can_remove_curves():
    """Whether ``Curves`` can be resized in place (``remove_curves``; older builds lack it)."""
    return "remove_curves" in bpy.types.Curves.bl_rna.functions


def resize_curves(obj, sizes):
    """Give the Curves object's data ``len(sizes)`` curves of the given point counts.

    Kept in place when the sizes already match. Blender versions without
    ``remove_curves`` get a fresh datablock that replaces the old one (which is
    removed), so the datablock count stays the same. Returns the data.
    """
    data = obj.data
    sizes = np.asarray(sizes, dtype=np.int64).reshape(-1)
    if len(data.curves) == len(sizes):
        offsets = np.empty(len(sizes) + 1, np.int32)
        data.curve_offset_data.foreach_get("value", offsets)
        if np.array_equal(np.diff(offsets), sizes):
            return data
    if can_remove_curves():
        if len(data.curves):
            data.remove_curves()
        if len(sizes):
            data.add_curves(sizes.tolist())
    else:
        old = data
        data = bpy.data.hair_curves.new(old.name)
        for mat in old.materials:
            data.materials.append(mat)
        for key in old.keys():
            data[key] = old[key]
        if len(sizes):
            data.add_curves(sizes.tolist())
        obj.data = data
        bpy.data.hair_curves.remove(old)
    if len(sizes) and "set_types" in bpy.types.Curves.bl_rna.functions:
        data.set_types(type="POLY")
    return data
