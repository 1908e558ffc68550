"""Blender presets for muscle parameters: the preset menu with add and remove, and the presets
shipped with MuscleRig (presets/muscle/*.py). Saved presets go where Blender keeps the user's
presets (scripts/presets/musclerig/muscle); one with a shipped preset's name replaces it in the menu.
"""

from __future__ import annotations

import os

import bpy
from bl_operators.presets import AddPresetBase
from bpy.props import EnumProperty

from ..muscle import params
from ..operators.muscles import MuscleOperator

SUBDIR = "musclerig/muscle"
BUNDLED = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "presets", "muscle")


def search_paths() -> list[str]:
    return [BUNDLED] + [p for p in bpy.utils.preset_paths(SUBDIR) if os.path.normpath(p) != os.path.normpath(BUNDLED)]


def preset_files() -> dict[str, str]:
    """Preset name (file stem) -> file; later folders (the user's) win."""
    found = {}
    for folder in search_paths():
        if os.path.isdir(folder):
            for name in sorted(os.listdir(folder)):
                if name.endswith(".py"):
                    found[name[:-3]] = os.path.join(folder, name)
    return found


class MUSCLERIG_MT_muscle_presets(bpy.types.Menu):
    bl_label = "Muscle Presets"
    preset_subdir = SUBDIR
    preset_operator = "script.execute_preset"
    preset_add_operator = "musclerig.add_muscle_preset"

    def draw(self, context):
        self.path_menu(search_paths(), self.preset_operator, filter_ext=lambda ext: ext.lower() == ".py",
                       add_operator=self.preset_add_operator,
                       display_name=lambda name: bpy.path.display_name(name, title_case=False))


class MUSCLERIG_OT_add_muscle_preset(MuscleOperator, AddPresetBase, bpy.types.Operator):
    """Save the active muscle's parameters as a preset (or remove the chosen one)"""

    bl_idname = "musclerig.add_muscle_preset"
    bl_label = "Add Muscle Preset"
    preset_menu = "MUSCLERIG_MT_muscle_presets"
    preset_subdir = SUBDIR
    preset_defines = ["s = bpy.context.active_object.musclerig_muscle"]
    # What a preset holds: every row of the parameter table but the animatable ones, not the rig.
    preset_values = [f"s.{key}" for key in params.preset_names()]


_ITEMS: list = []  # Blender keeps no reference to dynamic enum items: this list does


def _preset_items(self, context):
    _ITEMS[:] = [(stem, bpy.path.display_name(stem, title_case=False), path) for stem, path in preset_files().items()]
    return _ITEMS


class MUSCLERIG_OT_apply_preset(MuscleOperator, bpy.types.Operator):
    """Set the active muscle's parameters from a preset (scriptable: preset is the file's name)"""

    bl_idname = "musclerig.apply_preset"
    bl_label = "Apply Muscle Preset"
    bl_options = {"REGISTER", "UNDO"}

    preset: EnumProperty(name="Preset", items=_preset_items, description="The preset's file name, without .py")

    def execute(self, context):
        path = preset_files().get(self.preset)
        if path is None:
            self.report({"ERROR"}, f"no muscle preset '{self.preset}'")
            return {"CANCELLED"}
        try:
            bpy.utils.execfile(path)
        except Exception as exc:  # a user's preset file: report it, never raise into the UI
            self.report({"ERROR"}, f"preset {path}: {exc}")
            return {"CANCELLED"}
        return {"FINISHED"}


register, unregister = bpy.utils.register_classes_factory(
    (MUSCLERIG_MT_muscle_presets, MUSCLERIG_OT_add_muscle_preset, MUSCLERIG_OT_apply_preset))
