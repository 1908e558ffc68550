"""Helpers for tests that run the add-on in the real bpy (Blender as a Python module)."""

import contextlib
import importlib
import sys

from conftest import require_bpy

bpy = require_bpy()  # an error if bpy does not import, unless MUSCLERIG_NO_BPY=1 (then a skip)


def reset_scene():
    bpy.ops.wm.read_factory_settings(use_empty=True)


@contextlib.contextmanager
def registered_addon():
    """The add-on (package `addon` of this checkout) registered for the duration."""
    mod = importlib.import_module("addon")
    mod.register()
    try:
        yield mod
    finally:
        mod.unregister()


def enable_rigify():
    import addon_utils
    addon_utils.enable("rigify", default_set=True)
    return "rigify" in sys.modules
