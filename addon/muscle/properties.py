"""What MuscleRig saves on a muscle's mesh object (`object.musclerig_muscle`): its action lines,
its rest frame and its parameters, which come from the one parameter table (params.py)."""

import bpy
from bpy.props import (BoolProperty, BoolVectorProperty, CollectionProperty, EnumProperty, FloatProperty, FloatVectorProperty,
                       IntProperty, PointerProperty, StringProperty)

from .. import paths
from . import params


def _display_changed(self, context):
    obj = self.id_data
    obj.display_type = "WIRE" if self.display in ("WIRE", "PARTICLES") else "SOLID"
    obj.hide_viewport = self.display == "HIDDEN"


def _mark_params_changed(self, context):
    # Parameters are part of what a cached frame was made with: drop the live cache.
    from . import runtime
    runtime.params_changed(self.id_data)


def _enabled_changed(self, context):
    from . import runtime
    runtime.params_changed(self.id_data)
    if not self.enabled and self.bound_vertices:  # off: the mesh shows the artist's sculpt again
        try:
            runtime.restore_rest(self.id_data)
        except runtime.MuscleError as exc:  # the sculpt cannot be shown: say why, once, on switching off
            print(f"MuscleRig: {exc}")


def _error_changed(self, context):
    # Clearing the message starts the muscle again (the handler also remembers stops it could not
    # write, e.g. under a render's locked interface).
    if not self.error:
        from .. import status
        status.resume(self.id_data.name)


class MuscleRigLinePoint(bpy.types.PropertyGroup):
    """An action-line point: an object (normally an empty parented to a bone) whose location it follows."""
    target: PointerProperty(name="Point", type=bpy.types.Object, update=_mark_params_changed,
                            description="The object the point follows (normally an empty on a bone)")
    rest_mm: FloatVectorProperty(name="Rest Place (mm)", size=3, update=_mark_params_changed,
                                 description="Where the point is in the rig's rest pose (world, mm at the unit scale "
                                             "of binding): the rest shape is laid along the line through these")


class MuscleRigWrap(bpy.types.PropertyGroup):
    """A wrap surface: an object (normally an empty on a bone); a cylinder along its local Z, or a sphere."""
    target: PointerProperty(name="Surface", type=bpy.types.Object, update=_mark_params_changed,
                            description="The object the surface rides on (normally an empty on a bone)")
    kind: EnumProperty(name="Kind", items=[("CYLINDER", "Cylinder", "Along the object's local Z axis"),
                                           ("SPHERE", "Sphere", "")],
                       default="CYLINDER", update=_mark_params_changed, description="The surface's shape")
    radius: FloatProperty(name="Radius", default=0.015, min=1e-6, soft_max=1.0, unit="LENGTH", precision=4,
                          update=_mark_params_changed, description="Radius of the cylinder or sphere")
    rest_mm: FloatVectorProperty(name="Rest Place (mm)", size=3, update=_mark_params_changed,
                                 description="The centre in the rig's rest pose (world, mm at the unit scale of "
                                             "binding)")
    rest_axis: FloatVectorProperty(name="Rest Axis", size=3, default=(0.0, 0.0, 1.0), update=_mark_params_changed,
                                   description="A cylinder's axis in the rig's rest pose (world)")
    # The side the line keeps to (docs/muscles.md, "Wrap sides"): binding.wrap_side reads these two.
    side: EnumProperty(name="Side", items=[
        ("REST", "Rest Side", "The side the line passes the surface on when the muscle is bound (or the surface "
                              "added), kept in every pose: the line never jumps to the other side"),
        ("SHORTEST", "Shorter Way", "The shorter way round in each pose (the line jumps to the other side where it "
                                    "passes over the axis)"),
        ("POS_X", "+X", "Round the surface's local +X side (OpenSim's quadrant '+x')"),
        ("NEG_X", "-X", "Round the surface's local -X side"),
        ("POS_Y", "+Y", "Round the surface's local +Y side"),
        ("NEG_Y", "-Y", "Round the surface's local -Y side"),
        ("POS_Z", "+Z", "Round the surface's local +Z side (spheres: a cylinder's axis is its Z)"),
        ("NEG_Z", "-Z", "Round the surface's local -Z side (spheres)")],
        default="REST", update=_mark_params_changed,
        description="Which way round the surface the line goes: a side fixed in the surface's frame, so the path "
                    "moves continuously with the pose")
    rest_side: FloatVectorProperty(name="Rest Side", size=3, default=(0.0, 0.0, 0.0), update=_mark_params_changed,
                                   description="The side the line passed the surface on when bound, in the surface "
                                               "object's local axes (unit; zero: not recorded, the shorter way)")


class MuscleRigActionLine(bpy.types.PropertyGroup):
    points: CollectionProperty(type=MuscleRigLinePoint, description="Origin, control points and insertion")
    wraps: CollectionProperty(type=MuscleRigWrap, description="Surfaces the line wraps around")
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
    # Version 2 kept a head's rest ends here (mm); version 3 keeps them on its points.
    rest_origin: FloatVectorProperty(name="Rest Origin (mm)", size=3, description="Version 2's rest origin")
    rest_insertion: FloatVectorProperty(name="Rest Insertion (mm)", size=3, description="Version 2's rest insertion")


# What muscles saved by earlier versions of the add-on need converted when a file loads
# (handlers.musclerig_load_post): 1 = lengths in mm; 2 = lengths in Blender units, rest frame saved;
# 3 = every point and wrap keeps its rest place (Blender units).
MUSCLE_DATA_VERSION = 3

COLLISION_GROUPS = 8  # as Blender's rigid bodies' collision collections, a muscle and a collider touch when they share one


def _contact_changed(self, context):
    # Which bodies touch is read every frame (muscle/contact.py) and is part of each frame's key
    # natively, so kept frames made with other contacts are not shown; the frame is made again.
    from . import contact
    contact.changed()


class MuscleRigContactExclusion(bpy.types.PropertyGroup):
    """A body a muscle never touches (a collider or another muscle)."""
    target: PointerProperty(name="Object", type=bpy.types.Object, update=_contact_changed,
                            description="A collider or muscle this muscle passes through (no contact)")


class MuscleRigCollider(bpy.types.PropertyGroup):
    """A mesh muscles are kept outside of (`object.musclerig_collider`): a bone, or any closed mesh.
    It is rigid: its mesh (modifiers not applied) moved by the object's transform."""
    enabled: BoolProperty(name="Muscle Collider", default=False, update=_contact_changed,
                          description="Muscles with Contact Thickness above 0 that share a collision group with "
                                      "this mesh slide over it instead of passing through (the mesh must be closed)")
    groups: BoolVectorProperty(name="Collision Groups", size=COLLISION_GROUPS,
                               default=(True,) + (False,) * (COLLISION_GROUPS - 1), update=_contact_changed,
                               description="Muscles touch this collider when they share one of these groups")


def _bake_folder_chosen(self, context):
    from . import bake
    bake.folder_chosen(self, context)


class MuscleRigMuscle(bpy.types.PropertyGroup):
    """A simulated muscle on this mesh (thesis chapter 4). Its parameters are added from the
    parameter table when the add-on registers (see register)."""
    enabled: BoolProperty(name="Simulate", default=False, update=_enabled_changed,
                          description="Simulate this muscle on frame changes (off: the mesh shows its sculpt)")
    error: StringProperty(name="Error", description="Why the simulation stopped (empty: running)",
                          update=_error_changed)
    armature: PointerProperty(name="Armature", type=bpy.types.Object, poll=lambda self, o: o.type == "ARMATURE",
                              update=_mark_params_changed,
                              description="The rig the muscle rides with (its scale is the muscle's scale)")
    lines: CollectionProperty(type=MuscleRigActionLine, description="The muscle's action lines: the first, then "
                                                                     "its other heads")
    rest_origin: FloatVectorProperty(name="Rest Origin (mm)", size=3, description="Version 2's rest origin")
    rest_insertion: FloatVectorProperty(name="Rest Insertion (mm)", size=3, description="Version 2's rest insertion")
    bound_vertices: IntProperty(name="Bound Vertices", description="Vertices of the mesh when it was bound")
    data_version: IntProperty(name="Data Version", default=1,
                              description="Layout of these settings (converted on load when older)")
    # The rest frame at binding: the object's transform, the first line's origin point's world
    # rotation (quaternion) and the armature's uniform scale.
    rest_matrix: FloatVectorProperty(name="Rest Matrix", size=16, description="The object's world transform when bound")
    rest_basis: FloatVectorProperty(name="Rest Transform", size=16,
                                    description="The object's own transform when bound (matrix_basis)")
    rest_turn: FloatVectorProperty(name="Rest Turn", size=4, default=(1.0, 0.0, 0.0, 0.0),
                                   description="The first line's origin point's world rotation when bound")
    rest_scale: FloatProperty(name="Rest Scale", default=1.0, description="The armature's scale when bound")
    rest_frame: IntProperty(name="Rest Frame", description="The scene frame the muscle was bound at (its rig's "
                                                           "rest pose is the pose at that frame)")
    rest_mm_per_unit: FloatProperty(name="Rest Unit (mm)", default=1000.0,
                                    description="mm per Blender unit when bound: the rest places are in these mm")
    display: EnumProperty(name="Display", items=[("SHADED", "Shaded", ""), ("WIRE", "Wireframe", ""),
                                                 ("PARTICLES", "Particles", "Only the simulated particles"),
                                                 ("HIDDEN", "Hidden", "")], default="SHADED",
                          update=_display_changed, description="How the muscle shows in the viewport")
    show_action_lines: BoolProperty(name="Action Lines", default=True,
                                    description="Draw the muscle's action lines in the viewport")
    show_forces: EnumProperty(name="Forces", items=[("NONE", "None", ""), ("ELASTIC", "Elastic", ""),
                                                    ("CURVATURE", "Curvature", ""), ("RESULTANT", "Resultant", "")],
                              default="NONE", description="Draw each particle's force of this kind in the viewport")
    bake_directory: StringProperty(name="Bake Folder", subtype="DIR_PATH", default="//musclerig_cache",
                                   options=paths.relative_path_options(), update=_bake_folder_chosen,
                                   description="Where bakes are kept (// = next to the .blend). A folder outside "
                                               "the .blend's is written to only once you set it here")
    bake_file: StringProperty(name="Bake File", description="The bake's file in the bake folder (kept when the "
                                                            "object is renamed)")
    baked: BoolProperty(name="Baked", description="A bake is on disk and shown ahead of live frames")
    bake_start: IntProperty(name="Bake Start", description="The bake's first frame")
    bake_end: IntProperty(name="Bake End", description="The bake's last frame")
    # Contact (muscle/contact.py); the gap and friction are rows of the parameter table.
    collision_groups: BoolVectorProperty(name="Collision Groups", size=COLLISION_GROUPS,
                                         default=(True,) + (False,) * (COLLISION_GROUPS - 1),
                                         update=_contact_changed,
                                         description="The muscle touches colliders and muscles that share one of "
                                                     "these groups (with Contact Thickness above 0)")
    collide_muscles: BoolProperty(name="Muscles", default=True, update=_contact_changed,
                                  description="Slide over other muscles of its groups too, not only over colliders")
    contact_exclude: CollectionProperty(type=MuscleRigContactExclusion,
                                        description="Colliders and muscles this muscle never touches")
    show_contact: BoolProperty(name="Contact", default=False,
                               description="Draw where the muscle presses on a collider or muscle in the viewport")


CLASSES = (MuscleRigLinePoint, MuscleRigWrap, MuscleRigActionLine, MuscleRigContactExclusion, MuscleRigCollider,
           MuscleRigMuscle)


def register():
    # One property per row of the parameter table, declared there once.
    MuscleRigMuscle.__annotations__.update(params.blender_properties(_mark_params_changed))
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Object.musclerig_muscle = PointerProperty(type=MuscleRigMuscle)
    bpy.types.Object.musclerig_collider = PointerProperty(type=MuscleRigCollider)


def unregister():
    del bpy.types.Object.musclerig_collider
    del bpy.types.Object.musclerig_muscle
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
