"""Map Armature to BODY: which bone of the user's rig plays which BODY joint."""

import bpy
from bpy.props import StringProperty

from ..skeleton.rigmap import BODY_JOINTS, detect_mapping


def active_armature(context):
    obj = context.active_object
    return obj if obj is not None and obj.type == "ARMATURE" else None


class MUSCLERIG_OT_map_armature(bpy.types.Operator):
    """Detect which bones of the active armature play the BODY joints (Rigify, Mixamo, .L/.R names)"""

    bl_idname = "musclerig.map_armature"
    bl_label = "Map Armature to BODY"
    bl_options = {"REGISTER", "UNDO"}

    keep_existing: bpy.props.BoolProperty(
        name="Keep Existing", default=True, description="Keep bones already assigned by hand")

    @classmethod
    def poll(cls, context):
        if active_armature(context) is None:
            cls.poll_message_set("Select an armature")
            return False
        return True

    def execute(self, context):
        obj = active_armature(context)
        settings = obj.data.musclerig
        detected = detect_mapping([b.name for b in obj.data.bones])
        previous = {item.name: item.bone for item in settings.joint_map}
        settings.joint_map.clear()
        for joint in BODY_JOINTS:
            item = settings.joint_map.add()
            item.name = joint
            kept = previous.get(joint, "") if self.keep_existing else ""
            item.bone = kept if kept and kept in obj.data.bones else detected.get(joint, "")
        missing = settings.unmapped()
        mapped = len(BODY_JOINTS) - len(missing)
        self.report({"INFO"}, f"'{obj.name}': {mapped} of {len(BODY_JOINTS)} BODY joints mapped"
                              + (f"; unmapped: {', '.join(missing)}" if missing else ""))
        return {"FINISHED"}


class MUSCLERIG_OT_set_joint_bone(bpy.types.Operator):
    """Assign a bone to a BODY joint of the active armature (empty bone: unmap)"""

    bl_idname = "musclerig.set_joint_bone"
    bl_label = "Set BODY Joint Bone"
    bl_options = {"REGISTER", "UNDO"}

    joint: StringProperty(name="Joint", description="The BODY joint (see the BODY Mapping list)")
    bone: StringProperty(name="Bone", description="The bone that plays it (empty: unmapped)")

    @classmethod
    def poll(cls, context):
        if active_armature(context) is None:
            cls.poll_message_set("Select an armature")
            return False
        return True

    def execute(self, context):
        obj = active_armature(context)
        if self.joint not in BODY_JOINTS:
            self.report({"ERROR"}, f"'{self.joint}' is not a BODY joint")
            return {"CANCELLED"}
        if self.bone and self.bone not in obj.data.bones:
            self.report({"ERROR"}, f"armature '{obj.name}' has no bone '{self.bone}'")
            return {"CANCELLED"}
        settings = obj.data.musclerig
        item = settings.joint_map.get(self.joint) or settings.joint_map.add()
        item.name = self.joint
        item.bone = self.bone
        return {"FINISHED"}


CLASSES = (MUSCLERIG_OT_map_armature, MUSCLERIG_OT_set_joint_bone)

register, unregister = bpy.utils.register_classes_factory(CLASSES)
