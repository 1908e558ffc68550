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
  line's tendons, half at each end; the belly is an ellipsoid between the tendons whose volume is
  the muscle's physiological volume, max isometric force / specific tension x optimal fibre length.
"""

from __future__ import annotations

import math
import os
import time

import bpy
import numpy as np
from mathutils import Matrix, Vector

from musclerig import file_refs, osim, vtp

from .. import native, units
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
        mat.use_nodes = True
        bsdf = mat.node_tree.nodes.get("Principled BSDF")
        if bsdf is not None:
            bsdf.inputs["Base Color"].default_value = (*color, 1.0)
            bsdf.inputs["Roughness"].default_value = 0.6
    return mat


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


def find_mesh(model_dir: str, file: str) -> str:
    """Where OpenSim finds a geometry file: as given (absolute), beside the model, then in the
    model's Geometry folder; "" when it is nowhere. Only places the model may read from count
    (musclerig.file_refs: its folder, or one the user allowed): a mesh named elsewhere is refused
    (OutsideModelFolder) when it is found nowhere allowed."""
    candidates = [file] if os.path.isabs(file) else []
    candidates += [os.path.join(model_dir, file), os.path.join(model_dir, "Geometry", file),
                   os.path.join(model_dir, "Geometry", os.path.basename(file))]
    refused = None
    for c in candidates:
        try:
            c = file_refs.referenced(model_dir, c, "mesh file")
        except file_refs.OutsideModelFolder as exc:
            refused = refused or exc
            continue
        if os.path.isfile(c):
            return c
    if refused is not None and not os.path.isfile(os.path.join(model_dir, "Geometry", os.path.basename(file))):
        raise refused
    return ""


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

def _bone_meshes(model: osim.OsimModel, path: str, arm, frames: dict, u: float, coll, warnings: list) -> list:
    model_dir = os.path.dirname(os.path.abspath(path))
    bone_mat = _material("OpenSim Bone", (0.85, 0.80, 0.68))
    made = []
    for body, items in model.meshes.items():
        for item in items:
            file, scale = item[0], np.asarray(item[1], dtype=np.float64)
            X_BG = np.asarray(item[2], dtype=np.float64) if len(item) > 2 else np.eye(4)
            try:
                found = find_mesh(model_dir, file)
            except file_refs.OutsideModelFolder as exc:
                warnings.append(f"{path}: body '{body}': {exc}; the body is imported without it")
                continue
            if not found:
                warnings.append(f"{path}: body '{body}': mesh file '{file}' is missing (looked beside the model and in "
                                f"its Geometry folder); the body is imported without it")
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


def _place_point(context, name: str, arm, body: str, world: Vector, coll):
    empty = binding.point_empty(context, name, arm, body, world)
    _relink(empty, coll)
    return empty


def _muscles(context, model, arm, frames, q, u, mm, specific_tension, coll_muscles, coll_points, warnings) -> list:
    muscle_mat = _material("OpenSim Muscle", (0.62, 0.12, 0.10))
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
        a_end = _polyline_at(ground, design["tendon_origin"])
        b_end = _polyline_at(ground, length - design["tendon_insertion"])
        chord = float(np.linalg.norm(b_end - a_end))
        if chord <= 1e-6:
            warnings.append(f"muscle '{m.name}': its belly has no length at the default pose; not imported")
            continue
        c = chord / 2  # the ellipsoid spans the belly from tendon to tendon
        radius = math.sqrt(3.0 * design["volume"] / (4.0 * math.pi * c)) if design["volume"] > 0 else 0.1 * c
        V, F = native.native.ellipsoid(1000 * radius, 1000 * radius, 1000 * c, RINGS, SEGMENTS)  # mm
        V = np.asarray(V, dtype=np.float64)
        held = native.native.mesh_volume(V, np.asarray(F, dtype=np.int32)) * 1e-9  # m^3: a polygon holds less
        if design["volume"] > 0 and held > 0:
            V[:, :2] *= math.sqrt(design["volume"] / held)  # widened to hold the volume exactly
        world = [Vector((mw[:3, :3] @ (p * u) + mw[:3, 3]).tolist()) for p in ground]
        a_w = Vector((mw[:3, :3] @ (a_end * u) + mw[:3, 3]).tolist())
        b_w = Vector((mw[:3, :3] @ (b_end * u) + mw[:3, 3]).tolist())
        rot = np.array(Vector((0, 0, 1)).rotation_difference((b_w - a_w).normalized()).to_matrix())
        verts = (V / mm) @ rot.T + np.array((a_w + b_w) / 2)
        obj = bpy.data.objects.new(m.name, _mesh(m.name, verts, F, warnings))
        obj.data.materials.append(muscle_mat)
        obj.data.shade_smooth()
        coll_muscles.objects.link(obj)
        try:
            binding.make_muscle(context, obj, arm, places[0][0], places[-1][0], world[0], world[-1])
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
                 muscles: bool = True, timings: dict | None = None):
    """Builds the OpenSim model in the scene: (armature, warnings). Raises OsimImportError naming
    the file (and line) when the model cannot be read. `specific_tension` in MPa."""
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
    if meshes and model.meshes:
        _bone_meshes(model, path, arm, frames, u, _collection(coll, f"{model.name} Bones"), warnings)
    t3 = time.perf_counter()
    if muscles and model.muscles:
        coll_m = _collection(coll, f"{model.name} Muscles")
        coll_p = _collection(coll, f"{model.name} Path Points")
        _muscles(context, model, arm, frames, q, u, mm, specific_tension, coll_m, coll_p, warnings)
        _wrap_surfaces(model, arm, frames, u, _collection(coll, f"{model.name} Wrap Surfaces"))
        coll_p.hide_render = True
    t4 = time.perf_counter()
    arm.musclerig_osim.is_model = True
    osim_rig.pose(arm, osim_rig.coordinate_values(arm), model=model)
    scene.render.use_lock_interface = True  # renders run handlers that write the pose
    for other in context.selected_objects:
        other.select_set(False)
    arm.select_set(True)
    context.view_layer.objects.active = arm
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


def motion_frames(time_s: np.ndarray, fps: float, start: int) -> tuple[np.ndarray, np.ndarray]:
    """(scene frames, the motion row keyed at each): frame = start + round((t - t0) fps); when
    several rows fall on one frame, the row nearest that frame's time."""
    rel = (np.asarray(time_s, dtype=np.float64) - time_s[0]) * fps
    frames = start + np.round(rel).astype(np.int64)
    keep_frames, keep_rows = [], []
    for f in np.unique(frames):
        rows = np.nonzero(frames == f)[0]
        best = rows[np.argmin(np.abs(rel[rows] - (f - start)))]
        keep_frames.append(int(f))
        keep_rows.append(int(best))
    return np.array(keep_frames, dtype=np.int64), np.array(keep_rows, dtype=np.int64)


def import_motion(context, arm, path: str, start: int | None = None, set_range: bool = True):
    """Keys the armature's coordinates from an OpenSim motion: (keyed coordinate names, warnings).
    Values as the file's header says (degrees turned to radians; translations in metres), LINEAR
    keys at frame = start + round(time x fps) from the first row. Raises OsimImportError."""
    if arm is None or arm.type != "ARMATURE" or not arm.musclerig_osim.is_model:
        raise OsimImportError("choose an OpenSim armature (File > Import > OpenSim Model) to key the motion on")
    try:
        model = osim_rig.model_of(arm)
        motion = osim.read_motion(path, model)
    except (osim_rig.OsimRigError, osim.OsimError) as exc:
        raise OsimImportError(str(exc)) from None
    if not len(motion.time):
        raise OsimImportError(f"{path}: the motion has no rows")
    scene = context.scene
    fps = scene.render.fps / scene.render.fps_base
    start = scene.frame_start if start is None else int(start)
    frames, rows = motion_frames(motion.time, fps, start)
    s = arm.musclerig_osim
    warnings = []
    missing = [c for c in motion.columns if s.coordinates.find(c) < 0]
    if missing:
        warnings.append(f"{os.path.basename(path)}: {len(missing)} column(s) name no coordinate of model "
                        f"'{s.model_name}' and are not keyed: {', '.join(missing)}")
    if len(frames) < len(motion.time):
        rate = (len(motion.time) - 1) / max(motion.time[-1] - motion.time[0], 1e-12)
        warnings.append(f"{os.path.basename(path)}: {len(motion.time)} rows at about {rate:.4g} per second on a "
                        f"{fps:g} fps scene: {len(frames)} frames keyed, each with the row nearest its time (set "
                        f"the scene's frame rate to the motion's to key every row)")
    coupled = [c for c in motion.columns if s.coordinates.find(c) >= 0
               and s.coordinates[s.coordinates.find(c)].motion == "COUPLED"]
    if coupled:
        warnings.append(f"coordinate(s) {', '.join(coupled)} follow their couplers; their keys are kept but the pose "
                        f"uses the coupled values")
    keyed = []
    ad = arm.animation_data_create()
    new_action = ad.action is None
    with osim_rig.quiet():
        for col, name in enumerate(motion.columns):
            k = s.coordinates.find(name)
            if k < 0 or name in keyed:
                continue
            data_path = f"musclerig_osim.coordinates[{k}].value"
            fc = next((f for f in osim_rig.coordinate_fcurves(arm) if f.data_path == data_path), None)
            if fc is None:
                arm.keyframe_insert(data_path, frame=float(frames[0]), group="OpenSim Coordinates")
                fc = next(f for f in osim_rig.coordinate_fcurves(arm) if f.data_path == data_path)
            fc.keyframe_points.clear()
            fc.keyframe_points.add(len(frames))
            co = np.empty(2 * len(frames), dtype=np.float32)
            co[0::2] = frames
            co[1::2] = motion.values[rows, col]
            fc.keyframe_points.foreach_set("co", co)
            fc.keyframe_points.foreach_set("interpolation", np.full(len(frames), 1, dtype=np.int32))  # LINEAR
            fc.update()
            s.coordinates[k].value = float(motion.values[rows[0], col])
            keyed.append(name)
    if new_action and ad.action is not None:  # an action the artist made keeps its name
        ad.action.name = f"{arm.name} {os.path.splitext(os.path.basename(path))[0]}"
    if set_range:
        scene.frame_start, scene.frame_end = int(frames[0]), int(frames[-1])
    osim_rig.pose_at(arm, scene.frame_current + scene.frame_subframe)
    return keyed, warnings
