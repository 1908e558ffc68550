"""Muscles on Blender objects: the native runtime per muscle, evaluated per frame (bpy side).

Data flow per frame: the shape-driving action lines' points (objects, normally empties parented to
bones) are read from the evaluated depsgraph, with the rig's turn (the first line's origin point's
rotation since binding) and scale (the armature's, since binding) -> each line's belly sampled
natively into a spine -> the native muscle places its rest frame on the spine and steps (dynamic)
or solves (quasi-static) in that frame -> the bound high-resolution vertices in world mm -> the
object's current local space -> `foreach_set` on the mesh. Lengths cross in mm (the native core's
unit) and are converted from and to Blender units at this boundary only (units.py).

Runtime state (the native muscle, its cache) is not saved: it is rebuilt from the saved settings,
the rest shape stored on the mesh (attribute "musclerig_rest"), the rest frame saved at binding
and the bake on disk.
"""

from __future__ import annotations

import hashlib
import math
import os
import time
from dataclasses import dataclass, field

import bpy
import numpy as np
from mathutils import Matrix, Quaternion, Vector

from . import native, timeline, units

REST_ATTRIBUTE = "musclerig_rest"
SPINE_POINTS = 33        # samples along each line's belly: the shape follows bends through them
UNSTABLE_FRAMES = 3      # frames in a row reset as unstable before the muscle stops with the remedy
MOVED_TOLERANCE = 1e-6   # Blender units: an object transform closer than this to its bound one has not moved
HELPER_TAG = "musclerig_point"  # custom property on the empties MuscleRig makes for action-line points


class MuscleError(Exception):
    """A problem with a muscle's set-up, worded for the artist (names the object, bone, ...)."""


@dataclass
class Bake:
    frames: np.ndarray      # int [F]
    nodes: np.ndarray       # float32 [F, n, 3] grid nodes in the rest frame (mm)
    matrices: np.ndarray    # float64 [F, 4, 4] each frame's world mm from rest-frame mm
    drives: np.ndarray      # float64 [F, k, 3]
    signature: str
    frame_set: frozenset = frozenset()

    def __post_init__(self):
        self.frame_set = frozenset(int(f) for f in self.frames)

    def index(self, frame: int) -> int | None:
        i = int(frame - self.frames[0])
        return i if 0 <= i < len(self.frames) and self.frames[i] == frame else None

    def shown(self, frame: int, frac: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(rest-frame nodes float64 [n, 3], world matrix [4, 4]) at a baked frame; at a motion-blur
        subframe, between it and the next baked frame."""
        i = self.index(frame)
        nodes, matrix = self.nodes[i].astype(np.float64), self.matrices[i]
        j = self.index(frame + 1)
        if frac > 0 and j is not None:
            nodes = (1 - frac) * nodes + frac * self.nodes[j].astype(np.float64)
            matrix = (1 - frac) * matrix + frac * self.matrices[j]
        return nodes, matrix


@dataclass
class Runtime:
    key: str
    signature: str
    muscle: object
    grid: object
    binding: object
    cache: timeline.LiveCache
    mm: float                   # mm per Blender unit when built
    bake: Bake | None = None
    bake_stale: bool = False
    status: str = ""
    last_ms: float = 0.0
    last_decision: str = ""
    scratch: np.ndarray | None = None
    shown_nodes: np.ndarray | None = None   # world mm, float64 [n, 3]: what the mesh shows (grid nodes)
    lines: dict = field(default_factory=dict)  # line index -> native line, reused while the line has no wraps


RUNTIME: dict[str, Runtime] = {}
ERRORS: dict[str, str] = {}     # object name -> the message that stopped it
WARNINGS: dict[str, str] = {}   # object name -> a note that does not stop it (shown in the panel)
EDIT_SNAPSHOTS: dict[str, np.ndarray] = {}  # object name -> its vertices when it entered Edit Mode


def clear_runtime() -> None:
    RUNTIME.clear()
    ERRORS.clear()
    WARNINGS.clear()
    EDIT_SNAPSHOTS.clear()
    _SYSTEM["system"], _SYSTEM["members"] = None, ()


def params_changed(obj) -> None:
    """Called when a muscle's parameters change: the live cache no longer applies."""
    rt = RUNTIME.pop(obj.name, None) if obj is not None else None
    ERRORS.pop(getattr(obj, "name", ""), None)
    del rt


def muscle_objects(scene) -> list:
    return [o for o in scene.objects if o.type == "MESH" and o.musclerig_muscle.enabled]


def is_quasi_static(settings) -> bool:
    return settings.mode == "QUASI_STATIC"


# ---- set-up checks and drive --------------------------------------------------------------------

def _point_object(obj, line_index: int, point_index: int, point) -> bpy.types.Object:
    target = point.target
    if target is None:  # deleting an object clears every pointer to it
        raise MuscleError(f"{_where(obj, line_index, point_index)}: its object was deleted")
    if target.parent_type == "BONE":
        parent = target.parent
        if parent is None or parent.type != "ARMATURE":
            raise MuscleError(f"{_where(obj, line_index, point_index)}: '{target.name}' lost its armature "
                              f"(was it removed?)")
        if target.parent_bone not in parent.data.bones:
            raise MuscleError(f"{_where(obj, line_index, point_index)}: bone '{target.parent_bone}' of armature "
                              f"'{parent.name}' is missing (renamed or deleted); re-parent '{target.name}' to a bone")
    return target


def _where(obj, line_index: int, point_index: int) -> str:
    return f"muscle '{obj.name}', action line {line_index + 1}, point {point_index + 1}"


def shape_lines(settings) -> list:
    """(index, line) of the action lines that move the shape: the first, and each head marked so.
    The belly follows their mean; the other lines are mechanical only (the thesis's extra lines)."""
    return [(k, line) for k, line in enumerate(settings.lines) if k == 0 or line.drives_shape]


def _drive_rows(line) -> int:
    return len(line.points) + 2 * len(line.wraps)


def uniform_scale(obj, matrix) -> float:
    """The uniform scale of an object's world transform; a MuscleError for a non-uniform one."""
    scale = matrix.to_scale()
    lo, hi = min(scale), max(scale)
    if lo <= 0 or hi / lo > 1.001:
        raise MuscleError(f"armature '{obj.name}' has a non-uniform scale {tuple(round(v, 4) for v in scale)}: muscles "
                          f"scale with their rig only uniformly; apply the scale (Object > Apply > Scale) or make "
                          f"it uniform")
    return float(matrix.median_scale)


def drive_points(obj, depsgraph, layout: list | None = None, mm: float | None = None,
                 scales: dict | None = None) -> np.ndarray:
    """What a frame of this muscle is made with, float64 [k, 3]: per shape-driving line its points
    (world mm), then per wrap surface its centre and unit axis; then a row (activation, the rig's
    scale since binding, 0) and three rows of the rig's turn since binding (the first line's origin
    point's rotation). `layout`, if given, receives (line index, rows, wraps) per line; `scales`
    keeps each armature's scale for the other muscles of the frame."""
    settings = obj.musclerig_muscle
    mm = units.mm_per_unit(bpy.context.scene) if mm is None else mm
    if settings.armature is None:
        raise MuscleError(f"muscle '{obj.name}': its armature was removed; choose one and re-attach the points")
    if not len(settings.lines) or len(settings.lines[0].points) < 2:
        raise MuscleError(f"muscle '{obj.name}': needs an action line with an origin and an insertion")
    values = []  # flat: x, y, z per row
    origin_turn = None
    for k, line in shape_lines(settings):
        if len(line.points) < 2:
            raise MuscleError(f"muscle '{obj.name}', action line {k + 1}: needs an origin and an insertion")
        for pi, p in enumerate(line.points):
            target = _point_object(obj, k, pi, p)
            ev = target.evaluated_get(depsgraph) if depsgraph is not None else target
            mw = ev.matrix_world
            values.extend(mw.translation * mm)
            if origin_turn is None:
                origin_turn = mw.to_quaternion()
        if layout is not None:
            layout.append((k, _drive_rows(line), len(line.wraps)))
        for wi, w in enumerate(line.wraps):
            if w.target is None:
                raise MuscleError(f"muscle '{obj.name}', action line {k + 1}, wrap surface {wi + 1}: "
                                  f"its object was deleted")
            ev = w.target.evaluated_get(depsgraph) if depsgraph is not None else w.target
            values.extend(ev.matrix_world.translation * mm)
            values.extend(ev.matrix_world.to_quaternion() @ Vector((0.0, 0.0, 1.0)))
    arm = settings.armature
    scale = scales.get(arm.name) if scales is not None else None
    if scale is None:
        ev = arm.evaluated_get(depsgraph) if depsgraph is not None else arm
        scale = uniform_scale(arm, ev.matrix_world)
        if scales is not None:
            scales[arm.name] = scale
    values += (settings.activation, scale / (settings.rest_scale or 1.0), 0.0)
    for row in (origin_turn @ Quaternion(settings.rest_turn).inverted()).to_matrix():
        values.extend(row)
    drive = np.array(values, dtype=np.float64).reshape(-1, 3)
    if not np.isfinite(drive).all():
        raise MuscleError(f"muscle '{obj.name}': an action-line point is not at a finite position")
    return drive


def drive_turn(drive: np.ndarray) -> tuple[np.ndarray, float]:
    """The (turn 3x3, scale) rows of a drive."""
    return np.ascontiguousarray(drive[-3:]), float(drive[-4, 1])


def native_line(obj, line, rows: np.ndarray, mm: float = 1000.0):
    """A native ActionLine on identity frames from one line's drive rows: a frame per point (at its
    local origin) and per wrap surface. Returns the line and its frames (origins [f, 3], rotations)."""
    k = len(line.points)
    out = native.native.ActionLine()
    out.name = obj.name
    for i in range(k):
        out.add_point(i, [0.0, 0.0, 0.0])
    wraps = []
    for w, wrap in enumerate(line.wraps):
        axis = rows[k + 2 * w + 1]
        wraps.append(native.native.WrapSurface("cylinder" if wrap.kind == "CYLINDER" else "sphere", k + w,
                                                [0.0, 0.0, 0.0], wrap.radius * mm, axis))
    out.wraps = wraps
    out.tendon_origin = line.tendon_origin * mm
    out.tendon_insertion = line.tendon_insertion * mm
    out.rotation = line.rotation
    centres = [rows[k + 2 * w:k + 2 * w + 1] for w in range(len(line.wraps))]  # each wrap's axis row skipped
    origin = np.ascontiguousarray(np.vstack([rows[:k]] + centres))
    return out, origin, np.tile(np.eye(3), (len(origin), 1, 1))


def spine(obj, drive: np.ndarray, rt: "Runtime | None" = None, layout: list | None = None, mm: float | None = None):
    """The belly's spine (world mm, float64 [SPINE_POINTS, 3]): the mean, point by point, of the
    shape-driving lines' bellies sampled at equal arclength. Also returns the first line's native
    pose (lengths, moment arms). `layout` is what drive_points reported."""
    if layout is None:
        layout = [(k, _drive_rows(line), len(line.wraps)) for k, line in shape_lines(obj.musclerig_muscle)]
    mm = units.mm_per_unit(bpy.context.scene) if mm is None else mm
    paths, first_pose = [], None
    row = 0
    for k, n_rows, n_wraps in layout:
        rows = drive[row:row + n_rows]
        row += n_rows
        cached = rt.lines.get(k) if rt is not None and not n_wraps else None
        if cached is not None and cached[1].shape[0] == n_rows:
            nl, origin, rot = cached[0], np.ascontiguousarray(rows), cached[1]
        else:
            nl, origin, rot = native_line(obj, obj.musclerig_muscle.lines[k], rows, mm)
            if rt is not None and not n_wraps:  # a wrap's axis is part of the line: no reuse
                rt.lines[k] = (nl, rot)
        pose = native.native.evaluate_line(nl, origin, rot)
        paths.append(pose.belly_path(nl, SPINE_POINTS))
        first_pose = first_pose or pose
    points = paths[0] if len(paths) == 1 else np.mean(paths, axis=0)
    return np.ascontiguousarray(points, dtype=np.float64), first_pose


def rest_belly(settings, mm: float = 1000.0) -> tuple[np.ndarray, np.ndarray]:
    """The rest belly (world mm at binding): the mean over the shape-driving lines of each rest line
    less its tendons. The first line's rest is the muscle's rest_origin/rest_insertion."""
    starts, ends = [], []
    for k, line in shape_lines(settings):
        o = np.array(settings.rest_origin if k == 0 else line.rest_origin, dtype=np.float64)
        i = np.array(settings.rest_insertion if k == 0 else line.rest_insertion, dtype=np.float64)
        length = float(np.linalg.norm(i - o))
        t_o, t_i = line.tendon_origin * mm, line.tendon_insertion * mm
        if length <= 0 or t_o + t_i >= length:
            raise MuscleError(f"action line {k + 1}: its tendons ({t_o:g} + {t_i:g} mm) leave no belly on a "
                              f"{length:.1f} mm line")
        u = (i - o) / length
        starts.append(o + t_o * u)
        ends.append(i - t_i * u)
    return np.mean(starts, axis=0), np.mean(ends, axis=0)


PARAM_KEYS = ("time_step", "points", "slices", "elasticity_h", "elasticity_v", "curvature_h", "curvature_v",
              "total_mass", "damping", "activation", "max_contraction", "substeps", "fiber_stiffness",
              "shape_stiffness", "jiggle")


def native_params(settings, mm: float = 1000.0):
    """The native MuscleParams of a muscle's settings (lengths in mm)."""
    N = native.native
    p = N.MuscleParams()
    for key in PARAM_KEYS:
        setattr(p, key, getattr(settings, key))
    p.length_stepsize = settings.length_stepsize * mm
    p.integrator = N.Integrator.RK4 if settings.integrator == "RK4" else N.Integrator.IMPLICIT
    p.volume = N.VolumeMode.EXACT if settings.volume == "EXACT" else N.VolumeMode.APPROX
    p.mode = N.SolveMode.QUASI_STATIC if settings.mode == "QUASI_STATIC" else N.SolveMode.DYNAMIC
    return p


def apply_params(settings, p, mm: float = 1000.0) -> None:
    """Sets a muscle's settings from native MuscleParams (e.g. a .mms file; lengths in mm)."""
    N = native.native
    for key in PARAM_KEYS:
        setattr(settings, key, getattr(p, key))
    settings.length_stepsize = p.length_stepsize / mm
    settings.integrator = "RK4" if p.integrator == N.Integrator.RK4 else "IMPLICIT"
    settings.volume = "EXACT" if p.volume == N.VolumeMode.EXACT else "APPROX"
    settings.mode = "QUASI_STATIC" if p.mode == N.SolveMode.QUASI_STATIC else "DYNAMIC"


# Rough solver rates (particle-steps per second on one core) and the most a frame may ask for:
# beyond it the muscle stops with a message instead of freezing Blender for minutes per frame.
SOLVER_RATE = {"RK4": 2e7, "IMPLICIT": 3e5}
MAX_SECONDS_PER_FRAME = 20.0


def check_work(name: str, params, fps: float) -> None:
    if params.mode == native.native.SolveMode.QUASI_STATIC:
        nodes, steps, kind = params.slices * params.points + 2, 20, "IMPLICIT"  # about 20 iterations at most
    else:
        nodes = params.slices * params.points + 2
        steps = params.substeps or math.ceil(1.0 / fps / params.time_step - 1e-9)
        kind = "RK4" if params.integrator == native.native.Integrator.RK4 else "IMPLICIT"
    seconds = nodes * steps / SOLVER_RATE[kind]
    if seconds > MAX_SECONDS_PER_FRAME:
        raise MuscleError(f"muscle '{name}': {nodes:,} particles x {steps:,} {kind} steps per frame would take "
                          f"about {seconds:,.0f} s a frame; raise the time step, or lower the substeps or the "
                          f"subdivisions")


def signature(obj) -> str:
    """What a simulated frame depends on besides the drive: parameters, rest shape, line set-up."""
    s = obj.musclerig_muscle
    p = native_params(s)
    p.activation = 0.0  # animatable: part of each frame's drive instead
    parts = [p.to_text(), s.integrator, s.volume, s.mode, str(s.bound_vertices),
             repr(tuple(s.rest_origin)), repr(tuple(s.rest_insertion)), repr(tuple(s.rest_matrix)),
             repr(tuple(s.rest_turn)), repr(s.rest_scale)]
    for k, line in enumerate(s.lines):
        parts.append(f"{line.tendon_origin:.9f}/{line.tendon_insertion:.9f}/{line.rotation:.6f}/{len(line.points)}")
        parts += [f"{w.kind}/{w.radius:.9f}" for w in line.wraps]
        if k:
            parts.append(f"{line.drives_shape}/{tuple(line.rest_origin)!r}/{tuple(line.rest_insertion)!r}")
    return hashlib.sha1("|".join(parts).encode()).hexdigest()


def rest_local(obj) -> np.ndarray:
    """The bound rest shape: float32 [n, 3] object-local units."""
    attr = obj.data.attributes.get(REST_ATTRIBUTE)
    if attr is None:
        raise MuscleError(f"muscle '{obj.name}': its rest shape is missing; use Make Muscle again")
    n = len(obj.data.vertices)
    if len(attr.data) != n or n != obj.musclerig_muscle.bound_vertices:
        raise MuscleError(f"muscle '{obj.name}': the mesh was edited after binding ({n} vertices, "
                          f"{obj.musclerig_muscle.bound_vertices} bound); restore it or rebind")
    buf = np.empty(3 * n, dtype=np.float32)
    attr.data.foreach_get("vector", buf)
    return buf.reshape(n, 3)


def rest_matrix(obj) -> np.ndarray:
    """The object's world transform when it was bound (4x4)."""
    m = np.array(obj.musclerig_muscle.rest_matrix, dtype=np.float64).reshape(4, 4)
    if not np.any(m):  # bound by an add-on version that did not save it
        return np.array(obj.matrix_world, dtype=np.float64)
    return m


def rest_world_mm(obj, mm: float) -> np.ndarray:
    """The rest shape in the world at binding, float64 [n, 3] mm."""
    m = rest_matrix(obj)
    return (rest_local(obj).astype(np.float64) @ m[:3, :3].T + m[:3, 3]) * mm


def mesh_triangles(mesh) -> np.ndarray:
    """The loop triangles of a mesh, int32 [m, 3] vertex indices."""
    if not len(mesh.polygons):
        return np.empty((0, 3), dtype=np.int32)
    mesh.calc_loop_triangles()
    tris = np.empty(3 * len(mesh.loop_triangles), dtype=np.int32)
    mesh.loop_triangles.foreach_get("vertices", tris)
    return tris.reshape(-1, 3)


def mesh_positions(mesh) -> np.ndarray:
    """The mesh's vertex positions, float32 [n, 3] (object-local units)."""
    co = np.empty(3 * len(mesh.vertices), dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    return co.reshape(-1, 3)


def check_object(obj) -> None:
    """Set-ups MuscleRig refuses rather than deforming wrongly: each raises a MuscleError naming
    the object and what to do."""
    if obj.data.shape_keys is not None:
        raise MuscleError(f"muscle '{obj.name}': the mesh has shape keys, which would hide the simulated shape; "
                          f"apply or remove them")
    for mod in obj.modifiers:
        if mod.type == "ARMATURE":
            raise MuscleError(f"muscle '{obj.name}' has an Armature modifier '{mod.name}': MuscleRig already "
                              f"moves the muscle with its rig, so it would deform twice; remove the modifier")


def build_runtime(obj, scene) -> Runtime:
    settings = obj.musclerig_muscle
    check_object(obj)
    mm = units.mm_per_unit(scene)
    rest = rest_local(obj)
    rest_world = rest_world_mm(obj, mm)
    faces = mesh_triangles(obj.data)
    try:
        faces = native.native.validate_closed_mesh(rest_world, faces, f"the mesh of muscle '{obj.name}'")
        params = native_params(settings, mm)
        params.validate(f"muscle '{obj.name}'")
        check_work(obj.name, params, scene.render.fps / scene.render.fps_base)
        # The rest belly: the rest lines less their tendons (what the extremities will follow).
        if not len(settings.lines):
            raise MuscleError(f"muscle '{obj.name}': needs an action line with an origin and an insertion")
        try:
            start, end = rest_belly(settings, mm)
        except MuscleError as exc:
            raise MuscleError(f"muscle '{obj.name}', {exc}") from None
        grid = native.native.resample(rest_world, faces, params.slices, params.points, start, end,
                                      settings.lines[0].rotation, obj.name)
        muscle = native.native.Muscle(grid, params, obj.name)
        binding = native.native.bind_surface(grid, rest_world)
    except native.native.MuscleRigError as exc:
        raise MuscleError(str(exc)) from None
    cache = timeline.LiveCache(scene.frame_start, history_free=is_quasi_static(settings))
    rt = Runtime(obj.name, signature(obj), muscle, grid, binding, cache, mm)
    rt.scratch = np.empty((len(rest), 3), dtype=np.float32)
    rt.bake = load_bake(obj, rt.signature)
    return rt


def runtime_for(obj, scene) -> Runtime:
    # Parameter edits drop the runtime through their update callbacks (properties.py), so the
    # signature is not recomputed here, on the per-frame path.
    rt = RUNTIME.get(obj.name)
    if rt is not None and rt.cache.start == scene.frame_start and rt.mm == units.mm_per_unit(scene):
        n = len(obj.data.vertices)
        if n != len(rt.scratch) or obj.data.shape_keys is not None:
            RUNTIME.pop(obj.name, None)
            rest_local(obj)  # raises the artist-facing message
            check_object(obj)
            raise MuscleError(f"muscle '{obj.name}': the mesh changed after binding; rebind it")
        check_object(obj)
        return rt
    rt = build_runtime(obj, scene)
    RUNTIME[obj.name] = rt
    return rt


# ---- writing the mesh -----------------------------------------------------------------------------

def to_local(obj, depsgraph, mm: float) -> np.ndarray:
    """4x4: world mm -> the object's current local units (it may move with a parent)."""
    ev = obj.evaluated_get(depsgraph) if depsgraph is not None else obj
    m = np.array([v for row in ev.matrix_world.inverted() for v in row], dtype=np.float64).reshape(4, 4)
    m[:3, :3] /= mm
    return m


def write_nodes(obj, rt: Runtime, nodes: np.ndarray, matrix: np.ndarray, to_obj: np.ndarray,
                deformed: bool = False) -> None:
    """Deforms the bound mesh from grid nodes in the rest frame (mm), placed in the world by
    `matrix` and brought into object-local units by `to_obj` (unless `deformed`: rt.scratch already
    holds them), and writes it to the mesh's position attribute in one float32 copy. The binding
    deforms in the rest frame, so a scaled rig scales the surface details with the grid."""
    if not deformed:
        nodes = np.ascontiguousarray(nodes, dtype=np.float64)
        rt.binding.deform_nodes_into(rt.grid, nodes, rt.scratch, np.ascontiguousarray(to_obj @ matrix))
    obj.data.attributes["position"].data.foreach_set("vector", rt.scratch.ravel())
    obj.data.update()
    rt.shown_nodes = nodes @ matrix[:3, :3].T + matrix[:3, 3]


def restore_rest(obj) -> None:
    """Writes the bound rest shape back into the mesh (the artist's sculpt)."""
    rest = rest_local(obj)
    obj.data.vertices.foreach_set("co", rest.ravel())
    obj.data.update()
    EDIT_SNAPSHOTS.pop(obj.name, None)


# ---- checks made every frame ----------------------------------------------------------------------------

def note_edit_mode(obj) -> None:
    """Remembers the vertices of a muscle entering Edit Mode (the mesh still holds them there), so
    that edits made in it are found when it leaves instead of being overwritten."""
    if obj.name not in EDIT_SNAPSHOTS:
        EDIT_SNAPSHOTS[obj.name] = mesh_positions(obj.data).copy()


def check_edits(obj) -> None:
    """After Edit Mode: a MuscleError when vertices were moved there (the next write would lose them)."""
    before = EDIT_SNAPSHOTS.pop(obj.name, None)
    if before is None:
        return
    now = mesh_positions(obj.data)
    if now.shape != before.shape:
        return  # a changed vertex count is reported by rest_local as an edit after binding
    if np.abs(now - before).max() > 1e-7:
        raise MuscleError(f"muscle '{obj.name}': its vertices were moved in Edit Mode; Rebind to make the edited "
                          f"shape its new rest shape, or Restore Rest Shape to go back to the bound sculpt")


def moved_since_binding(obj) -> bool:
    bound = obj.musclerig_muscle.rest_basis
    now = [v for row in obj.matrix_basis for v in row]
    if now == list(bound) or not any(bound):
        return False
    return max(abs(a - b) for a, b in zip(now, bound)) > MOVED_TOLERANCE


def linked_duplicates(objects) -> dict:
    """Muscles sharing their mesh with an earlier one (by name): {object: the first one's name}."""
    first, dupes = {}, {}
    for obj in sorted(objects, key=lambda o: o.name):
        owner = first.setdefault(obj.data.name, obj.name)
        if owner != obj.name:
            dupes[obj] = owner
    return dupes


def instability_message(obj, m) -> str:
    s = obj.musclerig_muscle
    stiff = max(s.elasticity_h, s.elasticity_v, s.curvature_h, s.curvature_v, s.shape_stiffness)
    if s.mode == "QUASI_STATIC":
        return (f"muscle '{obj.name}': unstable on {m.consecutive_instabilities} frames in a row (reset to its rest "
                f"shape each time); lower the stiffness (up to {stiff:g} now) or raise the shape stiffness")
    return (f"muscle '{obj.name}': unstable on {m.consecutive_instabilities} frames in a row (reset to its rest shape "
            f"each time): {s.integrator} at a time step of {s.time_step:g} s cannot hold stiffness {stiff:g} with mass "
            f"{s.total_mass:g}; lower the time step or raise the substeps, lower the stiffness, raise the mass, or "
            f"use the Implicit integrator or Quasi-Static mode")


# ---- one frame ----------------------------------------------------------------------------------------

@dataclass
class Timing:
    """Where a frame's handler time went (ms): reading the rig, solving, writing meshes."""
    read: float = 0.0
    solve: float = 0.0
    write: float = 0.0
    muscles: int = 0

    @property
    def total(self) -> float:
        return self.read + self.solve + self.write


LAST_TIMING = Timing()
_SYSTEM = {"system": None, "members": ()}


def _system_for(runtimes):
    """A native MuscleSystem over these runtimes' muscles, rebuilt when the set changes."""
    members = tuple(id(rt.muscle) for rt in runtimes)
    if _SYSTEM["members"] != members:
        system = native.native.MuscleSystem(0)
        for rt in runtimes:
            system.add(rt.muscle)
        _SYSTEM["system"], _SYSTEM["members"] = system, members
    return _SYSTEM["system"]


def prepare(obj, rt: Runtime, decision: str, drive: np.ndarray, layout, frame: int) -> None:
    """Puts the muscle where `decision` starts from at `frame`: the line, the activation, and (to
    step) the cached state of the frame before. The solve itself is batched by the caller."""
    m = rt.muscle
    points = spine(obj, drive, rt, layout, rt.mm)[0]
    turn, scale = drive_turn(drive)
    if decision == timeline.STEP:
        m.set_state(rt.cache.frames[frame - 1].state)
    m.set_line(points, turn, scale)
    m.set_activation(obj.musclerig_muscle.activation)
    if decision in (timeline.SEED, timeline.REST):  # the rest shape on the current line
        m.reset()


SOLVES = (timeline.STEP, timeline.STATIC, timeline.SEED)  # decisions that run the native step


def evaluate_all(objects, scene, depsgraph, on_error) -> Timing:
    """Brings the muscles to the scene's current frame: decisions and drives first, then every muscle
    that steps in one parallel native call, then the meshes. `on_error(obj, message)` stops one."""
    timing = Timing()
    t0 = time.perf_counter()
    frame_float = scene.frame_current + scene.frame_subframe
    frame, frac = timeline.split_frame(frame_float)
    dt = 1.0 / (scene.render.fps / scene.render.fps_base)
    mm = units.mm_per_unit(scene)
    plans, scales = [], {}
    dupes = linked_duplicates(objects)
    for obj in objects:
        try:
            if obj in dupes:
                raise MuscleError(f"muscle '{obj.name}' shares its mesh '{obj.data.name}' with muscle "
                                  f"'{dupes[obj]}' (a linked duplicate), so both would write the same vertices; "
                                  f"make it single-user (Object > Relations > Make Single User > Object & Data)")
            if obj.mode == "EDIT":
                note_edit_mode(obj)
                WARNINGS[obj.name] = "in Edit Mode: not simulated until you leave it"
                continue
            check_edits(obj)
            rt = runtime_for(obj, scene)
            WARNINGS.pop(obj.name, None)
            if moved_since_binding(obj):
                WARNINGS[obj.name] = (f"'{obj.name}' was moved after binding; it stays on its bones. Move its "
                                      f"action-line points to move it on the rig, or Rebind where it is now")
            layout = []
            drive = drive_points(obj, depsgraph, layout, mm, scales)
            baked = rt.bake.frame_set if rt.bake is not None else None
            decision = timeline.decide(rt.cache, frame, drive, baked)
            shown = None  # (rest-frame nodes, world matrix) when known without solving
            if decision == timeline.SHOW_BAKED:
                shown = rt.bake.shown(frame, frac)
                i = rt.bake.index(frame)
                rt.bake_stale = (rt.bake.signature != rt.signature or not timeline.same_drive(rt.bake.drives[i], drive))
            elif decision == timeline.SHOW_CACHED:
                kept = rt.cache.frames[frame]
                shown = (kept.nodes, kept.matrix)
            else:
                prepare(obj, rt, decision, drive, layout, frame)
            plans.append((obj, rt, decision, drive, shown))
        except (MuscleError, native.native.MuscleRigError) as exc:
            on_error(obj, str(exc))
    t1 = time.perf_counter()
    system = _system_for([p[1] for p in plans]) if plans else None
    stepping = [k for k, p in enumerate(plans) if p[2] in SOLVES]
    if stepping:
        failed = {k: message for k, message in zip(stepping, system.step_some(dt, stepping)) if message}
        for k, message in failed.items():  # a solver set-up refused (named): stop that muscle only
            on_error(plans[k][0], message)
        plans = [p for k, p in enumerate(plans) if k not in failed]
    t2 = time.perf_counter()
    shown = []
    for obj, rt, decision, drive, known in plans:
        if known is None:
            m = rt.muscle
            if m.consecutive_instabilities >= UNSTABLE_FRAMES:
                on_error(obj, instability_message(obj, m))
                continue
            known = (m.local_positions(), m.frame["matrix"])
            if decision in (timeline.SEED, timeline.STEP, timeline.STATIC):
                rt.cache.store(frame, timeline.FrameState(m.state(), known[0], known[1], drive))
        nodes, matrix = known
        shown.append((obj, rt, decision, np.ascontiguousarray(nodes, dtype=np.float64), matrix,
                      to_local(obj, depsgraph, mm)))
    deformed = False
    if shown:  # every mesh deformed in one parallel native call; one by one if any job is refused
        try:
            system.deform_batch([(rt.binding, nodes, rt.scratch, np.ascontiguousarray(to_obj @ matrix))
                                 for _, rt, _, nodes, matrix, to_obj in shown])
            deformed = True
        except native.native.MuscleRigError:
            deformed = False
    for obj, rt, decision, nodes, matrix, to_obj in shown:
        try:
            write_nodes(obj, rt, nodes, matrix, to_obj, deformed=deformed)
            rt.last_decision = decision
            m = rt.muscle
            rt.status = ("instabilities recovered: %d" % m.instability_count) if m.instability_count else ""
        except (MuscleError, native.native.MuscleRigError, RuntimeError, KeyError) as exc:
            on_error(obj, f"muscle '{obj.name}': its mesh could not be written ({exc})")
    t3 = time.perf_counter()
    timing.read, timing.solve, timing.write = 1000 * (t1 - t0), 1000 * (t2 - t1), 1000 * (t3 - t2)
    timing.muscles = len(plans)
    share = timing.total / max(1, len(plans))
    for p in plans:
        p[1].last_ms = share
    global LAST_TIMING
    LAST_TIMING = timing
    return timing


# ---- bakes ---------------------------------------------------------------------------------------------

def bake_path(obj) -> str:
    folder = bpy.path.abspath(obj.musclerig_muscle.bake_directory)
    if obj.musclerig_muscle.bake_directory.startswith("//") and not bpy.data.filepath:
        raise MuscleError("save the .blend first: the bake is stored next to it")
    return os.path.join(folder, bpy.path.clean_name(obj.name) + ".npz")


def load_bake(obj, sig: str) -> Bake | None:
    if not obj.musclerig_muscle.baked:
        return None
    try:
        path = bake_path(obj)
    except MuscleError:
        return None
    if not os.path.exists(path):
        return None
    with np.load(path) as data:
        frames = data["frames"].astype(int)
        # Bakes from before the rest frame kept world nodes: an identity matrix shows them as they are.
        matrices = data["matrices"] if "matrices" in data else np.tile(np.eye(4), (len(frames), 1, 1))
        return Bake(frames, data["nodes"], matrices, data["drives"], str(data["signature"]))


def bake(obj, scene, frame_start: int, frame_end: int, progress=None) -> str:
    """Simulates frames start..end outside any handler and stores them next to the .blend."""
    from . import handlers
    if frame_end < frame_start:
        raise MuscleError(f"bake range {frame_start}..{frame_end} is empty")
    path = bake_path(obj)
    RUNTIME.pop(obj.name, None)
    settings = obj.musclerig_muscle
    settings.baked = False
    rt = build_runtime(obj, scene)
    rt.cache = timeline.LiveCache(frame_start, history_free=is_quasi_static(settings))
    m = rt.muscle
    fps = scene.render.fps / scene.render.fps_base
    nodes, matrices, drives, frames = [], [], [], []
    with handlers.suspended():
        for i, f in enumerate(range(frame_start, frame_end + 1)):
            scene.frame_set(f)
            depsgraph = bpy.context.evaluated_depsgraph_get()
            layout = []
            drive = drive_points(obj, depsgraph, layout, rt.mm)
            decision = timeline.decide(rt.cache, f, drive, None)
            prepare(obj, rt, decision, drive, layout, f)
            if decision in SOLVES:
                m.step(1.0 / fps)
            if m.consecutive_instabilities >= UNSTABLE_FRAMES:
                raise MuscleError(instability_message(obj, m))
            x, matrix = m.local_positions(), m.frame["matrix"]
            rt.cache.store(f, timeline.FrameState(m.state(), x, matrix, drive))
            nodes.append(x.astype(np.float32))
            matrices.append(matrix)
            drives.append(drive)
            frames.append(f)
            if progress:
                progress(i + 1, frame_end - frame_start + 1)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    np.savez(path, frames=np.array(frames), nodes=np.stack(nodes), matrices=np.stack(matrices),
             drives=np.stack(drives), signature=np.array(rt.signature))
    settings.baked = True
    settings.bake_start, settings.bake_end = frame_start, frame_end
    rt.bake = load_bake(obj, rt.signature)
    RUNTIME[obj.name] = rt
    return path


def free_bake(obj) -> None:
    settings = obj.musclerig_muscle
    try:
        path = bake_path(obj)
        if os.path.exists(path):
            os.remove(path)
    except MuscleError:
        pass
    settings.baked = False
    RUNTIME.pop(obj.name, None)


# ---- binding --------------------------------------------------------------------------------------------

def save_rest_frame(obj, arm, origin_point) -> None:
    """Records where the muscle is bound: the object's transforms, the rig's rotation at the first
    line's origin and the armature's scale. Call with the rig in the pose the sculpt was made in."""
    s = obj.musclerig_muscle
    s.rest_matrix = [v for row in obj.matrix_world for v in row]
    s.rest_basis = [v for row in obj.matrix_basis for v in row]
    s.rest_turn = tuple(origin_point.matrix_world.to_quaternion())
    s.rest_scale = uniform_scale(arm, arm.matrix_world)
    s.data_version = 2
