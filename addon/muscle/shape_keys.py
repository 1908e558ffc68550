"""Bake Shape Keys: muscle blend shapes for game engines (library functions; the operators are thin
wrappers).

For chosen DOFs (e.g. r_elbow_flexion) the range is sampled; at each sample the rig is posed and
every muscle concerned is solved quasi-statically (a copy of it in a private native system, so the
user's muscles, their caches and bakes are never touched), and the shapes are stored as shape keys
driven by the bone's rotation:

- per muscle a mesh object `<muscle>.shapes` (not a muscle: nothing simulates it), parented to the
  armature and skinned to the muscle's origin and insertion bones by an Armature modifier. Its
  basis is the muscle at the base pose (every chosen DOF at its first sample); one key per further
  sample holds the rest-space shape that the skinning carries onto the simulated shape at that
  sample (linear-blend skinning inverted per vertex). Each key's value is a driver reading the
  bone's local rotation (a Transform Channel variable, no expression) through a piecewise-linear
  F-Curve: 1 at its sample, 0 at the neighbouring samples, so the shape is exact at the samples,
  linear in the DOF between them, held beyond the range, and plays with scripts disabled;
- per character mesh bound to those muscles (Bind to Muscles), its displacement along the rest
  normals at each sample as shape keys driven the same way (one undriven key holds the
  displacement at the base pose); its live bulge key is muted, so the mesh plays the baked keys.

The skinning weights are fitted per vertex by default (between the origin bone's and the
insertion bone's motion, the weight that best explains the samples by skinning alone), so the keys
carry only what the skinning cannot and the shape between samples stays close to the simulated
one; they come out nearly 0 or 1. LINE skinning weights each vertex by its place along the line
instead (smooth for motions of DOFs not baked, farther off between samples). The bake solves the
midpoints between samples too and reports the largest gap there.

Several DOFs add up: exact whenever one DOF at a time leaves its first sample; the bake reports how
far the sum is with every DOF at its middle sample.

Spaces: "armature space" is the armature object's local space (Blender units); a shapes object's
mesh is in armature space less its centre (the object sits at the centre, parented to the armature).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import bpy
import numpy as np
from mathutils import Matrix, Quaternion

from .. import compat, native, status, units
from . import contact, drive, params, runtime

SHAPES_TAG = "musclerig_shapes_of"        # on a shapes object: the muscle it was baked from
SHAPES_DATA = "musclerig_shapes"          # on a shapes object: what was baked (DOFs, samples)
CHARACTER_DATA = "musclerig_shape_keys"   # on a character mesh: the keys baked on it
MODIFIER = "MuscleRig Shapes"
BASE_KEY = "MuscleRig Shapes Base"
FIT_STEPS = 41         # candidate skinning weights per vertex, 0 to 1
FOLD_LIMIT = 0.05      # smallest determinant of a vertex's blended skinning (a fold is refused)
REACH_TOLERANCE = 1e-4  # radians: a bone that does not reach its sampled angle is said


class ShapeKeyError(Exception):
    """Shape keys that cannot be baked as things are; the message names the object, bone or DOF."""


# ---- pure helpers (numpy only) ------------------------------------------------------------------------

AXIS_RE = re.compile(r"^(?P<sign>[+-]?)(?P<axis>[XYZxyz])$")


def parse_dof_list(text: str) -> list[tuple[str, int | None, float]]:
    """'r_elbow_flexion, forearm.R:X, mixamorig:LeftForeArm:-Z' -> [(name or bone, channel or None,
    sign)]: a name alone (a BODY DOF), or a bone and its local rotation axis (a minus sign: the DOF
    turns the other way). Bone names may hold ':' (only a final ':X' is an axis)."""
    out = []
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        head, _, tail = part.rpartition(":")
        m = AXIS_RE.match(tail.strip()) if head else None
        if m:
            out.append((head.strip(), "XYZ".index(m["axis"].upper()), -1.0 if m["sign"] == "-" else 1.0))
        else:
            out.append((part, None, 1.0))
    return out


def sample_values(lo: float, hi: float, count: int) -> np.ndarray:
    """`count` equally spaced DOF values from lo to hi."""
    if count < 2:
        raise ShapeKeyError(f"{count} sample(s): shape keys need at least 2 samples (the two ends of the range)")
    if not hi > lo:
        raise ShapeKeyError(f"the range {math.degrees(lo):.1f} to {math.degrees(hi):.1f} degrees is empty; "
                            f"give a maximum above the minimum")
    return np.linspace(lo, hi, count)


def tent_points(samples, k: int) -> list[tuple[float, float]]:
    """The (DOF value, key value) points of sample k's key: 1 at its sample, 0 at its neighbours,
    held beyond them (constant extrapolation). The last sample's key stays 1 past the range."""
    s = [float(v) for v in samples]
    pts = []
    if k > 0:
        pts.append((s[k - 1], 0.0))
    pts.append((s[k], 1.0))
    if k + 1 < len(s):
        pts.append((s[k + 1], 0.0))
    return pts


def tent_weights(samples, value: float) -> np.ndarray:
    """Every sample's key value at a DOF value (index 0: the base, implied), as the drivers give it."""
    s = np.asarray(samples, dtype=np.float64)
    w = np.zeros(len(s))
    v = min(max(value, s[0]), s[-1])
    j = int(np.clip(np.searchsorted(s, v, side="right") - 1, 0, len(s) - 2))
    t = (v - s[j]) / (s[j + 1] - s[j])
    w[j], w[j + 1] = 1.0 - t, t
    return w


def blend(S0: np.ndarray, S1: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Per vertex the linear-blend skinning matrix (1 - w) S0 + w S1: [n, 4, 4]."""
    return (1.0 - w)[:, None, None] * S0[None] + w[:, None, None] * S1[None]


def apply(A: np.ndarray, p: np.ndarray) -> np.ndarray:
    return np.einsum("nij,nj->ni", A[:, :3, :3], p) + A[:, :3, 3]


def unskin(A: np.ndarray, Y: np.ndarray, what: str) -> np.ndarray:
    """The rest positions that skinning matrices A [n, 4, 4] carry onto Y [n, 3]. Raises a
    ShapeKeyError when a vertex's skinning folds (its blended matrix nearly singular)."""
    L = A[:, :3, :3]
    det = np.linalg.det(L)
    if np.abs(det).min() < FOLD_LIMIT:
        raise ShapeKeyError(f"{what}: the skinning between the two bones nearly folds a vertex (determinant "
                            f"{np.abs(det).min():.3f}); narrow the DOF's range")
    return np.linalg.solve(L, (Y - A[:, :3, 3])[:, :, None])[:, :, 0]


def fit_weights(S0: list, S1: list, Y: list, prior: np.ndarray, size: float) -> np.ndarray:
    """Per vertex, the skinning weight w in [0, 1] (0: the origin bone, 1: the insertion bone) whose
    blend (1 - w) S0_k + w S1_k best carries one rest position onto every sample's Y_k (least
    squares over the samples), ties broken toward `prior` (the vertex's place along the line).
    S0, S1: [k] 4x4 armature-space bone matrices; Y: [k] [n, 3] shapes; size: the muscle's length."""
    n = len(prior)
    ws = np.linspace(0.0, 1.0, FIT_STEPS)
    best_score = np.full(n, np.inf)
    best = prior.copy()
    lam = 1e-6 * size * size * len(Y)
    for w in ws:
        L = [(1 - w) * a[:3, :3] + w * b[:3, :3] for a, b in zip(S0, S1)]
        t = [(1 - w) * a[:3, 3] + w * b[:3, 3] for a, b in zip(S0, S1)]
        M = sum(l.T @ l for l in L)
        if abs(np.linalg.det(M)) < 1e-12:
            continue
        rhs = sum((y - tk) @ l for l, tk, y in zip(L, t, Y))
        p = np.linalg.solve(M, rhs.T).T
        cost = sum(np.sum((p @ l.T + tk - y) ** 2, axis=1) for l, tk, y in zip(L, t, Y))
        score = cost + lam * (w - prior) ** 2
        better = score < best_score
        best_score[better] = score[better]
        best[better] = w
    return best


def line_weights(rest: np.ndarray, origin: np.ndarray, insertion: np.ndarray) -> np.ndarray:
    """Each point's place along the line origin -> insertion, clamped to [0, 1]."""
    d = insertion - origin
    return np.clip((rest - origin) @ d / max(float(d @ d), 1e-18), 0.0, 1.0)


# ---- DOFs on a rig ----------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Dof:
    """A DOF as one local rotation channel of a pose bone: DOF value = sign x the bone's rotation
    about `channel` (its Euler channel in its rotation order; XYZ Euler for quaternion bones)."""
    name: str
    bone: str
    channel: int
    sign: float

    @property
    def axis(self) -> str:
        return "XYZ"[self.channel]


def resolve_dof(arm, name: str, channel: int | None = None, sign: float = 1.0) -> Dof:
    """A BODY DOF by name (a BODY armature's `dofs`), or a bone and its rotation channel."""
    item = arm.data.musclerig.dofs.get(name) if channel is None else None
    if item is not None:
        if item.translation:
            raise ShapeKeyError(f"armature '{arm.name}': DOF '{name}' is a slide; shape keys follow rotations")
        if item.bone not in arm.pose.bones:
            raise ShapeKeyError(f"armature '{arm.name}': bone '{item.bone}' of DOF '{name}' is missing")
        return Dof(name, item.bone, int(item.channel), float(item.sign))
    if name in arm.pose.bones:
        if channel is None:
            raise ShapeKeyError(f"armature '{arm.name}': give bone '{name}' its rotation axis ('{name}:X', "
                                f"'{name}:-Z', ...)")
        return Dof(f"{name} {'-' if sign < 0 else ''}{'XYZ'[channel]}", name, channel, 1.0 if sign >= 0 else -1.0)
    raise ShapeKeyError(f"armature '{arm.name}' has no BODY DOF or bone named '{name}'; give a DOF name "
                        f"(r_elbow_flexion) or a bone and its axis (forearm.R:X)")


def dof_limits(arm, dof: Dof) -> tuple[float, float] | None:
    """The DOF's range from a local-space Limit Rotation constraint on its bone (None if none)."""
    pb = arm.pose.bones[dof.bone]
    letter = dof.axis.lower()
    for con in pb.constraints:
        if con.type == "LIMIT_ROTATION" and con.owner_space == "LOCAL" and not con.mute \
                and getattr(con, f"use_limit_{letter}"):
            a, b = (dof.sign * getattr(con, f"{k}_{letter}") for k in ("min", "max"))
            return (min(a, b), max(a, b))
    return None


def _set_channel(pb, channel: int, value: float) -> None:
    mode = pb.rotation_mode
    if mode == "QUATERNION":
        e = pb.rotation_quaternion.to_euler("XYZ")
        e[channel] = value
        pb.rotation_quaternion = e.to_quaternion()
    elif mode == "AXIS_ANGLE":
        a = pb.rotation_axis_angle
        e = Quaternion(a[1:], a[0]).to_euler("XYZ")
        e[channel] = value
        axis, angle = e.to_quaternion().to_axis_angle()
        pb.rotation_axis_angle = (angle, *axis)
    else:
        pb.rotation_euler[channel] = value


def local_angle(arm_eval, pb_eval, channel: int) -> float:
    """The bone's rotation about a channel as its driver reads it (local space, constraints in)."""
    m = arm_eval.convert_space(pose_bone=pb_eval, matrix=pb_eval.matrix, from_space="POSE", to_space="LOCAL")
    order = pb_eval.rotation_mode if len(pb_eval.rotation_mode) == 3 else "XYZ"
    return m.to_euler(order)[channel]


class _PoseKeeper:
    """Poses DOF bones for sampling and puts every value it touched back."""

    def __init__(self, arm, bones):
        self.arm = arm
        self.saved = {}
        for b in bones:
            pb = arm.pose.bones[b]
            self.saved[b] = (pb.rotation_euler.copy(), pb.rotation_quaternion.copy(), tuple(pb.rotation_axis_angle))

    def set(self, values: dict) -> None:
        """{Dof: value} (DOF units)."""
        for dof, value in values.items():
            _set_channel(self.arm.pose.bones[dof.bone], dof.channel, dof.sign * value)

    def restore(self) -> None:
        for b, (e, q, aa) in self.saved.items():
            pb = self.arm.pose.bones[b]
            pb.rotation_euler, pb.rotation_quaternion, pb.rotation_axis_angle = e, q, aa


# ---- muscles: what they span, their quasi-static copies ----------------------------------------------------

def spanned_bones(obj) -> tuple:
    """(armature, origin bone, insertion bone, every bone its shape-driving lines ride on) of a
    muscle, or a ShapeKeyError naming what is missing."""
    s = obj.musclerig_muscle
    if not s.bound_vertices:
        raise ShapeKeyError(f"'{obj.name}' is not a muscle (make it one with Make Muscle)")
    try:
        st = drive.structure(obj)
    except drive.DriveError as exc:
        raise ShapeKeyError(str(exc)) from None
    arm = s.armature
    _, points, _ = st.lines[0]
    ends = (points[0], points[-1])
    for h, what in zip(ends, ("origin", "insertion")):
        if h.armature != arm.name:
            raise ShapeKeyError(f"muscle '{obj.name}': its {what} '{h.target.name}' is not on a bone of armature "
                                f"'{arm.name}' (parent it to a bone); its shapes are skinned to the bones it rides on")
    bones = {h.bone_name for _, pts, wr in st.lines for h in pts + wr if h.armature == arm.name}
    for b in (ends[0].bone_name, ends[1].bone_name):
        if not arm.data.bones[b].use_deform:
            raise ShapeKeyError(f"muscle '{obj.name}': bone '{b}' of armature '{arm.name}' does not deform (Bone > "
                                f"Deform is off), so it cannot carry the shapes mesh; turn Deform on")
    return arm, ends[0].bone_name, ends[1].bone_name, bones


def check_drives(arm, obj, bones, dof: Dof) -> None:
    """A DOF whose bone moves some but not all of the bones the muscle rides on (it changes the
    muscle's line); otherwise a ShapeKeyError saying why nothing would change."""
    def moved_by(bone: str) -> bool:
        b = arm.data.bones[bone]
        while b is not None:
            if b.name == dof.bone:
                return True
            b = b.parent
        return False

    moved = [b for b in sorted(bones) if moved_by(b)]
    if not moved:
        raise ShapeKeyError(f"DOF '{dof.name}' (bone '{dof.bone}') moves none of the bones muscle '{obj.name}' "
                            f"rides on ({', '.join(sorted(bones))}); choose a DOF of a joint the muscle crosses")
    if len(moved) == len(bones):
        raise ShapeKeyError(f"DOF '{dof.name}' (bone '{dof.bone}') moves every bone muscle '{obj.name}' rides on "
                            f"together, so it carries the muscle without changing its shape; choose a DOF of a "
                            f"joint the muscle crosses")


class QuasiStatic:
    """Quasi-static copies of muscles in a native system of their own (the user's are untouched)."""

    def __init__(self, objects, scene):
        N = native.native
        self.system = N.MuscleSystem(0)
        self.scene = scene
        self.mm = units.mm_per_unit(scene)
        self.objects = list(objects)
        self.handles, self.structures, self.scratch = {}, {}, {}
        self.colliders = contact.Colliders(self.system)  # the same contacts as the live muscles
        self.contact_extra = {o.name: {} for o in self.objects}
        for obj in self.objects:
            self.handles[obj.name] = self._add(obj)
        self.frame = 0

    def _add(self, obj) -> int:
        N = native.native
        mm = self.mm
        settings = obj.musclerig_muscle
        try:
            runtime.check_object(obj)
            rest_world = runtime.rest_world_mm(obj, mm)
            st = drive.structure(obj)
            faces = N.validate_closed_mesh(rest_world, runtime.mesh_triangles(obj.data), obj.name)
            p = params.to_native(settings, mm)
            p.mode = N.SolveMode.QUASI_STATIC
            p.validate(f"muscle '{obj.name}'")
            spine = runtime.rest_spine(settings, mm)
            grid = N.resample(rest_world, faces, p.slices, p.points, spine[0], spine[-1],
                              settings.lines[0].rotation, obj.name)
            muscle = N.Muscle(grid, p, obj.name, spine)
            binding = N.bind_surface(grid, rest_world)
        except (runtime.MuscleError, drive.DriveError, N.MuscleRigError) as exc:
            raise ShapeKeyError(str(exc)) from None
        self.structures[obj.name] = st
        self.scratch[obj.name] = np.empty((len(obj.data.vertices), 3), dtype=np.float32)
        return self.system.add_driven(muscle, N.MuscleDrive(obj.name, [], 0, 1.0, 0), binding, 0)

    def solve(self, depsgraph) -> dict:
        """Every copy solved on the rig as evaluated now: {name: mesh vertices, world, float64}."""
        lay = drive.layout(bpy.data.objects, [self.structures[o.name] for o in self.objects])
        mm = self.mm
        attach, activations, worlds, outputs, handles = [], [], [], [], []
        for obj in self.objects:
            h = self.handles[obj.name]
            self.system.replace_drive(h, drive.build(obj, self.structures[obj.name], lay, mm))
            drive.attachments(self.structures[obj.name], mm, attach)
            ev = obj.evaluated_get(depsgraph)
            for row in ev.matrix_world:
                worlds.extend(row)
            activations.append(ev.musclerig_muscle.activation)
            outputs.append(self.scratch[obj.name])
            handles.append(h)
        pose = drive.rig_pose(lay, depsgraph, mm)
        contact.prepare(self.system, self.colliders, self.scene, depsgraph, mm,
                        [(o, self.handles[o.name], self.contact_extra[o.name]) for o in self.objects])
        self.frame += 1
        fps = self.scene.render.fps / self.scene.render.fps_base
        results = self.system.evaluate(self.frame, 0.0, 1.0 / fps, pose, handles,
                                       np.array(activations, dtype=np.float64), np.array(worlds, dtype=np.float64),
                                       mm, outputs, np.array(attach, dtype=np.float64))
        out = {}
        for obj, (decision, error, _) in zip(self.objects, results):
            if error:
                raise ShapeKeyError(error)
            m = np.array(obj.evaluated_get(depsgraph).matrix_world, dtype=np.float64)
            out[obj.name] = self.scratch[obj.name].astype(np.float64) @ m[:3, :3].T + m[:3, 3]
        return out


# ---- character meshes bound to the muscles -------------------------------------------------------------

def bound_characters(scene, muscle_names) -> list:
    """Meshes bound (Bind to Muscles) to any of these muscles."""
    names = set(muscle_names)
    return [o for o in scene.objects if o.type == "MESH" and o.musclerig_bound.enabled
            and names & set(o.get("musclerig_binding", {}).get("muscles", {}).keys())]


class _Character:
    """A bound mesh's bulge evaluated from the quasi-static copies."""

    def __init__(self, obj, qs: QuasiStatic):
        from ..skin import bind, params as skin_params
        self.obj = obj
        data = bind.stored(obj)
        if data is None:
            raise ShapeKeyError(f"bound mesh '{obj.name}': its binding data is missing; press Bind to Muscles again")
        V, Nm, nodes = data
        keys = obj.data.shape_keys
        if keys is None or len(V) != len(obj.data.vertices):
            raise ShapeKeyError(f"bound mesh '{obj.name}' changed since binding; press Bind to Muscles again")
        names = [n for n in sorted(nodes) if n in qs.handles]
        self.missing = [n for n in sorted(nodes) if n not in qs.handles]
        mm = qs.mm
        ref = keys.reference_key
        co = np.empty(3 * len(ref.data), dtype=np.float32)
        ref.data.foreach_get("co", co)
        self.reference = co
        no = np.empty(3 * len(obj.data.vertices), dtype=np.float32)
        obj.data.vertex_normals.foreach_get("vector", no)
        rest_normals = no.reshape(-1, 3).astype(np.float64)
        W = np.array(obj.matrix_world.to_3x3(), dtype=np.float64)
        factors = 1.0 / (mm * np.maximum(np.linalg.norm(rest_normals @ W.T, axis=1), 1e-12))
        N = native.native
        try:
            self.binding = N.BulgeBinding(obj.name, V, Nm, qs.system, [qs.handles[n] for n in names],
                                          [nodes[n] for n in names],
                                          skin_params.to_native(obj.musclerig_bound, mm, "bulge"),
                                          co.reshape(-1, 3).astype(np.float64), rest_normals, factors)
        except N.MuscleRigError as exc:
            raise ShapeKeyError(f"bound mesh '{obj.name}': {exc}") from None
        self.scratch = np.empty((len(V), 3), dtype=np.float32)

    def displacement(self, qs: QuasiStatic) -> np.ndarray:
        """The mesh's push at the pose the copies were last solved at (rest space, object units)."""
        self.binding.evaluate_scene(qs.system)
        self.binding.write(self.scratch, self.reference)
        return self.scratch.astype(np.float64) - self.reference.reshape(-1, 3).astype(np.float64)


# ---- the bake ---------------------------------------------------------------------------------------------

@dataclass
class DofSamples:
    dof: Dof
    values: np.ndarray


@dataclass
class ShapesReport:
    """One shapes object: its name, key count and the largest gap found between samples (mm) with
    the DOF value it was found at."""
    name: str
    muscle: str
    keys: int
    between_mm: float
    between_at: tuple = ("", 0.0)
    combined_mm: float | None = None   # several DOFs: how far the summed keys are at every DOF's middle sample


@dataclass
class CharacterReport:
    """One bound mesh: its name, key count, the largest gap between samples (mm) and, for several
    DOFs, at every DOF's middle sample."""
    name: str
    keys: int
    between_mm: float
    combined_mm: float | None = None


@dataclass
class BakeResult:
    shapes: list = field(default_factory=list)       # ShapesReport per muscle
    characters: list = field(default_factory=list)   # CharacterReport per bound mesh
    warnings: list = field(default_factory=list)
    samples: list = field(default_factory=list)      # DofSamples


@dataclass
class Sample:
    """The rig at one sampled pose, armature space: each baked muscle's simulated vertices, the
    skinning matrices of the bones they span, each muscle's line ends, each bound mesh's push (its
    rest space)."""
    shapes: dict
    bones: dict
    ends: dict
    pushes: list


def _bone_matrices(arm_eval, bones) -> dict:
    """Armature-space skinning matrices (pose x rest inverse) of these bones, float64 4x4."""
    out = {}
    for b in bones:
        pb = arm_eval.pose.bones[b]
        out[b] = np.array(pb.matrix @ pb.bone.matrix_local.inverted(), dtype=np.float64)
    return out


def _check_reached(arm, depsgraph, pose: dict) -> None:
    ev = arm.evaluated_get(depsgraph)
    for dof, value in pose.items():
        got = dof.sign * local_angle(ev, ev.pose.bones[dof.bone], dof.channel)
        if abs(got - value) > REACH_TOLERANCE:
            raise ShapeKeyError(f"armature '{arm.name}': bone '{dof.bone}' does not reach DOF '{dof.name}' = "
                                f"{math.degrees(value):.1f} degrees (a constraint holds it at "
                                f"{math.degrees(got):.1f}); choose a range within its limits")


def _resolve(arm, muscles, dofs, count: int, ranges) -> list[DofSamples]:
    if count < 2:
        raise ShapeKeyError(f"{count} sample(s): shape keys need at least 2 samples (the two ends of the range)")
    if not dofs:
        raise ShapeKeyError("choose at least one DOF to bake (e.g. r_elbow_flexion, or forearm.R:X)")
    out = []
    for entry, rng in zip(dofs, ranges):
        dof = entry if isinstance(entry, Dof) else resolve_dof(arm, *entry)
        for obj in muscles:
            _, _, _, bones = spanned_bones(obj)
            check_drives(arm, obj, bones, dof)
        if rng is None:
            rng = dof_limits(arm, dof)
            if rng is None:
                raise ShapeKeyError(f"DOF '{dof.name}': bone '{dof.bone}' has no rotation limits on {dof.axis} (a "
                                    f"local-space Limit Rotation constraint); give the range to sample")
        if any(d.dof.bone == dof.bone and d.dof.channel == dof.channel for d in out):
            raise ShapeKeyError(f"DOF '{dof.name}' is chosen twice")
        out.append(DofSamples(dof, sample_values(float(rng[0]), float(rng[1]), count)))
    return out


SKINNING = ("FITTED", "LINE")


def bake_shape_keys(context, muscles, dofs, count: int = 5, ranges=None, characters: bool = True,
                    skinning: str = "FITTED") -> BakeResult:
    """Bakes shape keys for these muscles (all on one armature) over these DOFs: each a Dof, or a
    (name, channel or None, sign) tuple as parse_dof_list gives; `ranges` per DOF (lo, hi) in
    radians, or None for the bone's rotation limits; `count` samples per DOF; `skinning` FITTED
    (weights fitted to the samples: closest between them) or LINE (each vertex's place along the
    line: smooth, for motions of other DOFs, but farther off between samples). The rig's pose, the
    frame and the muscles are as they were afterwards. Raises ShapeKeyError naming what is wrong
    (and then changes nothing)."""
    scene = context.scene
    muscles = list(dict.fromkeys(muscles))
    if skinning not in SKINNING:
        raise ShapeKeyError(f"skinning '{skinning}': choose one of {', '.join(SKINNING)}")
    if not muscles:
        raise ShapeKeyError("select the muscles to bake shape keys for")
    arms = {}
    for obj in muscles:
        arm, o_bone, i_bone, _ = spanned_bones(obj)
        arms.setdefault(arm.name, []).append(obj.name)
    if len(arms) > 1:
        raise ShapeKeyError("the muscles ride on different armatures (" + "; ".join(
            f"{a}: {', '.join(n)}" for a, n in arms.items()) + "); bake each armature's muscles on their own")
    arm = muscles[0].musclerig_muscle.armature
    ranges = list(ranges) if ranges is not None else [None] * len(dofs)
    if len(ranges) != len(dofs):
        raise ShapeKeyError(f"{len(dofs)} DOF(s) but {len(ranges)} range(s)")
    chosen = _resolve(arm, muscles, dofs, count, ranges)
    chars = bound_characters(scene, [m.name for m in muscles]) if characters else []
    result = BakeResult(samples=chosen)
    # Every muscle a character is bound to takes part (its push depends on them all).
    involved = {m.name: m for m in muscles}
    for c in chars:
        for n in c.get("musclerig_binding", {}).get("muscles", {}):
            o = bpy.data.objects.get(n)
            if o is not None and o.type == "MESH" and o.musclerig_muscle.enabled and o.name in scene.objects:
                involved.setdefault(n, o)
    qs = QuasiStatic(involved.values(), scene)
    char_rt = [_Character(c, qs) for c in chars]
    for c in char_rt:
        if c.missing:
            result.warnings.append(f"bound mesh '{c.obj.name}': muscles {', '.join(c.missing)} are not in the scene "
                                   f"or not simulated; its keys leave them out")
    spans = {m.name: spanned_bones(m) for m in muscles}
    bones = sorted({b for _, o, i, _ in spans.values() for b in (o, i)})
    base = {d.dof: float(d.values[0]) for d in chosen}
    keeper = _PoseKeeper(arm, {d.dof.bone for d in chosen})

    def sample(pose: dict):
        keeper.set(pose)
        context.view_layer.update()
        depsgraph = context.evaluated_depsgraph_get()
        _check_reached(arm, depsgraph, pose)
        shapes = qs.solve(depsgraph)
        aw = np.array(arm.evaluated_get(depsgraph).matrix_world, dtype=np.float64)
        inv = np.linalg.inv(aw)
        in_arm = {n: X @ inv[:3, :3].T + inv[:3, 3] for n, X in shapes.items() if n in spans}
        ends = {}
        for n in spans:
            pts = bpy.data.objects[n].musclerig_muscle.lines[0].points
            ends[n] = [inv[:3, :3] @ np.array(p.target.evaluated_get(depsgraph).matrix_world.translation) + inv[:3, 3]
                       for p in (pts[0], pts[len(pts) - 1])]
        return Sample(in_arm, _bone_matrices(arm.evaluated_get(depsgraph), bones), ends,
                      [c.displacement(qs) for c in char_rt])

    with status.suspended():
        try:
            base_sample = sample(dict(base))
            samples, middles = [], []   # per DOF: [sample k >= 1], [midpoint between k-1 and k]
            for d in chosen:
                row, mids = [], []
                for k in range(1, len(d.values)):
                    row.append(sample({**base, d.dof: float(d.values[k])}))
                    mids.append(sample({**base, d.dof: 0.5 * float(d.values[k - 1] + d.values[k])}))
                samples.append(row)
                middles.append(mids)
            # Several DOFs add up: what that gives with every DOF at its middle sample.
            combined = sample({d.dof: float(d.values[len(d.values) // 2]) for d in chosen}) \
                if len(chosen) > 1 else None
        finally:
            keeper.restore()
            context.view_layer.update()

    fitted = [_fit_shapes(m, spans[m.name], chosen, base_sample, samples, middles, combined, skinning)
              for m in muscles]  # everything that can fail, before anything is written
    for m, f in zip(muscles, fitted):
        result.shapes.append(_write_shapes(context, arm, m, spans[m.name], chosen, f, skinning))
    for ci, c in enumerate(char_rt):
        result.characters.append(_character_keys(arm, c.obj, chosen, ci, base_sample, samples, middles, combined))
    if combined is not None:
        pose = ", ".join(f"{d.dof.name} {math.degrees(float(d.values[len(d.values) // 2])):.1f} deg" for d in chosen)
        for name, gap in [(r.name, r.combined_mm) for r in result.shapes + result.characters]:
            result.warnings.append(f"'{name}': the keys of several DOFs add up, exact when one DOF at a time leaves "
                                   f"its first sample; at {pose} they are {gap:.2f} mm off the simulated shape")
    context.view_layer.update()
    return result


def _middle_sum(chosen, first, at):
    """first + the sum over DOFs of (its middle sample's value - first); at(flat sample index)."""
    total, offset = first.copy(), 1
    for d in chosen:
        total += at(offset + len(d.values) // 2 - 1) - first
        offset += len(d.values) - 1
    return total


@dataclass
class _Fitted:
    """A muscle's shapes worked out (nothing written yet): weights, rest shapes per sample (armature
    space, index 0 the base), the gaps found (Blender units)."""
    weights: np.ndarray
    rest: list
    worst: float
    at: tuple
    combined: float | None


def _fit_shapes(muscle, span, chosen, base_sample, samples, middles, combined, skinning) -> _Fitted:
    _, o_bone, i_bone, _ = span
    name = muscle.name
    flat = [base_sample] + [s for row in samples for s in row]
    Y = [s.shapes[name] for s in flat]
    Mo = [s.bones[o_bone] for s in flat]
    Mi = [s.bones[i_bone] for s in flat]
    # The prior: each vertex's place along the action line (origin to insertion) at the base pose.
    a, b = base_sample.ends[name]
    prior = line_weights(Y[0], a, b)
    size = float(np.linalg.norm(b - a))
    w = fit_weights(Mo, Mi, Y, prior, size) if skinning == "FITTED" else prior
    w = w.astype(np.float32).astype(np.float64)  # exactly the vertex groups' weights
    what = f"muscle '{name}'"
    rest = [unskin(blend(mo, mi, w), y, what) for mo, mi, y in zip(Mo, Mi, Y)]
    # The gap between samples: the skinned interpolation against the simulated midpoints.
    worst, at = 0.0, ("", 0.0)
    k = 1
    for d, row, mids in zip(chosen, samples, middles):
        for j, mid in enumerate(mids):
            lo = rest[0] if j == 0 else rest[k + j - 1]
            hi = rest[k + j]
            p = 0.5 * (lo + hi)
            got = apply(blend(mid.bones[o_bone], mid.bones[i_bone], w), p)
            gap = float(np.linalg.norm(got - mid.shapes[name], axis=1).max())
            if gap > worst:
                worst, at = gap, (d.dof.name, 0.5 * float(d.values[j] + d.values[j + 1]))
        k += len(row)
    gap = None
    if combined is not None:
        got = apply(blend(combined.bones[o_bone], combined.bones[i_bone], w),
                    _middle_sum(chosen, rest[0], rest.__getitem__))
        gap = float(np.linalg.norm(got - combined.shapes[name], axis=1).max())
    return _Fitted(w, rest, worst, at, gap)


def _write_shapes(context, arm, muscle, span, chosen, fitted: _Fitted, skinning) -> ShapesReport:
    _, o_bone, i_bone, _ = span
    w, rest = fitted.weights, fitted.rest
    centre = rest[0].mean(axis=0)
    obj = _shapes_object(context, arm, muscle, rest[0] - centre, centre)
    obj.vertex_groups.clear()
    for bone, weight in ((o_bone, 1.0 - w), (i_bone, w)):
        vg = obj.vertex_groups.new(name=bone)
        for value in np.unique(weight):
            if value > 0:
                vg.add(np.nonzero(weight == value)[0].tolist(), float(value), "REPLACE")
    mod = obj.modifiers.get(MODIFIER) or obj.modifiers.new(MODIFIER, "ARMATURE")
    mod.object = arm
    mod.use_vertex_groups, mod.use_bone_envelopes, mod.use_deform_preserve_volume = True, False, False
    me = obj.data
    obj.shape_key_add(name="Basis", from_mix=False)
    keys = []
    k = 1
    for d in chosen:
        for j in range(1, len(d.values)):
            key = obj.shape_key_add(name=_key_name(d, j), from_mix=False)
            key.data.foreach_set("co", (rest[k] - centre).astype(np.float32).ravel())
            key.relative_key = me.shape_keys.reference_key
            _drive(me.shape_keys, key, arm, d, j)
            keys.append(key.name)
            k += 1
    me.update()
    mm = units.mm_per_unit(context.scene)
    obj[SHAPES_TAG] = muscle.name
    obj[SHAPES_DATA] = {"dofs": [_dof_data(d) for d in chosen], "keys": keys, "between_mm": fitted.worst * mm,
                        "skinning": skinning}
    return ShapesReport(obj.name, muscle.name, len(keys), fitted.worst * mm, fitted.at,
                        None if fitted.combined is None else fitted.combined * mm)


def _key_name(d: DofSamples, k: int) -> str:
    return f"{d.dof.name} {k} ({math.degrees(float(d.values[k])):.1f} deg)"


def _dof_data(d: DofSamples) -> dict:
    return {"name": d.dof.name, "bone": d.dof.bone, "channel": d.dof.channel, "sign": d.dof.sign,
            "values": [float(v) for v in d.values]}


def shapes_object_of(muscle):
    """The shapes object baked from this muscle (None if none)."""
    return next((o for o in bpy.data.objects if o.get(SHAPES_TAG) == muscle.name), None)


def _shapes_object(context, arm, muscle, basis_local, centre):
    """The muscle's shapes object, new or emptied for a new bake: its mesh is a copy of the muscle's
    (faces, UVs, materials), vertices at the basis."""
    me = muscle.data.copy()
    me.name = f"{muscle.name}.shapes"
    for attr in [a.name for a in me.attributes if a.name.startswith("musclerig")]:
        me.attributes.remove(me.attributes[attr])
    me.vertices.foreach_set("co", basis_local.astype(np.float32).ravel())
    me.update()
    obj = shapes_object_of(muscle)
    if obj is None:
        obj = bpy.data.objects.new(f"{muscle.name}.shapes", me)
        for coll in muscle.users_collection or (context.collection,):
            coll.objects.link(obj)
    else:
        old = obj.data
        obj.data = me
        if old.users == 0:
            bpy.data.meshes.remove(old)
        me.name = f"{muscle.name}.shapes"
    obj.parent = arm
    obj.parent_type = "OBJECT"
    obj.matrix_parent_inverse = Matrix.Identity(4)
    obj.matrix_basis = Matrix.Translation(centre)
    return obj


def _drive(keys, key, arm, d: DofSamples, k: int) -> None:
    """Key k's value: the bone's local rotation through the tent F-Curve of sample k."""
    path = f'key_blocks["{bpy.utils.escape_identifier(key.name)}"].value'
    fc = compat.driver_curve(keys, path)
    drv = fc.driver
    drv.type = "AVERAGE"
    var = drv.variables.new()
    var.name = "angle"
    var.type = "TRANSFORMS"
    t = var.targets[0]
    t.id = arm
    t.bone_target = d.dof.bone
    t.transform_type = f"ROT_{d.dof.axis}"
    t.transform_space = "LOCAL_SPACE"
    t.rotation_mode = "AUTO"
    pts = sorted((d.dof.sign * x, y) for x, y in tent_points(d.values, k))
    fc.keyframe_points.add(len(pts))
    for kp, (x, y) in zip(fc.keyframe_points, pts):
        kp.co = (x, y)
        kp.interpolation = "LINEAR"
    fc.extrapolation = "CONSTANT"
    fc.update()


def _character_keys(arm, obj, chosen, ci, base_sample, samples, middles, combined) -> CharacterReport:
    """A bound mesh's push as keys: an undriven base key (the push at the base pose) and per DOF
    sample a key driven like the shapes' keys; its live bulge key muted."""
    remove_character_keys(obj)
    keys = obj.data.shape_keys
    ref = keys.reference_key
    R = ref.data
    basis = np.empty(3 * len(R), dtype=np.float32)
    R.foreach_get("co", basis)
    basis = basis.reshape(-1, 3).astype(np.float64)
    D0 = base_sample.pushes[ci]
    made = []
    key = obj.shape_key_add(name=BASE_KEY, from_mix=False)
    key.data.foreach_set("co", (basis + D0).astype(np.float32).ravel())
    key.relative_key = ref
    key.value = 1.0
    made.append(key.name)
    worst = 0.0
    for d, row, mids in zip(chosen, samples, middles):
        prev = D0
        for j, (s, mid) in enumerate(zip(row, mids)):
            D = s.pushes[ci]
            worst = max(worst, float(np.linalg.norm(0.5 * (prev + D) - mid.pushes[ci], axis=1).max()))
            prev = D
            key = obj.shape_key_add(name=f"MuscleRig {_key_name(d, j + 1)}", from_mix=False)
            key.data.foreach_set("co", (basis + D - D0).astype(np.float32).ravel())
            key.relative_key = ref
            _drive(obj.data.shape_keys, key, arm, d, j + 1)
            made.append(key.name)
    bulge = keys.key_blocks.get(obj.musclerig_bound.key_name)
    muted = ""
    if bulge is not None and not bulge.mute:
        bulge.mute = True
        muted = bulge.name
    obj[CHARACTER_DATA] = {"keys": made, "muted": muted}
    obj.data.update()
    flat = [s.pushes[ci] for row in samples for s in row]
    combined_gap = None
    if combined is not None:
        summed = _middle_sum(chosen, D0, lambda i: flat[i - 1])
        combined_gap = float(np.linalg.norm(summed - combined.pushes[ci], axis=1).max())
    # Rest-space lengths to world mm (the object's scale; its Armature modifier moves bones rigidly).
    scale = float(np.linalg.norm(np.array(obj.matrix_world.to_3x3()), axis=0).max())
    to_mm = scale * units.mm_per_unit(bpy.context.scene)
    return CharacterReport(obj.name, len(made), worst * to_mm,
                           None if combined_gap is None else combined_gap * to_mm)


# ---- removing ---------------------------------------------------------------------------------------------

def remove_character_keys(obj) -> int:
    """Removes the keys a bake made on a character mesh (and their drivers) and unmutes its live
    bulge key; returns how many keys went."""
    data = obj.get(CHARACTER_DATA)
    if data is None:
        return 0
    keys = obj.data.shape_keys
    n = 0
    if keys is not None:
        for name in data.get("keys", []):
            key = keys.key_blocks.get(name)
            if key is None:
                continue
            keys.driver_remove(f'key_blocks["{bpy.utils.escape_identifier(name)}"].value')
            obj.shape_key_remove(key)
            n += 1
        keys = obj.data.shape_keys
        muted = data.get("muted", "")
        if keys is not None and muted and muted in keys.key_blocks:
            keys.key_blocks[muted].mute = False
    del obj[CHARACTER_DATA]
    return n


def remove_shape_keys(context, objects) -> list[str]:
    """Removes what bakes made for these objects: a muscle's or a shapes object's shapes object,
    a character mesh's keys. Returns what was removed, named."""
    done = []
    for name in [o.name for o in objects]:
        obj = bpy.data.objects.get(name)
        if obj is None:
            continue
        if obj.get(CHARACTER_DATA) is not None:
            n = remove_character_keys(obj)
            done.append(f"{n} shape keys of '{obj.name}'")
        shapes = obj if obj.get(SHAPES_TAG) else (
            shapes_object_of(obj) if obj.type == "MESH" and obj.musclerig_muscle.bound_vertices else None)
        if shapes is not None:
            me = shapes.data
            done.append(f"'{shapes.name}'")
            bpy.data.objects.remove(shapes)
            if me.users == 0:
                bpy.data.meshes.remove(me)
    return done
