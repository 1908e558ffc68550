"""Making and editing muscles on a rig: the library the operators and importers call (never
bpy.ops). Each function raises MuscleError with a message for the artist, naming the object and
bone, and changes nothing when it does.

A muscle's action-line points and wrap surfaces are empties parented to bones, tagged
`musclerig_point`: they are the user's handles (move one to move the point on its bone).
"""

from __future__ import annotations

import bpy
import numpy as np
from mathutils import Matrix, Vector

from .. import native, units
from . import params, runtime
from .runtime import MuscleError


def find_armature(context, name: str = ""):
    """The armature named `name`, or else the first selected one; a MuscleError when there is none."""
    if name:
        arm = bpy.data.objects.get(name)
        if arm is None or arm.type != "ARMATURE":
            raise MuscleError(f"no armature object named '{name}' (give the name of an armature in this file)")
        return arm
    arm = next((o for o in context.selected_objects if o.type == "ARMATURE"), None)
    if arm is None:
        raise MuscleError("choose an armature: select one with the mesh, or give its name")
    return arm


def check_bone(arm, bone: str) -> None:
    if not bone:
        raise MuscleError(f"name a bone of armature '{arm.name}'")
    if bone not in arm.data.bones:
        raise MuscleError(f"armature '{arm.name}' has no bone '{bone}'")


def point_empty(context, name: str, arm, bone: str, world: Vector, posed: bool = False) -> bpy.types.Object:
    """A new action-line point: an empty at `world` parented to the bone. `posed`: the armature's
    pose is evaluated and unchanged since (the caller updated the view layer once), so the empty is
    placed from the bone's pose matrix without a view-layer update of its own (an update per empty
    makes placing n points cost n evaluations of the whole scene)."""
    empty = bpy.data.objects.new(name, None)
    empty.empty_display_type = "SPHERE"
    empty.empty_display_size = 0.01 / max(units.mm_per_unit(context.scene) / 1000.0, 1e-9)
    empty[runtime.HELPER_TAG] = True
    context.collection.objects.link(empty)
    empty.parent = arm
    empty.parent_type = "BONE"
    empty.parent_bone = bone
    if not posed:
        context.view_layer.update()
    # Setting the world matrix applies it through the parent's current matrices (the armature's and
    # its bone's pose matrix), which the update above, or the caller's, made current.
    empty.matrix_world = Matrix.Translation(world)
    return empty


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    d = b - a
    t = float(np.clip(np.dot(p - a, d) / max(float(np.dot(d, d)), 1e-18), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * d)))


def bone_segment(arm, bone: str) -> tuple[np.ndarray, np.ndarray]:
    """The bone's head and tail in the world, as posed now (Blender units)."""
    pb = arm.pose.bones[bone]
    mw = arm.matrix_world
    return np.array(mw @ pb.head), np.array(mw @ pb.tail)


def ends_by_bones(ends, arm, origin_bone: str, insertion_bone: str):
    """The two ends of a sculpt's axis ordered (origin, insertion): the pairing that puts each end
    nearest its own bone, so a sculpt laid either way round binds the same way."""
    a, b = (np.asarray(e, dtype=np.float64) for e in ends)
    o_seg, i_seg = bone_segment(arm, origin_bone), bone_segment(arm, insertion_bone)
    straight = _segment_distance(a, *o_seg) + _segment_distance(b, *i_seg)
    swapped = _segment_distance(b, *o_seg) + _segment_distance(a, *i_seg)
    return (a, b) if straight <= swapped else (b, a)


def helper_points(obj) -> list:
    """The empties MuscleRig made for this muscle's action lines and wraps."""
    out = []
    for line in obj.musclerig_muscle.lines:
        out += [p.target for p in line.points if p.target is not None and p.target.get(runtime.HELPER_TAG)]
        out += [w.target for w in line.wraps if w.target is not None and w.target.get(runtime.HELPER_TAG)]
    return out


def orphan_points(scene) -> list:
    """MuscleRig's action-line empties in `scene` that no muscle uses any more."""
    used = set()
    for o in scene.objects:
        if o.type == "MESH" and o.musclerig_muscle.bound_vertices:
            used.update(p.name for p in helper_points(o))
    return [o for o in scene.objects if o.type == "EMPTY" and o.get(runtime.HELPER_TAG) and o.name not in used]


def remove_points(points) -> int:
    n = 0
    for p in points:
        if p is not None and p.name in bpy.data.objects:
            bpy.data.objects.remove(p)
            n += 1
    return n


def _world_mm(obj, mm: float, co=None):
    co = runtime.mesh_positions(obj.data) if co is None else co
    return runtime.to_world_mm(co, obj.matrix_world, mm), co.ravel()


def lines_moved(obj, mm: float) -> str:
    """'' when the muscle's action lines are as they were when it was bound (up to the rig's motion
    and uniform scale since: every distance between its points and wraps kept); else how they differ,
    worded for the artist (the rig posed otherwise, or a point moved on its bone)."""
    s = obj.musclerig_muscle
    arm = s.armature
    ratio = (arm.matrix_world.median_scale / s.rest_scale) if arm is not None and s.rest_scale else 1.0
    items = []
    for k, line in enumerate(s.lines):
        for i, p in enumerate(line.points):
            if p.target is not None:
                items.append((k, i, p))
        for w in line.wraps:
            if w.target is not None:
                items.append((k, -1, w))
    if len(items) < 2:
        return ""
    now = np.array([np.array(it[2].target.matrix_world.translation) * mm for it in items])
    rest = np.array([runtime.rest_place(it[2], s, mm) for it in items]) * ratio
    d_now = np.linalg.norm(now[:, None] - now[None], axis=2)
    d_rest = np.linalg.norm(rest[:, None] - rest[None], axis=2)
    if np.abs(d_now - d_rest).max() <= 0.05 + 1e-4 * d_rest.max():
        return ""
    first = [j for j, it in enumerate(items) if it[0] == 0 and it[1] >= 0]
    a, b = first[0], first[-1]
    if abs(d_now[a, b] - d_rest[a, b]) > 0.05 + 1e-4 * d_rest[a, b]:
        return (f"its rig is not in the pose it was bound in (action line 1 runs {d_now[a, b]:.1f} mm from origin to "
                f"insertion, {d_rest[a, b]:.1f} mm when bound)")
    return "its rig is not in the pose it was bound in (its action-line points are not where they were when bound)"


def _sculpt_here(obj):
    """The stored sculpt (musclerig_rest) in the object's space as it is now: where it was bound
    on the rig, also when the object itself was moved since (its own transform compensated). None
    when the mesh has no sculpt bound to its current vertices."""
    s = obj.musclerig_muscle
    attr = obj.data.attributes.get(runtime.REST_ATTRIBUTE)
    if attr is None or not s.bound_vertices or len(attr.data) != len(obj.data.vertices) \
            or s.bound_vertices != len(obj.data.vertices):
        return None
    sculpt = runtime.rest_local(obj).astype(np.float64)
    values = list(s.rest_basis)
    if any(values) and runtime.moved_since_binding(obj):
        B = np.array(obj.matrix_basis.inverted(), dtype=np.float64) @ np.array(values, dtype=np.float64).reshape(4, 4)
        sculpt = sculpt @ B[:3, :3].T + B[:3, 3]
    return sculpt.astype(np.float32)


def _bound_frame(s) -> str:
    return f" (frame {s.rest_frame})" if s.rest_frame else ""


def shape_to_bind(context, obj, verb: str = "Rebind"):
    """The shape a (re)binding makes the rest shape, float32 [n, 3] object-local: never a simulated
    shape. The stored sculpt when the mesh shows it or MuscleRig's simulation of it; the mesh as
    it is when the artist edited the sculpt; a MuscleError naming the frame when the mesh shows (or
    was edited on) a simulated shape of a posed rig, so the sculpt is never replaced by it."""
    now = runtime.mesh_positions(obj.data)
    sculpt = _sculpt_here(obj)
    if sculpt is None:  # a new sculpt (or one of another vertex count): the mesh is the sculpt
        return now
    s = obj.musclerig_muscle
    size = float(np.linalg.norm(sculpt.max(axis=0) - sculpt.min(axis=0)))
    tol = 1e-5 * max(size, 1e-9)
    if np.abs(now - sculpt).max() <= tol:
        return sculpt
    frame = context.scene.frame_current
    mm = units.mm_per_unit(context.scene)
    off = float(np.abs(now - sculpt).max()) * mm
    base_frame, base = runtime.EDIT_BASES.get(obj.name, (None, None))
    if base is None or base.shape != now.shape:
        rt = runtime.RUNTIME.get(obj.name)
        if rt is not None and rt.last_decision and rt.scratch.shape == now.shape and np.array_equal(rt.scratch, now):
            base_frame, base = frame, now  # exactly what the simulation wrote: no edits
        else:
            base = None
    moved = lines_moved(obj, mm) if s.armature is not None else ""
    if base is not None and np.abs(base - sculpt).max() <= tol:
        return now  # edits made on the sculpt itself
    if base is not None and not np.array_equal(base, now):
        raise MuscleError(f"muscle '{obj.name}': its vertices were edited on the simulated shape of frame {base_frame} "
                          f"(up to {float(np.abs(base - sculpt).max()) * mm:.1f} mm from its sculpt), not on the "
                          f"sculpt; {verb} would make that shape its rest shape. Restore Rest Shape and edit the "
                          f"sculpt at the frame it was bound at{_bound_frame(s)}, then {verb}")
    if base is not None and not moved:
        return sculpt  # the simulation of the sculpt at its rest pose: the sculpt itself is bound
    if moved:
        raise MuscleError(f"muscle '{obj.name}': at frame {frame} {moved}, so the mesh shows the simulated shape "
                          f"(up to {off:.1f} mm from its sculpt), not the sculpt; {verb} would make that shape its "
                          f"rest shape. Go to the frame it was bound at{_bound_frame(s)} or clear the pose, or press "
                          f"Restore Rest Shape first to bind the sculpt on the lines as they are now")
    return now  # the rig at its rest pose, the mesh changed otherwise (a script, an older session): as it is


def _closed_faces(obj, world_mm):
    try:
        return native.native.validate_closed_mesh(world_mm, runtime.mesh_triangles(obj.data), obj.name)
    except native.native.MuscleRigError as exc:
        raise MuscleError(str(exc)) from None


def _keep_rest_shape(obj, co) -> None:
    if not np.array_equal(runtime.mesh_positions(obj.data).ravel(), co):  # the mesh shows what is bound
        obj.data.vertices.foreach_set("co", co)
        obj.data.update()
    attr = obj.data.attributes.get(runtime.REST_ATTRIBUTE)
    if attr is not None and len(attr.data) != len(co) // 3:  # a changed vertex count: a new attribute
        obj.data.attributes.remove(attr)
        attr = None
    if attr is None:
        attr = obj.data.attributes.new(runtime.REST_ATTRIBUTE, "FLOAT_VECTOR", "POINT")
    attr.data.foreach_set("vector", co)
    obj.musclerig_muscle.bound_vertices = len(obj.data.vertices)


def make_muscle(context, obj, arm, origin_bone: str, insertion_bone: str, origin=None, insertion=None,
                posed: bool = False) -> None:
    """Binds `obj`'s mesh as a muscle on the line origin -> insertion (world units; default: the
    mesh's principal axis end to end, its origin the end nearest the origin bone), its ends fixed
    to the two bones. The rig's current pose is the rest. `posed`: the caller updated the view
    layer since the rig was last posed (an importer making many muscles), so the points are placed
    without an update each (each evaluates the whole scene); a mesh parented to the rig here is
    still evaluated once."""
    for bone in (origin_bone, insertion_bone):
        check_bone(arm, bone)
    if obj.data.shape_keys is not None:
        raise MuscleError(f"'{obj.name}' has shape keys: MuscleRig writes the mesh's vertex positions; apply or "
                          f"remove them")
    runtime.check_object(obj)
    runtime.check_uniform(arm)
    mm = units.mm_per_unit(context.scene)
    shape = shape_to_bind(context, obj, "Make Muscle")
    world_mm, co = _world_mm(obj, mm, shape)
    faces = _closed_faces(obj, world_mm)
    if origin is None or insertion is None:
        axis = [np.asarray(e, dtype=np.float64).reshape(3) / mm for e in native.native.principal_axis(world_mm, faces)]
        a, b = ends_by_bones(axis, arm, origin_bone, insertion_bone)
        origin = Vector(a) if origin is None else origin
        insertion = Vector(b) if insertion is None else insertion
    settings = obj.musclerig_muscle
    remove_points(helper_points(obj))  # a muscle made again: its old points go with its old lines
    if obj.parent is None:  # rides with its rig: the object moves with the armature
        mw = obj.matrix_world.copy()
        obj.parent = arm
        obj.matrix_world = mw
        # Setting matrix_world with a parent applies it through the parent's current matrix: the
        # object's own matrices are right at once. `posed` (the scene evaluated, the rig unmoved
        # since): nothing more is evaluated here, as each update rebuilds the relations of the whole
        # scene once objects were added (n muscles would cost n^2); gait2392 imported with its meshes
        # gives the same bellies, lines and rest frames either way (to float32 rounding, 1.2e-7).
        if not posed:
            context.view_layer.update()
    _keep_rest_shape(obj, co)
    settings.armature = arm
    settings.lines.clear()
    line = settings.lines.add()
    for label, bone, where in (("origin", origin_bone, origin), ("insertion", insertion_bone, insertion)):
        p = line.points.add()
        p.target = point_empty(context, f"{obj.name}.{label}", arm, bone, Vector(where), posed)
    for p, where in zip(line.points, (origin, insertion)):
        runtime.keep_rest_place(p, where, mm)
    runtime.save_rest_frame(obj, arm, line.points[0].target)
    for r in params.table():  # lengths the user has not set: their defaults in this scene's units
        if r["unit"] == "mm" and not settings.is_property_set(r["name"]):
            setattr(settings, r["name"], r["default"] / mm)
    settings.error = ""
    settings.enabled = True
    # UI renders (F12) run in a job thread: keep the interface locked so handlers may write meshes.
    context.scene.render.use_lock_interface = True
    runtime.params_changed(obj)
    runtime.forget_edits(obj.name)


def add_ellipsoid_muscle(context, arm, origin_bone: str, insertion_bone: str, radius: float,
                         origin_along: float = 0.15, insertion_along: float = 0.2, offset: float = 0.0,
                         name: str = "Muscle", posed: bool = False) -> bpy.types.Object:
    """An ellipsoid muscle (thesis 4.4.2) between points along two bones (lengths in scene units).
    `posed`: the scene is evaluated since the rig was last posed (an operator's execute, after
    bpy.ops or the window manager evaluated it; a script adding many muscles after one
    view_layer.update()), so no view-layer update is made: each one evaluates the whole scene and
    rebuilds its relations when objects were added, so n muscles would cost n^2."""
    for bone in (origin_bone, insertion_bone):
        check_bone(arm, bone)
    if not posed:
        context.view_layer.update()
    pose, mw = arm.pose.bones, arm.matrix_world
    ob, ib = pose[origin_bone], pose[insertion_bone]
    side = (mw.to_3x3() @ (ob.matrix.to_3x3() @ Vector((0, 0, 1)))).normalized() * offset
    a = mw @ ob.head.lerp(ob.tail, origin_along) + side
    b = mw @ ib.head.lerp(ib.tail, insertion_along) + side
    length = (b - a).length
    if length < 1e-4 * arm.matrix_world.median_scale:
        raise MuscleError(f"the two attachment points on '{origin_bone}' and '{insertion_bone}' coincide")
    mm = units.mm_per_unit(context.scene)
    V, F = native.native.ellipsoid(radius * mm, radius * mm, 0.5 * length * mm, 16, 24)
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata((V / mm).tolist(), [], F.tolist())
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    context.collection.objects.link(obj)
    rot = Vector((0, 0, 1)).rotation_difference((b - a).normalized()).to_matrix().to_4x4()
    obj.matrix_world = Matrix.Translation((a + b) / 2) @ rot
    try:
        # The rig was evaluated above and nothing has moved it since: no update per point (each
        # evaluates the whole scene, so the n-th muscle would cost n).
        make_muscle(context, obj, arm, origin_bone, insertion_bone, a, b, posed=True)
    except MuscleError:
        bpy.data.objects.remove(obj)
        raise
    return obj


def rebind(context, obj) -> None:
    """Makes the mesh as it is now the muscle's rest shape, on its lines as they are now (the rig's
    current pose becomes the rest)."""
    s = obj.musclerig_muscle
    if not len(s.lines) or len(s.lines[0].points) < 2 or None in (s.lines[0].points[0].target,
                                                                   s.lines[0].points[-1].target):
        raise MuscleError(f"muscle '{obj.name}': its first action line lost its origin or insertion; make the muscle "
                          f"again")
    if s.armature is None:
        raise MuscleError(f"muscle '{obj.name}': its armature was removed; make the muscle again")
    mm = units.mm_per_unit(context.scene)
    runtime.check_object(obj)
    runtime.check_uniform(s.armature)
    world_mm, co = _world_mm(obj, mm, shape_to_bind(context, obj, "Rebind"))
    _closed_faces(obj, world_mm)
    context.view_layer.update()
    _keep_rest_shape(obj, co)
    keep_rest_places(s, mm)  # the lines as they are now are the rest lines
    runtime.save_rest_frame(obj, s.armature, s.lines[0].points[0].target)
    s.error = ""
    s.baked = False
    runtime.params_changed(obj)
    runtime.forget_edits(obj.name)


def keep_rest_places(settings, mm: float) -> None:
    """Every point's and wrap's place now becomes its rest place (the rig is in its rest pose)."""
    for line in settings.lines:
        for p in line.points:
            if p.target is not None:
                runtime.keep_rest_place(p, p.target.matrix_world.translation, mm)
        for w in line.wraps:
            if w.target is not None:
                runtime.keep_rest_place(w, w.target.matrix_world.translation, mm)
                w.rest_axis = w.target.matrix_world.to_quaternion() @ Vector((0.0, 0.0, 1.0))
        keep_rest_sides(settings, line, mm)


# A wrap's fixed sides (MuscleRigWrap.side), in its surface object's local axes.
SIDE_AXES = {"POS_X": (1.0, 0.0, 0.0), "NEG_X": (-1.0, 0.0, 0.0), "POS_Y": (0.0, 1.0, 0.0),
             "NEG_Y": (0.0, -1.0, 0.0), "POS_Z": (0.0, 0.0, 1.0), "NEG_Z": (0.0, 0.0, -1.0)}


def wrap_side(w) -> Vector:
    """The side wrap `w`'s line keeps to, in its surface object's local axes (the native
    WrapSurface's `side` once turned into the surface's frame); zero: the shorter way in each pose."""
    if w.side == "SHORTEST":
        return Vector((0.0, 0.0, 0.0))
    if w.side == "REST":
        return Vector(w.rest_side)
    return Vector(SIDE_AXES[w.side])


def rest_sides(settings, line, mm: float, wraps=None) -> list:
    """The side `line` passes each of its wraps (or those in `wraps`) on at its rest places, in each
    surface object's local axes as it is now (the rest pose): [Vector], zero where a point is inside."""
    N = native.native
    pts = [runtime.rest_place(p, settings, mm) for p in line.points]
    chosen = [w for w in line.wraps if w.target is not None and (wraps is None or w in wraps)]
    if len(pts) < 2 or not chosen:
        return [Vector((0.0, 0.0, 0.0)) for _ in chosen]
    nl = N.ActionLine()
    for i in range(len(pts)):
        nl.add_point(i, [0.0, 0.0, 0.0])
    nl.wraps = [N.WrapSurface("cylinder" if w.kind == "CYLINDER" else "sphere", len(pts) + j, [0.0, 0.0, 0.0],
                              w.radius * mm, [0.0, 0.0, 1.0]) for j, w in enumerate(chosen)]
    origins = np.array(pts + [runtime.rest_place(w, settings, mm) for w in chosen], dtype=np.float64)
    rots = np.array([np.eye(3)] * len(pts) + [np.array(w.target.matrix_world.to_3x3().normalized()) for w in chosen],
                    dtype=np.float64)
    return [Vector(v) for v in N.line_wrap_sides(nl, origins, rots)]


def keep_rest_sides(settings, line, mm: float, wraps=None) -> None:
    """Records the side `line` passes its wraps (or those in `wraps`) on at rest (MuscleRigWrap.rest_side)."""
    chosen = [w for w in line.wraps if w.target is not None and (wraps is None or w in wraps)]
    for w, side in zip(chosen, rest_sides(settings, line, mm, wraps)):
        w.rest_side = side


def _rest_mm(obj) -> float:
    """The mm per unit a muscle's rest places are kept in (those of its binding)."""
    return obj.musclerig_muscle.rest_mm_per_unit or units.mm_per_unit(bpy.context.scene)


def line_tag(index: int) -> str:
    """The name part of a line's empties: none for the first line, ".headN" for the others."""
    return "" if index == 0 else f".head{index + 1}"


def _line(obj, number: int):
    """Action line `number`, counted from 1 as messages count."""
    s = obj.musclerig_muscle
    if not 1 <= number <= len(s.lines):
        raise MuscleError(f"the muscle has {len(s.lines)} action line(s); there is no line {number}")
    return s.lines[number - 1]


def add_control_point(context, obj, bone: str, number: int = 1, location=None) -> bpy.types.Object:
    """A control point on a bone before the insertion of line `number`: the line becomes a polyline
    and the belly bends through it (default place: midway along the line's last segment)."""
    s = obj.musclerig_muscle
    check_bone(s.armature, bone)
    line = _line(obj, number)
    pts = [p.target.matrix_world.translation for p in line.points if p.target is not None]
    if location is None and len(pts) < 2:
        raise MuscleError(f"action line {number} lost a point; give the control point a location")
    where = Vector(location) if location is not None else (pts[-2] + pts[-1]) / 2
    p = line.points.add()
    p.target = point_empty(context, f"{obj.name}{line_tag(number - 1)}.control{len(line.points) - 2}", s.armature,
                           bone, where)
    runtime.keep_rest_place(p, where, _rest_mm(obj))  # made at the rest pose, as heads are
    line.points.move(len(line.points) - 1, len(line.points) - 2)  # keep the insertion last
    runtime.params_changed(obj)
    return line.points[len(line.points) - 2].target


def add_wrap_surface(context, obj, bone: str, kind: str, radius: float, location, axis,
                     number: int = 1) -> bpy.types.Object:
    """A wrap surface (an empty on a bone; a cylinder along its local Z, or a sphere) that line
    `number` wraps around. Radius in scene units."""
    s = obj.musclerig_muscle
    check_bone(s.armature, bone)
    line = _line(obj, number)
    if Vector(axis).length < 1e-9:
        raise MuscleError("the wrap axis must not be zero")
    if location is None:  # midway along the line's last segment
        pts = [p.target.matrix_world.translation for p in line.points if p.target is not None]
        if len(pts) < 2:
            raise MuscleError(f"action line {number} lost a point; give the wrap surface a location")
        location = (pts[-2] + pts[-1]) / 2
    empty = point_empty(context, f"{obj.name}{line_tag(number - 1)}.wrap{len(line.wraps) + 1}", s.armature, bone,
                        Vector(location))
    empty.empty_display_type = "CIRCLE" if kind == "CYLINDER" else "SPHERE"
    empty.empty_display_size = radius
    rot = Vector((0, 0, 1)).rotation_difference(Vector(axis).normalized()).to_matrix().to_4x4()
    empty.matrix_world = Matrix.Translation(Vector(location)) @ rot
    w = line.wraps.add()
    w.target, w.kind, w.radius = empty, kind, radius
    runtime.keep_rest_place(w, location, _rest_mm(obj))
    w.rest_axis = Vector(axis).normalized()
    keep_rest_sides(s, line, _rest_mm(obj), [w])
    runtime.params_changed(obj)
    return empty


def add_head(context, obj, origin_bone: str = "", insertion_bone: str = "", origin=None, insertion=None,
             drives_shape: bool = True):
    """Another head: an action line between two bones (default: the first line's bones and ends).
    Add heads with the rig in its rest pose: where a head is made is its rest."""
    s = obj.musclerig_muscle
    first = s.lines[0] if len(s.lines) else None
    ends = [first.points[0].target, first.points[-1].target] if first is not None and len(first.points) >= 2 else []
    if len(ends) < 2 or None in ends:
        raise MuscleError(f"muscle '{obj.name}': its first action line lost its origin or insertion")
    bones = [origin_bone or ends[0].parent_bone, insertion_bone or ends[1].parent_bone]
    for bone in bones:
        check_bone(s.armature, bone)
    where = ([Vector(origin), Vector(insertion)] if origin is not None and insertion is not None
             else [e.matrix_world.translation.copy() for e in ends])
    if (where[1] - where[0]).length < 1e-9:
        raise MuscleError("the head's origin and insertion must not coincide")
    line = s.lines.add()
    tag = line_tag(len(s.lines) - 1)
    for label, bone, w in zip(("origin", "insertion"), bones, where):
        p = line.points.add()
        p.target = point_empty(context, f"{obj.name}{tag}.{label}", s.armature, bone, w)
        runtime.keep_rest_place(p, w, _rest_mm(obj))
    line.drives_shape = drives_shape
    runtime.params_changed(obj)
    return line


def _used_elsewhere(obj) -> set:
    names = set()
    for o in bpy.data.objects:
        if o != obj and o.type == "MESH" and o.musclerig_muscle.bound_vertices:
            names.update(p.name for p in helper_points(o))
    return names


def remove_control_point(obj, number: int, index: int) -> None:
    """Removes control point `index` (counted from 1) of line `number`, with its empty."""
    line = _line(obj, number)
    controls = len(line.points) - 2
    if not 1 <= index <= controls:
        raise MuscleError(f"action line {number} of muscle '{obj.name}' has {controls} control point(s); there is "
                          f"no control point {index}")
    target = line.points[index].target
    line.points.remove(index)
    if target is not None and target.get(runtime.HELPER_TAG) and target.name not in _used_elsewhere(obj):
        remove_points([target])
    runtime.params_changed(obj)


def remove_wrap_surface(obj, number: int, index: int) -> None:
    """Removes wrap surface `index` (counted from 1) of line `number`, with its empty."""
    line = _line(obj, number)
    if not 1 <= index <= len(line.wraps):
        raise MuscleError(f"action line {number} of muscle '{obj.name}' has {len(line.wraps)} wrap surface(s); there "
                          f"is no wrap surface {index}")
    target = line.wraps[index - 1].target
    line.wraps.remove(index - 1)
    if target is not None and target.get(runtime.HELPER_TAG) and target.name not in _used_elsewhere(obj):
        remove_points([target])
    runtime.params_changed(obj)


def remove_head(obj, number: int) -> None:
    """Removes action line `number` (a head after the first), with its empties."""
    s = obj.musclerig_muscle
    line = _line(obj, number)
    if number == 1:
        raise MuscleError(f"muscle '{obj.name}': the first action line is the muscle's own; make the muscle again "
                          f"to change it")
    used = _used_elsewhere(obj)
    targets = [p.target for p in line.points] + [w.target for w in line.wraps]
    s.lines.remove(number - 1)
    remove_points([t for t in targets if t is not None and t.get(runtime.HELPER_TAG) and t.name not in used])
    runtime.params_changed(obj)


def delete_muscle(obj) -> int:
    """Deletes the muscle object with the empties MuscleRig made for it that no other muscle uses
    (a duplicate shares its original's); returns how many went."""
    from . import bake
    others = _used_elsewhere(obj)
    points = [p for p in helper_points(obj) if p.name not in others]
    bake.free_bake(obj)
    runtime.drop(obj.name)
    bpy.data.objects.remove(obj)
    return remove_points(points)


# ---- Apply Scale on a rig ------------------------------------------------------------------------------

def applied_scale(arm) -> float:
    """The factor every bone of the armature grew by since MuscleRig last saw it (Object > Apply >
    Scale, or the whole rig scaled in Edit Mode); 1.0 when unchanged or some bones were edited; 0.0
    when most bones changed length unevenly (a non-uniform scale applied)."""
    before = runtime.BONE_LENGTHS.get(arm.data.name)
    now = runtime.bone_lengths(arm)
    runtime.BONE_LENGTHS[arm.data.name] = now
    if before is None or before.shape != now.shape or not np.all(before > 0):
        return 1.0
    ratio = now / before
    k = float(np.median(ratio))
    if np.abs(ratio - k).max() > 1e-5 * k:
        changed = np.abs(ratio - 1.0) > 1e-6
        return 0.0 if changed.mean() > 0.5 else 1.0  # most bones changed, unevenly: a non-uniform scale applied
    return 1.0 if abs(k - 1.0) < 1e-6 else k


def _set_local(target, where) -> None:
    """Puts a bone-parented empty at `where` in its bone's frame (armature units), keeping its own
    transform (the artist's handle) and its turn on the bone: through its parent inverse."""
    length = target.parent.data.bones[target.parent_bone].length
    tail = Matrix.Translation((0.0, length, 0.0))
    local = tail @ target.matrix_parent_inverse @ target.matrix_basis
    local.translation = where
    target.matrix_parent_inverse = tail.inverted() @ local @ target.matrix_basis.inverted()


def follow_applied_scale(arm, k: float) -> tuple[list, list]:
    """The armature's bones grew k times in its own space (its scale applied: the rig the same size in
    the world): every muscle on it is carried over, its points put back at their places on their bones
    (k times further from the bones' tails), its rest scale and own transform re-expressed. Returns
    (muscles carried, muscles whose points could not be put back: they had not run since loading)."""
    carried, lost = [], []
    for obj in [o for o in bpy.data.objects if o.type == "MESH" and o.musclerig_muscle.armature == arm
                and o.musclerig_muscle.bound_vertices]:
        s = obj.musclerig_muscle
        rt = runtime.RUNTIME.get(obj.name)
        data = rt.extra.get("attach") if rt is not None else None
        if data is None:
            lost.append(obj.name)
            continue
        mm, values = data
        i = 0
        for _, points, wraps in rt.structure.lines:
            for h, size in [(h, 3) for h in points] + [(h, 6) for h in wraps]:
                if h.armature == arm.name and h.target is not None and h.target.parent == arm:
                    _set_local(h.target, Vector(values[i:i + 3]) * (k / mm))
                i += size
        s.rest_scale = s.rest_scale / k
        values = list(s.rest_basis)
        if any(values) and obj.parent == arm:  # its own transform, re-expressed by Blender for the applied scale
            from .. import status
            if "moved after binding" not in status.WARNINGS.get(obj.name, ""):
                s.rest_basis = [v for row in obj.matrix_basis for v in row]  # where it was bound, as it is now
            else:  # moved since binding: its bound transform scaled in its parent's space
                P = obj.matrix_parent_inverse
                B = Matrix([values[4 * r:4 * r + 4] for r in range(4)])
                s.rest_basis = [v for row in P.inverted() @ Matrix.Diagonal((k, k, k, 1.0)) @ P @ B for v in row]
        runtime.params_changed(obj)
        carried.append(obj.name)
    return carried, lost
