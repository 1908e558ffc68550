"""Add BODY Skeleton: an armature from a .tpl/.jts template and the five normalization parameters."""

import bpy
from bpy.props import FloatProperty, StringProperty

from .. import native
from ..armature import create_body_armature
from ..paths import bundled


class MUSCLERIG_OT_add_body_skeleton(bpy.types.Operator):
    """Add an armature whose bones are the BODY joints of a template, limited to their DOFs"""

    bl_idname = "musclerig.add_body_skeleton"
    bl_label = "Add BODY Skeleton"
    bl_options = {"REGISTER", "UNDO"}

    template_path: StringProperty(name="Template (.tpl)", subtype="FILE_PATH",
                                  description="BODY template; empty = the bundled newton.tpl")
    joint_limits_path: StringProperty(name="Joint Limits (.jts)", subtype="FILE_PATH",
                                      description="Empty = the template's own joint file")
    name: StringProperty(name="Name", default="BODY")
    total_height: FloatProperty(name="Total Height (mm)", default=0.0, min=0.0, max=5000.0,
                                description="0 = the template's height")
    frontal_ratio: FloatProperty(name="Frontal Ratio", default=1.0, min=0.05, max=20.0)
    high_lateral_scale: FloatProperty(name="High Lateral Scale", default=1.0, min=0.05, max=20.0)
    low_lateral_scale: FloatProperty(name="Low Lateral Scale", default=1.0, min=0.05, max=20.0)
    spine_ratio: FloatProperty(name="Spine Ratio", default=1.0, min=0.05, max=20.0)

    @classmethod
    def poll(cls, context):
        return native.poll_object_mode(cls, context)

    def execute(self, context):
        tpl = bpy.path.abspath(self.template_path) if self.template_path else bundled("newton.tpl")
        jts = bpy.path.abspath(self.joint_limits_path) if self.joint_limits_path else None
        try:
            loaded = native.skeleton_loader.load_skeleton(
                tpl, jts, total_height=self.total_height, frontal_ratio=self.frontal_ratio,
                high_lateral_scale=self.high_lateral_scale, low_lateral_scale=self.low_lateral_scale,
                spine_ratio=self.spine_ratio)
        except (native.native.MuscleRigError, OSError) as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        obj = create_body_armature(context, loaded, self.name)
        for other in context.selected_objects:
            other.select_set(False)
        obj.select_set(True)
        context.view_layer.objects.active = obj
        sk = loaded.skeleton
        self.report({"INFO"}, f"Added '{obj.name}': {sk.counted_joints} joints, {sk.counted_dofs} DOFs "
                              f"({len(obj.data.bones)} bones)")
        return {"FINISHED"}

    def invoke(self, context, event):
        return context.window_manager.invoke_props_dialog(self)


def menu_func(self, context):
    self.layout.operator(MUSCLERIG_OT_add_body_skeleton.bl_idname, text="BODY Skeleton", icon="ARMATURE_DATA")


def register():
    bpy.utils.register_class(MUSCLERIG_OT_add_body_skeleton)
    bpy.types.VIEW3D_MT_armature_add.append(menu_func)


def unregister():
    bpy.types.VIEW3D_MT_armature_add.remove(menu_func)
    bpy.utils.unregister_class(MUSCLERIG_OT_add_body_skeleton)
