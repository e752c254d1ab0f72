"""Keeping the scene in step: every change recasts the drawn rays and rewrites the geometry.

Settings and table rows call back through their property ``update`` functions;
moving the grid box or the camera is caught by a persistent
``depsgraph_update_post`` handler that compares their transforms with the ones
of the last cast (our own writes change neither, so they never recurse).
Failures (an unreadable file, an empty table, an orthographic camera) leave the
geometry as it was and are reported in ``scene.raycast.last_error``.
"""

import contextlib
import time

import bpy
import numpy as np
from bpy.app.handlers import persistent

from . import compute
from . import histogram_image
from . import loader
from . import preview_image
from . import ramp_sync
from . import ray_calc
from . import raycast_core as rc
from . import scene as sc
from . import table
from . import volume_object

__all__ = ["update_scene", "setup_scene", "select_pixel", "selected_records", "frame",
           "cached_frame", "cached_selected_records", "core_inputs", "settings_changed",
           "dataset_changed", "selection_changed", "volume_toggled", "table_changed",
           "table_replaced", "use_volume_file", "apply_recommended_transfer_function",
           "trilinear_changed", "selected_trilinear", "sample_selected", "highlighted_sample",
           "sub_ray_changed",
           "lattice_stride", "LATTICE_CELLS", "recast_after_undo", "render_key",
           "suspended", "is_suspended", "timing", "is_set_up", "register", "unregister"]

_STATES = {}
_suspend = 0
_busy = False
#: Above this many samples the spheres get fewer faces (the viewport stays responsive).
MANY_SAMPLES = 20000
#: The dataset a scene falls back to when its stored one is unknown.
DEFAULT_DATASET = "buckyball"
#: The voxel lattice draws at most this many cells along the grid's longest side.
LATTICE_CELLS = 32


class _State:
    """What the last successful update of a scene produced."""

    def __init__(self):
        self.frame = None
        self.transform_key = None
        self.good_source = None
        self.resolution = None
        self.timing = {}
        self.lattice_key = None


def _state(scene):
    return _STATES.setdefault(scene.session_uid, _State())


@contextlib.contextmanager
def suspended():
    """Property writes inside this block do not trigger updates."""
    global _suspend
    _suspend += 1
    try:
        yield
    finally:
        _suspend -= 1


def is_suspended():
    """Whether property callbacks are being ignored (inside :func:`suspended`)."""
    return _suspend > 0


def is_set_up(scene):
    """Whether the scene has the ray casting objects (so changes should recast)."""
    return any(sc.find_object(scene, r) is not None for r in ("rays", "samples", "screen"))


def _transform_key(objs):
    grid, cam = objs.get("grid"), objs.get("camera")
    key = []
    if grid is not None:
        key.append(tuple(round(v, 9) for row in grid.matrix_world for v in row))
    if cam is not None:
        key.append(tuple(round(v, 9) for row in cam.matrix_world for v in row))
        if cam.type == "CAMERA":
            d = cam.data
            key.append((d.type, d.lens, d.sensor_fit, d.sensor_width, d.sensor_height,
                        d.shift_x, d.shift_y))
    return tuple(key)


def _source(props):
    """What the scene shows: the dataset, or the file with the raw fields it was read with."""
    return (props.dataset, props.filepath, tuple(props.file_dims), props.file_dtype,
            tuple(props.file_spacing))


def _restore_source(props, source):
    """Set the settings back to :func:`_source`'s ``source`` (no updates run)."""
    with suspended():
        (props.dataset, props.filepath, props.file_dims, props.file_dtype,
         props.file_spacing) = source


def _sync_render_aspect(scene, width, height):
    # the camera's frame in the viewport (and F12) then matches the pixel screen
    r = scene.render
    want = max(1, round(r.resolution_x * height / width))
    if r.resolution_y != want or r.pixel_aspect_x != r.pixel_aspect_y:
        r.resolution_y = want
        r.pixel_aspect_x = r.pixel_aspect_y = 1.0


def update_scene(scene, raise_errors=False):
    """Recast the scene's rays with the core and rewrite its geometry in place.

    Returns the :class:`.compute.Frame` cast, or None when the scene is not set
    up or the update failed (then ``scene.raycast.last_error`` says why and the
    geometry is unchanged; with ``raise_errors`` the exception propagates).
    """
    global _busy
    if _busy:
        return None
    props = scene.raycast
    objs = {role: sc.find_object(scene, role) for role in sc.ROLES}
    state = _state(scene)
    W, H = props.screen_width, props.screen_height
    _busy = True
    try:
        t0 = time.perf_counter()
        try:
            vol = compute.load_volume(props)
            t_load = time.perf_counter()
            tf = compute.transfer_function_from_props(props)
            settings = compute.settings_from_props(props)
            if objs["grid"] is not None:
                vol.matrix = np.array(objs["grid"].matrix_world, dtype=np.float64)
            cam = compute.camera_from_object(objs["camera"], W, H)
            frame = compute.cast_frame(vol, tf, cam, settings, props.draw_sub_rays)
            t_cast = time.perf_counter()
            speed = props.animation_speed
            rays = compute.ray_arrays(frame, props.screen_distance, props.show_opacity,
                                      props.hide_no_hit_rays, speed, props.animate_sequentially)
            samples = compute.sample_arrays(frame, rays, props.show_opacity, speed)
            corners, colors = compute.screen_arrays(frame, props.screen_distance)
        except (ValueError, OSError, ImportError) as exc:
            _report(props, exc)
            state.transform_key = None  # the next transform change must try again
            if raise_errors:
                raise
            return None
        t_arrays = time.perf_counter()
        if objs["grid"] is not None:
            sc.write_grid(objs["grid"], vol.half_extent)
        _write_lattice(scene, vol, state)
        if objs["screen"] is not None:
            sc.write_screen(objs["screen"], corners, colors, H, W)
        fps = scene.render.fps / scene.render.fps_base
        anim = {"Animate": bool(props.animate), "Loop": bool(props.loop),
                "Period": float(rays["period"]), "Start Time": float(scene.frame_start / fps),
                "Speed": float(speed), "Selected Pixel": _selected_index(props)}
        if objs["rays"] is not None:
            sc.write_rays(objs["rays"], rays)
            sc.set_modifier_inputs(objs["rays"], dict(anim, Anchor=_anchor(objs)))
        if objs["samples"] is not None:
            sc.write_samples(objs["samples"], samples)
            subdiv = 2 if len(samples["positions"]) <= MANY_SAMPLES else 1
            sc.set_modifier_inputs(objs["samples"], dict(anim, Subdivisions=subdiv))
        _write_images(scene, frame, vol, tf)
        t_write = time.perf_counter()
        if state.resolution != (W, H):
            _sync_render_aspect(scene, W, H)
            state.resolution = (W, H)
        state.frame = frame
        _clamp_table_page(scene)
        state.transform_key = _transform_key(objs)
        state.good_source = _source(props)
        state.timing = {"load": t_load - t0, "cast": t_cast - t_load,
                        "arrays": t_arrays - t_cast, "write": t_write - t_arrays,
                        "total": time.perf_counter() - t0,
                        "rays": len(frame.records), "samples": len(samples["positions"])}
        _apply_sample_selection(scene)
        try:
            volume_object.sync_volume(scene, props.show_volume, vol, tf)
        except ImportError:  # no OpenVDB bindings in this Blender
            _report(props, RuntimeError(volume_object.NO_OPENVDB))
            if raise_errors:
                raise
        except (ValueError, OSError) as exc:
            _report(props, RuntimeError(f"the Volume object could not be made: {exc}"))
            if raise_errors:
                raise
        else:
            if props.last_error:
                props.last_error = ""
        return frame
    finally:
        _busy = False


def _write_lattice(scene, vol, state):
    """The voxel lattice of the setting, rewritten only when the grid or its placement
    changed."""
    mode = scene.raycast.voxel_lattice
    key = (mode, vol.shape, tuple(vol.spacing), vol.matrix.tobytes())
    if key == state.lattice_key and (mode == "NONE" or sc.find_object(scene, "lattice")):
        return
    if mode == "NONE":
        sc.write_lattice(scene, None, 0.0)
    else:
        segments, stride = vol.voxel_lattice(faces_only=mode == "FACES",
                                             max_cells=LATTICE_CELLS)
        voxel = float(np.linalg.norm(vol.index_to_world()[:3, :3], axis=0).min())
        sc.write_lattice(scene, segments, stride * voxel)
    state.lattice_key = key


def lattice_stride(vol):
    """Voxels per drawn lattice cell for a volume (1: every voxel boundary is drawn)."""
    return vol.lattice_stride(LATTICE_CELLS)


_ANCHOR_GREY = (0.5, 0.5, 0.5, 1.0)


def _anchor(objs):
    """The object lending the rays' tubes the active colour name ``raycast_color``.

    Realize Instances takes the name from a mesh that has one; the grid box (8 vertices,
    cheap to realize and drop) gets a grey ``raycast_color`` for it. The pixel screen no
    longer serves: its active colour is its per-corner copy, ``raycast_pixel_color``.
    """
    grid = objs.get("grid")
    if grid is None or grid.type != "MESH":
        return objs.get("screen")
    mesh = grid.data
    from . import geometry as geo
    from . import nodes
    name = nodes.COLOR_ATTRIBUTE
    a = mesh.attributes.get(name)
    if a is None or a.domain != "POINT" or len(a.data) != len(mesh.vertices):
        geo.write_attribute(mesh, name, np.tile(_ANCHOR_GREY, (len(mesh.vertices), 1)),
                            "POINT", "FLOAT_COLOR")
    if mesh.color_attributes.active_color_name != name:
        geo.set_active_color(mesh, name)
    return grid


def _write_images(scene, frame, vol, tf):
    """The render preview and the histogram follow every recast (failures only print)."""
    try:
        preview_image.write_preview(scene, frame)
        histogram_image.write_histogram(vol, tf)
    except (ValueError, RuntimeError, TypeError) as exc:
        print(f"Virtual Ray Caster: the preview images could not be written: {exc}")


def _report(props, exc):
    msg = str(exc) or type(exc).__name__
    print(f"Virtual Ray Caster: {msg}")
    props.last_error = msg


def _selected_index(props):
    r, c = props.selected_row, props.selected_col
    if 0 <= r < props.screen_height and 0 <= c < props.screen_width:
        return r * props.screen_width + c
    return -1


def timing(scene):
    """Seconds spent by the last update: load, cast, arrays, write, total (and counts)."""
    return dict(_state(scene).timing)


def frame(scene):
    """The last cast :class:`.compute.Frame` of the scene (cast now if there is none)."""
    f = _state(scene).frame
    if f is None:
        f = update_scene(scene)
    return f


def cached_frame(scene):
    """The last cast frame, or None: never casts (safe in a panel's draw())."""
    return _state(scene).frame


def core_inputs(scene, width=None, height=None):
    """``(volume, transfer function, camera, settings)`` of the scene, as the core takes them.

    The camera is the virtual camera at ``width`` x ``height`` (default: the pixel
    screen's resolution); the volume a shallow copy placed by the grid box, so a
    render in a thread is not moved under it. Raises ValueError/OSError like an update.
    """
    import copy
    props = scene.raycast
    vol = copy.copy(compute.load_volume(props))
    grid = sc.find_object(scene, "grid")
    if grid is not None:
        vol.matrix = np.array(grid.matrix_world, dtype=np.float64)
    tf = compute.transfer_function_from_props(props)
    settings = compute.settings_from_props(props)
    cam = compute.camera_from_object(sc.find_object(scene, "camera"),
                                     width or props.screen_width, height or props.screen_height)
    return vol, tf, cam, settings


def render_key(scene, width=None, height=None):
    """A text that changes whenever something a rendered image depends on changes: the
    settings, the table, the voxel grid and its placement, the virtual camera and the size
    (default: Render Image's); None when the scene cannot be cast (never loads or casts)."""
    props = scene.raycast
    try:
        settings = compute.settings_from_props(props)
        rows = [(round(r.density, 6), tuple(round(c, 6) for c in r.color))
                for r in props.transfer_function]
    except ValueError:
        return None
    parts = [repr(settings), repr(rows), props.dataset, props.filepath,
             tuple(props.file_dims), props.file_dtype,
             tuple(round(v, 6) for v in props.file_spacing),
             (width or props.render_width, height or props.render_height)]
    for role in ("grid", "camera"):
        ob = sc.find_object(scene, role)
        if ob is not None:
            parts.append(tuple(round(v, 6) for row in ob.matrix_world for v in row))
            if ob.type == "CAMERA":
                d = ob.data
                parts.append((d.type, round(d.lens, 6), round(d.sensor_width, 6),
                              round(d.sensor_height, 6), d.sensor_fit, d.shift_x, d.shift_y))
    return repr(parts)


def apply_recommended_transfer_function(props, name):
    """Replace the table with the core's recommended one for dataset ``name``."""
    table.set_rows(props, rc.datasets.recommended_transfer_function(name), active=0)
    ramp_sync.push(props)


def setup_scene(scene):
    """Build the ray casting scene (or complete it) and cast. Returns ``{role: object}``.

    Running it again reuses every object, material and node group. An empty
    table gets the dataset's recommended transfer function.
    """
    props = scene.raycast
    vol = compute.load_volume(props)  # fails early, before anything is made
    if not len(props.transfer_function):
        table.set_rows(props, table.default_rows(props, vol), active=0)
        props.table_owner = table.dataset_key(props)
    elif not props.table_owner:
        props.table_owner = table.dataset_key(props)
    objs = sc.setup_objects(scene, vol.half_extent)
    ramp_sync.ensure_ramp(props)
    _state(scene).resolution = None
    update_scene(scene, raise_errors=True)
    return objs


# -- callbacks ------------------------------------------------------------------------------
def settings_changed(scene):
    if _suspend or not is_set_up(scene):
        return
    update_scene(scene)


def volume_toggled(scene):
    settings_changed(scene)


def dataset_changed(scene):
    """A new dataset or file: load it, load its recommended table, recast; on failure undo."""
    if _suspend:
        return
    props = scene.raycast
    state = _state(scene)
    if props.dataset == "FILE" and not props.filepath:
        props.last_error = "choose a volume file (File Path) to cast through it"
        if state.good_source is not None and state.good_source[0] == "FILE":
            # the path of the file on screen was cleared: keep it (else every recast fails);
            # From File just picked has no file yet, and waits for one
            _restore_source(props, state.good_source)
        return
    if _load_in_background(scene, state):
        return
    try:
        vol = compute.load_volume(props)
    except (ValueError, OSError, ImportError) as exc:
        _report(props, exc)
        if state.good_source is not None:
            _restore_source(props, state.good_source)
        return
    # the user's table for this grid if they edited one before, else its recommended one
    try:
        table.switch_table(props, table.dataset_key(props),
                           lambda: table.default_rows(props, vol))
    except ValueError as exc:  # a remembered table the core refuses: use the default
        _report(props, exc)
        table.set_rows(props, table.default_rows(props, vol), active=0)
    ramp_sync.push(props)
    if is_set_up(scene):
        update_scene(scene)
    elif props.last_error:
        props.last_error = ""


def _load_in_background(scene, state):
    """A big file typed into File Path (or chosen with Voxel Grid > From File), in the GUI:
    hand it to the Open operator, which loads it behind a progress bar (Esc cancels) instead
    of freezing the window. Until it has loaded, the settings go back to the grid on screen,
    so a cancelled or failed load leaves them as they were. Returns True when handed over."""
    props = scene.raycast
    if not _gui() or props.dataset != "FILE":
        return False
    path = compute.file_path(props)
    if not loader.is_big(path) or compute.cached_volume(props) is not None:
        return False
    window = getattr(bpy.context, "window", None)
    # rc.load_volume's raw-file keywords are the Open operator's properties too
    kw = {k: v if k == "dtype" else tuple(v) for k, v in compute.file_arguments(props).items()}
    kw["filepath"] = path
    if state.good_source is not None:
        _restore_source(props, state.good_source)
    _later(lambda: _open_later(window, kw))
    return True


def _gui():
    return not bpy.app.background


def _later(fn):
    """Run ``fn`` from Blender's event loop, not inside a property update (and again after
    the seconds it returns, if any)."""
    bpy.app.timers.register(fn, first_interval=0.0)


def _open_later(window, kw):
    if "load" in loader.jobs:
        return 0.2  # another file is loading: this one after it (the timer runs again)
    # timers run without a window in the context; the operator's progress bar needs one
    wm = bpy.context.window_manager
    windows = list(wm.windows) if wm is not None else []
    if window is None or all(w.as_pointer() != window.as_pointer() for w in windows):
        window = windows[0] if windows else None
    override = {"window": window} if window is not None else {}
    with bpy.context.temp_override(**override):
        bpy.ops.raycast.open_volume("INVOKE_DEFAULT", **kw)
    return None  # once


def use_volume_file(scene, path, dims=None, dtype=None, spacing=None, volume=None):
    """Show the volume file ``path`` (raw fields as given), e.g. after the Open operator.

    ``volume``, when given, is the file already loaded (by the background loader),
    so it is not read again. Returns True when the scene now shows the file.
    """
    props = scene.raycast
    with suspended():
        props.file_dims = tuple(int(v) for v in dims) if dims else (0, 0, 0)
        props.file_dtype = dtype or "AUTO"
        props.file_spacing = tuple(float(v) for v in spacing) if spacing else (0.0, 0.0, 0.0)
        props.dataset = "FILE"
        props.filepath = path
        props.last_error = ""
    if volume is not None:
        compute.remember_volume(props, volume)
    dataset_changed(scene)
    return props.dataset == "FILE" and props.filepath == path and not props.last_error


def table_changed(scene):
    """A table row was edited: show it on the Color Ramp and recast."""
    if _suspend:
        return
    ramp_sync.push(scene.raycast)
    settings_changed(scene)


def table_replaced(scene):
    """The whole table was rewritten (preset, file, suggestion): the ramp follows, recast."""
    ramp_sync.push(scene.raycast)
    if is_set_up(scene):
        update_scene(scene)


def selection_changed(scene):
    if _suspend:
        return
    _apply_selection(scene)


def _apply_selection(scene):
    props = scene.raycast
    index = _selected_index(props)
    for role in ("rays", "samples"):
        ob = sc.find_object(scene, role)
        if ob is not None:
            sc.set_modifier_inputs(ob, {"Selected Pixel": index})
    with suspended():  # a new ray's calculation starts at its first page and sub-ray
        if props.ray_table_page:
            props.ray_table_page = 0
        if props.selected_sub_ray:
            props.selected_sub_ray = 0
    _apply_sample_selection(scene)
    f = _state(scene).frame
    if f is not None:  # frame the selected pixel in the render preview
        try:
            preview_image.write_preview(scene, f)
        except (ValueError, RuntimeError, TypeError) as exc:
            print(f"Virtual Ray Caster: the render preview could not be written: {exc}")


def _clamp_table_page(scene):
    """Keep the Ray Calculation table's page within the selected ray's pages (a recast can
    shorten the ray: another method, a larger sample distance)."""
    props = scene.raycast
    rec = ray_calc.record_of_selection(cached_selected_records(scene), props.selected_sub_ray)
    if rec is None or not props.ray_table_page:
        return
    last = ray_calc.page_count(len(rec.table()), props.ray_table_rows) - 1
    if props.ray_table_page > last:
        with suspended():
            props.ray_table_page = last


def trilinear_changed(scene):
    if _suspend:
        return
    _apply_sample_selection(scene)


def sub_ray_changed(scene):
    """Keep the sub-ray within the selected pixel's drawn rays, then redraw its sample."""
    if _suspend:
        return
    props = scene.raycast
    count = len(cached_selected_records(scene))
    if count and props.selected_sub_ray > count - 1:
        with suspended():
            props.selected_sub_ray = count - 1
    _apply_sample_selection(scene)


def sample_selected(scene):
    """The selected sample changed: highlight it and redraw its trilinear cell."""
    if _suspend:
        return
    _apply_sample_selection(scene)


def selected_trilinear(scene):
    """``(breakdown, n)`` of the chosen sample of the selected ray in the last cast (see
    :func:`.compute.trilinear_of`), or None (no selection, a miss): never casts."""
    props = scene.raycast
    f = _state(scene).frame
    rec = ray_calc.record_of_selection(cached_selected_records(scene), props.selected_sub_ray)
    if f is None or rec is None:
        return None
    return compute.trilinear_of(f, rec, props.selected_sample)


def highlighted_sample(scene):
    """``(drawn ray, sample index)`` of the selected sample (0-based, as the samples object's
    ``raycast_ray`` and ``raycast_index``), or ``(-1, -1)``: never casts."""
    props = scene.raycast
    f = _state(scene).frame
    if f is None or props.selected_sample < 1 or _selected_index(props) < 0:
        return -1, -1
    if (f.width, f.height) != (props.screen_width, props.screen_height):
        return -1, -1
    rays = np.flatnonzero(f.pixel == props.selected_row * f.width + props.selected_col)
    if not rays.size:
        return -1, -1
    ray = int(rays[max(0, min(props.selected_sub_ray, rays.size - 1))])
    n = len(f.records[ray])
    if not n:
        return -1, -1
    return ray, min(props.selected_sample, n) - 1


def _apply_sample_selection(scene):
    """Highlight the selected sample and draw its Trilinear Cell (or empty the cell: off,
    nothing selected)."""
    props = scene.raycast
    samples = sc.find_object(scene, "samples")
    if samples is not None:
        ray, index = highlighted_sample(scene)
        sc.set_modifier_inputs(samples, {"Selected Ray": ray, "Selected Sample": index})
    ob = sc.find_object(scene, "trilinear")
    got = selected_trilinear(scene) if props.show_trilinear and is_set_up(scene) else None
    if got is None:
        if ob is not None:
            sc.write_trilinear(ob, None)
        return
    f = _state(scene).frame
    if ob is None:
        ob = sc.ensure_trilinear_object(scene)
    sc.write_trilinear(ob, compute.trilinear_arrays(got[0], f.tf, f.volume))


def select_pixel(scene, row, col):
    """Select pixel (row, col): highlight its ray and return its RayRecords.

    ``row = col = -1`` clears the selection. Raises ``ValueError`` for a pixel
    outside the screen (the selection is then unchanged).
    """
    props = scene.raycast
    if (row, col) != (-1, -1) and not (0 <= row < props.screen_height
                                       and 0 <= col < props.screen_width):
        raise ValueError(f"pixel (row {row}, column {col}) is outside the "
                         f"{props.screen_height} x {props.screen_width} screen")
    with suspended():
        props.selected_row, props.selected_col = row, col
    _apply_selection(scene)
    return selected_records(scene)


def selected_records(scene):
    """The RayRecords of the selected pixel (its drawn ray, or its sub-rays); [] if none."""
    props = scene.raycast
    if _selected_index(props) < 0:
        return []
    f = frame(scene)
    return f.records_of(props.selected_row, props.selected_col) if f is not None else []


def cached_selected_records(scene):
    """:func:`selected_records` from the last cast only (never casts: safe in draw())."""
    props = scene.raycast
    f = _state(scene).frame
    if f is None or _selected_index(props) < 0:
        return []
    if (f.width, f.height) != (props.screen_width, props.screen_height):
        return []
    return f.records_of(props.selected_row, props.selected_col)


# -- handlers -------------------------------------------------------------------------------
@persistent
def _on_depsgraph_update(scene, depsgraph):
    if _suspend or _busy:
        return
    moved = False
    for u in depsgraph.updates:
        idb = u.id.original if u.id.is_evaluated else u.id
        if isinstance(idb, bpy.types.Object):
            if u.is_updated_transform and idb.get("raycast_role") in ("grid", "camera"):
                moved = True
                break
        elif isinstance(idb, bpy.types.Camera):
            moved = True  # lens or sensor of (maybe) the virtual camera
            break
    if not moved:
        return
    scene = scene.original if scene.is_evaluated else scene
    if not hasattr(scene, "raycast") or not is_set_up(scene):
        return
    objs = {r: sc.find_object(scene, r) for r in ("grid", "camera")}
    if _transform_key(objs) != _state(scene).transform_key:
        update_scene(scene)


@persistent
def _on_load_post(*_args):
    _STATES.clear()
    compute.clear_cache()
    volume_object.clear_cache()
    histogram_image.clear_cache()
    ramp_sync.forget()
    # a job of the file before (its modal operator is gone) must not block the operators
    from . import loader
    for job in loader.jobs.values():
        job.cancel()
    loader.jobs.clear()
    unknown = []
    for scene in bpy.data.scenes:
        p = getattr(scene, "raycast", None)
        if p is not None and p.dataset == "":
            # a stored value that names no item (a file of an add-on whose values were
            # rounded by the menu, or a dataset since removed): the default, said aloud
            with suspended():
                p.dataset = DEFAULT_DATASET
            unknown.append(p)
    for scene in bpy.data.scenes:  # saved while loading or rendering: not any more
        p = getattr(scene, "raycast", None)
        if p is not None and (p.loading or p.rendering or p.load_progress or p.render_progress):
            with suspended():
                p.loading = p.rendering = False
                p.load_progress = p.render_progress = 0.0
    # recast every set-up scene: the preview, histogram and render images are generated
    # images and the sidebar icons live in memory, so neither comes back from the file;
    # .vdb files live in the session's temp folder and are written again; colours of files
    # saved before they were linearised are rewritten too
    for scene in bpy.data.scenes:
        if hasattr(scene, "raycast") and is_set_up(scene):
            # matrix_world is not saved (runtime data): evaluate it before casting from it
            if scene.view_layers:
                scene.view_layers[0].update()
            sc.upgrade_node_groups(scene)   # a file of an older version of the add-on
            update_scene(scene)
    for p in unknown:
        _report(p, RuntimeError(f"the file's voxel grid is not one this add-on knows; showing "
                                f"{DEFAULT_DATASET} (choose another in the Voxel Grid panel)"))


@persistent
def _on_save_pre(*_args):
    # the rendered image is a generated image (its pixels are not saved) and it is not
    # recast on load (a whole render): pack it into the file, as it is now
    img = preview_image.find_image("render")
    if img is not None and img.has_data and img.size[0] > 0:
        preview_image.pack(img)


@persistent
def _on_undo(*_args):
    # undo restored older geometry and settings: recast from them, from the event loop
    # (the Ray Calculation panel, the sample count and the preview need a cast frame)
    _STATES.clear()
    ramp_sync.forget()
    _later(recast_after_undo)


def recast_after_undo():
    """Recast every set-up scene (after an undo or redo; the timer runs it once)."""
    for scene in bpy.data.scenes:
        if hasattr(scene, "raycast") and is_set_up(scene) and _state(scene).frame is None:
            update_scene(scene)
    return None


_HANDLERS = ((bpy.app.handlers.depsgraph_update_post, _on_depsgraph_update),
             (bpy.app.handlers.load_post, _on_load_post),
             (bpy.app.handlers.save_pre, _on_save_pre),
             (bpy.app.handlers.undo_post, _on_undo),
             (bpy.app.handlers.redo_post, _on_undo))


def _remove_handlers():
    # by module and name: a reloaded add-on's old functions are other objects
    for handlers, fn in _HANDLERS:
        for h in list(handlers):
            if getattr(h, "__module__", None) == __name__ and h.__name__ == fn.__name__:
                handlers.remove(h)


def register():
    _remove_handlers()
    for handlers, fn in _HANDLERS:
        handlers.append(fn)


def unregister():
    _remove_handlers()
    _STATES.clear()
    compute.clear_cache()
    volume_object.clear_cache()
    histogram_image.clear_cache()
