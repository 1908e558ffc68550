"""What MuscleRig saves on an Armature datablock: the BODY skeleton's settings, its DOF channels
and the mapping of BODY joints to the bones of any rig (`armature.data.musclerig`)."""

import bpy
from bpy.props import BoolProperty, CollectionProperty, FloatProperty, IntProperty, PointerProperty, StringProperty

from .. import paths


class MuscleRigDof(bpy.types.PropertyGroup):
    """One BODY DOF as a channel of a pose bone (name = the DOF name)."""
    bone: StringProperty(name="Bone", description="Pose bone that carries this DOF")
    channel: IntProperty(name="Channel", min=0, max=2, description="Bone-local X, Y or Z")
    sign: FloatProperty(name="Sign", default=1.0, description="Channel value = sign x DOF value")
    translation: BoolProperty(name="Slide", description="A location channel (mm in BODY, scene units here)")


class MuscleRigJointMap(bpy.types.PropertyGroup):
    """Which bone of this armature plays a BODY joint (name = the joint name)."""
    bone: StringProperty(name="Bone", description="Bone that plays this BODY joint (empty: unmapped)")


class MuscleRigArmature(bpy.types.PropertyGroup):
    is_body_skeleton: BoolProperty(name="BODY Skeleton", description="Built from a BODY template")
    template_path: StringProperty(name="Template", subtype="FILE_PATH", options=paths.relative_path_options(),
                                 description="The .tpl it was built from")
    joint_limits_path: StringProperty(name="Joint Limits", subtype="FILE_PATH", options=paths.relative_path_options(),
                                     description="The .jts of its limits")
    total_height: FloatProperty(name="Total Height", unit="LENGTH", description="Normalization: the instance's height")
    frontal_ratio: FloatProperty(name="Frontal Ratio", default=1.0, description="Normalization: front-back scale")
    high_lateral_scale: FloatProperty(name="High Lateral Scale", default=1.0,
                                      description="Normalization: width of the upper body")
    low_lateral_scale: FloatProperty(name="Low Lateral Scale", default=1.0,
                                     description="Normalization: width of the lower body")
    spine_ratio: FloatProperty(name="Spine Ratio", default=1.0, description="Normalization: spine length")
    dofs: CollectionProperty(type=MuscleRigDof, description="Each BODY DOF as a channel of a pose bone")
    joint_map: CollectionProperty(type=MuscleRigJointMap, description="Which bone plays each BODY joint")
    joint_map_index: IntProperty(description="The joint selected in the mapping list")

    def joint_bone(self, joint: str) -> str:
        item = self.joint_map.get(joint)
        return item.bone if item else ""

    def unmapped(self) -> list[str]:
        return [item.name for item in self.joint_map if not item.bone]

    def lost(self) -> list[tuple[str, str]]:
        """(joint, bone) of joints mapped to a bone this armature no longer has (renamed or deleted
        where MuscleRig could not see it: follow_renames keeps the map when it can)."""
        bones = self.id_data.bones
        return [(item.name, item.bone) for item in self.joint_map if item.bone and item.bone not in bones]


# Armature data name -> its bones' names in order, when MuscleRig last saw it: a bone renamed keeps its
# place in the order, so a rename is recognised and the BODY joint map and DOF channels follow it.
BONE_NAMES: dict[str, list] = {}


def remember_bones(data) -> None:
    if data.name not in BONE_NAMES:
        BONE_NAMES[data.name] = data.bones.keys()


def follow_renames(data) -> list[tuple[str, str]]:
    """Bones of this armature renamed since MuscleRig last saw it: its joint map and DOF channels
    (and primitives' reference bones) follow them. Returns the (old, new) names."""
    before = BONE_NAMES.get(data.name)
    now = data.bones.keys()
    BONE_NAMES[data.name] = now
    if before is None or before == now or len(before) != len(now):
        return []
    gone, came = set(before) - set(now), set(now) - set(before)
    renames = [(a, b) for a, b in zip(before, now) if a != b and a in gone and b in came]
    if not renames or len(renames) != len(gone) or len(renames) != len(came):
        return []  # reordered, or bones added and removed at once: not a rename MuscleRig can be sure of
    new = dict(renames)
    s = data.musclerig
    for item in list(s.joint_map) + list(s.dofs):
        if item.bone in new:
            item.bone = new[item.bone]
    for obj in bpy.data.objects:
        skin = getattr(obj, "musclerig_skin", None)
        if obj.parent is not None and obj.parent.data == data and skin is not None \
                and getattr(skin, "reference_bone", "") in new:
            skin.reference_bone = new[skin.reference_bone]
    return renames


CLASSES = (MuscleRigDof, MuscleRigJointMap, MuscleRigArmature)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Armature.musclerig = PointerProperty(type=MuscleRigArmature)


def unregister():
    del bpy.types.Armature.musclerig
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
