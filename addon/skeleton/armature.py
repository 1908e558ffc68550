"""Building a BODY armature and posing it by DOF values (bpy side of bodyrig.py)."""

from __future__ import annotations

import math

import bpy
from mathutils import Matrix, Vector

from .. import units
from . import bodyrig
from .rigmap import BODY_JOINTS

LIMIT_CONSTRAINT = "BODY limits"


def create_body_armature(context, loaded, name: str = "BODY") -> bpy.types.Object:
    """Creates an armature object from a musclerig.skeleton.LoadedSkeleton, in the active collection.

    Bones are the BODY joints, rest pose = the template's zero pose, each free only in its DOFs and
    held within the joint limits. The object turns the BODY frame (facing +Y) to face -Y.
    """
    sk = loaded.skeleton
    specs = bodyrig.bone_specs(sk, sk.state(), unit=1.0 / units.mm_per_unit(context.scene))
    arm = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, arm)
    context.collection.objects.link(obj)
    obj.rotation_euler = (0.0, 0.0, math.pi)
    arm.display_type = "STICK"

    previous_active = context.view_layer.objects.active
    previous_mode = previous_active.mode if previous_active else "OBJECT"
    if previous_active and previous_mode != "OBJECT":
        bpy.ops.object.mode_set(mode="OBJECT")
    context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    try:
        for spec in specs:
            eb = arm.edit_bones.new(spec.joint)
            eb.head = Vector(spec.head)
            eb.tail = Vector(spec.tail)
            m = Matrix.Identity(4)
            for r in range(3):
                for c in range(3):
                    m[r][c] = float(spec.matrix[r, c])
                m[r][3] = float(spec.head[r])
            eb.matrix = m
        for spec in specs:
            if spec.parent:
                arm.edit_bones[spec.joint].parent = arm.edit_bones[spec.parent]
                arm.edit_bones[spec.joint].use_connect = False
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")

    settings = arm.musclerig
    settings.is_body_skeleton = True
    settings.template_path = loaded.template_path
    settings.joint_limits_path = loaded.limits_path
    for key, value in loaded.normalization.items():
        setattr(settings, key, value)
    for spec in specs:
        _configure_pose_bone(obj.pose.bones[spec.joint], spec)
        for ch in spec.dofs:
            item = settings.dofs.add()
            item.name, item.bone, item.channel, item.sign, item.translation = (
                ch.name, spec.joint, ch.channel, ch.sign, ch.translation)
    for joint in BODY_JOINTS:
        item = settings.joint_map.add()
        item.name = joint
        item.bone = joint if joint in arm.bones else ""
    if previous_active is not None and previous_active.name in context.view_layer.objects:
        context.view_layer.objects.active = obj
    return obj


def add_body_skeleton(context, template_path: str = "", joint_limits_path: str = "", name: str = "BODY",
                      **normalization):
    """A BODY armature from a template (default: the bundled newton.tpl and its own .jts), selected
    and active; returns (object, the loaded skeleton). Raises MuscleRigError / OSError naming the file."""
    from .. import native
    from ..paths import bundled
    tpl = template_path or bundled("newton.tpl")
    loaded = native.skeleton_loader.load_skeleton(tpl, joint_limits_path or None, **normalization)
    obj = create_body_armature(context, loaded, name)
    for other in context.selected_objects:
        other.select_set(False)
    obj.select_set(True)
    context.view_layer.objects.active = obj
    return obj, loaded


def _configure_pose_bone(pb, spec: bodyrig.BoneSpec) -> None:
    pb.rotation_mode = spec.rotation_mode
    rot = {ch.channel: ch for ch in spec.dofs if not ch.translation}
    loc = {ch.channel: ch for ch in spec.dofs if ch.translation}
    pb.lock_rotation = [axis not in rot for axis in range(3)]
    pb.lock_location = [axis not in loc for axis in range(3)]
    pb.lock_scale = (True, True, True)
    pb.lock_rotation_w = True
    pb["body_joint"] = spec.joint
    pb["body_dofs"] = [ch.name for ch in spec.dofs]
    if rot:
        con = pb.constraints.new("LIMIT_ROTATION")
        con.name = LIMIT_CONSTRAINT
        con.owner_space = "LOCAL"
        con.euler_order = spec.rotation_mode
        for axis, letter in enumerate("xyz"):
            ch = rot.get(axis)
            setattr(con, f"use_limit_{letter}", True)
            setattr(con, f"min_{letter}", ch.minimum if ch else 0.0)
            setattr(con, f"max_{letter}", ch.maximum if ch else 0.0)
            setattr(pb, f"use_ik_limit_{letter}", ch is not None)
            setattr(pb, f"lock_ik_{letter}", ch is None)
            if ch:
                setattr(pb, f"ik_min_{letter}", max(ch.minimum, -math.pi))
                setattr(pb, f"ik_max_{letter}", min(ch.maximum, math.pi))
    if loc:
        con = pb.constraints.new("LIMIT_LOCATION")
        con.name = LIMIT_CONSTRAINT + " (slides)"
        con.owner_space = "LOCAL"
        for axis, letter in enumerate("xyz"):
            ch = loc.get(axis)
            if ch:
                setattr(con, f"use_min_{letter}", True)
                setattr(con, f"use_max_{letter}", True)
                setattr(con, f"min_{letter}", ch.minimum)
                setattr(con, f"max_{letter}", ch.maximum)


def set_dofs(obj: bpy.types.Object, values: dict[str, float]) -> None:
    """Poses a BODY armature by DOF values (radians; mm for slides). Raises KeyError naming the DOF."""
    dofs = obj.data.musclerig.dofs
    for name, value in values.items():
        item = dofs.get(name)
        if item is None:
            raise KeyError(f"armature '{obj.name}' has no BODY DOF '{name}'")
        pb = obj.pose.bones.get(item.bone)
        if pb is None:
            raise KeyError(f"armature '{obj.name}': bone '{item.bone}' of DOF '{name}' is missing")
        if item.translation:
            pb.location[item.channel] = item.sign * value / units.mm_per_unit(bpy.context.scene)
        else:
            pb.rotation_euler[item.channel] = item.sign * value


def key_dofs(obj: bpy.types.Object, values: dict[str, float], frame: int) -> None:
    """Poses a BODY armature by DOF values (as set_dofs) and keys each DOF's channel at `frame`."""
    set_dofs(obj, values)
    dofs = obj.data.musclerig.dofs
    for name in values:
        item = dofs[name]
        pb = obj.pose.bones[item.bone]
        pb.keyframe_insert("location" if item.translation else "rotation_euler", index=item.channel, frame=frame)


def joint_positions_mm(obj: bpy.types.Object, depsgraph=None) -> dict[str, tuple]:
    """Evaluated bone heads in the BODY frame (armature space), in mm."""
    ob = obj.evaluated_get(depsgraph) if depsgraph else obj
    mm = units.mm_per_unit(bpy.context.scene)
    return {pb.name: tuple(v * mm for v in pb.head) for pb in ob.pose.bones}
