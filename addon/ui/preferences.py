"""MuscleRig's add-on preferences: the folders searched for OpenSim geometry after the model's own."""

import os

import bpy
from bpy.props import StringProperty

ROOT_PACKAGE = __package__.rpartition(".")[0]  # "addon" in the tests, bl_ext.<repo>.musclerig installed


class MuscleRigPreferences(bpy.types.AddonPreferences):
    bl_idname = ROOT_PACKAGE

    geometry_folders: StringProperty(
        name="OpenSim Geometry Folders",
        description=f"Folders searched, in order, for an OpenSim model's mesh files after the model's folder and "
                    f"its Geometry folder (as OpenSim's geometry search path), separated by '{os.pathsep}'; "
                    f"meshes are read from these folders too",
        default="")

    def draw(self, context):
        self.layout.prop(self, "geometry_folders")


def geometry_folders() -> list:
    """The preference's folders, those that exist (none when the add-on runs without preferences)."""
    addon = bpy.context.preferences.addons.get(ROOT_PACKAGE)
    prefs = getattr(addon, "preferences", None) if addon is not None else None
    text = getattr(prefs, "geometry_folders", "") if prefs is not None else ""
    return [os.path.abspath(bpy.path.abspath(p.strip())) for p in text.split(os.pathsep) if p.strip()]


def register():
    bpy.utils.register_class(MuscleRigPreferences)


def unregister():
    bpy.utils.unregister_class(MuscleRigPreferences)
