"""Add BODY Skeleton: an armature from a .tpl/.jts template and the five normalization parameters."""

import bpy
from bpy.props import FloatProperty, StringProperty

from .. import native
from ..skeleton.armature import add_body_skeleton


class MUSCLERIG_OT_add_body_skeleton(bpy.types.Operator):
    """Add an armature whose bones are the BODY joints of a template, limited to their DOFs"""

    bl_idname = "musclerig.add_body_skeleton"
    bl_label = "Add BODY Skeleton"
    bl_options = {"REGISTER", "UNDO"}

    template_path: StringProperty(name="Template (.tpl)", subtype="FILE_PATH",
                                  description="BODY template; empty = the bundled newton.tpl")
    joint_limits_path: StringProperty(name="Joint Limits (.jts)", subtype="FILE_PATH",
                                      description="Empty = the template's own joint file")
    name: StringProperty(name="Name", default="BODY", description="Name of the new armature object")
    total_height: FloatProperty(name="Total Height (mm)", default=0.0, min=0.0, max=5000.0,
                                description="0 = the template's height")
    frontal_ratio: FloatProperty(name="Frontal Ratio", default=1.0, min=0.05, max=20.0,
                                 description="Normalization: front-back scale of the instance")
    high_lateral_scale: FloatProperty(name="High Lateral Scale", default=1.0, min=0.05, max=20.0,
                                      description="Normalization: width of the upper body")
    low_lateral_scale: FloatProperty(name="Low Lateral Scale", default=1.0, min=0.05, max=20.0,
                                     description="Normalization: width of the lower body")
    spine_ratio: FloatProperty(name="Spine Ratio", default=1.0, min=0.05, max=20.0,
                               description="Normalization: length of the spine")

    @classmethod
    def poll(cls, context):
        return native.poll_object_mode(cls, context)

    def execute(self, context):
        try:
            obj, loaded = add_body_skeleton(
                context, bpy.path.abspath(self.template_path) if self.template_path else "",
                bpy.path.abspath(self.joint_limits_path) if self.joint_limits_path else "", self.name,
                total_height=self.total_height, frontal_ratio=self.frontal_ratio,
                high_lateral_scale=self.high_lateral_scale, low_lateral_scale=self.low_lateral_scale,
                spine_ratio=self.spine_ratio)
        except (native.native.MuscleRigError, OSError) as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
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
