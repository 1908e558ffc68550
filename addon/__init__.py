"""MuscleRig: anatomical, physically based muscles for Blender (BODY skeleton, muscles, skin)."""

bl_info = {
    "name": "MuscleRig",
    "author": "MuscleRig developers",
    "version": (0, 1, 0),
    "blender": (4, 2, 0),
    "location": "View3D > Sidebar > MuscleRig; Add > Armature > BODY Skeleton",
    "description": "Anatomical BODY skeletons and physically based muscles with a native core",
    "category": "Rigging",
}

if "bpy" in locals():  # Reload Scripts: pick up edited modules
    import importlib
    for _name in ("native", "properties", "armature", "timeline", "simulation", "handlers", "operators",
                  "muscle_presets", "panels"):
        if _name in locals():
            importlib.reload(locals()[_name])

import bpy  # noqa: E402

from . import handlers, muscle_presets, native, operators, overlay, panels, properties  # noqa: E402


def register():
    properties.register()
    operators.register()
    muscle_presets.register()
    panels.register()
    handlers.register()
    overlay.register()
    if not native.available():
        print(f"MuscleRig: {native.problem()}")


def unregister():
    overlay.unregister()
    handlers.unregister()
    panels.unregister()
    muscle_presets.unregister()
    operators.unregister()
    properties.unregister()
