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


# Defaults for new muscles: a muscle comes to rest within about a second of animation when its pose
# holds (the shape goals ring at about 3 Hz and are damped in a few periods).
DEFAULT_SHAPE_STIFFNESS = 50.0
DEFAULT_DAMPING = 3.0


def _display_changed(self, context):
    obj = self.id_data
    obj.display_type = "WIRE" if self.display in ("WIRE", "PARTICLES") else "SOLID"
    obj.hide_viewport = self.display == "HIDDEN"


def _mark_params_changed(self, context):
    # Parameters are part of what a cached frame was made with: drop the live cache.
    from . import simulation
    simulation.params_changed(self.id_data)


def _error_changed(self, context):
    # Clearing the message starts the muscle again (the handler also remembers stops it could not
    # write, e.g. under a render's locked interface).
    if not self.error:
        from . import simulation
        simulation.ERRORS.pop(self.id_data.name, None)


class MuscleRigLinePoint(bpy.types.PropertyGroup):
    """An action-line point: an object (normally an empty parented to a bone) whose location it follows."""
    target: PointerProperty(name="Point", type=bpy.types.Object)


class MuscleRigWrap(bpy.types.PropertyGroup):
    """A wrap surface: an object (normally an empty on a bone); a cylinder along its local Z, or a sphere."""
    target: PointerProperty(name="Surface", type=bpy.types.Object)
    kind: EnumProperty(name="Kind", items=[("CYLINDER", "Cylinder", ""), ("SPHERE", "Sphere", "")],
                       default="CYLINDER", update=_mark_params_changed)
    radius: FloatProperty(name="Radius", default=0.015, min=1e-6, soft_max=1.0, unit="LENGTH", precision=4,
                          update=_mark_params_changed, description="Radius of the cylinder or sphere")


class MuscleRigActionLine(bpy.types.PropertyGroup):
    points: CollectionProperty(type=MuscleRigLinePoint)
    wraps: CollectionProperty(type=MuscleRigWrap)
    tendon_origin: FloatProperty(name="Tendon at Origin", min=0.0, soft_max=1.0, unit="LENGTH", precision=4,
                                 update=_mark_params_changed,
                                 description="Length of line kept as tendon at the origin end (not belly)")
    tendon_insertion: FloatProperty(name="Tendon at Insertion", min=0.0, soft_max=1.0, unit="LENGTH", precision=4,
                                    update=_mark_params_changed,
                                    description="Length of line kept as tendon at the insertion end (not belly)")
    rotation: FloatProperty(name="Rotation", subtype="ANGLE", description="Turns the muscle shape about its line",
                            update=_mark_params_changed)
    # Heads after the first: whether this line moves the shape, and where it was at rest.
    drives_shape: BoolProperty(name="Moves the Shape", default=False, update=_mark_params_changed,
                               description="The belly follows the mean of the first line and every line with "
                                           "this set; other lines only pull (moment arms, forces)")
    rest_origin: FloatVectorProperty(name="Rest Origin (mm)", size=3, update=_mark_params_changed)
    rest_insertion: FloatVectorProperty(name="Rest Insertion (mm)", size=3, update=_mark_params_changed)


# What muscles saved by earlier versions of the add-on need converted when a file loads
# (handlers.musclerig_load_post): 1 = lengths in mm, 2 = lengths in Blender units, rest frame saved.
MUSCLE_DATA_VERSION = 2

MODES = [("QUASI_STATIC", "Quasi-Static",
          "Every frame is the muscle's equilibrium on that frame's line: no history, so scrubbing, any frame "
          "order, farm chunks and F12 show the same shapes without a bake"),
         ("DYNAMIC", "Dynamic",
          "Simulated through time from the start frame (mass, damping, jiggle): play from the start or bake "
          "before rendering")]


class MuscleRigMuscle(bpy.types.PropertyGroup):
    """A simulated muscle on this mesh (thesis chapter 4). Stiffness and mass in the .mms file's units."""
    enabled: BoolProperty(name="Simulate", default=False, update=_mark_params_changed,
                          description="Simulate this muscle on frame changes")
    error: StringProperty(name="Error", description="Why the simulation stopped (empty: running)",
                          update=_error_changed)
    armature: PointerProperty(name="Armature", type=bpy.types.Object)
    lines: CollectionProperty(type=MuscleRigActionLine)
    rest_origin: FloatVectorProperty(name="Rest Origin (mm)", size=3)
    rest_insertion: FloatVectorProperty(name="Rest Insertion (mm)", size=3)
    bound_vertices: IntProperty(name="Bound Vertices")
    data_version: IntProperty(name="Data Version", default=1,
                              description="Layout of these settings (converted on load when older)")
    # The rest frame at binding: the object's transform, the first line's origin point's world
    # rotation (quaternion) and the armature's uniform scale.
    rest_matrix: FloatVectorProperty(name="Rest Matrix", size=16)
    rest_basis: FloatVectorProperty(name="Rest Transform", size=16,
                                    description="The object's own transform when bound (matrix_basis)")
    rest_turn: FloatVectorProperty(name="Rest Turn", size=4, default=(1.0, 0.0, 0.0, 0.0))
    rest_scale: FloatProperty(name="Rest Scale", default=1.0)
    # .mms parameters (Figure 4.19). Only soft limits: values out of range are refused by name when
    # the muscle is built, never clamped silently.
    time_step: FloatProperty(name="Time Step (s)", default=0.01, soft_min=1e-4, soft_max=1.0, precision=4,
                             update=_mark_params_changed,
                             description="Largest integration step (TIME STEP FOR THE SIMULATION)")
    points: IntProperty(name="Points per Slice (X)", default=12, soft_min=3, soft_max=64, update=_mark_params_changed,
                        description="Nodes around each slice (DEGREE OF SUBDIVISION IN X); rebinds the muscle")
    slices: IntProperty(name="Slices (Y)", default=12, soft_min=1, soft_max=64, update=_mark_params_changed,
                        description="Slices along the line (DEGREE OF SUBDIVISION IN Y); rebinds the muscle")
    elasticity_h: FloatProperty(name="Elasticity (H)", default=2.0, soft_min=0.0, soft_max=1000.0,
                                update=_mark_params_changed, description="Springs within a slice")
    elasticity_v: FloatProperty(name="Elasticity (V)", default=5.0, soft_min=0.0, soft_max=1000.0,
                                update=_mark_params_changed, description="Springs between slices")
    curvature_h: FloatProperty(name="Curvature (H)", default=2.0, soft_min=0.0, soft_max=1000.0,
                               update=_mark_params_changed, description="Angular springs within a slice")
    curvature_v: FloatProperty(name="Curvature (V)", default=5.0, soft_min=0.0, soft_max=1000.0,
                               update=_mark_params_changed, description="Angular springs along the line")
    total_mass: FloatProperty(name="Total Mass", default=20.0, soft_min=0.01, soft_max=1000.0,
                              update=_mark_params_changed, description="Mass of all particles together")
    damping: FloatProperty(name="Damping", default=DEFAULT_DAMPING, soft_min=0.0, soft_max=100.0,
                           update=_mark_params_changed, description="Velocity damping per particle (gamma)")
    length_stepsize: FloatProperty(name="Length Stepsize", default=0.005, soft_min=1e-6, soft_max=1.0, unit="LENGTH",
                                   precision=4, update=_mark_params_changed,
                                   description="Largest line-length change per iteration in the .mms simulator "
                                               "(LENGTH STEPSIZE)")
    # MuscleRig extensions
    mode: EnumProperty(name="Mode", items=MODES, default="QUASI_STATIC", update=_mark_params_changed)
    shape_stiffness: FloatProperty(name="Shape Stiffness", default=DEFAULT_SHAPE_STIFFNESS, soft_min=0.0,
                                   soft_max=1000.0, update=_mark_params_changed,
                                   description="Pull of every particle toward the rest shape laid on the current "
                                               "action line: keeps the belly on its line and the ends in shape")
    jiggle: FloatProperty(name="Jiggle", default=0.0, soft_min=0.0, soft_max=1.0, update=_mark_params_changed,
                          description="Dynamic mode: how much of the rig's acceleration the muscle feels as "
                                      "inertia (0 = rides with the rig exactly, 1 = all of it)")
    integrator: EnumProperty(name="Integrator", items=[("RK4", "RK4", "The thesis's fourth-order Runge-Kutta"),
                                                       ("IMPLICIT", "Implicit", "Stable at large steps")],
                             default="RK4", update=_mark_params_changed)
    volume: EnumProperty(name="Volume", items=[("APPROX", "Approximate", "Angular springs only (the thesis)"),
                                               ("EXACT", "Exact", "Keep the rest volume")],
                         default="EXACT", update=_mark_params_changed)
    activation: FloatProperty(name="Activation", default=0.0, soft_min=0.0, soft_max=1.0,
                              description="Isometric contraction, animatable")
    max_contraction: FloatProperty(name="Max Contraction", default=0.3, soft_min=0.0, soft_max=0.9,
                                   update=_mark_params_changed, description="Belly shortening at activation 1")
    substeps: IntProperty(name="Substeps", default=0, soft_min=0, soft_max=1000,
                          description="Per frame; 0 = from the time step", update=_mark_params_changed)
    fiber_stiffness: FloatProperty(name="Fiber Stiffness", default=2.0, soft_min=0.0, soft_max=1000.0,
                                   update=_mark_params_changed,
                                   description="Pulls particles along the line toward their rest place in the belly")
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
