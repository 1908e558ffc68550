"""Blender -> native: the rig's pose read in bulk, and each muscle's action lines on it (bpy side).

Per frame the add-on reads, per armature, its world matrix and all its pose bones' matrices in one
`foreach_get` (RigPose); the native core places every action-line point on its bone from there.
The points themselves are the user's handles, empties parented to bones: each frame their place
in their bone (parent inverse and own transform, a few property reads each) goes to the native
drive as one array, so moving an empty takes effect at once, in scripts too. An empty that is
animated or constrained, or not parented to a bone, is read whole from the depsgraph instead (a
free frame).

The structure of a drive (which frame each point rides on) is built once and rebuilt only when it
changes: a point re-parented, an armature added to the frame, a head added.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from mathutils import Matrix, Quaternion, Vector

from .. import native

SPINE_POINTS = 33  # samples along each line's belly: the shape follows bends through them


class DriveError(Exception):
    """A line that cannot be driven, worded for the artist (names the muscle, line, point, bone)."""


def shape_lines(settings) -> list:
    """(index, line) of the action lines that move the shape: the first, and each head marked so.
    The belly follows their mean; the other lines are mechanical only (the thesis's extra lines)."""
    return [(k, line) for k, line in enumerate(settings.lines) if k == 0 or line.drives_shape]


def _where(obj, line_index: int, what: str) -> str:
    return f"muscle '{obj.name}', action line {line_index + 1}, {what}"


def _free(target) -> bool:
    """Read whole from the depsgraph: not on a bone, or moved by more than its bone (animation,
    drivers, constraints)."""
    if target.parent_type != "BONE" or target.parent is None:
        return True
    ad = target.animation_data
    return bool(target.constraints) or (ad is not None and (ad.action is not None or len(ad.drivers)))


def _bone_of(obj, k: int, what: str, target):
    """The armature and bone index a point rides on, with the artist-facing message when lost."""
    parent = target.parent
    if parent is None or parent.type != "ARMATURE":
        raise DriveError(f"{_where(obj, k, what)}: '{target.name}' lost its armature (was it removed?)")
    index = parent.pose.bones.find(target.parent_bone)
    if index < 0:
        raise DriveError(f"{_where(obj, k, what)}: bone '{target.parent_bone}' of armature '{parent.name}' is "
                         f"missing (renamed or deleted); re-parent '{target.name}' to a bone")
    return parent, index


@dataclass
class Handle:
    """One empty a drive reads: where it rides (armature name and bone index, or free) and what it is."""
    target: object
    kind: str               # "point" or "wrap"
    armature: str = ""      # "" for a free frame
    bone: int = -1
    bone_name: str = ""


@dataclass
class Structure:
    """Which frame every point of a muscle's shape-driving lines rides on."""
    lines: list = field(default_factory=list)   # per line: [(line index, [Handle points], [Handle wraps])]
    armatures: tuple = ()                        # armature names the muscle needs
    free: tuple = ()                             # names of free-frame objects

    def key(self) -> tuple:
        return tuple((k, tuple((h.target.name, h.armature, h.bone_name) for h in pts),
                      tuple((h.target.name, h.armature, h.bone_name) for h in wr)) for k, pts, wr in self.lines)


def structure(obj) -> Structure:
    """Reads which bone each point of `obj`'s shape-driving lines rides on (DriveError when lost)."""
    s = obj.musclerig_muscle
    if s.armature is None:
        raise DriveError(f"muscle '{obj.name}': its armature was removed; choose one and re-attach the points")
    if not len(s.lines) or len(s.lines[0].points) < 2:
        raise DriveError(f"muscle '{obj.name}': needs an action line with an origin and an insertion")
    out = Structure()
    arms, free = {s.armature.name}, []
    for k, line in shape_lines(s):
        if len(line.points) < 2:
            raise DriveError(f"muscle '{obj.name}', action line {k + 1}: needs an origin and an insertion")
        handles = []
        for kind, items in (("point", line.points), ("wrap", line.wraps)):
            row = []
            for i, item in enumerate(items):
                target = item.target
                what = f"point {i + 1}" if kind == "point" else f"wrap surface {i + 1}"
                if target is None:  # deleting an object clears every pointer to it
                    raise DriveError(f"{_where(obj, k, what)}: its object was deleted")
                if _free(target):
                    row.append(Handle(target, kind))
                    free.append(target.name)
                else:
                    arm, bone = _bone_of(obj, k, what, target)
                    row.append(Handle(target, kind, arm.name, bone, target.parent_bone))
                    arms.add(arm.name)
            handles.append(row)
        out.lines.append((k, handles[0], handles[1]))
    out.armatures = tuple(sorted(arms))
    out.free = tuple(dict.fromkeys(free))
    return out


@dataclass
class Layout:
    """How this frame's RigPose is laid out: armatures in name order, each with its bones' frames,
    then the free frames."""
    armatures: list     # armature objects
    bones: dict         # armature name -> bone count
    free: list          # free-frame objects

    def key(self) -> tuple:
        return tuple((a.name, self.bones[a.name]) for a in self.armatures) + tuple(o.name for o in self.free)

    def first_frame(self, name: str) -> int:
        n = 0
        for a in self.armatures:
            if a.name == name:
                return n
            n += self.bones[a.name]
        raise KeyError(name)

    def armature_index(self, name: str) -> int:
        return [a.name for a in self.armatures].index(name)

    def free_frame(self, name: str) -> int:
        return sum(self.bones.values()) + [o.name for o in self.free].index(name)


def layout(objects_by_name, structures) -> Layout:
    names = sorted({a for s in structures for a in s.armatures})
    arms = [objects_by_name[n] for n in names]
    free = list({n: objects_by_name[n] for s in structures for n in s.free}.values())
    return Layout(arms, {a.name: len(a.pose.bones) for a in arms}, free)


def _bulk_matrix(m) -> np.ndarray:
    return np.array([v for row in m for v in row], dtype=np.float64)


_POSE_BUFFERS: dict = {}


def rig_pose(lay: Layout, depsgraph, mm: float):
    """This frame's RigPose: per armature one bulk read of its evaluated pose bones."""
    pose = native.native.RigPose()
    for arm in lay.armatures:
        ev = arm.evaluated_get(depsgraph) if depsgraph is not None else arm
        n = lay.bones[arm.name]
        buf = _POSE_BUFFERS.get(n)
        if buf is None:
            buf = _POSE_BUFFERS[n] = np.empty(16 * n, dtype=np.float32)
        ev.pose.bones.foreach_get("matrix", buf)
        pose.add_armature(arm.name, _bulk_matrix(ev.matrix_world), buf, mm)
    for obj in lay.free:
        pose.add_frame(_bulk_matrix(free_world(obj, depsgraph)), mm)
    return pose


def free_world(obj, depsgraph):
    """A free frame's world matrix this frame. An object that only rides on its parent (no
    animation or constraints of its own) is placed through its parent chain from the evaluated
    armature: an exporter's or a render's depsgraph evaluates the objects it writes and what they
    depend on, and may leave others (a skin's primitives and bone meshes) where an earlier frame put
    them."""
    ev = obj.evaluated_get(depsgraph) if depsgraph is not None else obj
    parent = obj.parent
    if (depsgraph is None or parent is None or len(obj.constraints) or
            (obj.animation_data is not None and obj.animation_data.action is not None)):
        return ev.matrix_world
    if obj.parent_type == "BONE" and parent.type == "ARMATURE":
        pev = parent.evaluated_get(depsgraph)
        pb = pev.pose.bones.get(obj.parent_bone)
        if pb is None:
            return ev.matrix_world
        tail = Matrix.Translation((0.0, parent.data.bones[obj.parent_bone].length, 0.0))
        return pev.matrix_world @ pb.matrix @ tail @ obj.matrix_parent_inverse @ obj.matrix_basis
    if obj.parent_type == "OBJECT":
        return free_world(parent, depsgraph) @ obj.matrix_parent_inverse @ obj.matrix_basis
    return ev.matrix_world


def _frame_of(h: Handle, lay: Layout) -> int:
    if not h.armature:
        return lay.free_frame(h.target.name)
    return lay.first_frame(h.armature) + h.bone


def build(obj, st: Structure, lay: Layout, mm: float):
    """The native MuscleDrive of a muscle on this layout (attachments filled in per frame)."""
    N = native.native
    s = obj.musclerig_muscle
    lines = []
    for k, points, wraps in st.lines:
        line = s.lines[k]
        nl = N.ActionLine()
        nl.name = obj.name
        for h in points:
            nl.add_point(_frame_of(h, lay), [0.0, 0.0, 0.0])
        nl.wraps = [N.WrapSurface("cylinder" if line.wraps[i].kind == "CYLINDER" else "sphere", _frame_of(h, lay),
                                  [0.0, 0.0, 0.0], line.wraps[i].radius * mm, [0.0, 0.0, 1.0],
                                  _wrap_side_in_frame(h, line.wraps[i]))
                    for i, h in enumerate(wraps)]
        nl.tendon_origin = line.tendon_origin * mm
        nl.tendon_insertion = line.tendon_insertion * mm
        nl.rotation = line.rotation
        lines.append(nl)
    origin = st.lines[0][1][0]
    rest_turn = np.array(Quaternion(s.rest_turn).to_matrix())
    return N.MuscleDrive(obj.name, lines, lay.armature_index(s.armature.name), s.rest_scale or 1.0,
                         _frame_of(origin, lay), None, rest_turn, SPINE_POINTS)


def _wrap_side_in_frame(h: Handle, w) -> tuple:
    """The side the line keeps to round wrap `w` (binding.wrap_side: the wrap object's own axes; zero:
    the shorter way) in the frame the wrap rides on."""
    from . import binding  # binding -> runtime -> drive
    side = binding.wrap_side(w)
    local = _local(h)
    return tuple(local.to_quaternion() @ side) if local is not None else tuple(side)


_TAIL: dict = {}


def attachments(st: Structure, mm: float, out: list) -> None:
    """Appends the drive's attachment values this frame (MuscleDrive.set_attachments' layout): each
    point's place in its frame (mm), each wrap's centre and axis, and the origin point's rotation
    in its frame. Reads each empty's parent inverse and own transform: the user's handles."""
    first = None
    for _, points, wraps in st.lines:
        for h in points:
            local = _local(h)
            out.extend(local.translation * mm if local is not None else (0.0, 0.0, 0.0))
            if first is None:
                first = local
        for h in wraps:
            local = _local(h)
            if local is None:
                out.extend((0.0, 0.0, 0.0, 0.0, 0.0, 1.0))
            else:
                out.extend(local.translation * mm)
                out.extend((local.to_quaternion() @ Vector((0.0, 0.0, 1.0))))
    rot = first.to_quaternion().to_matrix() if first is not None else Matrix.Identity(3)
    for row in rot:
        out.extend(row)


def _local(h: Handle):
    """The empty's transform in its bone's frame (Blender parents to the bone's tail), or None for
    a free frame (the object's own world transform is the frame)."""
    if not h.armature:
        return None
    t = h.target
    length = t.parent.data.bones[h.bone].length
    tail = _TAIL.get(length)
    if tail is None:
        tail = _TAIL[length] = Matrix.Translation((0.0, length, 0.0))
    return tail @ t.matrix_parent_inverse @ t.matrix_basis


def still_valid(st: Structure, bone_names: dict | None = None) -> bool:
    """False when a point was re-parented, retargeted or started to animate since `st` was read.
    `bone_names` ({armature name: its pose bones' names}) is filled as armatures are met, to share
    between the muscles of one frame."""
    names_of = {} if bone_names is None else bone_names
    for _, points, wraps in st.lines:
        for h in points + wraps:
            t = h.target
            try:
                if _free(t):
                    if h.armature:
                        return False
                    continue
                parent = t.parent
                name = parent.name
                if name != h.armature or t.parent_bone != h.bone_name:
                    return False
                names = names_of.get(name)
                if names is None:
                    names = names_of[name] = parent.pose.bones.keys()
                if not 0 <= h.bone < len(names) or names[h.bone] != h.bone_name:  # renamed, deleted or reordered
                    return False
            except ReferenceError:  # the object was deleted
                return False
    return True


def inspect(obj, depsgraph=None, mm: float | None = None):
    """The muscle's drive on the rig as it is now, for tools and tests: ({spine, turn, scale, key},
    the native ActionLine of each shape-driving line, and its LinePose)."""
    import bpy
    from .. import units
    mm = units.mm_per_unit(bpy.context.scene) if mm is None else mm
    st = structure(obj)
    lay = layout(bpy.data.objects, [st])
    d = build(obj, st, lay, mm)
    values = []
    attachments(st, mm, values)
    pose = rig_pose(lay, depsgraph, mm)
    N = native.native
    d.set_attachments(np.array(values, dtype=np.float64))  # as the frame step places them
    value = N.evaluate_drive(d, pose, obj.musclerig_muscle.activation)
    origin, rot = pose.frames()
    lines = d.lines
    return value, lines, [N.evaluate_line(line, origin, rot) for line in lines]
