"""The "Ray Casting" tab of the 3D viewport's sidebar: the controls of the thesis's chapter 3.

Panels, in order: Voxel Grid, Ray Casting, Transfer Function (with its Histogram and
Color Ramp sub-panels), Render, Ray Calculation (Legend, Formulas, Table, Trilinear
Interpolation), Animation and
Tutorial. draw() only reads: it never casts or writes data (the cached frame and volume
are used; a Color Ramp edit seen while drawing is applied on a timer).
"""

import os
import textwrap

import bpy
import numpy as np

from . import compute, icons, live, preview_image, ramp_sync, ray_calc, tutorial, volume_object
from .raycast_core.trilinear import CORNER_OFFSETS
from . import ui_operators
from .ui_operators import PRESET_ITEMS

__all__ = ["classes", "CATEGORY"]

CATEGORY = "Ray Casting"


def _width(context):
    region = getattr(context, "region", None)
    prefs = getattr(context, "preferences", None)
    scale = prefs.system.ui_scale if prefs is not None else 1.0
    if not scale or scale <= 0:  # 0 in background mode
        scale = 1.0
    width = region.width if region is not None and region.width > 1 else 300
    return width / scale


def _chars(context):
    """About how many characters of label text fit across the panel."""
    return max(20, int(_width(context) / 7.0) - 3)   # wide letters (m, w) need the margin


def _labels(layout, text, context, icon="NONE", inset=0):
    """``text`` as wrapped labels; ``inset``: characters less room (boxes, icons)."""
    col = layout.column(align=True)
    col.scale_y = 0.8
    room = _chars(context) - inset - (4 if icon != "NONE" else 0)
    for i, line in enumerate(tutorial.wrap(text, room)):
        col.label(text=line, icon=icon if i == 0 else "NONE")
    return col


def _size(nbytes):
    """A file or array size for a label: KB below a megabyte (a 32^3 grid is 32 KB)."""
    if nbytes < 2 ** 20:
        return f"{nbytes / 2 ** 10:.0f} KB"
    return f"{nbytes / 2 ** 20:.1f} MB"


def _icon_scale(context):
    return max(4.0, min(20.0, (_width(context) - 30) / 20.0))


class _Panel:
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = CATEGORY

    @classmethod
    def poll(cls, context):
        return context.scene is not None and hasattr(context.scene, "raycast")


# -- voxel grid -----------------------------------------------------------------------------
class RAYCAST_MT_local_volumes(bpy.types.Menu):
    """Real volumes found on this computer (raw files with JSON sidecars in $RAYCAST_DATA)"""

    bl_idname = "RAYCAST_MT_local_volumes"
    bl_label = "Local Volumes"

    def draw(self, context):
        layout = self.layout
        from .properties import local_volumes, local_volumes_folder
        found = local_volumes(context)
        if not found:
            folder = local_volumes_folder(context)
            if folder and not os.path.isdir(folder):
                layout.label(text=f"The Local Volumes folder does not exist: {folder}",
                             icon="ERROR")
            layout.label(text="No local volumes found: choose their folder in the add-on's "
                              "preferences")
            return
        for lv in found:
            nx, ny, nz = lv.dims
            text = f"{lv.name}  ({nx} x {ny} x {nz} {lv.dtype}, {_size(lv.nbytes)})"
            op = layout.operator("raycast.open_volume", text=text, icon="VOLUME_DATA")
            op.filepath = str(lv.path)


class RAYCAST_PT_voxel_grid(_Panel, bpy.types.Panel):
    """The voxel grid the rays are cast through"""

    bl_idname = "RAYCAST_PT_voxel_grid"
    bl_label = "Voxel Grid"
    bl_order = 0

    def draw(self, context):
        layout = self.layout
        scene = context.scene
        p = scene.raycast
        if p.last_error:
            box = layout.box()
            box.alert = True
            _labels(box, p.last_error, context, icon="ERROR", inset=3)
        if not live.is_set_up(scene):
            row = layout.row()
            row.scale_y = 1.4
            row.operator("raycast.setup_scene", icon="SCENE_DATA")
        else:
            row = layout.row(align=True)
            row.operator("raycast.setup_scene", text="Set Up Again", icon="SCENE_DATA")
            row.operator("raycast.update", text="Recast", icon="FILE_REFRESH")
        layout.prop(p, "dataset", text="")
        row = layout.row(align=True)
        row.menu("RAYCAST_MT_local_volumes", text="Local Volumes")
        row.operator("raycast.open_volume", text="Open...").filepath = ""
        if p.dataset == "FILE":
            layout.prop(p, "filepath", text="")
        if p.loading:
            row = layout.row(align=True)
            row.progress(factor=p.load_progress, type="BAR",
                         text=f"Loading... {100 * p.load_progress:.0f}%  (Esc cancels)")
            row.operator("raycast.cancel_job", text="", icon="CANCEL").kind = "load"
        vol = compute.cached_volume(p)
        box = layout.box()
        col = box.column(align=True)
        if vol is None:
            col.label(text="Not loaded yet", icon="INFO")
        else:
            nx, ny, nz = vol.shape
            name = vol.name or (os.path.basename(p.filepath) if p.dataset == "FILE" else p.dataset)
            col.label(text=f"{name}", icon="VOLUME_DATA")
            col.label(text=f"Dimensions: {nx} x {ny} x {nz} voxels")
            col.label(text=f"Data type: {vol.dtype}  ({_size(vol.nbytes)})")
            sx, sy, sz = (float(v) for v in vol.spacing)
            col.label(text=f"Spacing: {sx:.4g} x {sy:.4g} x {sz:.4g}")
            lo, hi = vol.value_range
            col.label(text=f"Value range: {lo:.6g} to {hi:.6g} (densities 0 to 1)")
        layout.label(text="Voxel Lattice:")
        layout.row().prop(p, "voxel_lattice", expand=True)
        if p.voxel_lattice != "NONE" and vol is not None:
            k = live.lattice_stride(vol)
            if k > 1:
                _labels(layout, f"Every {k}th voxel boundary: {max(vol.shape)} voxels along "
                        f"the longest side are too many lines to draw one by one.", context)
        row = layout.row()
        row.active = volume_object.openvdb_available()
        row.prop(p, "show_volume")
        if not row.active:
            _labels(layout, "This Blender has no OpenVDB Python module, so no Volume object "
                    "(the rays and images do not need it).", context, icon="INFO")


# -- ray casting ----------------------------------------------------------------------------
class RAYCAST_PT_ray_casting(_Panel, bpy.types.Panel):
    """How the rays sample the grid and composite their samples"""

    bl_idname = "RAYCAST_PT_ray_casting"
    bl_label = "Ray Casting"
    bl_order = 1

    def draw(self, context):
        layout = self.layout
        scene = context.scene
        p = scene.raycast
        layout.label(text="Compositing Method:")
        layout.prop(p, "method", text="")
        layout.prop(p, "sample_distance", text="Distance Between Samples", slider=True)
        samples = live.timing(scene).get("samples", 0)
        if samples > live.MANY_SAMPLES:
            col = layout.column(align=True)
            col.alert = True
            _labels(col, f"{samples} samples are drawn: Blender may get slow. Slide the "
                         "distance down carefully, or use fewer pixels.", context, icon="ERROR")
        elif samples:
            layout.label(text=f"{samples} samples drawn", icon="INFO")
        row = layout.row()
        row.active = p.method == "first"
        row.prop(p, "density_matching_value", text="Density Matching (Y)", slider=True)
        row = layout.row(align=True)
        row.active = p.method == "first"
        row.prop(p, "shading")
        sub = row.row(align=True)
        sub.active = p.method == "first" and p.shading
        sub.prop(p, "ambient", slider=True)
        row = layout.row()
        row.active = p.method == "accumulate"
        row.prop(p, "opacity_cutoff", text="Opacity Cutoff (X)", slider=True)
        col = layout.column()
        col.prop(p, "show_opacity")
        col.prop(p, "hide_no_hit_rays")
        row = layout.row()
        row.active = p.method in ("accumulate", "first")
        row.prop(p, "early_ray_termination")
        row = layout.row()
        row.active = p.method == "accumulate"      # the others use the table's alpha as it is
        row.prop(p, "opacity_correction")
        row = layout.row()
        row.active = p.opacity_correction and p.method == "accumulate"
        row.prop(p, "reference_distance")
        layout.prop(p, "supersampling")
        row = layout.row()
        row.active = p.supersampling > 1
        row.prop(p, "draw_sub_rays")
        # the option that buys accuracy for the chosen method, then jitter (any method)
        box = layout.box()
        box.label(text="Accuracy:")
        if p.method == "accumulate":
            row = box.row()
            row.active = p.opacity_correction      # its table integrates the corrected medium
            row.prop(p, "preintegrated")
            if p.preintegrated and not p.opacity_correction:
                _labels(box, "Pre-integration needs Opacity Correction on.", context,
                        icon="ERROR")
        elif p.method == "maximum":
            box.prop(p, "exact_maximum")
        elif p.method == "first":
            box.label(text="Hit Refinement:")
            box.prop(p, "hit_refinement", text="")
        row = box.row()
        row.active = not (p.method == "accumulate" and p.preintegrated)   # no wood grain there
        row.prop(p, "jitter")
        layout.label(text="Pixel Screen:")
        row = layout.row(align=True)
        row.prop(p, "screen_width", text="X")
        row.prop(p, "screen_height", text="Y")
        layout.prop(p, "screen_distance", text="Distance")
        layout.prop(p, "background")


# -- transfer function ----------------------------------------------------------------------
class RAYCAST_UL_transfer_function(bpy.types.UIList):
    """The colour lookup table, one row per density, always shown sorted by density"""

    bl_idname = "RAYCAST_UL_transfer_function"

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname,
                  index=0, flt_flag=0):
        row = layout.row(align=True)
        row.prop(item, "density", text="", emboss=True)
        row.prop(item, "color", text="")

    def filter_items(self, context, data, propname):
        rows = getattr(data, propname)
        from .table import sorted_order
        order = sorted_order([r.density for r in rows])
        neworder = [0] * len(order)
        for pos, orig in enumerate(order):
            neworder[orig] = pos
        return [self.bitflag_filter_item] * len(order), neworder


class RAYCAST_MT_tf_presets(bpy.types.Menu):
    """Transfer functions: the voxel grid's recommended one and the thesis's tables"""

    bl_idname = "RAYCAST_MT_tf_presets"
    bl_label = "Presets"

    def draw(self, context):
        layout = self.layout
        for ident, name, _desc in PRESET_ITEMS:
            layout.operator("raycast.tf_preset", text=name).preset = ident
            if ident == "RECOMMENDED":
                layout.separator()


class RAYCAST_PT_transfer_function(_Panel, bpy.types.Panel):
    """The colour lookup table from density to colour and opacity"""

    bl_idname = "RAYCAST_PT_transfer_function"
    bl_label = "Transfer Function"
    bl_order = 2

    def draw(self, context):
        layout = self.layout
        p = context.scene.raycast
        row = layout.row()
        row.template_list("RAYCAST_UL_transfer_function", "", p, "transfer_function", p,
                          "transfer_function_index", rows=5)
        col = row.column(align=True)
        col.operator("raycast.tf_add_row", text="", icon="ADD")
        col.operator("raycast.tf_remove_row", text="", icon="REMOVE")
        col.separator()
        col.operator("raycast.tf_move_row", text="", icon="TRIA_UP").direction = "UP"
        col.operator("raycast.tf_move_row", text="", icon="TRIA_DOWN").direction = "DOWN"
        col.separator()
        col.menu("RAYCAST_MT_tf_presets", text="", icon="PRESET")
        layout.label(text=f"{len(p.transfer_function)} rows: density, then RGBA")
        layout.operator("raycast.tf_suggest", icon="SHADERFX")
        row = layout.row(align=True)
        row.operator("raycast.tf_load", text="Load JSON...", icon="FILE_FOLDER")
        row.operator("raycast.tf_save", text="Save JSON...", icon="FILE_TICK").filepath = ""


class RAYCAST_PT_transfer_function_histogram(_Panel, bpy.types.Panel):
    """The density histogram of the voxel grid, full and ignoring densities under 0.07"""

    bl_idname = "RAYCAST_PT_transfer_function_histogram"
    bl_label = "Histogram"
    bl_parent_id = "RAYCAST_PT_transfer_function"
    bl_order = 2  # the parent's: re-registering in bl_order keeps parents first

    def draw(self, context):
        layout = self.layout
        from .histogram_image import HISTOGRAM_ICON
        icon = icons.icon_id(HISTOGRAM_ICON)
        if preview_image.find_image("histogram") is None:
            layout.label(text="Set up the scene to see the histogram", icon="INFO")
            return
        if icon:
            layout.template_icon(icon_value=icon, scale=_icon_scale(context))
        col = layout.column(align=True)
        col.scale_y = 0.8
        col.label(text="Top: all densities, 0 to 1")
        col.label(text="Bottom: densities under 0.07 ignored")
        col.label(text="Orange lines: the table's densities")
        col.label(text="Curve: the table's opacity, in its colours")
        col.label(text="   (alpha 0 at each half's bottom, 1 at its top)")
        layout.operator("raycast.open_image", text="Open in Image Editor",
                        icon="IMAGE_DATA").image = "HISTOGRAM"


class RAYCAST_PT_transfer_function_ramp(_Panel, bpy.types.Panel):
    """The table as a graph: Blender's Color Ramp, kept in step with the rows"""

    bl_idname = "RAYCAST_PT_transfer_function_ramp"
    bl_label = "Color Ramp"
    bl_parent_id = "RAYCAST_PT_transfer_function"
    bl_order = 2

    def draw(self, context):
        layout = self.layout
        p = context.scene.raycast
        node = ramp_sync.find_node()
        if node is None:
            layout.operator("raycast.tf_show_ramp", icon="NODE_TEXTURE")
            return
        if ramp_sync.needs_pull(p):
            ramp_sync.schedule_pull()  # applied on a timer: draw() may not write
        layout.template_color_ramp(node, "color_ramp", expand=True)
        if ramp_sync.ramp_is_partial(p):
            col = layout.column(align=True)
            col.alert = True
            _labels(col, f"The table has {len(p.transfer_function)} rows; a Color Ramp holds "
                         "32, so this shows it resampled (edit the table).", context)
        else:
            _labels(layout, "Each stop is a row: its place is the density, its colour and "
                            "alpha the row's RGBA (interpolated linearly).", context)


# -- render ---------------------------------------------------------------------------------
class RAYCAST_PT_render(_Panel, bpy.types.Panel):
    """The render preview, picking a pixel, and rendering an image"""

    bl_idname = "RAYCAST_PT_render"
    bl_label = "Render"
    bl_order = 3

    def draw(self, context):
        layout = self.layout
        scene = context.scene
        p = scene.raycast
        icon = icons.icon_id(preview_image.PREVIEW_ICON)
        if preview_image.find_image("preview") is None:
            layout.label(text="Set up the scene to see the render preview", icon="INFO")
        else:
            if icon:
                layout.template_icon(icon_value=icon, scale=_icon_scale(context))
            layout.operator("raycast.open_image", text="Open Preview in Image Editor",
                            icon="IMAGE_DATA").image = "PREVIEW"
            _labels(layout, "Click a pixel there to see how its colour is calculated.",
                    context)
        box = layout.box()
        box.label(text="Selected Pixel", icon="RESTRICT_SELECT_OFF")
        row = box.row(align=True)
        row.prop(p, "selected_row", text="Row")
        row.prop(p, "selected_col", text="Column")
        op = row.operator("raycast.select_pixel", text="", icon="X")
        op.row, op.col = -1, -1
        col = layout.column(align=True)
        row = col.row(align=True)
        row.prop(p, "render_width")
        row.prop(p, "render_height")
        row = col.row(align=True)
        row.prop(p, "render_save_png")
        sub = row.row(align=True)
        sub.active = p.render_save_png
        sub.prop(p, "render_filepath", text="")
        if p.rendering:
            row = layout.row(align=True)
            row.progress(factor=p.render_progress, type="BAR",
                         text=f"Rendering... {100 * p.render_progress:.0f}%  (Esc cancels)")
            row.operator("raycast.cancel_job", text="", icon="CANCEL").kind = "render"
        else:
            row = layout.row()
            row.scale_y = 1.3
            row.operator("raycast.render_image", icon="RENDER_STILL")
            if p.last_render:
                layout.label(text=p.last_render, icon="TIME")
            if ui_operators.render_is_stale(context.scene):
                _labels(layout, "The rendered image is older than the scene: Render Image "
                        "again to see the changes.", context, icon="INFO")
        col = layout.column(align=True)
        col.operator("raycast.open_image", icon="IMAGE_DATA").image = "RENDER"
        col.operator("raycast.fly_to_camera", icon="VIEW_CAMERA")


# -- ray calculation ------------------------------------------------------------------------
def _calc_record(context):
    p = context.scene.raycast
    records = live.cached_selected_records(context.scene)
    return records, ray_calc.record_of_selection(records, p.selected_sub_ray)


class RAYCAST_PT_ray_calculation(_Panel, bpy.types.Panel):
    """How the selected ray's composited colour is calculated (the ray calculation window)"""

    bl_idname = "RAYCAST_PT_ray_calculation"
    bl_label = "Ray Calculation"
    bl_order = 4

    def draw(self, context):
        layout = self.layout
        p = context.scene.raycast
        records, rec = _calc_record(context)
        if rec is None:
            _labels(layout, "Select a pixel: click it in the render preview (Image Editor) or "
                            "set Row and Column in the Render panel.", context, icon="INFO")
            if p.selected_row >= 0 and live.cached_frame(context.scene) is None:
                layout.operator("raycast.update", text="Cast the Rays", icon="FILE_REFRESH")
            return
        layout.label(text=f"Pixel: row {p.selected_row}, column {p.selected_col}",
                     icon_value=icons.swatch(rec.color, checker=False))
        layout.label(text=f"Method: {p.method.title()}")
        if len(records) > 1:
            row = layout.row(align=True)
            row.prop(p, "selected_sub_ray")
            row.label(text=f"0 to {len(records) - 1} ({len(records)} sub-rays)")
        _labels(layout, ray_calc.summary(rec), context)


class RAYCAST_PT_ray_calculation_legend(_Panel, bpy.types.Panel):
    bl_idname = "RAYCAST_PT_ray_calculation_legend"
    bl_label = "Legend"
    bl_parent_id = "RAYCAST_PT_ray_calculation"
    bl_order = 4

    def draw(self, context):
        col = self.layout.column(align=True)
        room = _chars(context) - 8
        for symbol, meaning in ray_calc.legend():
            for i, line in enumerate(tutorial.wrap(meaning, room)):
                split = col.split(factor=0.16)
                split.scale_y = 0.8
                split.label(text=symbol if i == 0 else "")
                split.label(text=line)


class RAYCAST_PT_ray_calculation_formulas(_Panel, bpy.types.Panel):
    bl_idname = "RAYCAST_PT_ray_calculation_formulas"
    bl_label = "Formulas"
    bl_parent_id = "RAYCAST_PT_ray_calculation"
    bl_order = 4

    def draw(self, context):
        p = context.scene.raycast
        box = self.layout.box()
        col = box.column(align=True)
        col.scale_y = 0.8
        col.label(text=f"{p.method.title()}:")
        try:
            settings = compute.settings_from_props(p)   # with the options' notes
        except ValueError:
            settings = None
        for line in ray_calc.formula_lines(p.method, settings):
            for part in textwrap.wrap(line, max(16, _chars(context) - 3),
                                      subsequent_indent="      ") or [""]:
                col.label(text=part)


def _sample_button(layout, n, chosen, label=None):
    """A table row's n: a radio button selecting that sample (highlighted in the viewport,
    broken down under Trilinear Interpolation; clicking the selected one clears it), then
    ``label`` (default n) as text: the icon-only button never cuts the number short."""
    row = layout.row(align=True)
    op = row.operator("raycast.select_sample", text="", emboss=False,
                      icon="RADIOBUT_ON" if chosen else "RADIOBUT_OFF")
    op.n = int(n)
    row.label(text=n if label is None else label)


class RAYCAST_PT_ray_calculation_table(_Panel, bpy.types.Panel):
    bl_idname = "RAYCAST_PT_ray_calculation_table"
    bl_label = "Table"
    bl_parent_id = "RAYCAST_PT_ray_calculation"
    bl_order = 4

    def draw(self, context):
        layout = self.layout
        p = context.scene.raycast
        _records, rec = _calc_record(context)
        if rec is None:
            layout.label(text="No ray selected")
            return
        rows = rec.table()
        page_rows, page, pages = ray_calc.page_of(rows, p.ray_table_page, p.ray_table_rows)
        wide = _width(context) >= 430
        col = layout.column(align=True)
        col.scale_y = 0.85
        room = _chars(context)
        self._row(col, wide, header=True, room=room)
        for row in page_rows:
            cells = ray_calc.row_cells(row)
            if "label" in cells:
                r = col.row()
                r.alert = True
                r.label(text=f"--- {cells['label']} ---", icon="CANCEL")
                continue
            self._row(col, wide, cells=cells, raw=row, room=room,
                      chosen=row["n"] == p.selected_sample)
        if not rows:
            col.label(text="No samples: the ray misses the voxel grid")
        row = layout.row(align=True)
        row.operator("raycast.ray_table_page", text="", icon="REW").direction = "FIRST"
        row.operator("raycast.ray_table_page", text="", icon="TRIA_LEFT").direction = "PREVIOUS"
        row.label(text=f"Page {page + 1} of {pages}")
        row.operator("raycast.ray_table_page", text="", icon="TRIA_RIGHT").direction = "NEXT"
        row.operator("raycast.ray_table_page", text="", icon="FF").direction = "LAST"
        layout.prop(p, "ray_table_rows")
        row = layout.row(align=True)
        row.operator("raycast.ray_table_copy", icon="COPYDOWN")
        row.operator("raycast.ray_table_save_csv", text="Save CSV...",
                     icon="FILE_TICK").filepath = ""

    @staticmethod
    def _row(col, wide, header=False, cells=None, raw=None, room=40, chosen=False):
        if wide:  # n | d | c & o | C | O on one line
            split = col.split(factor=0.1)
            if header:
                split.label(text="n")
            else:
                _sample_button(split, cells["n"], chosen)
            split = split.split(factor=0.13)
            split.label(text="d" if header else cells["d"])
            split = split.split(factor=0.5)
            if header:
                split.label(text="c & o")
            else:
                split.label(text=f"{cells['c']} {cells['o']}",
                            icon_value=icons.swatch(raw["color"][:3] + (raw["opacity"],)))
            split = split.split(factor=0.75)
            if header:
                split.label(text="C")
            else:
                split.label(text=cells["C"],
                            icon_value=icons.swatch(raw["composited_color"], checker=False))
            split.label(text="O" if header else cells["O"])
            return
        # narrow: two lines per sample; n and d | c & o: swatch, o | C, O: swatch, O
        split = col.split(factor=0.42)
        if header:
            split.label(text="      n   d")
        else:
            _sample_button(split, cells["n"], chosen, f"{cells['n']}  {cells['d']}")
        sub = split.split(factor=0.5)
        if header:
            sub.label(text="c & o")
            sub.label(text="C, O")
        else:
            sub.label(text=cells["o"],
                      icon_value=icons.swatch(raw["color"][:3] + (raw["opacity"],)))
            sub.label(text=cells["O"],
                      icon_value=icons.swatch(raw["composited_color"], checker=False))
        if room >= 48:  # c and C on one more line (digits are wider than the average)
            col.label(text="   c (r g b) | C (r g b)" if header else
                      f"   {cells['c']} | {cells['C']}")
        else:  # on two
            col.label(text="   c (r g b)" if header else f"   c {cells['c']}")
            col.label(text="   C (r g b)" if header else f"   C {cells['C']}")


class RAYCAST_PT_ray_calculation_trilinear(_Panel, bpy.types.Panel):
    """How the chosen sample's density is interpolated from the 8 voxels around it"""

    bl_idname = "RAYCAST_PT_ray_calculation_trilinear"
    bl_label = "Trilinear Interpolation"
    bl_parent_id = "RAYCAST_PT_ray_calculation"
    bl_order = 4

    def draw_header(self, context):
        self.layout.prop(context.scene.raycast, "show_trilinear", text="")

    def draw(self, context):
        layout = self.layout
        p = context.scene.raycast
        _records, rec = _calc_record(context)
        if rec is None:
            layout.label(text="No ray selected")
            return
        if not len(rec):
            layout.label(text="No samples: the ray misses the voxel grid")
            return
        row = layout.row(align=True)
        row.prop(p, "selected_sample", text="Sample n")
        row.label(text=f"of {len(rec)}")
        got = live.selected_trilinear(context.scene)
        if got is None:
            _labels(layout, "Choose a sample: click its n in the Table, or set Sample n.",
                    context, icon="INFO")
            return
        b, n = got
        room = max(16, _chars(context) - 3)
        if n != p.selected_sample:
            _labels(layout, f"The ray has {len(rec)} samples: showing sample {n}.", context,
                    icon="INFO")
        if rec.front_densities is not None:
            _labels(layout, "Pre-integrated: each row's density is at its segment's back end.",
                    context)
        box = layout.box()
        col = box.column(align=True)
        col.scale_y = 0.8
        lines = b.lines()
        lerps = ("c0", "c1", "d = ")   # c00 ... c11, c0, c1 and d: the seven lerps
        head = [ln for ln in lines[:6] if not ln.startswith(("d0", "d1") + lerps)]
        for line in head:
            for part in textwrap.wrap(line, room, subsequent_indent="   ") or [""]:
                col.label(text=part)
        # the 8 voxels: their density's colour, (i, j, k), density and weight
        col = layout.column(align=True)
        col.scale_y = 0.85
        tf = live.cached_frame(context.scene).tf
        colours = tf(np.clip(b.densities, 0.0, 1.0)) if tf is not None else None
        for c, (off, vox) in enumerate(zip(CORNER_OFFSETS, b.voxels)):
            name = "d" + "".join(str(int(v)) for v in off)
            ijk = ", ".join(str(int(v)) for v in vox)
            text = f"{name} ({ijk})  {b.densities[c]:.3f}   w {b.weights[c]:.3f}"
            if colours is not None:
                col.label(text=text, icon_value=icons.swatch(tuple(colours[c][:3]) + (1.0,)))
            else:
                col.label(text=text)
        box = layout.box()
        col = box.column(align=True)
        col.scale_y = 0.8
        for line in lines:
            if line.startswith(lerps):
                for part in textwrap.wrap(line, room, subsequent_indent="      ") or [""]:
                    col.label(text=part)
        col.label(text=f"= d{n} in the table")
        layout.operator("raycast.zoom_to_cell", icon="ZOOM_SELECTED")


# -- animation ------------------------------------------------------------------------------
class RAYCAST_PT_animation(_Panel, bpy.types.Panel):
    """Drawing the samples as the rays travel through the grid"""

    bl_idname = "RAYCAST_PT_animation"
    bl_label = "Animation"
    bl_order = 5

    def draw(self, context):
        layout = self.layout
        p = context.scene.raycast
        layout.prop(p, "animate")
        col = layout.column()
        col.active = p.animate
        col.prop(p, "animate_sequentially")
        col.prop(p, "loop")
        col.prop(p, "animation_speed")
        screen = context.screen
        playing = screen is not None and screen.is_animation_playing
        row = layout.row(align=True)
        row.scale_y = 1.2
        row.operator("raycast.animation_play", icon="PLAY", depress=playing)
        row.operator("raycast.animation_stop", icon="PAUSE")


# -- tutorial -------------------------------------------------------------------------------
class RAYCAST_PT_tutorial(_Panel, bpy.types.Panel):
    """The tutorial: ray casting step by step"""

    bl_idname = "RAYCAST_PT_tutorial"
    bl_label = "Tutorial"
    bl_order = 6

    def draw(self, context):
        layout = self.layout
        scene = context.scene
        p = scene.raycast
        i = p.tutorial_step
        step = tutorial.STEPS[i]
        _labels(layout, f"Step {i + 1} of {len(tutorial.STEPS)}: {step.title}", context,
                icon="HELP")
        _labels(layout, step.text, context)
        if step.task:
            done = tutorial.is_done(scene, i)
            box = layout.box()
            _labels(box, ("Done: " if done else "Task: ") + step.task, context,
                    icon="CHECKBOX_HLT" if done else "CHECKBOX_DEHLT", inset=3)
        row = layout.row(align=True)
        row.scale_y = 1.2
        sub = row.row(align=True)
        sub.enabled = i > 0
        sub.operator("raycast.tutorial_back", icon="TRIA_LEFT")
        sub = row.row(align=True)
        sub.enabled = i < len(tutorial.STEPS) - 1
        sub.operator("raycast.tutorial_next", icon="TRIA_RIGHT")
        if i:
            layout.separator(factor=2.0)   # apart from Back and Next: it asks before it resets
            layout.operator("raycast.tutorial_goto", text="Start Again",
                            icon="LOOP_BACK").step = 0


classes = (RAYCAST_MT_local_volumes, RAYCAST_MT_tf_presets, RAYCAST_UL_transfer_function,
           RAYCAST_PT_voxel_grid, RAYCAST_PT_ray_casting, RAYCAST_PT_transfer_function,
           RAYCAST_PT_transfer_function_histogram, RAYCAST_PT_transfer_function_ramp,
           RAYCAST_PT_render, RAYCAST_PT_ray_calculation, RAYCAST_PT_ray_calculation_legend,
           RAYCAST_PT_ray_calculation_formulas, RAYCAST_PT_ray_calculation_table,
           RAYCAST_PT_ray_calculation_trilinear,
           RAYCAST_PT_animation, RAYCAST_PT_tutorial)
