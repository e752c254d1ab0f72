"""A Workbench render of the scene shows each ray's colour where the ray projects."""

import numpy as np
import pytest

try:
    import bpy
except Exception as exc:  # not installed, or its libraries fail to load
    pytest.skip(f"the add-on tests need Blender's Python module 'bpy' (pip install bpy==5.0.1): "
                f"{exc}", allow_module_level=True)
from addon_helpers import obj  # noqa: E402
from bpy_extras.object_utils import world_to_camera_view  # noqa: E402
from mathutils import Vector  # noqa: E402

W_PX, H_PX = 640, 480


def _srgb(linear):
    c = np.clip(np.asarray(linear, np.float64), 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)


def _project(scene, cam, points):
    out = []
    for p in points:
        q = world_to_camera_view(scene, cam, Vector(p.tolist()))
        out.append((q.x * W_PX, (1.0 - q.y) * H_PX))
    return np.array(out)


def _segment_distance(p, a, b):
    ab = b - a
    t = np.clip(((p - a) @ ab) / max(ab @ ab, 1e-12), 0.0, 1.0)
    return np.linalg.norm(a + t * ab - p)


def test_workbench_render_shows_ray_colours(ext, scene, tmp_path):
    from PIL import Image

    p = scene.raycast
    p.dataset = "shells"
    rows = p.transfer_function
    rows.clear()
    for d, c in [(0.0, (0, 0, 0, 0)), (0.4, (1, 0, 0, 0.9)), (0.7, (0, 1, 0, 0.9)),
                 (1.0, (0, 0, 1, 0.9))]:
        r = rows.add()
        r.density, r.color = d, c
    p.screen_width = p.screen_height = 5
    p.hide_no_hit_rays = True
    for role in ("samples", "screen", "grid"):
        obj(scene, role).hide_render = True
    frame = ext.live.frame(scene)
    hits = [(i, r) for i, r in enumerate(frame.records) if r.hit]
    assert len(hits) >= 5
    cam_data = bpy.data.cameras.new("Test View")
    view = bpy.data.objects.new("Test View", cam_data)
    scene.collection.objects.link(view)
    view.location = (3.2, -3.5, 2.4)
    view.rotation_euler = (Vector((0.0, -0.6, 0.0)) - view.location).to_track_quat(
        "-Z", "Y").to_euler()
    scene.camera = view
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.render.resolution_x, scene.render.resolution_y = W_PX, H_PX
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = True
    scene.display.render_aa = "OFF"
    scene.display.shading.light = "FLAT"
    scene.display.shading.color_type = "VERTEX"  # "Attribute": the active colour attribute
    scene.view_settings.view_transform = "Standard"
    scene.render.image_settings.file_format = "PNG"
    scene.render.filepath = str(tmp_path / "rays.png")
    bpy.ops.render.render(write_still=True)
    img = np.asarray(Image.open(tmp_path / "rays.png").convert("RGBA"), np.float64) / 255.0

    # each ray's inside section, projected; check points far from every other drawn ray
    segs = {i: _project(scene, view, np.array([r.origin + r.t_in * r.direction,
                                               r.origin + r.t_out * r.direction]))
            for i, r in hits}
    whole = {i: _project(scene, view, np.array([r.origin, r.origin + (r.t_out + 1.0)
                                                * r.direction])) for i, r in hits}
    checked = 0
    for i, rec in hits:
        a, b = segs[i]
        for f in np.linspace(0.15, 0.85, 15):
            q = a + f * (b - a)
            if not (2 <= q[0] < W_PX - 2 and 2 <= q[1] < H_PX - 2):
                continue
            if any(_segment_distance(q, *whole[j]) < 8.0 for j, _ in hits if j != i):
                continue
            px = img[int(q[1]), int(q[0])]
            assert px[3] > 0.99, f"ray {i}: nothing drawn at {q}"
            assert px[:3] == pytest.approx(_srgb(rec.color[:3]), abs=6 / 255), f"ray {i} at {q}"
            checked += 1
            break

    assert checked >= max(3, len(hits) // 2)
