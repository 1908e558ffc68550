"""File > Import/Export > MuscleRig Model (.M)."""

import bpy
from bpy.props import StringProperty
from bpy_extras.io_utils import ExportHelper, ImportHelper

from .. import native
from ..io import model_io


class MUSCLERIG_OT_import_model(bpy.types.Operator, ImportHelper):
    """Import a Body Builder Plus model file: the BODY skeleton instance, bones and muscles"""

    bl_idname = "musclerig.import_model"
    bl_label = "Import MuscleRig Model (.M)"
    bl_options = {"REGISTER", "UNDO"}

    filename_ext = ".M"
    filter_glob: StringProperty(default="*.M;*.m", options={"HIDDEN"})

    @classmethod
    def poll(cls, context):
        return native.poll_object_mode(cls, context)

    def execute(self, context):
        try:
            warnings = model_io.import_model(context, self.filepath)
        except model_io.ModelImportError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        for w in warnings:
            self.report({"WARNING"}, w)
        self.report({"INFO"}, f"imported {bpy.path.basename(self.filepath)}")
        return {"FINISHED"}


class MUSCLERIG_OT_export_model(bpy.types.Operator, ExportHelper):
    """Export the scene's BODY skeleton, bones and muscles as a model file (meshes as OBJ beside it)"""

    bl_idname = "musclerig.export_model"
    bl_label = "Export MuscleRig Model (.M)"

    filename_ext = ".M"
    filter_glob: StringProperty(default="*.M;*.m", options={"HIDDEN"})

    @classmethod
    def poll(cls, context):
        return native.poll_native(cls)

    def execute(self, context):
        try:
            warnings = model_io.export_model(context, self.filepath)
        except (model_io.ModelImportError, OSError) as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        for w in warnings:
            self.report({"WARNING"}, w)
        return {"FINISHED"}


def menu_import(self, context):
    self.layout.operator(MUSCLERIG_OT_import_model.bl_idname, text="MuscleRig Model (.M)")


def menu_export(self, context):
    self.layout.operator(MUSCLERIG_OT_export_model.bl_idname, text="MuscleRig Model (.M)")


def register():
    bpy.utils.register_class(MUSCLERIG_OT_import_model)
    bpy.utils.register_class(MUSCLERIG_OT_export_model)
    bpy.types.TOPBAR_MT_file_import.append(menu_import)
    bpy.types.TOPBAR_MT_file_export.append(menu_export)


def unregister():
    bpy.types.TOPBAR_MT_file_export.remove(menu_export)
    bpy.types.TOPBAR_MT_file_import.remove(menu_import)
    bpy.utils.unregister_class(MUSCLERIG_OT_export_model)
    bpy.utils.unregister_class(MUSCLERIG_OT_import_model)
