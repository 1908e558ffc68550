"""Skin operations as library functions (the operators are thin wrappers; nothing here calls
bpy.ops): make a skin, rebuild its mesh, add primitives (one, or a whole default body), set a
deformable primitive's states and reference DOF."""

from __future__ import annotations

import numpy as np
from mathutils import Matrix, Quaternion, Vector

import bpy

from .. import native, units
from musclerig import body
from . import params, properties, rig, runtime, sources


class SkinSetupError(Exception):
    """What the artist asked cannot be done as things are; the message says what to change."""


def _collection(context, name: str):
    coll = bpy.data.collections.get(name)
    if coll is None:
        coll = bpy.data.collections.new(name)
        context.scene.collection.children.link(coll)
    return coll


def rebuild_mesh(obj, scene) -> None:
    """Gives the skin's mesh the topology of its settings (vertices and faces; the face attribute
    `musclerig_piece` names each face's skin piece). Keeps the object, its modifiers and materials."""
    try:
        layout = runtime.layout_for(obj, scene)
    except runtime.SkinError as exc:
        raise SkinSetupError(str(exc)) from None
    me = obj.data
    if runtime.mesh_matches(obj, layout):
        return
    me.clear_geometry()
    n = layout.vertex_count
    F = np.asarray(layout.faces, dtype=np.int32)
    me.vertices.add(n)
    me.loops.add(3 * len(F))
    me.polygons.add(len(F))
    me.loops.foreach_set("vertex_index", F.ravel())
    me.polygons.foreach_set("loop_start", np.arange(0, 3 * len(F), 3, dtype=np.int32))
    me.polygons.foreach_set("loop_total", np.full(len(F), 3, dtype=np.int32))
    me.polygons.foreach_set("use_smooth", np.ones(len(F), dtype=bool))
    attr = me.attributes.get("musclerig_piece") or me.attributes.new("musclerig_piece", "INT", "FACE")
    attr.data.foreach_set("value", np.asarray(layout.face_pieces, dtype=np.int32))
    me.update()
    me.validate(clean_customdata=False)
    runtime.RUNTIME.pop(obj.name, None)


def make_skin(context, arm, name: str = "Skin"):
    """A skin over the armature's body: a mesh object whose vertices the skin stage writes every
    frame (parented to the armature). Raises SkinSetupError naming what the rig lacks."""
    if arm is None or arm.type != "ARMATURE":
        raise SkinSetupError("choose the armature the skin covers")
    mm = units.mm_per_unit(context.scene)
    try:
        rig.landmarks(arm, mm)
    except rig.RigError as exc:
        raise SkinSetupError(str(exc)) from None
    me = bpy.data.meshes.new(name)
    obj = bpy.data.objects.new(name, me)
    context.scene.collection.objects.link(obj)
    obj.parent = arm
    obj.matrix_parent_inverse = arm.matrix_world.inverted()
    s = obj.musclerig_skin
    s.armature = arm
    params.scale_defaults(s, mm)
    try:
        rebuild_mesh(obj, context.scene)
    except SkinSetupError:
        bpy.data.objects.remove(obj)
        bpy.data.meshes.remove(me)
        raise
    s.enabled = True
    if not sources.primitives_of(context.scene, arm) and not sources.muscles_of(context.scene, arm) \
            and not sources.bones_of(context.scene, arm):
        s.error = ""  # nothing to hit yet: the panel offers Add Body Primitives
    return obj


def _metaball(context, name: str, arm, bone: str, centre_world: Vector, rotation_world: Quaternion, axes_world,
              kind: str, groups, collection):
    """A primitive: a metaball object at the centre with one ellipsoid element, parented to a bone."""
    mb = bpy.data.metaballs.new(name)
    mb.threshold = properties_threshold(arm, context.scene)
    mb.resolution = 0.02
    mb.render_resolution = 0.01
    e = mb.elements.new(type="ELLIPSOID")
    e.stiffness = 2.0
    obj = bpy.data.objects.new(name, mb)
    collection.objects.link(obj)
    obj.matrix_world = Matrix.Translation(centre_world)
    world = obj.matrix_world.copy()
    obj.parent = arm
    obj.parent_type = "BONE"
    obj.parent_bone = bone
    obj.matrix_world = world
    inv = obj.matrix_world.to_3x3().inverted()
    local_rot = (inv @ rotation_world.to_matrix()).to_quaternion()
    sources.set_element_shape(obj, (0.0, 0.0, 0.0), tuple(local_rot), tuple(axes_world))
    obj.musclerig_primitive.is_primitive = True
    obj.musclerig_primitive.kind = kind
    obj.musclerig_part.groups = {g.upper() for g in groups}
    obj.display_type = "WIRE"
    obj.hide_render = True  # a handle for the skin: the skin is what renders
    return obj


def properties_threshold(arm, scene) -> float:
    """The metaball threshold of the armature's skin (its primitives show alone as the skin sees them)."""
    for o in sources.skin_objects(scene):
        if o.musclerig_skin.armature == arm:
            return o.musclerig_skin.threshold
    return 0.6


def add_body_primitives(context, arm) -> list:
    """The default body's primitives (musclerig.body.DEFAULT_PRIMITIVES), sized to this skeleton and
    placed on its bones at rest, in a collection '<armature> Primitives'."""
    mm = units.mm_per_unit(context.scene)
    try:
        rest = rig.rest_positions(arm, mm)
    except rig.RigError as exc:
        raise SkinSetupError(str(exc)) from None
    jb = rig.joint_bones(arm)
    points, _ = rig.landmarks(arm, mm)
    bone_names = [b.name for b in arm.data.bones]

    def at(name):
        if name in rest:
            return rest[name]
        raise SkinSetupError(f"armature '{arm.name}': the default body needs the landmark '{name}'")

    specs = body.default_primitives(at, have=set(rest))
    coll = _collection(context, f"{arm.name} Primitives")
    made = []
    for p in specs:
        joint = p["joint"]
        bone = jb.get(joint) or bone_names[points[joint][0]]
        name = f"{arm.name}_{p['name']}"
        obj = _metaball(context, name, arm, bone, Vector(p["centre"]) / mm, Quaternion(p["rotation"]),
                        [a / mm for a in p["axes"]], "METABALL" if p["kind"] == "metaball" else "ELLIPSOID",
                        p["groups"], coll)
        made.append(obj)
    runtime.changed()
    return made


def add_primitive(context, arm, bone: str, location: Vector, radius: float, kind: str = "METABALL",
                  name: str = "Primitive"):
    """One primitive (a sphere of `radius`, scene units) at `location` on `bone`, in the bone's group."""
    if bone not in arm.data.bones:
        raise SkinSetupError(f"armature '{arm.name}' has no bone '{bone}'")
    joint = rig.joint_of_bone(arm, bone)
    group = body.joint_group(joint) if joint else None
    coll = _collection(context, f"{arm.name} Primitives")
    obj = _metaball(context, name, arm, bone, Vector(location), Quaternion(), [radius] * 3, kind,
                    [group or "root"], coll)
    runtime.changed()
    return obj


STATES = {"MIN": "at_min", "DEFAULT": "at_default", "MAX": "at_max"}


def set_reference_dof(obj, arm, dof: str) -> None:
    """A BODY DOF as the primitive's reference: its bone, channel and sign, and its limits."""
    item = arm.data.musclerig.dofs.get(dof)
    if item is None:
        raise SkinSetupError(f"armature '{arm.name}' has no BODY DOF '{dof}'")
    if item.translation:
        raise SkinSetupError(f"DOF '{dof}' slides; a primitive's reference DOF must turn")
    s = obj.musclerig_primitive
    s.reference_dof = dof
    s.reference_bone = item.bone
    s.reference_axis = "XYZ"[item.channel]
    s.reference_sign = item.sign
    pb = arm.pose.bones.get(item.bone)
    limits = None
    for c in pb.constraints if pb else ():
        if c.type == "LIMIT_ROTATION":
            ax = "xyz"[item.channel]
            lo, hi = getattr(c, f"min_{ax}"), getattr(c, f"max_{ax}")
            limits = sorted((lo * item.sign, hi * item.sign))
    if limits:
        s.angle_min, s.angle_max = limits
        s.angle_default = min(max(0.0, limits[0]), limits[1])


def set_state(obj, arm, which: str) -> None:
    """Takes the element as it is now as the primitive's state at the minimum, default or maximum
    reference angle; the angle itself is read from the pose when the reference is set."""
    s = obj.musclerig_primitive
    if which not in STATES:
        raise SkinSetupError(f"no state '{which}' (MIN, DEFAULT or MAX)")
    centre, rotation, axes = sources.element_shape(obj)
    st = getattr(s, STATES[which])
    st.centre, st.rotation, st.axes = centre, rotation, axes
    st.is_set = True
    if s.reference_bone and arm is not None and s.reference_bone in arm.pose.bones:
        angle = sources.reference_angle(obj, arm)
        setattr(s, {"MIN": "angle_min", "DEFAULT": "angle_default", "MAX": "angle_max"}[which], angle)
    if s.at_min.is_set and s.at_default.is_set and s.at_max.is_set:
        s.deformable = True
    runtime.changed()
