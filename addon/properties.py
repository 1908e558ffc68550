"""Everything MuscleRig saves in the .blend, on the Armature datablock."""

import bpy
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty, FloatVectorProperty,
                       IntProperty, PointerProperty, StringProperty)


class MuscleRigDof(bpy.types.PropertyGroup):
    """One BODY DOF as a channel of a pose bone (name = the DOF name)."""
    bone: StringProperty(name="Bone")
    channel: IntProperty(name="Channel", min=0, max=2, description="Bone-local X, Y or Z")
    sign: FloatProperty(name="Sign", default=1.0, description="Channel value = sign x DOF value")
    translation: BoolProperty(name="Slide", description="A location channel (mm in BODY, metres here)")


class MuscleRigJointMap(bpy.types.PropertyGroup):
    """Which bone of this armature plays a BODY joint (name = the joint name)."""
    bone: StringProperty(name="Bone", description="Bone that plays this BODY joint (empty: unmapped)")


class MuscleRigArmature(bpy.types.PropertyGroup):
    is_body_skeleton: BoolProperty(name="BODY Skeleton", description="Built from a BODY template")
    template_path: StringProperty(name="Template", subtype="FILE_PATH")
    joint_limits_path: StringProperty(name="Joint Limits", subtype="FILE_PATH")
    total_height: FloatProperty(name="Total Height", unit="LENGTH")
    frontal_ratio: FloatProperty(name="Frontal Ratio", default=1.0)
    high_lateral_scale: FloatProperty(name="High Lateral Scale", default=1.0)
    low_lateral_scale: FloatProperty(name="Low Lateral Scale", default=1.0)
    spine_ratio: FloatProperty(name="Spine Ratio", default=1.0)
    dofs: CollectionProperty(type=MuscleRigDof)
    joint_map: CollectionProperty(type=MuscleRigJointMap)
    joint_map_index: IntProperty()

    def joint_bone(self, joint: str) -> str:
        item = self.joint_map.get(joint)
        return item.bone if item else ""

    def unmapped(self) -> list[str]:
        return [item.name for item in self.joint_map if not item.bone]


def _display_changed(self, context):
    obj = self.id_data
    obj.display_type = "WIRE" if self.display in ("WIRE", "PARTICLES") else "SOLID"
    obj.hide_viewport = self.display == "HIDDEN"


def _mark_params_changed(self, context):
    # Parameters are part of what a cached frame was made with: drop the live cache.
    from . import simulation
    simulation.params_changed(self.id_data)


class MuscleRigLinePoint(bpy.types.PropertyGroup):
    """An action-line point: an object (normally an empty parented to a bone) whose location it follows."""
    target: PointerProperty(name="Point", type=bpy.types.Object)


class MuscleRigWrap(bpy.types.PropertyGroup):
    """A wrap surface: an object (normally an empty on a bone); a cylinder along its local Z, or a sphere."""
    target: PointerProperty(name="Surface", type=bpy.types.Object)
    kind: EnumProperty(name="Kind", items=[("CYLINDER", "Cylinder", ""), ("SPHERE", "Sphere", "")],
                       default="CYLINDER", update=_mark_params_changed)
    radius: FloatProperty(name="Radius (mm)", default=15.0, min=0.01, max=10000.0, update=_mark_params_changed)


class MuscleRigActionLine(bpy.types.PropertyGroup):
    points: CollectionProperty(type=MuscleRigLinePoint)
    wraps: CollectionProperty(type=MuscleRigWrap)
    tendon_origin: FloatProperty(name="Tendon at Origin (mm)", min=0.0, max=10000.0, update=_mark_params_changed)
    tendon_insertion: FloatProperty(name="Tendon at Insertion (mm)", min=0.0, max=10000.0,
                                    update=_mark_params_changed)
    rotation: FloatProperty(name="Rotation", subtype="ANGLE", description="Turns the muscle shape about its line")
    # Heads after the first: whether this line moves the shape, and where it was at rest.
    drives_shape: BoolProperty(name="Moves the Shape", default=False, update=_mark_params_changed,
                               description="The belly follows the mean of the first line and every line with "
                                           "this set; other lines only pull (moment arms, forces)")
    rest_origin: FloatVectorProperty(name="Rest Origin (mm)", size=3, update=_mark_params_changed)
    rest_insertion: FloatVectorProperty(name="Rest Insertion (mm)", size=3, update=_mark_params_changed)


class MuscleRigMuscle(bpy.types.PropertyGroup):
    """A simulated muscle on this mesh (thesis chapter 4). Lengths in mm, as in .mms files."""
    enabled: BoolProperty(name="Simulate", default=False, update=_mark_params_changed)
    error: StringProperty(name="Error", description="Why the simulation stopped (empty: running)")
    armature: PointerProperty(name="Armature", type=bpy.types.Object)
    lines: CollectionProperty(type=MuscleRigActionLine)
    rest_origin: FloatVectorProperty(name="Rest Origin (mm)", size=3)
    rest_insertion: FloatVectorProperty(name="Rest Insertion (mm)", size=3)
    bound_vertices: IntProperty(name="Bound Vertices")
    # .mms parameters (Figure 4.19)
    time_step: FloatProperty(name="Time Step (s)", default=0.01, min=1e-5, max=10.0, precision=4,
                             update=_mark_params_changed)
    points: IntProperty(name="Points per Slice (X)", default=12, min=3, max=1000)
    slices: IntProperty(name="Slices (Y)", default=12, min=1, max=1000)
    elasticity_h: FloatProperty(name="Elasticity (H)", default=2.0, min=0.0, max=1e9, update=_mark_params_changed)
    elasticity_v: FloatProperty(name="Elasticity (V)", default=5.0, min=0.0, max=1e9, update=_mark_params_changed)
    curvature_h: FloatProperty(name="Curvature (H)", default=2.0, min=0.0, max=1e9, update=_mark_params_changed)
    curvature_v: FloatProperty(name="Curvature (V)", default=5.0, min=0.0, max=1e9, update=_mark_params_changed)
    total_mass: FloatProperty(name="Total Mass", default=20.0, min=1e-6, max=1e9, update=_mark_params_changed)
    damping: FloatProperty(name="Damping", default=0.5, min=0.0, max=1e9, update=_mark_params_changed)
    length_stepsize: FloatProperty(name="Length Stepsize (mm)", default=5.0, min=1e-6, max=1e6,
                                   update=_mark_params_changed)
    # MuscleRig extensions
    integrator: EnumProperty(name="Integrator", items=[("RK4", "RK4", "The thesis's fourth-order Runge-Kutta"),
                                                       ("IMPLICIT", "Implicit", "Stable at large steps")],
                             default="RK4", update=_mark_params_changed)
    volume: EnumProperty(name="Volume", items=[("APPROX", "Approximate", "Angular springs only (the thesis)"),
                                               ("EXACT", "Exact", "Keep the rest volume")],
                         default="EXACT", update=_mark_params_changed)
    activation: FloatProperty(name="Activation", default=0.0, min=0.0, max=1.0,
                              description="Isometric contraction, animatable")
    max_contraction: FloatProperty(name="Max Contraction", default=0.3, min=0.0, max=0.9, update=_mark_params_changed)
    substeps: IntProperty(name="Substeps", default=0, min=0, max=100000,
                          description="Per frame; 0 = from the time step", update=_mark_params_changed)
    fiber_stiffness: FloatProperty(name="Fiber Stiffness", default=2.0, min=0.0, max=1e9,
                                   update=_mark_params_changed)
    display: EnumProperty(name="Display", items=[("SHADED", "Shaded", ""), ("WIRE", "Wireframe", ""),
                                                 ("PARTICLES", "Particles", "Only the simulated particles"),
                                                 ("HIDDEN", "Hidden", "")], default="SHADED",
                          update=_display_changed)
    show_action_lines: BoolProperty(name="Action Lines", default=True)
    show_forces: EnumProperty(name="Forces", items=[("NONE", "None", ""), ("ELASTIC", "Elastic", ""),
                                                    ("CURVATURE", "Curvature", ""), ("RESULTANT", "Resultant", "")],
                              default="NONE")
    bake_directory: StringProperty(name="Bake Folder", subtype="DIR_PATH", default="//musclerig_cache")
    baked: BoolProperty(name="Baked")
    bake_start: IntProperty(name="Bake Start")
    bake_end: IntProperty(name="Bake End")


CLASSES = (MuscleRigDof, MuscleRigJointMap, MuscleRigArmature, MuscleRigLinePoint, MuscleRigWrap, MuscleRigActionLine,
           MuscleRigMuscle)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Armature.musclerig = PointerProperty(type=MuscleRigArmature)
    bpy.types.Object.musclerig_muscle = PointerProperty(type=MuscleRigMuscle)


def unregister():
    del bpy.types.Object.musclerig_muscle
    del bpy.types.Armature.musclerig
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
