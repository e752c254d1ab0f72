"""Virtual Ray Caster: volume ray casting drawn in Blender's viewport.

This module only registers. The scene is built by the ``raycast.setup_scene``
operator, never here, and unregistering removes every class, property and
handler it added.
"""

import bpy

from . import live, operators, properties

classes = (*properties.classes, *operators.classes)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.Scene.raycast = bpy.props.PointerProperty(type=properties.RayCastingSettings)
    live.register()


def unregister():
    live.unregister()
    del bpy.types.Scene.raycast
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
