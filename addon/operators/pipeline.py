"""Operators of the pipeline workflow (thin wrappers over the library): *Export Bake* writes the
baked muscles, skins and bound meshes as Alembic or USD (io/cache_export.py); *Swap to Cache*
saves a copy of the shot that reads that cache, for a Blender without MuscleRig."""

import os

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty
from bpy_extras.io_utils import ExportHelper

from .. import native
from ..io import cache_export
from ..muscle.runtime import MuscleError

FORMAT_ITEMS = [("ABC", "Alembic (.abc)", "Alembic: read by most animation, lighting and compositing applications"),
                ("USD", "USD (.usd)", "Universal Scene Description")]
EXTENSIONS = (".abc", ".usd", ".usdc", ".usda")


def _poll(cls, context) -> bool:
    if not native.poll_native(cls):
        return False
    if context.mode != "OBJECT":
        cls.poll_message_set("Works in Object Mode")
        return False
    if not any(cache_export.kind(o) for o in context.scene.objects):
        cls.poll_message_set("The scene has no muscles, skins or bound meshes")
        return False
    return True


def _report_left_out(op, scene) -> None:
    for obj, message in cache_export.stopped_objects(scene):
        op.report({"WARNING"}, f"'{obj.name}' is left out of the cache: it stopped: {message}")


class MUSCLERIG_OT_export_bake(bpy.types.Operator, ExportHelper):
    """Write the baked muscles, skins and bound meshes as an Alembic or USD cache (the scene's frame range and unit scale)"""

    bl_idname = "musclerig.export_bake"
    bl_label = "Export Bake"

    filename_ext = ".abc"
    filter_glob: StringProperty(default="*.abc;*.usd;*.usdc;*.usda", options={"HIDDEN"})
    format: EnumProperty(name="Format", items=FORMAT_ITEMS, default="ABC",
                         description="The cache's file format: Alembic (.abc) or USD (.usd)")
    selected_only: BoolProperty(name="Selected Only", default=False,
                                description="Only the selected muscles, skins and bound meshes")
    frame_start: IntProperty(name="Start", default=-1, description="-1: the scene's start")
    frame_end: IntProperty(name="End", default=-1, description="-1: the scene's end")
    scale: FloatProperty(name="Scale", default=0.0, min=0.0, soft_max=100.0,
                         description="File lengths per Blender unit; 0: the scene's Unit Scale (the file in metres)")

    @classmethod
    def poll(cls, context):
        return _poll(cls, context)

    def check(self, context):
        """Keeps the file's extension in step with the format."""
        root, ext = os.path.splitext(self.filepath)
        allowed = (".abc",) if self.format == "ABC" else (".usd", ".usdc", ".usda")
        if ext.lower() in allowed:
            return False
        self.filepath = (root if ext.lower() in EXTENSIONS else self.filepath) + allowed[0]
        return True

    def execute(self, context):
        scene = context.scene
        objects = [o for o in cache_export.cache_objects(scene) if not self.selected_only or o.select_get()]
        self.check(context)
        path = self.filepath
        try:
            written = cache_export.export_cache(scene, objects, path, self.format,
                                                None if self.frame_start < 0 else self.frame_start,
                                                None if self.frame_end < 0 else self.frame_end,
                                                self.scale or None)
        except (MuscleError, native.native.MuscleRigError) as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        _report_left_out(self, scene)
        self.report({"INFO"}, f"cache of {len(objects)} object(s) written: {written}")
        return {"FINISHED"}


class MUSCLERIG_OT_swap_to_cache(bpy.types.Operator, ExportHelper):
    """Save a copy of the shot whose muscles, skins and bound meshes read a cache written beside it, so it renders on a Blender without MuscleRig; the open file is unchanged"""

    bl_idname = "musclerig.swap_to_cache"
    bl_label = "Swap to Cache"

    filename_ext = ".blend"
    filter_glob: StringProperty(default="*.blend", options={"HIDDEN"})
    format: EnumProperty(name="Cache Format", items=FORMAT_ITEMS, default="ABC",
                         description="The format of the cache the copy reads: Alembic (.abc) or USD (.usd)")

    @classmethod
    def poll(cls, context):
        if not bpy.data.filepath:
            cls.poll_message_set("Save the .blend first: the copy and its cache are placed from it")
            return False
        return _poll(cls, context)

    def invoke(self, context, event):
        if not self.filepath:
            self.filepath = os.path.splitext(bpy.data.filepath)[0] + "_cached.blend"
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        try:
            copy = cache_export.swap_to_cache(context.scene, self.filepath, self.format)
        except (MuscleError, native.native.MuscleRigError) as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        self.report({"INFO"}, f"saved {copy}, reading {os.path.splitext(copy)[0] + cache_export.FORMATS[self.format]}")
        return {"FINISHED"}


def menu_export(self, context):
    self.layout.operator(MUSCLERIG_OT_export_bake.bl_idname, text="MuscleRig Bake (.abc/.usd)")


CLASSES = (MUSCLERIG_OT_export_bake, MUSCLERIG_OT_swap_to_cache)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.TOPBAR_MT_file_export.append(menu_export)


def unregister():
    bpy.types.TOPBAR_MT_file_export.remove(menu_export)
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
