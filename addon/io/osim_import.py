"""Importing OpenSim models (.osim) and motions (.mot/.sto) into a scene: the library behind File >
Import > OpenSim Model / OpenSim Motion (operators/osim.py), never bpy.ops for the work itself.
What the files say is read by musclerig.osim and musclerig.vtp (no bpy); posing is the "osim"
pre-frame stage (skeleton/osim_rig.py).

What a model becomes:
- an armature named after the model, turned +90 degrees about X so that its local space is
  OpenSim's ground (Y up), in scene units (Scene > Units > Unit Scale respected; OpenSim is in
  metres). One bone per body (ground has none), parented as the joints say; a bone's rest matrix
  is its body's frame at the default pose, its length the distance to its first child body's
  origin (0.1 m without a child, at least 0.02 m);
- the coordinates, stored on the armature object (`musclerig_osim`), animatable;
- each body's meshes (.vtp, or .obj/.stl/.ply/.off), found beside the .osim and then in a
  Geometry folder beside it as OpenSim looks for them, as mesh objects on their bones with their
  vertices in the body's frame (ground's meshes ride on the armature object); a mesh that is
  missing or unreadable is left out and named in the warnings;
- one quasi-static MuscleRig muscle per OpenSim muscle: the first path point is the origin, the
  last the insertion, the ones between are control points, each an empty on its body's bone (the
  moving and conditional ones are moved by the pre-frame stage); the tendon slack length is the
  line's tendons, half at each end (split otherwise where a bone lies on the belly's chord); the
  belly is a tube along the path between the tendons, clear of the bone meshes at the default pose
  and at sampled poses (belly_tube), whose volume is the muscle's physiological volume, max
  isometric force / specific tension x optimal fibre length; contact with the bones on (Contact
  Thickness, 1 mm by default), muscle against muscle off.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass

import bpy
import numpy as np
from mathutils import Matrix, Vector

from musclerig import file_refs, osim, vtp

from .. import compat, native, units
from ..muscle import binding, runtime
from ..muscle.runtime import MuscleError
from ..skeleton import osim_rig

# Specific tension (maximal isometric stress) in MPa, 0.3 by default: values used for human muscle
# mostly span 0.25-0.6 MPa (0.225 for mammalian muscle, Powell et al. 1984; 0.268 recommended by
# Persad et al. 2024's review of in-vivo human studies; about 0.6 in OpenSim's Arnold 2010 and
# Rajagopal 2016 models; not one value for all muscles, Buchanan 1995). See docs/opensim.md.
SPECIFIC_TENSION_MPA = 0.3

BONE_MIN = 0.02          # m
BONE_DEFAULT = 0.1       # m: a body without a child
SLENDER = 0.35     # the widest a belly is made: its semi-axes' ratio (0.7 as wide as it is long)
MIN_TENDON = 0.1   # the least of the path a lengthened belly leaves to its tendons
MIN_BELLY = 0.05         # the belly is at least this part of the path at the default pose
RINGS, SEGMENTS = 16, 24  # the ellipsoid's tessellation
MESH_SUFFIXES = (".vtp", ".obj", ".stl", ".ply", ".off")


class OsimImportError(Exception):
    """The file cannot be imported; the message names the file (and line) and what is wrong."""


# ---- small helpers -------------------------------------------------------------------------------

def _collection(parent, name: str):
    coll = bpy.data.collections.new(name)
    parent.children.link(coll)
    return coll


def _relink(obj, coll) -> None:
    for c in list(obj.users_collection):
        if c != coll:
            c.objects.unlink(obj)
    if coll not in obj.users_collection:
        coll.objects.link(obj)


def _material(name: str, color) -> bpy.types.Material:
    mat = bpy.data.materials.get(name)
    if mat is None:
        mat = bpy.data.materials.new(name)
        mat.diffuse_color = (*color, 1.0)
        compat.use_nodes(mat)
        bsdf = mat.node_tree.nodes.get("Principled BSDF")
        if bsdf is not None:
            bsdf.inputs["Base Color"].default_value = (*color, 1.0)
            bsdf.inputs["Roughness"].default_value = 0.6
    return mat


MUSCLE_MATERIAL = "OpenSim Muscle"
ACTIVATION_MATERIAL = "OpenSim Muscle (activation)"
ACTIVATION_COLORS = ((0.30, 0.16, 0.15), (0.95, 0.08, 0.03))   # at activation 0 and 1

# A muscle's fibre length (mm) and force (N) from a states or analysis file, keyed on its object and
# shown in the OpenSim panel, and each as a fraction (of the optimal fibre length, of the maximum
# isometric force) that the bellies' colour can show.
FIBER_LENGTH_PROP = "musclerig_osim_fiber_length_mm"
FIBER_FRACTION_PROP = "musclerig_osim_fiber_length_fraction"
FORCE_PROP = "musclerig_osim_force_n"
FORCE_FRACTION_PROP = "musclerig_osim_force_fraction"


@dataclass(frozen=True)
class ShownState:
    """How the bellies show one of a muscle's states (osim.MUSCLE_STATES) as their colour."""
    label: str
    material: str           # the importer's material for it
    attribute: str          # the Object attribute its colour reads
    low: float              # the attribute's value at the ramp's first colour ...
    high: float             # ... and at its last
    colors: tuple           # the ramp's colours, low to high (linear RGB)
    of: str = ""            # what low and high are fractions of (the Colour By choice's description)


# The one table the colour choice (osim_rig's colour_by), the materials and the panel iterate.
SHOWN_STATES = {
    "activation": ShownState("Activation", ACTIVATION_MATERIAL, "musclerig_muscle.activation", 0.0, 1.0,
                             ACTIVATION_COLORS),
    "fiber_length": ShownState("Fibre Length", "OpenSim Muscle (fibre length)", f'["{FIBER_FRACTION_PROP}"]',
                               0.5, 1.5, ((0.05, 0.20, 0.85), (0.85, 0.80, 0.75), (0.95, 0.35, 0.02)),
                               "the optimal fibre length"),
    "force": ShownState("Force", "OpenSim Muscle (force)", f'["{FORCE_FRACTION_PROP}"]', 0.0, 1.0,
                        ((0.30, 0.28, 0.25), (0.55, 0.02, 0.45)), "the maximum isometric force"),
}


def state_material(state: str) -> bpy.types.Material:
    """The bellies' material showing a state (SHOWN_STATES): an Object attribute node reads the
    object's own value (`attribute`), mapped from low-high onto a colour ramp, so renders (EEVEE
    and Cycles) show each muscle's value at its frame. Made once per file."""
    shown = SHOWN_STATES[state]
    mat = bpy.data.materials.get(shown.material)
    if mat is not None:
        return mat
    mat = _material(shown.material, shown.colors[-1])
    nt = mat.node_tree
    bsdf = nt.nodes.get("Principled BSDF")
    attr = nt.nodes.new("ShaderNodeAttribute")
    attr.attribute_type = "OBJECT"
    attr.attribute_name = shown.attribute
    fit = nt.nodes.new("ShaderNodeMapRange")
    fit.clamp = True
    fit.inputs["From Min"].default_value = shown.low
    fit.inputs["From Max"].default_value = shown.high
    ramp = nt.nodes.new("ShaderNodeValToRGB")
    elements = ramp.color_ramp.elements
    while len(elements) < len(shown.colors):
        elements.new(0.5)
    for k, (e, color) in enumerate(zip(elements, shown.colors)):
        e.position = k / (len(shown.colors) - 1)
        e.color = (*color, 1.0)
    nt.links.new(attr.outputs["Fac"], fit.inputs["Value"])
    nt.links.new(fit.outputs["Result"], ramp.inputs["Fac"])
    if bsdf is not None:
        nt.links.new(ramp.outputs["Color"], bsdf.inputs["Base Color"])
    return mat


def has_state(obj, state: str) -> bool:
    """Whether a file keyed `state` on the muscle object (osim.MUSCLE_STATES)."""
    if state == "activation":
        return compat.fcurve(obj, "musclerig_muscle.activation") is not None
    return (FIBER_FRACTION_PROP if state == "fiber_length" else FORCE_FRACTION_PROP) in obj


def show_state(arm, state: str) -> int:
    """Colours the model's bellies by `state` (SHOWN_STATES), on those whose first material is one
    of the importer's own (an artist's material is left as it is). Returns how many."""
    ours = {MUSCLE_MATERIAL} | {s.material for s in SHOWN_STATES.values()}
    mat = state_material(state)
    count = 0
    for obj in model_muscle_objects(arm).values():
        slots = obj.data.materials
        if len(slots) and slots[0] is not None and slots[0].name in ours:
            slots[0] = mat
            count += 1
    return count


def _mesh(name: str, V: np.ndarray, F: np.ndarray, warnings: list) -> bpy.types.Mesh:
    """A mesh from vertices [n, 3] (scene units) and triangles [m, 3], written in bulk once checked
    (check_mesh: ValueError naming the mesh and the row of a face that names no vertex; triangles
    that repeat a corner or another triangle, which draw nothing, left out). Anything Blender's
    validation still changes is said in `warnings` by the mesh's name."""
    F = native.native.check_mesh(np.asarray(V, dtype=np.float64), np.asarray(F, dtype=np.int32), name)
    me = bpy.data.meshes.new(name)
    V = np.ascontiguousarray(V, dtype=np.float32)
    F = np.ascontiguousarray(F, dtype=np.int32)
    me.vertices.add(len(V))
    me.vertices.foreach_set("co", V.ravel())
    me.loops.add(F.size)
    me.loops.foreach_set("vertex_index", F.ravel())
    me.polygons.add(len(F))
    me.polygons.foreach_set("loop_start", np.arange(0, F.size, 3, dtype=np.int32))
    me.update(calc_edges=True)
    if me.validate(verbose=False, clean_customdata=False):
        warnings.append(f"mesh '{name}': Blender's mesh validation changed it ({len(F)} faces, {len(me.polygons)} "
                        f"kept)")
    return me


def _bone_tail(bone_length: float) -> np.ndarray:
    """Blender parents an object to a bone's tail: the bone frame -> the parenting frame."""
    X = np.eye(4)
    X[1, 3] = bone_length
    return X


def read_mesh(path: str) -> tuple[np.ndarray, np.ndarray]:
    """A bone mesh (metres): .vtp by musclerig.vtp, the other formats by the native readers."""
    if path.lower().endswith(".vtp"):
        return vtp.read_vtp(path)
    V, F = native.native.read_mesh(path)
    return np.asarray(V, dtype=np.float64), np.asarray(F, dtype=np.int32)


# ---- the armature ------------------------------------------------------------------------------------

def _bone_lengths(model: osim.OsimModel, frames: dict) -> dict:
    out = {}
    for body in model.bodies[1:]:
        child = next((b for b in model.bodies[1:] if model.joints[b].parent_body == body), None)
        length = BONE_DEFAULT
        if child is not None:
            length = float(np.linalg.norm(frames[child][:3, 3] - frames[body][:3, 3]))
        out[body] = max(length, BONE_MIN) if length > 0 else BONE_DEFAULT
    return out


def needs_ground_bone(model: osim.OsimModel) -> bool:
    """Whether a muscle's path point or wrap surface is fixed in ground: the armature then has a
    bone 'ground' at its origin that the coordinates never move."""
    return any(p.body == "ground" for m in model.muscles for p in m.points) or \
        any(model.wrap_objects[pw.object].body == "ground" for m in model.muscles for pw in m.wraps)


def _armature(context, model: osim.OsimModel, frames: dict, u: float, coll) -> bpy.types.Object:
    data = bpy.data.armatures.new(model.name)
    arm = bpy.data.objects.new(model.name, data)
    coll.objects.link(arm)
    arm.rotation_euler = (math.pi / 2, 0.0, 0.0)   # OpenSim's Y up -> Blender's Z up
    arm.show_in_front = True
    lengths = _bone_lengths(model, frames)
    view_layer = context.view_layer
    previous = view_layer.objects.active
    if previous is not None and previous.mode != "OBJECT":
        bpy.ops.object.mode_set(mode="OBJECT")
    view_layer.objects.active = arm
    bpy.ops.object.mode_set(mode="EDIT")  # edit bones exist only in Edit Mode
    try:
        for body in model.bodies[1:]:
            eb = data.edit_bones.new(body)
            eb.head = (0.0, 0.0, 0.0)
            eb.tail = (0.0, lengths[body] * u, 0.0)
            X = np.array(frames[body], dtype=np.float64)
            X[:3, 3] *= u
            eb.matrix = Matrix(X.tolist())   # keeps the length: head at the origin, Y along the body's Y
        for body in model.bodies[1:]:
            parent = model.joints[body].parent_body
            if parent != "ground":
                data.edit_bones[body].parent = data.edit_bones[parent]
                data.edit_bones[body].use_connect = False
        if needs_ground_bone(model):  # path points or wrap surfaces fixed in ground ride on it
            eb = data.edit_bones.new("ground")
            eb.head, eb.tail = (0.0, 0.0, 0.0), (0.0, 0.1 * u, 0.0)
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")
    for pb in arm.pose.bones:
        pb.rotation_mode = "QUATERNION"
    return arm


def _store_model(arm, model: osim.OsimModel, path: str, u: float) -> None:
    s = arm.musclerig_osim
    try:
        s.source = bpy.path.relpath(path) if bpy.data.filepath else path
    except ValueError:  # another drive (Windows): keep it absolute
        s.source = path
    s.model_name = model.name
    s.units_per_metre = u
    with osim_rig.quiet():
        for c in model.coordinates.values():
            item = s.coordinates.add()
            item.name = c.name
            item.joint = c.joint
            item.default = c.default
            item.value = c.default
            item.range_min, item.range_max = float(c.range[0]), float(c.range[1])
            item.motion = c.motion.upper() if c.motion.upper() in ("ROTATIONAL", "TRANSLATIONAL", "COUPLED") \
                else "ROTATIONAL"
            item.locked = bool(c.locked)
        for note in model.unsupported:
            s.unsupported.add().name = note


# ---- bone meshes ---------------------------------------------------------------------------------

def _bone_meshes(model: osim.OsimModel, path: str, arm, frames: dict, u: float, coll, warnings: list,
                 ground_meshes: list | None = None, folders=None) -> list:
    model_dir = os.path.dirname(os.path.abspath(path))
    if folders is None:
        from ..ui import preferences
        folders = preferences.geometry_folders()
    bone_mat = _material("OpenSim Bone", (0.85, 0.80, 0.68))
    made = []
    for body, items in model.meshes.items():
        for item in items:
            file, scale = item[0], np.asarray(item[1], dtype=np.float64)
            X_BG = np.asarray(item[2], dtype=np.float64) if len(item) > 2 else np.eye(4)
            try:
                found = osim.find_geometry(model_dir, file, folders)
            except file_refs.OutsideModelFolder as exc:
                warnings.append(f"{path}: body '{body}': {exc}; the body is imported without it")
                continue
            if not found:
                warnings.append(f"{path}: body '{body}': mesh file '{file}' is missing (looked beside the model, in "
                                f"its Geometry folder and in the add-on preferences' geometry folders"
                                f"{': ' + ', '.join(folders) if folders else ' (none set)'}); the body is imported "
                                "without it")
                continue
            try:
                V, F = read_mesh(found)
            except (vtp.VtpError, OSError, ValueError, native.native.MuscleRigError) as exc:
                warnings.append(f"{path}: body '{body}': mesh file '{file}' could not be read ({exc}); the body is "
                                f"imported without it")
                continue
            if not len(V) or not len(F):
                warnings.append(f"{path}: body '{body}': mesh file '{file}' has no triangles; left out")
                continue
            V = (np.asarray(V, dtype=np.float64) * scale) @ X_BG[:3, :3].T + X_BG[:3, 3]
            name = os.path.splitext(os.path.basename(file))[0]
            try:
                me = _mesh(name, V * u, F, warnings)
            except ValueError as exc:
                warnings.append(f"{path}: body '{body}': mesh file '{file}' could not be built ({exc}); the body is "
                                f"imported without it")
                continue
            obj = bpy.data.objects.new(name, me)
            obj.data.materials.append(bone_mat)
            obj.data.shade_smooth()
            coll.objects.link(obj)
            obj.parent = arm
            if body == "ground" or body not in arm.data.bones:
                obj.matrix_basis = Matrix.Identity(4)  # the armature's space is ground
            else:
                obj.parent_type = "BONE"
                obj.parent_bone = body
                # The parenting frame is the bone's tail; at rest the bone is the body's frame.
                obj.matrix_parent_inverse = Matrix.Identity(4)
                obj.matrix_basis = Matrix(np.linalg.inv(_bone_tail(arm.data.bones[body].length)).tolist())
            obj["musclerig_osim_body"] = body
            # A body's bone keeps the bellies out (muscle/contact.py); ground's meshes (a floor) do not.
            obj.musclerig_collider.enabled = body != "ground"
            made.append(obj)
            if body != "ground" and body in frames and ground_meshes is not None:
                X = np.asarray(frames[body], dtype=np.float64)  # at the default pose, in ground (metres)
                VG = np.ascontiguousarray(V @ X[:3, :3].T + X[:3, 3])
                FG = native.native.check_mesh(VG, np.asarray(F, dtype=np.int32), name)  # as the object's mesh
                ground_meshes.append((name, VG, np.ascontiguousarray(FG, dtype=np.int32), body, V))
    return made


# ---- muscles -------------------------------------------------------------------------------------

def _polyline_at(P: np.ndarray, s: float) -> np.ndarray:
    """The point at arclength s along the polyline P [k, 3] (clamped to its ends)."""
    seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
    acc = np.concatenate([[0.0], np.cumsum(seg)])
    for i in range(len(seg)):
        if seg[i] > 0.0 and s <= acc[i + 1]:
            return P[i] + max(s - acc[i], 0.0) / seg[i] * (P[i + 1] - P[i])
    return P[-1].copy()


def belly_design(muscle: osim.Muscle, path_length: float, specific_tension_mpa: float) -> dict:
    """The muscle's shape from its physiology (metres): tendons, rest volume (m^3)."""
    sigma = specific_tension_mpa * 1e6  # N/m^2
    volume = muscle.max_isometric_force / sigma * muscle.optimal_fiber_length if sigma > 0 else 0.0
    tendon = max(muscle.tendon_slack_length, 0.0)
    note = ""
    if path_length - tendon < MIN_BELLY * path_length:  # the tendons would leave (almost) no belly
        tendon = (1.0 - MIN_BELLY) * path_length
        note = (f"its tendon slack length ({1000 * muscle.tendon_slack_length:.1f} mm) leaves too little belly on its "
                f"{1000 * path_length:.1f} mm path at the default pose: tendons shortened to "
                f"{1000 * tendon:.1f} mm")
    # A pennate muscle's fleshy belly runs along its tendon's aponeurosis: where the volume on the
    # fibre part alone would make the belly wider than SLENDER x its length, the belly is lengthened
    # into the tendon (the same volume, at that slenderness, within the path).
    c = 0.5 * (path_length - tendon)
    if volume > 0 and c > 0 and math.sqrt(3 * volume / (4 * math.pi * c)) > SLENDER * c:
        c_slender = (3 * volume / (4 * math.pi * SLENDER ** 2)) ** (1 / 3)
        c = min(c_slender, 0.5 * (1.0 - MIN_TENDON) * path_length)
        tendon = max(path_length - 2 * c, 0.0)
    return {"tendon_origin": tendon / 2, "tendon_insertion": tendon / 2, "volume": volume, "note": note}


# ---- bellies along their paths, clear of the bones ------------------------------------------------------
# A belly is a tube swept along the muscle's path between its tendons' ends, with sections in planes
# across the belly's chord (the straight line between those ends) and each section's outline a
# radius per direction about the chord. That is the shape the resampler reads exactly (runtime.build:
# slices across the chord, rays from it, the outermost hit; the chord must stay inside), and the
# muscle lays it along its bent rest spine. Each section is a circle whose centre follows the path
# off the chord (as far as MAX_OFFSET of its radius, so the chord stays inside), its radius an
# ellipsoid's profile; then every section is cut back where a bone vertex of the default pose would
# lie within BONE_CLEARANCE of the surface, and the whole widened until it holds the muscle's volume.

TUBE_RINGS, TUBE_SEGMENTS = 20, 24
BONE_CLEARANCE = 0.003     # m: the least a bone vertex lies outside a belly at rest
MAX_OFFSET = 0.6          # a section's centre strays at most this part of its radius from the chord
MIN_SECTION = 0.0005      # m: the least radius a section keeps where a bone crosses its chord
MAX_WIDEN = 4.0           # a belly cut back by bones is widened elsewhere at most this much
POSE_REACH = 0.4          # the sampled poses: this part of the way from each coordinate's default to its ends
CONTACT_THICKNESS_MM = 1.0  # the bellies' contact thickness with the bones at import (0: no contact)
TENDON_SPLITS = (0.5, 0.35, 0.65, 0.2, 0.8, 0.0, 1.0)  # the origin's part of the tendon slack, tried in turn


class Bones:
    """The model's bone meshes in ground at the default pose (metres): their vertices, which the
    bellies keep clear of, and native colliders (mm) to measure a belly's vertices against."""

    def __init__(self, meshes: list):
        self.names = [n for n, *_ in meshes]
        self.points = np.concatenate([V for _, V, *_ in meshes]) if meshes else np.zeros((0, 3))
        self.boxes = [(V.min(0), V.max(0)) for _, V, *_ in meshes]
        self.local = [(body, VB) for _, _, _, body, VB in meshes]  # each mesh's body and its vertices there
        self.poses = []  # (coordinate values, body frames, [(a mesh's vertices in ground, their box)]) per pose
        self.colliders = []
        for name, V, F, *_ in meshes:
            try:
                self.colliders.append(native.native.RigidCollider(np.ascontiguousarray(V * 1000.0), F, name))
            except native.native.MuscleRigError:
                self.colliders.append(None)

    def sample_poses(self, model: osim.OsimModel, reach: float = None) -> None:
        """The poses a belly is also kept clear of the bones at: each coordinate that moves one body
        against another (not the root's free joint, not locked, not coupled) moved `reach` of the way
        from its default to each end of its range, one at a time."""
        reach = POSE_REACH if reach is None else reach
        for c in model.coordinates.values():
            parent = next((j.parent_body for j in model.joints.values() if j.name == c.joint), "ground")
            if c.locked or c.motion.upper() == "COUPLED" or parent == "ground":
                continue
            for end in c.range:
                q = dict(model.default_values())
                q[c.name] = c.default + reach * (float(end) - c.default)
                q = osim.resolve(model, q)
                frames = osim.body_frames(model, q)
                pts = [VB @ frames[body][:3, :3].T + frames[body][:3, 3] for body, VB in self.local]
                self.poses.append((q, frames, [(P, P.min(0), P.max(0)) for P in pts]))

    def depths(self, P: np.ndarray) -> np.ndarray:
        """Per point (metres) the most it lies inside a bone or within BONE_CLEARANCE of one
        (metres; <= 0 clear): the clearance less its signed distance to the nearest bone."""
        out = np.full(len(P), -np.inf)
        lo, hi = P.min(0) - BONE_CLEARANCE, P.max(0) + BONE_CLEARANCE
        for c, (blo, bhi) in zip(self.colliders, self.boxes):
            if c is None or np.any(bhi < lo) or np.any(blo > hi):
                continue
            _, _, d = c.closest_points(np.ascontiguousarray(P * 1000.0))  # signed (pseudonormals): < 0 inside
            out = np.maximum(out, BONE_CLEARANCE - d / 1000.0)
        return out


def _polyline_between(P: np.ndarray, s0: float, s1: float) -> np.ndarray:
    """The part of the polyline P between arclengths s0 < s1: its two ends and the corners between."""
    seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
    acc = np.concatenate([[0.0], np.cumsum(seg)])
    inner = [P[i] for i in range(len(P)) if s0 < acc[i] < s1]
    return np.array([_polyline_at(P, s0)] + inner + [_polyline_at(P, s1)])


def _tube_faces(rings: int, segments: int) -> np.ndarray:
    """A closed tube's triangles, outward: apex 0, ring i's vertex j at 1 + i*segments + j, apex last."""
    def node(i, j):
        return 1 + i * segments + j % segments
    last = 1 + rings * segments
    F = [(0, node(0, j + 1), node(0, j)) for j in range(segments)]
    for i in range(rings - 1):
        for j in range(segments):
            F.append((node(i, j), node(i, j + 1), node(i + 1, j + 1)))
            F.append((node(i, j), node(i + 1, j + 1), node(i + 1, j)))
    F += [(last, node(rings - 1, j), node(rings - 1, j + 1)) for j in range(segments)]
    return np.array(F, dtype=np.int32)


def _volume(V: np.ndarray, F: np.ndarray) -> float:
    a, b, c = V[F[:, 0]].T, V[F[:, 1]].T, V[F[:, 2]].T
    return float((a[0] * (b[1] * c[2] - b[2] * c[1]) + a[1] * (b[2] * c[0] - b[0] * c[2])
                  + a[2] * (b[0] * c[1] - b[1] * c[0])).sum() / 6.0)


def belly_tube(P: np.ndarray, volume: float, bones: Bones | None, rings: int = TUBE_RINGS,
               segments: int = TUBE_SEGMENTS, extra: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, dict]:
    """The belly along the path P [k, 3] (metres; P[0] and P[-1] the tendons' ends) holding
    `volume` (m^3), clear of the bones' vertices: (V [2 + rings*segments, 3], F, info). info:
    `held` (m^3), `blocked` (bone vertices within MIN_SECTION + BONE_CLEARANCE of the chord, which
    no section can clear), `capped` (bone vertices the sections were cut back for), `inside` (the
    belly's vertices still inside a bone), `near` (those within the clearance of one). `extra`: more
    points [k, 3] to keep clear of, such as the bones' vertices at other poses carried into the
    belly's frame at rest (_posed_bone_points)."""
    a, b = P[0], P[-1]
    L = float(np.linalg.norm(b - a))
    u = (b - a) / L
    e1, e2 = _basis(u)
    t = np.arange(1, rings + 1) / (rings + 1)
    seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
    total = float(seg.sum())
    on_path = np.array([_polyline_at(P, x * total) for x in t])
    dev = (on_path - a) - np.outer((on_path - a) @ u, u)          # the path off the chord, per ring
    r0 = math.sqrt(3.0 * volume / (4.0 * math.pi * (L / 2))) if volume > 0 else 0.1 * L
    w = np.sqrt(np.clip(1.0 - (2.0 * t - 1.0) ** 2, 0.0, 1.0))    # an ellipsoid's profile
    off = np.linalg.norm(dev, axis=1)
    keep = np.minimum(1.0, MAX_OFFSET * r0 * w / np.maximum(off, 1e-12))
    o = np.stack([dev @ e1, dev @ e2], axis=1) * keep[:, None]  # each section's centre about the chord
    th = 2.0 * math.pi * np.arange(segments) / segments
    dirs = np.stack([np.cos(th), np.sin(th)], axis=1)
    oe = o @ dirs.T                                               # [rings, segments]
    oo = (o ** 2).sum(1)[:, None]

    def radial(scale):
        return oe + np.sqrt(np.maximum((scale * r0 * w[:, None]) ** 2 - oo + oe ** 2, 0.0))

    caps = np.full((rings, segments), np.inf)
    info = {"blocked": 0, "capped": 0}
    if bones is not None and len(bones.points):
        reach = (MAX_WIDEN + MAX_OFFSET) * r0 + BONE_CLEARANCE
        lo, hi = np.minimum(a, b) - reach, np.maximum(a, b) + reach
        cand = bones.points if extra is None or not len(extra) else np.concatenate([bones.points, extra])
        Q = cand[np.all((cand > lo) & (cand < hi), axis=1)]
        x = Q - a
        along = x @ u
        tq = along / L
        perp = x - np.outer(along, u)
        rho = np.linalg.norm(perp, axis=1)
        sel = (tq > 0) & (tq < 1) & (rho < reach)
        tq, rho, perp = tq[sel], rho[sel], perp[sel]
        ang = np.mod(np.arctan2(perp @ e2, perp @ e1), 2 * math.pi)
        cap = rho - BONE_CLEARANCE
        info["blocked"] = int((cap < MIN_SECTION).sum())
        f = tq * (rings + 1) - 1.0
        i0 = np.floor(f).astype(int)
        # Between an apex and its ring the surface is a cone: the ring may be wider by 1 / its share.
        near_end = np.where(i0 < 0, tq / t[0], np.where(i0 >= rings - 1, (1 - tq) / (1 - t[-1]), 1.0))
        cap = np.maximum(cap / np.maximum(near_end, 1e-6), MIN_SECTION)
        g = ang / (2 * math.pi) * segments
        j0 = np.floor(g).astype(int) % segments
        for ii in (np.clip(i0, 0, rings - 1), np.clip(i0 + 1, 0, rings - 1)):
            for jj in (j0, (j0 + 1) % segments):
                np.minimum.at(caps, (ii, jj), cap)
        info["capped"] = int(len(cap))
    F = _tube_faces(rings, segments)
    ring_dirs = dirs[:, 0:1] * e1 + dirs[:, 1:2] * e2              # [segments, 3]
    centres = a + np.outer(t * L, u)

    def mesh(scale, caps):
        R = np.minimum(radial(scale), caps)
        ringV = centres[:, None, :] + R[:, :, None] * ring_dirs[None, :, :]
        return np.concatenate([a[None], ringV.reshape(-1, 3), b[None]])

    def fit(caps):
        if volume <= 0:
            return 1.0
        lo_s, hi_s = 0.2, MAX_WIDEN
        if _volume(mesh(hi_s, caps), F) < volume:
            return hi_s
        for _ in range(22):
            mid = 0.5 * (lo_s + hi_s)
            lo_s, hi_s = (mid, hi_s) if _volume(mesh(mid, caps), F) < volume else (lo_s, mid)
        return hi_s

    scale = fit(caps)
    V = mesh(scale, caps)
    inside = near = 0
    if bones is not None:
        # Bone faces may still cut the belly between bone vertices: its own vertices are cut back
        # along their rays by how far they are inside (or within the clearance), a few times.
        for _ in range(4):
            depth = bones.depths(V[1:-1]).reshape(rings, segments)
            bad = depth > 0
            if not bad.any():
                break
            R = np.minimum(radial(scale), caps)
            caps = np.where(bad, np.maximum(R - 1.5 * depth, MIN_SECTION), caps)
            scale = fit(caps)
            V = mesh(scale, caps)
        depth = bones.depths(V[1:-1])
        inside, near = int((depth > BONE_CLEARANCE).sum()), int((depth > 0).sum())
    info.update(held=_volume(V, F), scale=scale, inside=inside, near=near)
    return V, F, info


def _turn(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The least rotation taking unit u onto unit v."""
    w, c = np.cross(u, v), float(u @ v)
    if c < -1.0 + 1e-9:
        e, _ = _basis(u)
        return 2.0 * np.outer(e, e) - np.eye(3)
    K = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    return np.eye(3) + K + K @ K / (1.0 + c)


def _posed_bone_points(model, m, bones: Bones, s0: float, s1: float, a0: np.ndarray, b0: np.ndarray,
                       reach: float) -> np.ndarray | None:
    """The bones' vertices at each of `bones.poses`, carried into the belly's frame at rest as the
    muscle carries its shape (muscle.cpp: its chord turned the least way onto the rest chord,
    stretched along it, thickened by sqrt(rest / posed length)): a belly clear of these is clear
    of the bones at those poses too, to the extent its shape follows its chord. s0 and s1: the
    tendons (metres along the path) at the origin and insertion."""
    if bones is None or not bones.poses:
        return None
    L0 = float(np.linalg.norm(b0 - a0))
    u0 = (b0 - a0) / L0
    out = []
    for q, frames, pts in bones.poses:
        if m.wraps:
            g = osim_rig.slot_polyline(model, m, frames, q)
        else:
            g = np.array([frames[b][:3, :3] @ loc + frames[b][:3, 3]
                          for b, loc, _ in osim_rig.point_places(model, m, frames, q)])
        length = float(np.linalg.norm(np.diff(g, axis=0), axis=1).sum())
        if length - s0 - s1 <= 1e-6:
            continue
        a, b = _polyline_at(g, s0), _polyline_at(g, length - s1)
        L = float(np.linalg.norm(b - a))
        if L <= 1e-6:
            continue
        u = (b - a) / L
        rho = min(10.0, math.sqrt(L0 / L))
        r = reach * rho
        lo, hi = np.minimum(a, b) - r, np.maximum(a, b) + r
        Q = [P[np.all((P > lo) & (P < hi), axis=1)] for P, plo, phi in pts if np.all(phi > lo) and np.all(plo < hi)]
        Q = np.concatenate(Q) if Q else np.zeros((0, 3))
        if not len(Q):
            continue
        x = Q - a
        along = x @ u
        perp = x - np.outer(along, u)
        out.append(a0 + np.outer(along * (L0 / L), u0) + (perp @ _turn(u, u0).T) / rho)
    return np.concatenate(out) if out else None


def _basis(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    k = int(np.argmin(np.abs(u)))
    w = np.zeros(3)
    w[k] = 1.0
    e1 = w - (w @ u) * u
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(u, e1)


def _wrap_surfaces(model: osim.OsimModel, arm, frames: dict, u: float, coll) -> list:
    """Each wrap object a muscle uses, as a wireframe mesh on its body's bone (not rendered)."""
    import bmesh
    used = {pw.object for m in model.muscles for pw in m.wraps}
    made = []
    for name in sorted(used):
        w = model.wrap_objects[name]
        if w.body not in arm.data.bones:
            continue
        bm = bmesh.new()
        if w.kind in ("WrapSphere", "WrapEllipsoid"):
            bmesh.ops.create_uvsphere(bm, u_segments=24, v_segments=12, radius=1.0)
            scale = (w.radius,) * 3 if w.kind == "WrapSphere" else tuple(w.dimensions)
            for v in bm.verts:
                v.co = Vector((v.co.x * scale[0], v.co.y * scale[1], v.co.z * scale[2]))
        elif w.kind == "WrapCylinder":
            bmesh.ops.create_cone(bm, cap_ends=True, segments=24, radius1=w.radius, radius2=w.radius,
                                  depth=w.length)
        else:  # torus: the ring of the outer radius, the tube of the inner
            ring, tube = 32, 12
            verts = [bm.verts.new((math.cos(a) * (w.outer_radius + w.inner_radius * math.cos(b)),
                                   math.sin(a) * (w.outer_radius + w.inner_radius * math.cos(b)),
                                   w.inner_radius * math.sin(b)))
                     for a in np.linspace(0, 2 * math.pi, ring, endpoint=False)
                     for b in np.linspace(0, 2 * math.pi, tube, endpoint=False)]
            for i in range(ring):
                for j in range(tube):
                    bm.faces.new([verts[i * tube + j], verts[((i + 1) % ring) * tube + j],
                                  verts[((i + 1) % ring) * tube + (j + 1) % tube], verts[i * tube + (j + 1) % tube]])
        for v in bm.verts:
            v.co = Vector((w.X[:3, :3] @ np.array(v.co) + w.X[:3, 3]).tolist()) * u  # in the body frame
        me = bpy.data.meshes.new(name)
        bm.to_mesh(me)
        bm.free()
        obj = bpy.data.objects.new(name, me)
        coll.objects.link(obj)
        obj.parent, obj.parent_type, obj.parent_bone = arm, "BONE", w.body  # as the bone meshes
        obj.matrix_parent_inverse = Matrix.Identity(4)
        obj.matrix_basis = Matrix(np.linalg.inv(_bone_tail(arm.data.bones[w.body].length)).tolist())
        obj.display_type = "WIRE"
        obj.hide_render = True
        obj["musclerig_osim_wrap"] = w.kind
        made.append(obj)
    return made


def _markers(model: osim.OsimModel, arm, u: float, coll) -> list:
    """The model's markers as plain-axes empties on their bodies' bones (ground's on the armature,
    whose space is ground), placed as the bone meshes are: they move with the pose, as OpenSim's
    markers move with their bodies. Each keeps its OpenSim name and body."""
    made = []
    for mk in model.markers:
        obj = bpy.data.objects.new(mk.name, None)
        obj.empty_display_type = "PLAIN_AXES"
        obj.empty_display_size = 0.01 * u
        coll.objects.link(obj)
        obj.parent = arm
        X = np.eye(4)
        X[:3, 3] = np.asarray(mk.location, dtype=np.float64) * u
        if mk.body == "ground" or mk.body not in arm.data.bones:
            obj.matrix_basis = Matrix(X.tolist())
        else:
            obj.parent_type = "BONE"
            obj.parent_bone = mk.body
            obj.matrix_parent_inverse = Matrix.Identity(4)
            obj.matrix_basis = Matrix((np.linalg.inv(_bone_tail(arm.data.bones[mk.body].length)) @ X).tolist())
        obj.hide_render = True
        obj["musclerig_osim_marker"] = mk.body
        made.append(obj)
    return made


def _place_point(context, name: str, arm, body: str, world: Vector, coll):
    empty = binding.point_empty(context, name, arm, body, world, posed=True)
    _relink(empty, coll)
    return empty


def _muscles(context, model, arm, frames, q, u, mm, specific_tension, coll_muscles, coll_points, warnings,
             bones: Bones | None = None, contact_thickness: float = CONTACT_THICKNESS_MM, notes=None) -> list:
    notes = [] if notes is None else notes
    muscle_mat = _material(MUSCLE_MATERIAL, (0.62, 0.12, 0.10))
    mw = np.array(arm.matrix_world, dtype=np.float64)
    made = []
    for m in model.muscles:
        places = osim_rig.point_places(model, m, frames, q)
        if any(body not in arm.data.bones for body, _, _ in places):
            warnings.append(f"muscle '{m.name}': a path point is on a body the armature has no bone for; not "
                            "imported")
            continue
        if m.wraps:
            # A wrapping path: the line's points between its ends are slots the stage fills with the
            # path's polyline each frame (tangent points and the surface path between them).
            ground = osim_rig.slot_polyline(model, m, frames, q)
            origins = [frames[p.body][:3, 3] for p in m.points]
            places = [places[0]] + [(m.points[int(np.argmin([np.linalg.norm(g - o) for o in origins]))].body,
                                     None, True) for g in ground[1:-1]] + [places[-1]]
        else:
            ground = np.array([frames[b][:3, :3] @ loc + frames[b][:3, 3] for b, loc, _ in places])  # metres
        length = float(np.linalg.norm(np.diff(ground, axis=0), axis=1).sum())  # inactive points add nothing
        if length <= 1e-6:
            warnings.append(f"muscle '{m.name}': its path has no length at the default pose; not imported")
            continue
        design = belly_design(m, length, specific_tension)
        if design["note"]:
            warnings.append(f"muscle '{m.name}': {design['note']}")
        tendon = design["tendon_origin"] + design["tendon_insertion"]
        best = None
        for split in TENDON_SPLITS:  # the tendon's place along the path: half and half unless a bone is in the way
            s0 = split * tendon
            P = _polyline_between(ground, s0, length - (tendon - s0))
            if float(np.linalg.norm(P[-1] - P[0])) <= 1e-6:
                continue
            r0 = math.sqrt(3.0 * design["volume"] / (2.0 * math.pi * float(np.linalg.norm(P[-1] - P[0]))))
            extra = _posed_bone_points(model, m, bones, s0, tendon - s0, P[0], P[-1],
                                       (MAX_WIDEN + MAX_OFFSET) * r0 + BONE_CLEARANCE)
            V, F, info = belly_tube(P, design["volume"], bones, extra=extra)
            score = (info["blocked"] > 0, info["inside"] > 0, -min(info["held"] / max(design["volume"], 1e-12), 1.0))
            if best is None or score < best[0]:
                best = (score, s0, P, V, F, info)
            if not info["blocked"]:
                break
        if best is None:
            warnings.append(f"muscle '{m.name}': its belly has no length at the default pose; not imported")
            continue
        _, s0, P, V, F, info = best
        design["tendon_origin"], design["tendon_insertion"] = s0, tendon - s0
        if info["blocked"] or info["inside"]:
            notes.append(f"{m.name}: {info['blocked']} bone vertices on its chord, {info['inside']} of its vertices "
                         f"in a bone, {info['near']} within {1000 * BONE_CLEARANCE:g} mm of one")
        if design["volume"] > 0 and info["held"] < 0.99 * design["volume"]:
            notes.append(f"{m.name}: holds {info['held'] * 1e6:.1f} of {design['volume'] * 1e6:.1f} cm^3 between "
                         f"its bones")
        world = [Vector((mw[:3, :3] @ (p * u) + mw[:3, 3]).tolist()) for p in ground]
        verts = (V * u) @ mw[:3, :3].T + mw[:3, 3]
        obj = bpy.data.objects.new(m.name, _mesh(m.name, verts, F, warnings))
        obj.data.materials.append(muscle_mat)
        obj.data.shade_smooth()
        coll_muscles.objects.link(obj)
        try:
            binding.make_muscle(context, obj, arm, places[0][0], places[-1][0], world[0], world[-1], posed=True)
        except MuscleError as err:
            warnings.append(f"muscle '{m.name}': {err}; not imported")
            bpy.data.objects.remove(obj)
            continue
        s = obj.musclerig_muscle
        line = s.lines[0]
        for p in line.points:
            _relink(p.target, coll_points)
        for k in range(1, len(places) - 1):  # control points, in path order, before the insertion
            p = line.points.add()
            p.target = _place_point(context, f"{obj.name}.control{k}", arm, places[k][0], world[k], coll_points)
            runtime.keep_rest_place(p, world[k], mm)
            line.points.move(len(line.points) - 1, len(line.points) - 2)
        line.tendon_origin = design["tendon_origin"] * u
        line.tendon_insertion = design["tendon_insertion"] * u
        s.mode = "QUASI_STATIC"
        # Kept off the bones (their meshes are colliders); not off each other: many bellies overlap
        # deeply at rest, and muscle-against-muscle contact among them costs seconds a frame.
        s.collide_muscles = False
        s.contact_thickness = contact_thickness / mm if bones is not None else 0.0
        obj["musclerig_osim_muscle"] = m.name
        obj["musclerig_osim_volume_cm3"] = design["volume"] * 1e6
        runtime.params_changed(obj)
        items = arm.musclerig_osim.moved_points
        if m.wraps:
            for k in range(1, len(places) - 1):  # every slot, by its place in the polyline (negative)
                item = items.add()
                item.muscle, item.index, item.target = m.name, -k, line.points[k].target
        for k, p in enumerate(m.points if not m.wraps else ()):
            if p.moving is not None or p.condition is not None:
                item = items.add()
                item.muscle, item.index, item.target = m.name, k, line.points[k].target
        made.append(obj)
    return made


# ---- the model --------------------------------------------------------------------------------------

def import_model(context, path: str, specific_tension: float = SPECIFIC_TENSION_MPA, meshes: bool = True,
                 muscles: bool = True, timings: dict | None = None, contact_thickness: float = CONTACT_THICKNESS_MM,
                 belly_notes: list | None = None, geometry_folders=None):
    """Builds the OpenSim model in the scene: (armature, warnings). Raises OsimImportError naming
    the file (and line) when the model cannot be read. `specific_tension` in MPa;
    `contact_thickness` in mm: the bellies' Contact Thickness against the bone meshes (0: off;
    muscle-against-muscle contact is always off for them). With meshes, the bellies are built clear
    of the bones at the default pose; what could not be cleared is listed in `belly_notes`.
    `geometry_folders`: searched for mesh files after the model's folder and its Geometry folder
    (None: the add-on preferences' folders)."""
    t0 = time.perf_counter()
    path = os.path.abspath(path)
    try:
        model = osim.read_model(path)
    except osim.OsimError as exc:
        raise OsimImportError(str(exc)) from None
    if specific_tension <= 0:
        raise OsimImportError(f"the specific tension must be positive (got {specific_tension:g} MPa)")
    osim_rig.remember(path, model)
    warnings = [f"{os.path.basename(path)}: not imported: {note}" for note in model.unsupported]
    scene = context.scene
    mm = units.mm_per_unit(scene)
    u = 1000.0 / mm                                   # scene units per metre
    q = osim.resolve(model)
    frames = osim.body_frames(model, q)
    t1 = time.perf_counter()
    coll = _collection(context.collection, model.name)
    arm = _armature(context, model, frames, u, coll)
    _store_model(arm, model, path, u)
    context.view_layer.update()                       # the pose exists: children can be placed on bones
    t2 = time.perf_counter()
    if contact_thickness < 0:
        raise OsimImportError(f"the contact thickness cannot be negative (got {contact_thickness:g} mm)")
    ground_meshes = []
    if meshes and model.meshes:
        _bone_meshes(model, path, arm, frames, u, _collection(coll, f"{model.name} Bones"), warnings, ground_meshes,
                     geometry_folders)
    bones = Bones(ground_meshes) if ground_meshes else None
    if bones is not None and muscles:
        bones.sample_poses(model)
    t3 = time.perf_counter()
    if muscles and model.muscles:
        coll_m = _collection(coll, f"{model.name} Muscles")
        coll_p = _collection(coll, f"{model.name} Path Points")
        _muscles(context, model, arm, frames, q, u, mm, specific_tension, coll_m, coll_p, warnings, bones,
                 contact_thickness, belly_notes)
        _wrap_surfaces(model, arm, frames, u, _collection(coll, f"{model.name} Wrap Surfaces"))
        coll_p.hide_render = True
    if model.markers:
        _markers(model, arm, u, _collection(coll, f"{model.name} Markers"))
    t4 = time.perf_counter()
    arm.musclerig_osim.is_model = True
    osim_rig.pose(arm, osim_rig.coordinate_values(arm), model=model)
    scene.render.use_lock_interface = True  # renders run handlers that write the pose
    for other in context.selected_objects:
        other.select_set(False)
    arm.select_set(True)
    context.view_layer.objects.active = arm
    # Once for the whole import (none per muscle or point, binding.make_muscle): the objects made
    # here are returned evaluated, their world matrices current for the caller.
    context.view_layer.update()
    if timings is not None:
        timings.update(read=t1 - t0, armature=t2 - t1, meshes=t3 - t2, muscles=t4 - t3,
                       total=time.perf_counter() - t0)
    return arm, warnings


# ---- motions --------------------------------------------------------------------------------------

def osim_armature_of(obj):
    """The OpenSim armature an object is or rides on (its parent chain, or a muscle's armature)."""
    seen = set()
    while obj is not None and obj.name not in seen:
        seen.add(obj.name)
        if obj.type == "ARMATURE" and obj.musclerig_osim.is_model:
            return obj
        if obj.type == "MESH" and obj.musclerig_muscle.armature is not None \
                and obj.musclerig_muscle.armature.musclerig_osim.is_model:
            return obj.musclerig_muscle.armature
        obj = obj.parent
    return None


def motion_keys(time_s: np.ndarray, fps: float, start: int) -> np.ndarray:
    """Each motion row's (fractional) scene frame: start + (t - t0) fps. Keys there, LINEAR, make
    every scene frame the motion interpolated in time between the rows around it: no row is dropped
    or moved to the nearest frame, whatever the motion's rate and the scene's."""
    return start + (np.asarray(time_s, dtype=np.float64) - time_s[0]) * fps


def motion_frame_range(time_s: np.ndarray, fps: float, start: int) -> tuple[int, int]:
    """The scene frames the motion covers: its first row's frame to the last whole frame within it."""
    return int(start), int(start + math.floor((time_s[-1] - time_s[0]) * fps + 1e-6))


def _key_linear(obj, data_path: str, frames: np.ndarray, values: np.ndarray, group: str, index: int = 0) -> None:
    """One F-Curve of `obj` (data_path[index]) set to LINEAR keys (frames, values), replacing the keys it had."""
    from .. import compat
    fc = compat.fcurve_ensure(obj, data_path, index, group)
    fc.keyframe_points.clear()
    fc.keyframe_points.add(len(frames))
    co = np.empty(2 * len(frames), dtype=np.float32)
    co[0::2] = frames
    co[1::2] = values
    fc.keyframe_points.foreach_set("co", co)
    fc.keyframe_points.foreach_set("interpolation", np.full(len(frames), 1, dtype=np.int32))  # LINEAR
    fc.update()


# The first time and start frame of the last motion keyed on an armature (a .trc of the same trial
# is keyed on the same clock).
MOTION_T0_PROP = "musclerig_osim_motion_t0"
MOTION_START_PROP = "musclerig_osim_motion_start"

def model_muscle_objects(arm) -> dict:
    """OpenSim muscle name -> its muscle object on this armature."""
    return {o["musclerig_osim_muscle"]: o for o in bpy.data.objects
            if o.type == "MESH" and o.get("musclerig_osim_muscle") and o.musclerig_muscle.armature == arm}


def import_motion(context, arm, path: str, start: int | None = None, set_range: bool = True):
    """Keys an OpenSim motion or states file on the model: (keyed names, warnings). Coordinates on
    the armature (degrees turned to radians as the header says; translations in metres); from a
    states file also each muscle's activation (its Activation, which the muscle stage reads every
    frame) and fibre length (a property shown in the OpenSim panel). LINEAR keys at each row's own
    time, frame = start + (time - t0) x fps (fractional), so each frame is the file interpolated in
    time. Raises OsimImportError naming the file, line and column of what it cannot use."""
    if arm is None or arm.type != "ARMATURE" or not arm.musclerig_osim.is_model:
        raise OsimImportError("choose an OpenSim armature (File > Import > OpenSim Model) to key the motion on")
    try:
        model = osim_rig.model_of(arm)
        motion = osim.read_motion(path, model)
        columns = osim.motion_columns(motion, model)
    except (osim_rig.OsimRigError, osim.OsimError) as exc:
        raise OsimImportError(str(exc)) from None
    if not len(motion.time):
        raise OsimImportError(f"{path}: the motion has no rows")
    scene = context.scene
    fps = scene.render.fps / scene.render.fps_base
    start = scene.frame_start if start is None else int(start)
    frames = motion_keys(motion.time, fps, start)
    s = arm.musclerig_osim
    name = os.path.basename(path)
    warnings = []
    if columns.unknown:
        warnings.append(f"{name}: {len(columns.unknown)} column(s) name no coordinate or muscle state of model "
                        f"'{s.model_name}' and are not keyed: {', '.join(columns.unknown)}")
    if columns.speeds:
        warnings.append(f"{name}: {len(columns.speeds)} coordinate speed column(s) are not keyed (the pose is "
                        "made from the values)")
    absent = [c.name for c in s.coordinates if c.name not in columns.coordinates and c.motion != "COUPLED"]
    if absent and (columns.coordinates or not columns.muscle_states):
        warnings.append(f"{name}: {len(absent)} coordinate(s) of model '{s.model_name}' are not in the file and "
                        f"keep their values: {', '.join(absent)}")
    coupled = [c for c in columns.coordinates if s.coordinates[s.coordinates.find(c)].motion == "COUPLED"]
    if coupled:
        warnings.append(f"coordinate(s) {', '.join(coupled)} follow their couplers; their keys are kept but the pose "
                        f"uses the coupled values")
    objects = model_muscle_objects(arm) if columns.muscle_states else {}
    states_of = {m for m, _ in columns.muscle_states}
    not_in_scene = sorted(m for m in states_of if m not in objects)
    if not_in_scene:
        warnings.append(f"{name}: states of {len(not_in_scene)} muscle(s) not in the scene (imported without "
                        f"muscles?) are not keyed: {', '.join(not_in_scene)}")
    if columns.muscle_states:
        without = sorted(m for m in objects if (m, "activation") not in columns.muscle_states)
        if without:
            warnings.append(f"{name}: {len(without)} muscle(s) have no activation in the file and keep theirs: "
                            f"{', '.join(without)}")
    design = {m.name: m for m in model.muscles}
    keyed = []
    ad = arm.animation_data_create()
    new_action = ad.action is None
    with osim_rig.quiet():
        for cname, col in columns.coordinates.items():
            k = s.coordinates.find(cname)
            _key_linear(arm, f"musclerig_osim.coordinates[{k}].value", frames, motion.values[:, col],
                        "OpenSim Coordinates")
            s.coordinates[k].value = float(motion.values[0, col])
            keyed.append(cname)
        for (muscle, state), col in columns.muscle_states.items():
            obj = objects.get(muscle)
            if obj is None:
                continue
            values = motion.values[:, col]
            if state == "activation":
                obj.musclerig_muscle.activation = float(values[0])
                _key_linear(obj, "musclerig_muscle.activation", frames, values, "OpenSim States")
            else:  # fiber_length (metres in the file) or force (N): the value and its fraction
                m = design[muscle]
                prop, fraction_prop, value, whole = (
                    (FIBER_LENGTH_PROP, FIBER_FRACTION_PROP, values * 1000.0, m.optimal_fiber_length)
                    if state == "fiber_length" else (FORCE_PROP, FORCE_FRACTION_PROP, values, m.max_isometric_force))
                fraction = values / whole if whole > 0 else np.zeros_like(values)
                for key, series in ((prop, value), (fraction_prop, fraction)):
                    obj[key] = float(series[0])
                    _key_linear(obj, f'["{key}"]', frames, series, "OpenSim States")
            keyed.append(f"{muscle}/{state}")
    shown = {state for _, state in columns.muscle_states}
    chosen = s.colour_by.lower()
    if shown and not (chosen in shown or any(has_state(o, chosen) for o in objects.values())):
        s.colour_by = next(k for k in SHOWN_STATES if k in shown).upper()  # what this file brings (update: shown)
    elif shown:
        show_state(arm, chosen)
    if new_action and ad.action is not None:  # an action the artist made keeps its name
        ad.action.name = f"{arm.name} {os.path.splitext(name)[0]}"
    # Marker files of the same trial key their times from this one (.trc and .mot share a clock).
    arm[MOTION_T0_PROP] = float(motion.time[0])
    arm[MOTION_START_PROP] = int(start)
    if set_range:
        scene.frame_start, scene.frame_end = motion_frame_range(motion.time, fps, start)
    osim_rig.pose_at(arm, scene.frame_current + scene.frame_subframe)
    return keyed, warnings


def import_markers(context, arm, path: str, start: int | None = None):
    """An experimental marker file (.trc) as animated empties beside the model's own markers (in the
    armature's space, which is OpenSim's ground), LINEAR keys at each row's time on the clock of the
    motion keyed last on the armature (else from the file's first row at `start`, default the
    scene's start frame). A marker's unseen rows are left out (its keys bridge them), said once.
    Returns (empties, warnings). Raises OsimImportError naming the file and line."""
    if arm is None or arm.type != "ARMATURE" or not arm.musclerig_osim.is_model:
        raise OsimImportError("choose an OpenSim armature (File > Import > OpenSim Model) to show the markers on")
    try:
        trc = osim.read_trc(path)
    except osim.OsimError as exc:
        raise OsimImportError(str(exc)) from None
    if not len(trc.time):
        raise OsimImportError(f"{path}: the marker file has no rows")
    scene = context.scene
    fps = scene.render.fps / scene.render.fps_base
    if start is None and MOTION_T0_PROP in arm:
        t0, first = float(arm[MOTION_T0_PROP]), int(arm[MOTION_START_PROP])
    else:
        t0, first = float(trc.time[0]), scene.frame_start if start is None else int(start)
    frames = first + (trc.time - t0) * fps
    u = arm.musclerig_osim.units_per_metre
    coll = _collection(context.collection, f"{arm.name} Experimental Markers")
    name = os.path.basename(path)
    made, gaps = [], []
    for m, marker in enumerate(trc.names):
        seen = ~np.isnan(trc.points[:, m, 0])
        obj = bpy.data.objects.new(f"{marker} ({os.path.splitext(name)[0]})", None)
        obj.empty_display_type = "SPHERE"
        obj.empty_display_size = 0.008 * u
        coll.objects.link(obj)
        obj.parent = arm
        obj.hide_render = True
        obj["musclerig_osim_trc_marker"] = marker
        made.append(obj)
        if not seen.any():
            gaps.append(f"{marker} (never seen)")
            continue
        if not seen.all():
            gaps.append(f"{marker} ({int((~seen).sum())} rows)")
        P = trc.points[seen, m] * u
        obj.location = P[0].tolist()
        for axis in range(3):
            _key_linear(obj, "location", frames[seen], P[:, axis], "Markers", axis)
    warnings = []
    if gaps:
        warnings.append(f"{name}: {len(gaps)} marker(s) not seen in some rows, their keys bridge them: "
                        f"{', '.join(gaps)}")
    return made, warnings
