"""Each muscle object's native runtime (bpy side): its model and state live in one native
MuscleSystem, with its frame cache and bake; this module builds them from what the .blend saves
and drops them when the muscle's set-up changes.

Nothing here is saved: a runtime is rebuilt from the settings (`object.musclerig_muscle`), the
rest shape kept on the mesh (attribute "musclerig_rest"), the rest frame saved at binding, and the
bake on disk. Lengths cross to the native core in mm (units.py).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field

import bpy
import numpy as np
from mathutils import Matrix

from .. import native, status, units
from . import drive, params

REST_ATTRIBUTE = "musclerig_rest"
HELPER_TAG = "musclerig_point"  # custom property on the empties MuscleRig makes for action-line points


class MuscleError(Exception):
    """A problem with a muscle's set-up, worded for the artist (names the object, bone, ...)."""


@dataclass
class Runtime:
    key: str                    # the object's name
    signature: str              # what its frames depend on besides the drive (see signature())
    handle: int                 # in SYSTEM
    grid: object                # native MuscleGrid: the resampled rest shape
    mm: float                   # mm per Blender unit when built
    structure: drive.Structure  # which frame each point rides on
    scratch: np.ndarray         # float32 [vertices, 3]: the mesh's positions as written
    drive_layout: tuple = ()    # the RigPose layout its native drive was built on
    bake_stale: bool = False
    status: str = ""
    last_ms: float = 0.0
    last_decision: str = ""
    extra: dict = field(default_factory=dict)

    @property
    def muscle(self):
        return SYSTEM["system"].muscle(self.handle)

    @property
    def cache(self) -> "CacheView":
        """The frames its native cache keeps."""
        return CacheView(self.handle)

    @property
    def shown_nodes(self) -> np.ndarray | None:
        """The grid nodes the mesh shows, world mm (None before the first frame)."""
        return SYSTEM["system"].shown_world(self.handle) if self.last_decision else None


@dataclass
class CacheView:
    handle: int

    @property
    def frames(self) -> list[int]:
        return [int(f) for f in SYSTEM["system"].cache_frames(self.handle)[0]]


RUNTIME: dict[str, Runtime] = {}
SYSTEM: dict = {"system": None}
# Quasi-static muscles whose bake no longer matches their rig: solved live instead, until baked
# again or the file is loaded again (muscle/stage.py sets it aside, muscle/bake.py clears it).
STALE_BAKES: set[str] = set()
STALE_SAID: set[str] = set()  # muscles whose stale bake was said in the console (once each)


def system():
    if SYSTEM["system"] is None:
        SYSTEM["system"] = native.native.MuscleSystem(0)
    return SYSTEM["system"]


def clear() -> None:
    """Drops every runtime (file loaded, undo): they are rebuilt from the saved data."""
    from . import contact
    RUNTIME.clear()
    SYSTEM["system"] = None
    contact.clear()
    STALE_BAKES.clear()
    STALE_SAID.clear()
    status.clear()
    EDIT_SNAPSHOTS.clear()
    EDIT_FRAMES.clear()
    EDIT_BASES.clear()
    BONE_LENGTHS.clear()


def drop(name: str) -> None:
    rt = RUNTIME.pop(name, None)
    if rt is not None and SYSTEM["system"] is not None and SYSTEM["system"].has(rt.handle):
        SYSTEM["system"].remove(rt.handle)


def params_changed(obj) -> None:
    """Called when a muscle's set-up changes: its runtime, live cache included, no longer applies."""
    if obj is None:
        return
    drop(obj.name)
    status.resume(obj.name)


def muscle_objects(scene) -> list:
    return [o for o in scene.objects if o.type == "MESH" and o.musclerig_muscle.enabled]


# ---- the mesh and its rest -------------------------------------------------------------------------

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


def to_world_mm(points, matrix, mm: float) -> np.ndarray:
    """Object-local points [n, 3] through a 4x4 world matrix, in mm (float64)."""
    m = np.asarray(matrix, dtype=np.float64)
    return (np.asarray(points, dtype=np.float64) @ m[:3, :3].T + m[:3, 3]) * mm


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
    return to_world_mm(rest_local(obj), rest_matrix(obj), mm)


def restore_rest(obj) -> None:
    """Writes the bound rest shape back into the mesh (the artist's sculpt)."""
    rest = rest_local(obj)
    obj.data.vertices.foreach_set("co", rest.ravel())
    obj.data.update()
    forget_edits(obj.name)


def forget_edits(name: str) -> None:
    """The muscle's mesh is its bound rest again (restored, or bound anew): no edits pending."""
    EDIT_SNAPSHOTS.pop(name, None)
    EDIT_FRAMES.pop(name, None)
    EDIT_BASES.pop(name, None)


# ---- checks --------------------------------------------------------------------------------------------

EDIT_SNAPSHOTS: dict[str, np.ndarray] = {}  # object name -> its vertices when it entered Edit Mode
EDIT_FRAMES: dict[str, int] = {}  # object name -> the frame it entered Edit Mode at
# Object name -> (frame, vertices before the edits) of edits found on leaving Edit Mode: what Rebind
# needs to know whether the edits were made on the sculpt or on a simulated shape (binding.py).
EDIT_BASES: dict[str, tuple] = {}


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


def note_edit_mode(obj) -> None:
    """Remembers the vertices of a muscle entering Edit Mode (the mesh still holds them there), so
    that edits made in it are found when it leaves instead of being overwritten."""
    if obj.name not in EDIT_SNAPSHOTS:
        EDIT_SNAPSHOTS[obj.name] = mesh_positions(obj.data).copy()
        EDIT_FRAMES[obj.name] = bpy.context.scene.frame_current


def check_edits(obj) -> None:
    """After Edit Mode: a MuscleError when vertices were moved there (the next write would lose them)."""
    before = EDIT_SNAPSHOTS.pop(obj.name, None)
    frame = EDIT_FRAMES.pop(obj.name, None)
    if before is None:
        return
    now = mesh_positions(obj.data)
    if now.shape != before.shape:
        return  # a changed vertex count is reported by rest_local as an edit after binding
    if np.abs(now - before).max() > 1e-7:
        EDIT_BASES[obj.name] = (frame, before)
        raise MuscleError(f"muscle '{obj.name}': its vertices were moved in Edit Mode; Rebind to make the edited "
                          f"shape its new rest shape, or Restore Rest Shape to go back to the bound sculpt")


MOVED_TOLERANCE = 1e-6  # Blender units: an object transform closer than this to its bound one has not moved


def moved_since_binding(obj, rt: "Runtime | None" = None) -> bool:
    """Whether the muscle object's own transform left the one it was bound with. With its runtime,
    the bound transform is read once (a Matrix compare per frame)."""
    bound = rt.extra.get("bound_basis") if rt is not None else None
    if bound is None:
        values = list(obj.musclerig_muscle.rest_basis)
        bound = Matrix([values[4 * r:4 * r + 4] for r in range(4)]) if any(values) else False
        if rt is not None:
            rt.extra["bound_basis"] = bound
    if bound is False:
        return False
    now = obj.matrix_basis
    if now == bound:
        return False
    return max(abs(a - b) for ra, rb in zip(now, bound) for a, b in zip(ra, rb)) > MOVED_TOLERANCE


def _made_here(obj) -> bool:
    """The muscle whose action-line points bear its name (the original of a duplicate)."""
    pts = [p.target for line in obj.musclerig_muscle.lines[:1] for p in line.points if p.target is not None]
    return bool(pts) and pts[0].name.startswith(obj.name + ".")


def linked_duplicates(objects) -> dict:
    """Muscles sharing their mesh with another: {duplicate: the original's name}. The original is the
    one its points are named after, else the first by name."""
    by_mesh: dict = {}
    for obj in objects:
        by_mesh.setdefault(obj.data.name, []).append(obj)
    dupes = {}
    for group in by_mesh.values():
        if len(group) < 2:
            continue
        group.sort(key=lambda o: (not _made_here(o), o.name))
        for obj in group[1:]:
            dupes[obj] = group[0].name
    return dupes


# ---- building -----------------------------------------------------------------------------------------

def keep_rest_place(item, world, mm: float) -> None:
    """Records a point's (or wrap's) rest place: `world` in Blender units, kept in mm."""
    item.rest_mm = tuple(np.asarray(world, dtype=np.float64) * mm)


def rest_place(item, settings, mm: float) -> np.ndarray:
    """A point's (or wrap's) rest place in mm now (the unit scale may have changed since binding)."""
    return np.array(item.rest_mm, dtype=np.float64) * (mm / (settings.rest_mm_per_unit or mm))


def rest_spine(settings, mm: float) -> np.ndarray:
    """The belly's path at rest (world mm at binding, float64 [SPINE_POINTS, 3]): the shape-driving
    lines through their points' and wraps' rest places, each less its tendons, averaged point by
    point. The rest shape is laid along it, so a line that bends at rest keeps the sculpt as it is."""
    N = native.native
    paths = []
    for k, line in drive.shape_lines(settings):
        pts = [rest_place(p, settings, mm) for p in line.points]
        nl = N.ActionLine()
        for i in range(len(pts)):
            nl.add_point(i, [0.0, 0.0, 0.0])
        nl.wraps = [N.WrapSurface("cylinder" if w.kind == "CYLINDER" else "sphere", len(pts) + j, [0.0, 0.0, 0.0],
                                  w.radius * mm, np.array(w.rest_axis, dtype=np.float64))
                    for j, w in enumerate(line.wraps)]
        nl.tendon_origin, nl.tendon_insertion = line.tendon_origin * mm, line.tendon_insertion * mm
        origins = np.array(pts + [rest_place(w, settings, mm) for w in line.wraps])
        pose = N.evaluate_line(nl, origins, np.tile(np.eye(3), (len(origins), 1, 1)))
        if pose.length <= 0 or nl.tendon_origin + nl.tendon_insertion >= pose.length:
            raise MuscleError(f"action line {k + 1}: its tendons ({nl.tendon_origin:g} + {nl.tendon_insertion:g} mm) "
                              f"leave no belly on a {pose.length:.1f} mm line")
        paths.append(pose.belly_path(nl, drive.SPINE_POINTS))
    return np.ascontiguousarray(np.mean(paths, axis=0))


# Rough solver rates (particle-steps per second on one core) and the most a frame may ask for:
# beyond it the muscle stops with a message instead of freezing Blender for minutes per frame.
SOLVER_RATE = {"RK4": 2e7, "IMPLICIT": 3e5}
MAX_SECONDS_PER_FRAME = 20.0


def check_work(name: str, p, fps: float) -> None:
    N = native.native
    nodes = p.slices * p.points + 2
    if p.mode == N.SolveMode.QUASI_STATIC:
        steps, kind = 20, "IMPLICIT"  # about 20 iterations at most
    else:
        steps = p.substeps or math.ceil(1.0 / fps / p.time_step - 1e-9)
        kind = "RK4" if p.integrator == N.Integrator.RK4 else "IMPLICIT"
    seconds = nodes * steps / SOLVER_RATE[kind]
    if seconds > MAX_SECONDS_PER_FRAME:
        raise MuscleError(f"muscle '{name}': {nodes:,} particles x {steps:,} {kind} steps per frame would take "
                          f"about {seconds:,.0f} s a frame; raise the time step, or lower the substeps or the "
                          f"subdivisions")


def signature(obj) -> str:
    """What a simulated frame depends on besides the drive: parameters, rest shape, line set-up."""
    s = obj.musclerig_muscle
    p = params.to_native(s)
    p.activation = 0.0  # animatable: part of each frame's drive instead
    parts = [p.to_text(), str(s.bound_vertices), repr(tuple(s.rest_matrix)), repr(tuple(s.rest_turn)),
             repr(s.rest_scale)]
    for k, line in enumerate(s.lines):
        parts.append(f"{line.tendon_origin:.9f}/{line.tendon_insertion:.9f}/{line.rotation:.6f}/{len(line.points)}")
        parts += [repr(tuple(p.rest_mm)) for p in line.points]
        parts += [f"{w.kind}/{w.radius:.9f}/{tuple(w.rest_mm)!r}/{tuple(w.rest_axis)!r}/{w.side}/{tuple(w.rest_side)!r}"
                  for w in line.wraps]
        if k:
            parts.append(str(line.drives_shape))
    return hashlib.sha1("|".join(parts).encode()).hexdigest()


def build(obj, scene) -> Runtime:
    """Checks, resamples and binds the muscle, and adds it to the native system."""
    from . import bake
    settings = obj.musclerig_muscle
    check_object(obj)
    mm = units.mm_per_unit(scene)
    rest = rest_local(obj)
    rest_world = rest_world_mm(obj, mm)
    N = native.native
    try:
        st = drive.structure(obj)
        faces = N.validate_closed_mesh(rest_world, mesh_triangles(obj.data), obj.name)
        p = params.to_native(settings, mm)
        p.validate(f"muscle '{obj.name}'")
        check_work(obj.name, p, scene.render.fps / scene.render.fps_base)
        try:
            spine = rest_spine(settings, mm)
        except MuscleError as exc:
            raise MuscleError(f"muscle '{obj.name}', {exc}") from None
        grid = N.resample(rest_world, faces, p.slices, p.points, spine[0], spine[-1], settings.lines[0].rotation,
                          obj.name)
        muscle = N.Muscle(grid, p, obj.name, spine)
        binding = N.bind_surface(grid, rest_world, faces, obj.name)  # faces: colliders' vertices kept out of it
    except drive.DriveError as exc:
        raise MuscleError(str(exc)) from None
    except N.MuscleRigError as exc:
        raise MuscleError(str(exc)) from None
    # A placeholder drive until the first frame lays out the pose (stage.py replaces it).
    placeholder = N.MuscleDrive(obj.name, [], 0, 1.0, 0)
    handle = system().add_driven(muscle, placeholder, binding, scene.frame_start)
    rt = Runtime(obj.name, signature(obj), handle, grid, mm, st, np.empty((len(rest), 3), dtype=np.float32))
    bake.load_into(obj, rt)
    return rt


BONE_LENGTHS: dict[str, np.ndarray] = {}  # armature data name -> its bones' rest lengths when last seen


def bone_lengths(arm) -> np.ndarray:
    out = np.empty(len(arm.data.bones), dtype=np.float64)
    arm.data.bones.foreach_get("length", out)
    return out


def note_rig(arm) -> None:
    """Remembers the armature's bone lengths (a muscle on it is built): a later Apply Scale is
    recognised from them (handlers.py, binding.follow_applied_scale)."""
    if arm is not None and arm.data.name not in BONE_LENGTHS:
        BONE_LENGTHS[arm.data.name] = bone_lengths(arm)


def runtime_for(obj, scene) -> Runtime:
    """The muscle's runtime, built when missing or when the frame range or unit scale changed.
    Parameter edits drop it through their update callbacks (properties.py)."""
    rt = RUNTIME.get(obj.name)
    if rt is not None and rt.extra.get("start") == scene.frame_start and rt.mm == units.mm_per_unit(scene):
        if len(obj.data.vertices) != len(rt.scratch) or obj.data.shape_keys is not None:
            drop(obj.name)
            rest_local(obj)  # raises the artist-facing message
            check_object(obj)
            raise MuscleError(f"muscle '{obj.name}': the mesh changed after binding; rebind it")
        check_object(obj)
        return rt
    drop(obj.name)
    rt = build(obj, scene)
    note_rig(obj.musclerig_muscle.armature)
    rt.extra["start"] = scene.frame_start
    RUNTIME[obj.name] = rt
    return rt


# ---- binding ------------------------------------------------------------------------------------------

def check_uniform(arm) -> None:
    """Muscles scale with their rig only uniformly: a MuscleError naming the armature otherwise (checked
    before a binding changes anything)."""
    scale = arm.matrix_world.to_scale()
    if max(scale) / max(min(scale), 1e-30) > 1.001:
        raise MuscleError(f"armature '{arm.name}' has a non-uniform scale {tuple(round(v, 4) for v in scale)}: "
                          f"muscles scale with their rig only uniformly; give it the same scale on X, Y and Z "
                          f"(Object > Transform > Scale)")


def save_rest_frame(obj, arm, origin_point) -> None:
    """Records where the muscle is bound: the object's transforms, the rotation of the first line's
    origin point and the armature's scale. Call with the rig in the pose the sculpt was made in."""
    s = obj.musclerig_muscle
    s.rest_matrix = [v for row in obj.matrix_world for v in row]
    s.rest_basis = [v for row in obj.matrix_basis for v in row]
    rt = RUNTIME.get(obj.name)
    if rt is not None:
        rt.extra.pop("bound_basis", None)
    s.rest_turn = tuple(origin_point.matrix_world.to_quaternion())
    check_uniform(arm)
    s.rest_scale = float(arm.matrix_world.median_scale)
    s.rest_mm_per_unit = units.mm_per_unit(bpy.context.scene)
    s.rest_frame = bpy.context.scene.frame_current
    from .properties import MUSCLE_DATA_VERSION
    s.data_version = MUSCLE_DATA_VERSION
