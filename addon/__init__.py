"""MuscleRig: anatomical, physically based muscles for Blender (BODY skeleton, muscles, skin).

Layers: skeleton/ (BODY armatures, rig mapping, OpenSim armatures), muscle/ (parameters, runtime,
the frame stage, bakes, binding), skin/ (primitives, groups, the skin and its stage), io/ (.M model
files, OpenSim models and motions), ui/ (panels, overlay, presets), operators/ (thin wrappers over
the library), pipeline.py (the frame's stages) and handlers.py (Blender's app handlers).
"""

bl_info = {
    "name": "MuscleRig",
    "author": "MuscleRig developers",
    "version": (0, 1, 0),
    "blender": (4, 5, 0),
    "location": "View3D > Sidebar > MuscleRig; Add > Armature > BODY Skeleton; File > Import > OpenSim Model",
    "description": "Anatomical BODY skeletons and physically based muscles with a native core",
    "category": "Rigging",
}

# Every module of the add-on, in dependency order: Reload Scripts reloads them all, in this order.
MODULES = ("compat", "native", "units", "paths", "status", "skeleton.bodyrig", "skeleton.rigmap", "skeleton.properties",
           "skeleton.armature", "skeleton.osim_rig", "muscle.params", "muscle.drive", "muscle.runtime",
           "muscle.properties", "muscle.migrate", "muscle.contact", "muscle.stage", "muscle.bake", "muscle.binding", "muscle.mirror", "muscle.shape_keys", "skin.params",
           "skin.properties", "skin.rig", "skin.sources", "skin.runtime", "skin.stage", "skin.bound_stage",
           "skin.bind", "skin.library", "io.model_io", "io.osim_import", "io.cache_export", "io.shot", "pipeline", "handlers", "operators.skeleton",
           "operators.mapping", "operators.muscles", "operators.contact", "operators.skin", "operators.model_file", "operators.osim",
           "operators.pipeline", "operators.shape_keys", "operators.shot",
           "operators", "ui.presets", "ui.panels", "ui.skin_panels", "ui.preferences", "ui.osim_panels", "ui.overlay")

if "bpy" in locals():  # Reload Scripts: pick up edited modules
    import importlib
    import sys
    for _name in MODULES:
        _module = sys.modules.get(f"{__name__}.{_name}")
        if _module is not None:
            importlib.reload(_module)

import atexit  # noqa: E402
import sys  # noqa: E402

import bpy  # noqa: E402

from . import handlers, native, operators  # noqa: E402
from .muscle import properties as muscle_properties  # noqa: E402
from .skeleton import osim_rig  # noqa: E402
from .skeleton import properties as skeleton_properties  # noqa: E402
from .skin import properties as skin_properties  # noqa: E402
from .ui import osim_panels, overlay, panels, presets, skin_panels  # noqa: E402


MUSCLERIG_ADDON = True  # how `musclerig.blender.addon()` finds this package under any module name
_registered = False


def is_registered() -> bool:
    return _registered


# ---- leaving a `python` script that loaded MuscleRig -------------------------------------------------
# The bpy module (Blender as a Python module: `python script.py`, `musclerig bake`) shuts Blender down
# only when the `bpy` module object is freed as the interpreter finalizes (its m_free runs WM_exit, which
# among others stops the audio device's delayed-close thread). Anything Blender itself holds a reference
# to (registered classes, app handlers, timers) keeps functions alive whose globals hold `bpy`, so the
# module is never freed, WM_exit never runs, and the process blocks for ever in exit() (destroying the
# audio thread's condition variable while the thread still waits on it). bpy's own atexit hook,
# addon_utils.disable_all, disables the add-ons addon_utils enabled; one registered by register()
# itself (musclerig.blender.load_addon's fallback, a checkout's `addon`) it does not know, and the
# handler the text 'MuscleRig README' arms when MuscleRig is disabled with live muscles outlives both.
# So at interpreter exit, before that teardown (atexit runs first, the latest registered first), the
# add-on unregisters itself (through addon_utils when addon_utils enabled it, so it is disabled once)
# and removes MuscleRig's handlers. The hook stays armed after unregister() for that README handler.
# Blender itself (the `blender` executable) quits through WM_exit directly: no hook there.

def _at_exit():
    try:
        if _registered:
            # No 'MuscleRig README' text (and its warning) for a file that is not saved after this.
            handlers.write_readme = lambda frame=None: ""
            if getattr(sys.modules.get(__name__), "__addon_enabled__", False):
                import addon_utils
                addon_utils.disable(__name__, default_set=False)
            else:
                unregister()
    except Exception as exc:  # the interpreter is leaving: say it, never stop the exit
        print(f"MuscleRig: unregistering at exit: {exc}", file=sys.stderr)
    try:
        for name in dir(bpy.app.handlers):
            handler_list = getattr(bpy.app.handlers, name)
            if isinstance(handler_list, list):
                for h in list(handler_list):
                    if getattr(h, "__name__", "").startswith("musclerig_"):
                        handler_list.remove(h)
    except Exception as exc:
        print(f"MuscleRig: removing handlers at exit: {exc}", file=sys.stderr)


def register():
    global _registered
    skeleton_properties.register()
    osim_rig.register()
    muscle_properties.register()
    skin_properties.register()
    operators.register()
    presets.register()
    panels.register()
    skin_panels.register()
    osim_panels.register()
    handlers.register()
    overlay.register()
    _registered = True
    if bpy.app.module:  # Blender as a Python module: see _at_exit (armed once, kept after unregister)
        atexit.unregister(_at_exit)
        atexit.register(_at_exit)
    if not native.available():
        print(f"MuscleRig: {native.problem()}")


def unregister():
    global _registered
    _registered = False
    overlay.unregister()
    handlers.unregister()
    osim_panels.unregister()
    skin_panels.unregister()
    panels.unregister()
    presets.unregister()
    operators.unregister()
    skin_properties.unregister()
    muscle_properties.unregister()
    osim_rig.unregister()
    skeleton_properties.unregister()
