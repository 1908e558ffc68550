"""Muscles on Blender objects: the native runtime per muscle, evaluated per frame (bpy side).

Data flow per frame: the action-line points (objects, normally empties parented to bones) are
read from the evaluated depsgraph in one pass -> native line and muscle step -> the bound
high-resolution vertices -> `foreach_set("co")` on the muscle's mesh. Lengths cross in mm (the
native core's unit) and are converted from and to Blender metres at this boundary only.

Runtime state (the native muscle, its cache) is not saved: it is rebuilt from the saved settings,
the rest shape stored on the mesh (attribute "musclerig_rest") and the bake on disk.
"""

from __future__ import annotations

import hashlib
import math
import os
import time
from dataclasses import dataclass, field

import bpy
import numpy as np
from mathutils import Vector

from . import native, timeline

REST_ATTRIBUTE = "musclerig_rest"
MM = 1000.0  # mm per metre


class MuscleError(Exception):
    """A problem with a muscle's set-up, worded for the artist (names the object, bone, ...)."""


@dataclass
class Bake:
    frames: np.ndarray      # int [F]
    nodes: np.ndarray       # float32 [F, n, 3]
    drives: np.ndarray      # float64 [F, k, 3]
    signature: str
    frame_set: frozenset = frozenset()

    def __post_init__(self):
        self.frame_set = frozenset(int(f) for f in self.frames)

    def index(self, frame: int) -> int | None:
        i = int(frame - self.frames[0])
        return i if 0 <= i < len(self.frames) and self.frames[i] == frame else None


@dataclass
class Runtime:
    key: str
    signature: str
    muscle: object
    grid: object
    binding: object
    matrix: np.ndarray          # the object's world matrix when bound (4x4)
    cache: timeline.LiveCache
    bake: Bake | None = None
    bake_stale: bool = False
    status: str = ""
    last_ms: float = 0.0
    last_decision: str = ""
    scratch: np.ndarray | None = None
    shown_nodes: np.ndarray | None = None
    to_local: np.ndarray | None = None   # 4x4: world mm -> object-local metres
    lines: dict = field(default_factory=dict)  # line index -> (native line, frame rotations), reused


RUNTIME: dict[str, Runtime] = {}
ERRORS: dict[str, str] = {}   # object name -> the message that stopped it


def clear_runtime() -> None:
    RUNTIME.clear()
    ERRORS.clear()
    _SYSTEM["system"], _SYSTEM["members"] = None, ()


def params_changed(obj) -> None:
    """Called when a muscle's parameters change: the live cache no longer applies."""
    rt = RUNTIME.pop(obj.name, None) if obj is not None else None
    ERRORS.pop(getattr(obj, "name", ""), None)
    del rt


def muscle_objects(scene) -> list:
    return [o for o in scene.objects if o.type == "MESH" and o.musclerig_muscle.enabled]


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


def drive_points(obj, depsgraph, layout: list | None = None) -> np.ndarray:
    """The shape-driving action lines' points, world mm, float64 [k, 3], from the evaluated
    depsgraph: per line its points, then per wrap surface its centre and unit axis; last, a row
    holding the activation. `layout`, if given, receives (line index, rows, wraps) per line."""
    settings = obj.musclerig_muscle
    if settings.armature is None:
        raise MuscleError(f"muscle '{obj.name}': its armature was removed; choose one and re-attach the points")
    if not len(settings.lines) or len(settings.lines[0].points) < 2:
        raise MuscleError(f"muscle '{obj.name}': needs an action line with an origin and an insertion")
    values = []  # flat: x, y, z per row
    for k, line in shape_lines(settings):
        if len(line.points) < 2:
            raise MuscleError(f"muscle '{obj.name}', action line {k + 1}: needs an origin and an insertion")
        for pi, p in enumerate(line.points):
            target = _point_object(obj, k, pi, p)
            ev = target.evaluated_get(depsgraph) if depsgraph is not None else target
            values.extend(ev.matrix_world.translation)
        if layout is not None:
            layout.append((k, _drive_rows(line), len(line.wraps)))
        for wi, w in enumerate(line.wraps):
            if w.target is None:
                raise MuscleError(f"muscle '{obj.name}', action line {k + 1}, wrap surface {wi + 1}: "
                                  f"its object was deleted")
            ev = w.target.evaluated_get(depsgraph) if depsgraph is not None else w.target
            values.extend(ev.matrix_world.translation)
            values.extend(ev.matrix_world.to_3x3().normalized() @ Vector((0.0, 0.0, 1.0)) / MM)  # * MM below
    if not math.isfinite(sum(values)):  # a NaN or infinity anywhere makes the sum one
        raise MuscleError(f"muscle '{obj.name}': an action-line point is not at a finite position")
    # The activation (animatable) is part of what a frame is made with: a last row.
    values += (settings.activation, 0.0, 0.0)
    drive = np.array(values, dtype=np.float64).reshape(-1, 3)
    drive[:-1] *= MM
    return drive


def native_line(obj, line, rows: np.ndarray):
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
                                                [0.0, 0.0, 0.0], wrap.radius, axis))
    out.wraps = wraps
    out.tendon_origin = line.tendon_origin
    out.tendon_insertion = line.tendon_insertion
    out.rotation = line.rotation
    centres = [rows[k + 2 * w:k + 2 * w + 1] for w in range(len(line.wraps))]  # each wrap's axis row skipped
    origin = np.ascontiguousarray(np.vstack([rows[:k]] + centres))
    return out, origin, np.tile(np.eye(3), (len(origin), 1, 1))


def belly(obj, drive: np.ndarray, rt: "Runtime | None" = None, layout: list | None = None):
    """The belly's ends (world mm): the mean of the shape-driving lines' bellies. Also returns the
    first line's native pose (lengths, moment arms). `layout` is what drive_points reported."""
    if layout is None:
        layout = [(k, _drive_rows(line), len(line.wraps)) for k, line in shape_lines(obj.musclerig_muscle)]
    starts, ends, first_pose = [], [], None
    row = 0
    for k, n_rows, n_wraps in layout:
        rows = drive[row:row + n_rows]
        row += n_rows
        cached = rt.lines.get(k) if rt is not None and not n_wraps else None
        if cached is not None and cached[1].shape[0] == n_rows:
            nl, origin, rot = cached[0], np.ascontiguousarray(rows), cached[1]
        else:
            nl, origin, rot = native_line(obj, obj.musclerig_muscle.lines[k], rows)
            if rt is not None and not n_wraps:  # a wrap's axis is part of the line: no reuse
                rt.lines[k] = (nl, rot)
        pose = native.native.evaluate_line(nl, origin, rot)
        start, end = pose.belly(nl)
        starts.append(start.reshape(3))
        ends.append(end.reshape(3))
        first_pose = first_pose or pose
    if len(starts) == 1:
        return starts[0].astype(np.float64), ends[0].astype(np.float64), first_pose
    return np.mean(starts, axis=0, dtype=np.float64), np.mean(ends, axis=0, dtype=np.float64), first_pose


def rest_belly(settings) -> tuple[np.ndarray, np.ndarray]:
    """The rest belly (world mm): the mean over the shape-driving lines of each rest line less its
    tendons. The first line's rest is the muscle's rest_origin/rest_insertion."""
    starts, ends = [], []
    for k, line in shape_lines(settings):
        o = np.array(settings.rest_origin if k == 0 else line.rest_origin, dtype=np.float64)
        i = np.array(settings.rest_insertion if k == 0 else line.rest_insertion, dtype=np.float64)
        length = float(np.linalg.norm(i - o))
        t_o, t_i = line.tendon_origin, line.tendon_insertion
        if length <= 0 or t_o + t_i >= length:
            raise MuscleError(f"action line {k + 1}: its tendons ({t_o:g} + {t_i:g} mm) leave no belly on a "
                              f"{length:.1f} mm line")
        u = (i - o) / length
        starts.append(o + t_o * u)
        ends.append(i - t_i * u)
    return np.mean(starts, axis=0), np.mean(ends, axis=0)


def native_params(settings):
    p = native.native.MuscleParams()
    for key in ("time_step", "points", "slices", "elasticity_h", "elasticity_v", "curvature_h", "curvature_v",
                "total_mass", "damping", "length_stepsize", "activation", "max_contraction", "substeps",
                "fiber_stiffness"):
        setattr(p, key, getattr(settings, key))
    p.integrator = native.native.Integrator.RK4 if settings.integrator == "RK4" else native.native.Integrator.IMPLICIT
    p.volume = native.native.VolumeMode.EXACT if settings.volume == "EXACT" else native.native.VolumeMode.APPROX
    return p


# Rough solver rates (particle-steps per second on one core) and the most a frame may ask for:
# beyond it the muscle stops with a message instead of freezing Blender for minutes per frame.
SOLVER_RATE = {"RK4": 2e7, "IMPLICIT": 3e5}
MAX_SECONDS_PER_FRAME = 20.0


def check_work(name: str, params, fps: float) -> None:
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
    parts = [p.to_text(), s.integrator, s.volume, str(s.bound_vertices),
             repr(tuple(s.rest_origin)), repr(tuple(s.rest_insertion))]
    for k, line in enumerate(s.lines):
        parts.append(f"{line.tendon_origin:.6f}/{line.tendon_insertion:.6f}/{line.rotation:.6f}/{len(line.points)}")
        if k:
            parts.append(f"{line.drives_shape}/{tuple(line.rest_origin)!r}/{tuple(line.rest_insertion)!r}")
    return hashlib.sha1("|".join(parts).encode()).hexdigest()


def rest_local(obj) -> np.ndarray:
    """The bound rest shape: float32 [n, 3] object-local metres."""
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


def _world(matrix: np.ndarray, local: np.ndarray) -> np.ndarray:
    return local @ matrix[:3, :3].T + matrix[:3, 3]


def build_runtime(obj, scene) -> Runtime:
    settings = obj.musclerig_muscle
    if obj.data.shape_keys is not None:
        raise MuscleError(f"muscle '{obj.name}': the mesh has shape keys, which would hide the simulated shape")
    rest = rest_local(obj)
    matrix = np.array(obj.matrix_world, dtype=np.float64)
    rest_world_mm = _world(matrix, rest.astype(np.float64)) * MM
    faces = np.empty(0, dtype=np.int32)
    if len(obj.data.polygons):
        obj.data.calc_loop_triangles()
        tris = np.empty(3 * len(obj.data.loop_triangles), dtype=np.int32)
        obj.data.loop_triangles.foreach_get("vertices", tris)
        faces = tris.reshape(-1, 3)
    try:
        faces = native.native.validate_closed_mesh(rest_world_mm, faces, f"mesh of '{obj.name}'")
        params = native_params(settings)
        params.validate(f"muscle '{obj.name}'")
        check_work(obj.name, params, scene.render.fps / scene.render.fps_base)
        # The rest belly: the rest lines less their tendons (what the extremities will follow).
        if not len(settings.lines):
            raise MuscleError(f"muscle '{obj.name}': needs an action line with an origin and an insertion")
        try:
            start, end = rest_belly(settings)
        except MuscleError as exc:
            raise MuscleError(f"muscle '{obj.name}', {exc}") from None
        grid = native.native.resample(rest_world_mm, faces, params.slices, params.points, start, end,
                                      settings.lines[0].rotation, obj.name)
        muscle = native.native.Muscle(grid, params, obj.name)
        binding = native.native.bind_surface(grid, rest_world_mm)
    except native.native.MuscleRigError as exc:
        raise MuscleError(str(exc)) from None
    rt = Runtime(obj.name, signature(obj), muscle, grid, binding, matrix, timeline.LiveCache(scene.frame_start))
    rt.scratch = np.empty((len(rest), 3), dtype=np.float32)
    to_local = np.linalg.inv(matrix)
    to_local[:3, :3] /= MM
    rt.to_local = np.ascontiguousarray(to_local)
    rt.bake = load_bake(obj, rt.signature)
    return rt


def runtime_for(obj, scene) -> Runtime:
    # Parameter edits drop the runtime through their update callbacks (properties.py), so the
    # signature is not recomputed here, on the per-frame path.
    rt = RUNTIME.get(obj.name)
    if rt is not None and rt.cache.start == scene.frame_start:
        n = len(obj.data.vertices)
        if n != len(rt.scratch) or obj.data.shape_keys is not None:
            RUNTIME.pop(obj.name, None)
            rest_local(obj)  # raises the artist-facing message
            raise MuscleError(f"muscle '{obj.name}': the mesh changed after binding; rebind it")
        return rt
    rt = build_runtime(obj, scene)
    RUNTIME[obj.name] = rt
    return rt


# ---- writing the mesh -----------------------------------------------------------------------------

def write_nodes(obj, rt: Runtime, nodes: np.ndarray, deformed: bool = False) -> None:
    """Deforms the bound mesh from grid nodes (world mm) into object-local metres (unless
    `deformed`: rt.scratch already holds them), and writes it to the mesh's position attribute in
    one float32 copy."""
    if not deformed:
        nodes = np.ascontiguousarray(nodes, dtype=np.float64)
        rt.binding.deform_nodes_into(rt.grid, nodes, rt.scratch, rt.to_local)
    obj.data.attributes["position"].data.foreach_set("vector", rt.scratch.ravel())
    obj.data.update()
    rt.shown_nodes = nodes


def restore_rest(obj) -> None:
    """Writes the bound rest shape back into the mesh (the artist's sculpt)."""
    rest = rest_local(obj)
    obj.data.vertices.foreach_set("co", rest.ravel())
    obj.data.update()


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


def evaluate_all(objects, scene, depsgraph, on_error) -> Timing:
    """Brings the muscles to the scene's current frame: decisions and drives first, then every muscle
    that steps in one parallel native call, then the meshes. `on_error(obj, message)` stops one."""
    timing = Timing()
    t0 = time.perf_counter()
    frame_float = scene.frame_current + scene.frame_subframe
    frame, frac = timeline.split_frame(frame_float)
    dt = 1.0 / (scene.render.fps / scene.render.fps_base)
    plans = []
    for obj in objects:
        try:
            rt = runtime_for(obj, scene)
            layout = []
            drive = drive_points(obj, depsgraph, layout)
            baked = rt.bake.frame_set if rt.bake is not None else None
            decision = timeline.decide(rt.cache, frame, drive, baked)
            m = rt.muscle
            nodes = None
            if decision == timeline.SHOW_BAKED:
                i = rt.bake.index(frame)
                nodes = rt.bake.nodes[i].astype(np.float64)
                j = rt.bake.index(frame + 1)
                if frac > 0 and j is not None:  # motion-blur subframes: between the two baked frames
                    nodes = (1 - frac) * nodes + frac * rt.bake.nodes[j].astype(np.float64)
                rt.bake_stale = (rt.bake.signature != rt.signature or not timeline.same_drive(rt.bake.drives[i], drive))
            elif decision == timeline.SHOW_CACHED:
                nodes = rt.cache.frames[frame].positions
            else:
                start, end = belly(obj, drive, rt, layout)[:2]
                m.set_activation(obj.musclerig_muscle.activation)
                if decision == timeline.STEP:
                    prev = rt.cache.frames[frame - 1]
                    m.set_state(prev.positions, prev.velocities)
                    m.set_belly(start, end)
                else:  # SEED or REST: the rest shape on the current line
                    m.set_belly(start, end)
                    m.reset()
            plans.append((obj, rt, decision, drive, nodes))
        except (MuscleError, native.native.MuscleRigError) as exc:
            on_error(obj, str(exc))
    t1 = time.perf_counter()
    system = _system_for([p[1] for p in plans]) if plans else None
    stepping = [k for k, p in enumerate(plans) if p[2] == timeline.STEP]
    if stepping:
        system.step_some(dt, stepping)
    t2 = time.perf_counter()
    shown = []
    for obj, rt, decision, drive, nodes in plans:
        if nodes is None:
            x, v = rt.muscle.state()
            if decision in (timeline.SEED, timeline.STEP):
                rt.cache.frames[frame] = timeline.FrameState(x, v, drive)
            nodes = x
        shown.append((obj, rt, decision, np.ascontiguousarray(nodes, dtype=np.float64)))
    if shown:  # every mesh deformed in one parallel native call; one by one if any job is refused
        try:
            system.deform_batch([(rt.binding, nodes, rt.scratch, rt.to_local) for _, rt, _, nodes in shown])
            deformed = True
        except native.native.MuscleRigError:
            deformed = False
    for obj, rt, decision, nodes in shown:
        try:
            write_nodes(obj, rt, nodes, deformed=deformed)
            rt.last_decision = decision
            m = rt.muscle
            rt.status = ("instabilities recovered: %d" % m.instability_count) if m.instability_count else ""
        except (MuscleError, native.native.MuscleRigError, RuntimeError) as exc:
            on_error(obj, str(exc))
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
        return Bake(data["frames"].astype(int), data["nodes"], data["drives"], str(data["signature"]))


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
    rt.cache = timeline.LiveCache(frame_start)
    m = rt.muscle
    fps = scene.render.fps / scene.render.fps_base
    nodes, drives, frames = [], [], []
    with handlers.suspended():
        for i, f in enumerate(range(frame_start, frame_end + 1)):
            scene.frame_set(f)
            depsgraph = bpy.context.evaluated_depsgraph_get()
            drive = drive_points(obj, depsgraph)
            start, end = belly(obj, drive)[:2]
            m.set_activation(settings.activation)
            m.set_belly(start, end)
            if i == 0:
                m.reset()
            else:
                m.step(1.0 / fps)
            x, v = m.state()
            rt.cache.frames[f] = timeline.FrameState(x, v, drive)
            nodes.append(x.astype(np.float32))
            drives.append(drive)
            frames.append(f)
            if progress:
                progress(i + 1, frame_end - frame_start + 1)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    np.savez(path, frames=np.array(frames), nodes=np.stack(nodes), drives=np.stack(drives),
             signature=np.array(rt.signature))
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
