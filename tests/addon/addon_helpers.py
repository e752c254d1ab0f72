"""Helpers shared by the add-on tests (imported by them; bpy is loaded by conftest)."""

import numpy as np


def obj(scene, role):
    for ob in scene.objects:
        if ob.get("raycast_role") == role:
            return ob
    raise AssertionError(f"no object with raycast_role {role!r}")


def attr(data, name):
    a = data.attributes[name]
    width = {"FLOAT_VECTOR": 3, "FLOAT_COLOR": 4}.get(a.data_type, 1)
    field = {"FLOAT_VECTOR": "vector", "FLOAT_COLOR": "color"}.get(a.data_type, "value")
    dtype = {"INT": np.int32, "BOOLEAN": bool}.get(a.data_type, np.float32)
    out = np.empty(len(a.data) * width, dtype)
    a.data.foreach_get(field, out)
    return out.reshape(-1, width) if width > 1 else out


class _EvaluatedMesh:
    """``.mesh``: the mesh an object evaluates to, for Blender before 4.5 (no GeometrySet
    API): a mesh object's evaluated data, or for a Curves object the mesh its geometry nodes
    make, which the depsgraph lists as an instance of it. None when there is none."""

    def __init__(self, ob, dg):
        ob_eval = ob.evaluated_get(dg)
        self.mesh = None
        if ob_eval.type == "MESH":
            self.mesh = ob_eval.data
            return
        for inst in dg.object_instances:
            if inst.is_instance and inst.object.type == "MESH" and inst.object.original == ob:
                self.mesh = inst.object.data
                break


def evaluated(ob):
    """The evaluated geometry set of an object (keep it alive while using its ``.mesh``)."""
    import bpy
    dg = bpy.context.evaluated_depsgraph_get()
    ob_eval = ob.evaluated_get(dg)
    if not hasattr(ob_eval, "evaluated_geometry"):  # Blender 4.2 to 4.4
        return _EvaluatedMesh(ob, dg)
    return ob_eval.evaluated_geometry()


def datablock_counts():
    import bpy
    return {name: len(getattr(bpy.data, name)) for name in
            ("objects", "meshes", "hair_curves", "curves", "node_groups", "materials", "images",
             "cameras", "collections", "volumes")}


def to_linear(colors):
    """The core's (sRGB display) colours as Blender stores them: RGB linearised, alpha kept.

    The exact sRGB transfer function, written out here on its own (not the add-on's).
    """
    c = np.array(colors, np.float64)
    rgb = c[..., :3]
    c[..., :3] = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    return c
