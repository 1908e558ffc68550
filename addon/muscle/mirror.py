"""Mirror Muscle (library; the operator is a thin wrapper): the muscle on the rig's other side,
its action lines' points, control points, heads and wraps at the mirror images of the original's,
on the mirrored bones (named in the rig's convention: musclerig.naming), its rest shape mirrored,
its settings copied.

The mirror is the armature's own: reflection across the plane x = 0 of the armature object's
space, which is the body's midplane for BODY, Rigify, Mixamo and other symmetric rigs. The rig must
be in its rest pose (a muscle is bound at the rest pose, and a mirrored pose would not be a rest)."""

from __future__ import annotations

import numpy as np
from mathutils import Matrix, Vector

import bpy

from musclerig.naming import mirror_name
from .. import native, units
from . import binding, params, runtime
from .runtime import MuscleError


def reflection(arm) -> Matrix:
    """World -> world mirror across the armature's plane x = 0."""
    return arm.matrix_world @ Matrix.Diagonal((-1.0, 1.0, 1.0, 1.0)) @ arm.matrix_world.inverted()


def _other_bone(arm, bone: str, muscle: str) -> str:
    if not bone:
        raise MuscleError(f"muscle '{muscle}': a point is not on a bone; mirror needs every point on a bone")
    other = mirror_name(bone) or bone  # a bone on the midline (spine, pelvis) is its own mirror
    if other not in arm.data.bones:
        raise MuscleError(f"muscle '{muscle}': bone '{bone}' mirrors to '{other}', which armature '{arm.name}' "
                          f"does not have")
    return other


def _slice_basis(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The directions of a grid's ray 0 and ray points/4 at rotation 0 about axis u, by the
    resampler's own rule (muscle/resample.cpp slice_basis)."""
    u = u / np.linalg.norm(u)
    w = np.zeros(3)
    w[int(np.argmin(np.abs(u)))] = 1.0
    a = w - (w @ u) * u
    a /= np.linalg.norm(a)
    return a, np.cross(u, a)


def mirrored_rotation(axis: np.ndarray, rotation: float, R: np.ndarray) -> float:
    """The rotation that puts the mirrored grid's ray 0 at the mirror image (R) of the original's,
    about the mirrored axis (the resampler's reference direction is not mirror-symmetric)."""
    a, b = _slice_basis(axis)
    ray0 = R @ (np.cos(rotation) * a + np.sin(rotation) * b)
    a2, b2 = _slice_basis(R @ axis)
    return float(np.arctan2(ray0 @ b2, ray0 @ a2))


def _check_rest_pose(arm) -> None:
    for pb in arm.pose.bones:
        if any(abs(v - (1.0 if i == j else 0.0)) > 1e-6 for i, row in enumerate(pb.matrix_basis) for j, v in
               enumerate(row)):
            raise MuscleError(f"armature '{arm.name}': bone '{pb.name}' is posed; put the rig in its rest pose "
                              "(Pose > Clear Transform > All) to mirror a muscle")


def snapshot() -> tuple:
    """What exists now (objects and meshes), for `roll_back`."""
    return ({o.as_pointer() for o in bpy.data.objects}, {m.as_pointer() for m in bpy.data.meshes})


def roll_back(before: tuple) -> list[str]:
    """Removes every object and mesh made since `before` (a failed mirror leaves nothing half-made:
    no muscle, no empties, no mesh to block the name the next try needs). Returns their names."""
    objects, meshes = before
    gone = []
    for o in [o for o in bpy.data.objects if o.as_pointer() not in objects]:
        gone.append(o.name)
        runtime.drop(o.name)
        runtime.forget_edits(o.name)
        bpy.data.objects.remove(o)
    for m in [m for m in bpy.data.meshes if m.as_pointer() not in meshes and not m.users]:
        bpy.data.meshes.remove(m)
    return gone


def mirror_muscle(context, obj, name: str = "") -> bpy.types.Object:
    """The mirrored twin of muscle `obj`; returns the new muscle object. Raises MuscleError naming
    the muscle and bone when it cannot be mirrored, having removed whatever it made."""
    before = snapshot()
    try:
        return _mirror_muscle(context, obj, name)
    except BaseException:
        roll_back(before)
        raise


def _mirror_muscle(context, obj, name: str = "") -> bpy.types.Object:
    s = obj.musclerig_muscle
    arm = s.armature
    if arm is None or not len(s.lines):
        raise MuscleError(f"'{obj.name}' is not a muscle on an armature")
    _check_rest_pose(arm)
    context.view_layer.update()
    M = reflection(arm)
    M3 = M.to_3x3()
    new_name = name or mirror_name(obj.name) or f"{obj.name}.mirrored"
    if new_name in bpy.data.objects:
        raise MuscleError(f"muscle '{obj.name}': an object named '{new_name}' exists; rename it or give a name")
    # The rest shape (the sculpt), mirrored: the same object transform composed with the reflection
    # and a local one, so the new object's own transform stays a proper rotation.
    S = Matrix.Diagonal((-1.0, 1.0, 1.0, 1.0))
    rest = runtime.rest_local(obj).astype(np.float64)
    mesh = obj.data.copy()
    mesh.name = new_name
    for key in [a for a in mesh.attributes if a.name == runtime.REST_ATTRIBUTE]:
        mesh.attributes.remove(key)
    mesh.vertices.foreach_set("co", (rest * [-1.0, 1.0, 1.0]).astype(np.float32).ravel())
    mesh.flip_normals()  # a reflection turns the surface inside out
    mesh.update()
    new = bpy.data.objects.new(new_name, mesh)
    for c in obj.users_collection:
        c.objects.link(new)
    new.matrix_world = M @ obj.matrix_world @ S
    context.view_layer.update()
    lines = list(s.lines)
    first = lines[0]
    ends = [first.points[0].target, first.points[-1].target]
    if None in ends:
        raise MuscleError(f"muscle '{obj.name}': its first action line lost its origin or insertion")
    bones = [_other_bone(arm, e.parent_bone, obj.name) for e in ends]
    try:
        binding.make_muscle(context, new, arm, bones[0], bones[1], M @ ends[0].matrix_world.translation,
                            M @ ends[1].matrix_world.translation)
        t = new.musclerig_muscle
        params.from_native(t, params.to_native(s, 1.0), 1.0, skip=())  # every setting, as it is
        t.mode = s.mode
        # Contact: the same groups; an excluded body's twin where there is one (a midline bone is its own).
        t.collision_groups, t.collide_muscles, t.show_contact = s.collision_groups, s.collide_muscles, s.show_contact
        for e in s.contact_exclude:
            if e.target is not None:
                twin = bpy.data.objects.get(mirror_name(e.target.name) or "")
                t.contact_exclude.add().target = twin or e.target
        for number, line in enumerate(lines, start=1):
            pts = [p.target for p in line.points]
            if None in pts:
                raise MuscleError(f"muscle '{obj.name}': action line {number} lost a point")
            if number > 1:
                binding.add_head(context, new, _other_bone(arm, pts[0].parent_bone, obj.name),
                                 _other_bone(arm, pts[-1].parent_bone, obj.name), M @ pts[0].matrix_world.translation,
                                 M @ pts[-1].matrix_world.translation, drives_shape=line.drives_shape)
            for c in pts[1:-1]:
                binding.add_control_point(context, new, _other_bone(arm, c.parent_bone, obj.name), number,
                                          M @ c.matrix_world.translation)
            for w in line.wraps:
                axis = (w.target.matrix_world.to_3x3() @ Vector((0.0, 0.0, 1.0))).normalized()
                binding.add_wrap_surface(context, new, _other_bone(arm, w.target.parent_bone, obj.name), w.kind,
                                         w.radius, M @ w.target.matrix_world.translation, M3 @ axis, number)
            mine = t.lines[number - 1]
            mine.tendon_origin, mine.tendon_insertion = line.tendon_origin, line.tendon_insertion
            chord = np.array(pts[-1].matrix_world.translation - pts[0].matrix_world.translation)
            if number == 1:  # the grid is resampled about the first line's rest spine
                spine = runtime.rest_spine(s, units.mm_per_unit(context.scene))
                chord = np.asarray(spine[-1], float) - np.asarray(spine[0], float)
            mine.rotation = mirrored_rotation(chord, line.rotation, np.array(M3))
        runtime.params_changed(new)
    except native.native.MuscleRigError as exc:  # rolled back by mirror_muscle
        raise MuscleError(str(exc)) from None
    return new
