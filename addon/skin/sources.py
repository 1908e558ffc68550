"""What a skin's rays hit, read from the scene: its volume primitives (metaball objects), bone
meshes and muscles on its armature, each with its skin groups, and the primitives as native data."""

from __future__ import annotations

import math

import numpy as np

from .. import native
from musclerig import body
from . import rig
from .properties import group_names


class SourceError(Exception):
    """A primitive, bone or muscle the skin cannot use; the message names it and what to do."""


def skin_objects(scene) -> list:
    return [o for o in scene.objects if o.type == "MESH" and o.musclerig_skin.enabled]


def rides_on(obj, arm) -> bool:
    """Whether an object hangs from the armature (directly or through its parents)."""
    p = obj.parent
    while p is not None:
        if p == arm:
            return True
        p = p.parent
    return False


def primitives_of(scene, arm) -> list:
    return sorted((o for o in scene.objects if o.type == "META" and o.musclerig_primitive.is_primitive
                   and o.musclerig_part.in_skin and rides_on(o, arm)), key=lambda o: o.name)


def bones_of(scene, arm) -> list:
    """Bone meshes: meshes parented to one of the armature's bones that are neither muscles nor skins."""
    return sorted((o for o in scene.objects if o.type == "MESH" and o.parent == arm and o.parent_type == "BONE"
                   and not o.musclerig_muscle.enabled and not len(o.musclerig_muscle.lines)
                   and not o.musclerig_skin.enabled and o.musclerig_part.in_skin), key=lambda o: o.name)


def muscles_of(scene, arm) -> list:
    return sorted((o for o in scene.objects if o.type == "MESH" and o.musclerig_muscle.enabled
                   and o.musclerig_muscle.armature == arm and o.musclerig_part.in_skin), key=lambda o: o.name)


def _bone_of(obj):
    """The bone an object rides on: its parent bone, or its parent empty's (action-line points)."""
    if obj.parent_type == "BONE" and obj.parent_bone:
        return obj.parent_bone
    if obj.parent is not None and obj.parent.type != "ARMATURE":
        return _bone_of(obj.parent)
    return ""


def groups_of(obj, arm, joints: dict | None = None) -> list[str]:
    """The object's skin groups: its own, else those of the bones it rides on (a muscle spans the
    bones between its attachments, thesis 5.2.3)."""
    own = group_names(obj.musclerig_part.groups)
    if own:
        return own
    joints = joints if joints is not None else rig.bone_joints(arm)
    if obj.type == "MESH" and len(obj.musclerig_muscle.lines):
        bones = [_bone_of(p.target) for line in obj.musclerig_muscle.lines for p in line.points if p.target]
        found = [rig.joint_of_bone(arm, b, joints) for b in bones if b]
        return body.spanned_groups(found) or ["root"]
    joint = rig.joint_of_bone(arm, _bone_of(obj), joints)
    group = body.joint_group(joint) if joint else None
    return [group] if group else ["root"]


# ---- primitives ---------------------------------------------------------------------------------------

def _element(obj):
    elements = obj.data.elements
    if not len(elements):
        raise SourceError(f"primitive '{obj.name}': its metaball has no element; add an ellipsoid element")
    return elements[0]


def iso_factor(stiffness: float, threshold: float) -> float:
    """An element alone shows the ellipsoid of its support scaled by this (Blender's density)."""
    if not stiffness > threshold:
        return 0.0
    return math.sqrt(1.0 - (threshold / stiffness) ** (1.0 / 3.0))


def element_shape(obj) -> tuple:
    """The element's surface in its object's space (Blender units): centre, rotation (w, x, y, z),
    semi-axes of what it shows alone."""
    e = _element(obj)
    size = (1.0, 1.0, 1.0) if e.type == "BALL" else (e.size_x, e.size_y, e.size_z)
    k = iso_factor(e.stiffness, obj.data.threshold)
    return tuple(e.co), tuple(e.rotation), tuple(e.radius * s * k for s in size)


def set_element_shape(obj, centre, rotation, axes) -> None:
    """Shapes the element to show this surface (its radius the largest support semi-axis)."""
    e = _element(obj)
    k = iso_factor(e.stiffness, obj.data.threshold) or 1.0
    support = [a / k for a in axes]
    radius = max(max(support), 1e-9)
    if e.type != "ELLIPSOID":
        e.type = "ELLIPSOID"
    e.co = centre
    e.rotation = rotation
    e.radius = radius
    e.size_x, e.size_y, e.size_z = (s / radius for s in support)


def element_signature(obj) -> tuple:
    e = _element(obj)
    return (tuple(e.co), tuple(e.rotation), e.radius, e.size_x, e.size_y, e.size_z, e.stiffness, e.type,
            obj.data.threshold)


def _native_shape(centre, rotation, axes, mm: float):
    return native.native.EllipsoidShape(np.asarray(centre) * mm, rotation, np.asarray(axes) * mm)


def native_primitive(obj, arm, frame: int, mm: float, threshold: float, joints: dict | None = None):
    """The native Primitive of a metaball object riding on free frame `frame` (its object's space)."""
    s = obj.musclerig_primitive
    check_bone(obj, arm, "primitive")
    e = _element(obj)
    p = native.native.Primitive()
    p.name = obj.name
    p.kind = "ellipsoid" if s.kind == "ELLIPSOID" else "metaball"
    p.groups = groups_of(obj, arm, joints)
    p.frame = frame
    p.stiffness = e.stiffness
    if s.kind == "METABALL" and not e.stiffness > threshold:
        raise SourceError(f"primitive '{obj.name}': its stiffness {e.stiffness:g} must exceed the skin's metaball "
                          f"threshold {threshold:g}, or it is invisible on its own; raise its stiffness")
    if s.deformable:
        states = (s.at_min, s.at_default, s.at_max)
        if not all(st.is_set for st in states):
            raise SourceError(f"primitive '{obj.name}' is deformable but its states at the minimum, default and "
                              f"maximum angles are not all set: pose the reference DOF there and Set each state")
        p.deformable = True
        p.at_min, p.shape, p.at_max = (_native_shape(st.centre, st.rotation, st.axes, mm) for st in states)
        p.angle_min, p.angle_default, p.angle_max = s.angle_min, s.angle_default, s.angle_max
    else:
        p.shape = _native_shape(*element_shape(obj), mm)
    try:
        p.validate(threshold)
    except native.native.MuscleRigError as exc:
        raise SourceError(str(exc)) from None
    return p


def check_bone(obj, arm, what: str) -> None:
    """An object parented to a bone that is no longer there follows no bone: said, not guessed."""
    if obj.parent == arm and obj.parent_type == "BONE" and obj.parent_bone not in arm.data.bones:
        raise SourceError(f"{what} '{obj.name}': its bone '{obj.parent_bone}' is not in armature '{arm.name}' "
                          f"(deleted or renamed); parent it to a bone again (Object > Parent > Bone)")


def reference_angle(obj, arm, depsgraph=None) -> float:
    """A deformable primitive's reference DOF angle now (its bone's rotation about the axis), read
    from `depsgraph` when given: an exporter's or a render's depsgraph plays frames without moving
    the original pose bones."""
    s = obj.musclerig_primitive
    source = arm.evaluated_get(depsgraph) if depsgraph is not None else arm
    pb = source.pose.bones.get(s.reference_bone)
    if pb is None:
        raise SourceError(f"primitive '{obj.name}': its reference bone '{s.reference_bone}' is not in armature "
                          f"'{arm.name}' (renamed or deleted?); choose its reference DOF again")
    mode = pb.rotation_mode if pb.rotation_mode not in ("QUATERNION", "AXIS_ANGLE") else "XYZ"
    return s.reference_sign * pb.matrix_basis.to_euler(mode)["XYZ".index(s.reference_axis)]


def bone_mesh(obj, mm: float):
    """A bone mesh's triangles in its object's space (mm), for a rigid source on its own frame."""
    from ..muscle import runtime as muscle_runtime
    check_bone(obj, obj.parent, "bone")
    me = obj.data
    V = np.empty(3 * len(me.vertices), dtype=np.float64)
    me.vertices.foreach_get("co", V)
    F = muscle_runtime.mesh_triangles(me)
    if not len(F):
        raise SourceError(f"bone '{obj.name}': its mesh has no faces for the skin's rays to hit")
    return V.reshape(-1, 3) * mm, F
