"""The settings of the ray casting scene: ``scene.raycast`` (saved with the .blend).

Names, ranges and defaults follow the thesis and ``raycast_core.Settings``.
Every update callback asks :mod:`.live` to recast, so the viewport follows
each change.
"""

import zlib

import bpy
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty,
                       FloatVectorProperty, IntProperty, StringProperty)

from . import live
from . import raycast_core as rc

__all__ = ["TransferFunctionRow", "RayCastingSettings", "classes", "DATASETS"]


def _stable_id(identifier):
    # enum values are what .blend files store: derive them from the name, not the order
    return zlib.crc32(identifier.encode()) & 0x7FFFFFFF


def _dataset_items():
    names = rc.datasets.names(include_local=False)
    items = [(n, n.replace("_", " ").title(), f"The built-in {n.replace('_', ' ')} volume",
              _stable_id(n)) for n in names]
    items.append(("FILE", "From File", "A volume file (.raw, .raw.gz, .npy, .vdb) named by "
                  "File Path", _stable_id("FILE")))
    return items


#: The dataset menu: the core's built-in volumes, then "From File".
DATASETS = _dataset_items()

_METHODS = [
    ("accumulate", "Accumulate", "Composite every sample front to back: "
     "C_n = C_(n-1) + (1 - O_(n-1)) o_n c_n, O_n = O_(n-1) + (1 - O_(n-1)) o_n"),
    ("average", "Average", "The transfer function of the mean density of the samples so far"),
    ("maximum", "Maximum", "The transfer function of the largest density so far"),
    ("first", "First", "The transfer function of the density matching value, at the first "
     "sample that reaches it"),
]


def _changed(self, context):
    live.settings_changed(self.id_data)


def _dataset_changed(self, context):
    live.dataset_changed(self.id_data)


def _filepath_changed(self, context):
    if self.dataset == "FILE":  # the path matters only when the grid comes from a file
        live.dataset_changed(self.id_data)


def _selection_changed(self, context):
    live.selection_changed(self.id_data)


def _volume_toggled(self, context):
    live.volume_toggled(self.id_data)


class TransferFunctionRow(bpy.types.PropertyGroup):
    """One row of the colour lookup table: a density and its RGBA."""

    density: FloatProperty(
        name="Density", description="The density this row's colour belongs to",
        min=0.0, max=1.0, default=0.0, precision=3, update=_changed)
    color: FloatVectorProperty(
        name="Color", description="The RGBA colour of this density; alpha is its opacity",
        subtype="COLOR", size=4, min=0.0, max=1.0, default=(1.0, 1.0, 1.0, 1.0),
        update=_changed)


class RayCastingSettings(bpy.types.PropertyGroup):
    """Everything the ray casting scene draws and how it composites."""

    # -- voxel grid
    dataset: EnumProperty(
        name="Voxel Grid", description="The voxel grid the rays are cast through",
        items=DATASETS, default=DATASETS[0][0], update=_dataset_changed)
    filepath: StringProperty(
        name="File Path", description="A volume file (.raw, .raw.gz, .npy, .vdb), used when "
        "Voxel Grid is From File", subtype="FILE_PATH", update=_filepath_changed)

    # -- ray casting
    method: EnumProperty(
        name="Compositing Method", description="How the samples of a ray are combined into "
        "its composited colour", items=_METHODS, default="accumulate", update=_changed)
    sample_distance: FloatProperty(
        name="Distance Between Samples", description="The distance between the samples taken "
        "by a ray. Low values take many samples and can be slow", min=0.005, max=0.5,
        default=0.1, precision=3, step=1, update=_changed)
    density_matching_value: FloatProperty(
        name="Density Matching Value", description="The density the 'first' method looks "
        "for (Y)", min=0.0, max=1.0, default=0.5, subtype="FACTOR", update=_changed)
    opacity_cutoff: FloatProperty(
        name="Opacity Cutoff", description="'Accumulate' stops compositing when the "
        "composited opacity reaches this value (X)", min=0.0, max=1.0, default=0.99,
        subtype="FACTOR", update=_changed)
    show_opacity: BoolProperty(
        name="Show Opacity", description="Make the rays and samples transparent: a sample "
        "has its sample opacity, a ray its composited opacity", default=False,
        update=_changed)
    early_ray_termination: BoolProperty(
        name="Early Ray Termination", description="Stop taking samples once compositing "
        "ends (T is true); the drawn rays are cut at that sample", default=False,
        update=_changed)
    hide_no_hit_rays: BoolProperty(
        name="Hide No Hit Rays", description="Hide the rays that miss the voxel grid",
        default=False, update=_changed)
    opacity_correction: BoolProperty(
        name="Opacity Correction", description="Scale sample opacities to the distance "
        "between samples (alpha value scaling), so the image does not change with it",
        default=True, update=_changed)
    reference_distance: FloatProperty(
        name="Reference Distance", description="The sample distance at which the table's "
        "opacities are used as they are", min=0.001, soft_max=1.0, default=0.1,
        precision=3, update=_changed)
    supersampling: IntProperty(
        name="Supersampling", description="Cast s x s rays per pixel and average their "
        "colours", min=1, max=3, default=1, update=_changed)
    draw_sub_rays: BoolProperty(
        name="Draw Sub-Rays", description="Draw every supersampling ray instead of one ray "
        "per pixel", default=False, update=_changed)
    background: FloatVectorProperty(
        name="Background", description="The colour behind the voxel grid", subtype="COLOR",
        size=3, min=0.0, max=1.0, default=(0.0, 0.0, 0.0), update=_changed)

    # -- transfer function
    transfer_function: CollectionProperty(
        type=TransferFunctionRow, name="Transfer Function",
        description="The colour lookup table: density to RGBA, interpolated between rows")
    transfer_function_index: IntProperty(name="Active Row", default=0, min=0)

    # -- pixel screen
    screen_width: IntProperty(
        name="Screen Width", description="Pixels across the screen (rays per row)",
        min=1, max=32, default=8, update=_changed)
    screen_height: IntProperty(
        name="Screen Height", description="Pixels down the screen (rays per column)",
        min=1, max=32, default=8, update=_changed)
    screen_distance: FloatProperty(
        name="Screen Distance", description="Distance from the virtual camera to its pixel "
        "screen", min=0.01, soft_max=5.0, default=1.0, update=_changed)

    # -- animation
    animate: BoolProperty(
        name="Animate Rays", description="Draw the rays as if they travel through the grid, "
        "each sample appearing as the ray reaches it (plays on the timeline)",
        default=False, update=_changed)
    animate_sequentially: BoolProperty(
        name="Animate Sequentially", description="Animate one pixel's ray after another",
        default=False, update=_changed)
    loop: BoolProperty(
        name="Loop Animation", description="Start the animation again when it ends",
        default=False, update=_changed)
    animation_speed: FloatProperty(
        name="Animation Speed", description="Speed of the ray front, in scene units per "
        "second", min=0.01, max=100.0, default=2.0, update=_changed)

    # -- volume object and selection
    show_volume: BoolProperty(
        name="Show Volume", description="Also show the voxel grid itself as a Blender volume "
        "(written as OpenVDB), coloured by the transfer function", default=False,
        update=_volume_toggled)
    selected_row: IntProperty(
        name="Selected Row", description="Row of the selected pixel (-1: none)",
        min=-1, max=31, default=-1, update=_selection_changed)
    selected_col: IntProperty(
        name="Selected Column", description="Column of the selected pixel (-1: none)",
        min=-1, max=31, default=-1, update=_selection_changed)
    last_error: StringProperty(
        name="Last Error", description="Why the last update failed (empty when it worked)")


classes = (TransferFunctionRow, RayCastingSettings)
