"""What MuscleRig saves for the skin layer:

- `object.musclerig_skin` on a skin's mesh object: its armature and settings (the settings table);
- `object.musclerig_primitive` on a volume primitive (a metaball object with one ellipsoid
  element, parented to a bone): its kind and, when deformable, its reference DOF and its states
  at the DOF's minimum, default and maximum angles;
- `object.musclerig_bound` on an artist's character mesh bound to the muscles: its armature, the
  shape key the bound stage rewrites, and its settings (the bulge settings table);
- `object.musclerig_part` on anything a skin's rays hit (muscles, bone meshes, primitives): its
  skin groups (none set: taken from the bones it rides on) and whether the skin uses it.
"""

import bpy
from bpy.props import (BoolProperty, EnumProperty, FloatProperty, FloatVectorProperty, IntProperty, PointerProperty,
                       StringProperty)

from . import params

GROUP_NAMES = ("root", "upper_torso", "lower_torso", "hip", "left_shoulder", "right_shoulder", "left_upper_arm",
               "left_lower_arm", "right_upper_arm", "right_lower_arm", "left_upper_leg", "left_lower_leg",
               "right_upper_leg", "right_lower_leg", "left_ankle", "right_ankle")
GROUP_ITEMS = [(g.upper(), g.replace("_", " ").title(),
                "Sampled by every contour" if g == "root" else f"Contours of the {g.replace('_', ' ')} sample it",
                1 << i) for i, g in enumerate(GROUP_NAMES)]


def group_names(flags) -> list[str]:
    """The canonical names of an ENUM_FLAG set of groups, in group order."""
    return [g for g in GROUP_NAMES if g.upper() in flags]


def _skin_changed(self, context):
    from . import runtime
    runtime.changed()


def _skin_error_changed(self, context):
    if not self.error:
        from .. import status
        status.resume(self.id_data.name)
        from . import bound_stage, runtime
        runtime.changed()
        bound_stage.changed(self.id_data.name)


class MuscleRigPart(bpy.types.PropertyGroup):
    """How the skin sees an object its rays may hit."""
    groups: EnumProperty(name="Skin Groups", items=GROUP_ITEMS, options={"ENUM_FLAG"}, update=_skin_changed,
                         description="The skin groups whose contours sample this (none: from the bones it rides on)")
    in_skin: BoolProperty(name="In Skin", default=True, update=_skin_changed,
                          description="The skin's rays hit this object (off: the skin ignores it)")


class MuscleRigPrimitiveState(bpy.types.PropertyGroup):
    """A primitive's ellipsoid at one reference angle, in its object's space."""
    centre: FloatVectorProperty(name="Centre", size=3, subtype="TRANSLATION", unit="LENGTH", update=_skin_changed,
                                description="The element's centre in the primitive object's space")
    rotation: FloatVectorProperty(name="Rotation", size=4, subtype="QUATERNION", default=(1.0, 0.0, 0.0, 0.0),
                                  update=_skin_changed, description="The element's orientation")
    axes: FloatVectorProperty(name="Semi-axes", size=3, unit="LENGTH", default=(0.05, 0.05, 0.05), min=0.0,
                              update=_skin_changed, description="The surface's semi-axes (what the primitive shows alone)")
    is_set: BoolProperty(name="Set", description="This state was taken from the element")


class MuscleRigPrimitive(bpy.types.PropertyGroup):
    """A volume primitive of the skin (thesis 5.2.1): a metaball object with one ellipsoid element."""
    is_primitive: BoolProperty(name="Skin Primitive", update=_skin_changed,
                               description="The skin's rays hit this metaball's ellipsoid")
    kind: EnumProperty(name="Kind", items=[("METABALL", "Metaball", "Blends with the other metaballs a contour samples"),
                                           ("ELLIPSOID", "Ellipsoid", "Does not blend: its own surface")],
                       default="METABALL", update=_skin_changed, description="Blendable or not (thesis 5.2.1)")
    deformable: BoolProperty(name="Deformable", update=_skin_changed,
                             description="Its shape follows a DOF: interpolated between its states at the DOF's "
                                         "minimum, default and maximum angles")
    reference_bone: StringProperty(name="Reference Bone", update=_skin_changed,
                                   description="The pose bone whose rotation is the reference DOF")
    reference_axis: EnumProperty(name="Axis", items=[("X", "X", ""), ("Y", "Y", ""), ("Z", "Z", "")], default="X",
                                 update=_skin_changed, description="The bone's local rotation axis of the DOF")
    reference_sign: FloatProperty(name="Sign", default=1.0, update=_skin_changed,
                                  description="DOF angle = sign x the bone's rotation about the axis")
    reference_dof: StringProperty(name="Reference DOF", description="The BODY DOF it was set from (for display)")
    angle_min: FloatProperty(name="Minimum", subtype="ANGLE", default=-1.0, update=_skin_changed,
                             description="The reference DOF's minimum angle")
    angle_default: FloatProperty(name="Default", subtype="ANGLE", default=0.0, update=_skin_changed,
                                 description="The reference DOF's default angle")
    angle_max: FloatProperty(name="Maximum", subtype="ANGLE", default=1.0, update=_skin_changed,
                             description="The reference DOF's maximum angle")
    at_min: PointerProperty(type=MuscleRigPrimitiveState, description="The shape at the minimum angle")
    at_default: PointerProperty(type=MuscleRigPrimitiveState, description="The shape at the default angle")
    at_max: PointerProperty(type=MuscleRigPrimitiveState, description="The shape at the maximum angle")


SKIN_DATA_VERSION = 1


class MuscleRigSkin(bpy.types.PropertyGroup):
    """A body's skin on this mesh (thesis 5.2.3): its mesh is rewritten every frame. Its settings
    come from the skin settings table (see register)."""
    enabled: BoolProperty(name="Generate", default=False, update=_skin_changed,
                          description="Regenerate this skin on frame changes")
    armature: PointerProperty(name="Armature", type=bpy.types.Object, poll=lambda self, o: o.type == "ARMATURE",
                              update=_skin_changed, description="The body the skin covers")
    error: StringProperty(name="Error", update=_skin_error_changed,
                          description="Why the skin stopped (empty: running)")
    data_version: IntProperty(name="Data Version", default=SKIN_DATA_VERSION)


def _bound_changed(self, context):
    from . import bound_stage
    if self.error:  # a setting changed: try again with it
        self.error = ""
    bound_stage.changed(self.id_data.name)


class MuscleRigBound(bpy.types.PropertyGroup):
    """A character mesh bound to the muscles: the bound stage rewrites one rest-space shape key
    with the muscles' bulge every frame (its settings come from the bulge settings table)."""
    enabled: BoolProperty(name="Bound to Muscles", default=False, update=_bound_changed,
                          description="The muscles push this mesh out where they bulge")
    armature: PointerProperty(name="Armature", type=bpy.types.Object, poll=lambda self, o: o.type == "ARMATURE",
                              description="The armature whose muscles push the mesh (its Armature modifier's)")
    key_name: StringProperty(name="Shape Key", default="MuscleRig Bulge",
                             description="The shape key the muscles' bulge is written to every frame")
    made_basis: BoolProperty(name="Made Basis", description="Binding added the Basis key (unbinding removes it)")
    strength_group: StringProperty(name="Strength Group", update=_bound_changed,
                                   description="A vertex group painting how much each vertex follows the muscles "
                                               "(its weight times the whole displacement, fat included; 0: the "
                                               "vertex does not move; empty: 1 everywhere)")
    thickness_group: StringProperty(name="Fat Thickness Group", update=_bound_changed,
                                    description="A vertex group painting the fat's thickness (its weight times the "
                                                "fat's lag; 0: no jiggle there; empty: 1 everywhere)")
    error: StringProperty(name="Error", update=_skin_error_changed, description="Why the binding stopped (empty: running)")


CLASSES = (MuscleRigPart, MuscleRigPrimitiveState, MuscleRigPrimitive, MuscleRigSkin, MuscleRigBound)


def register():
    for name, prop in params.blender_properties(_skin_changed).items():
        MuscleRigSkin.__annotations__[name] = prop
    for name, prop in params.blender_properties(_bound_changed, "bulge").items():
        MuscleRigBound.__annotations__[name] = prop
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Object.musclerig_part = PointerProperty(type=MuscleRigPart)
    bpy.types.Object.musclerig_primitive = PointerProperty(type=MuscleRigPrimitive)
    bpy.types.Object.musclerig_skin = PointerProperty(type=MuscleRigSkin)
    bpy.types.Object.musclerig_bound = PointerProperty(type=MuscleRigBound)


def unregister():
    del bpy.types.Object.musclerig_bound
    del bpy.types.Object.musclerig_skin
    del bpy.types.Object.musclerig_primitive
    del bpy.types.Object.musclerig_part
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
