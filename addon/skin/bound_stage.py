"""The bound stage of the frame pipeline, after the skins: every mesh bound to muscles (bind.py)
gets its bulge shape key rewritten from the muscles as the muscle stage left them.

1. native: the binding's frame step reads each bound muscle's grid nodes from the muscle system
   (live, cached or baked alike) and gives every vertex its displacement along its rest normal;
2. write: reference shape + displacement into the shape key with one `foreach_set`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .. import native, status, units
from ..muscle import runtime as muscle_runtime
from . import params, sources


class BoundError(Exception):
    """A bound mesh that cannot run; the message names it and what to do."""


@dataclass
class BoundRuntime:
    binding: object      # musclerig_native.BulgeBinding
    structure: tuple
    scratch: np.ndarray  # float32 [n, 3]
    reference: np.ndarray  # float32 [n * 3]: the reference key as this frame reads it
    missing: list        # bound muscles that are not running now
    regrid: dict = None  # bound muscles resampled since binding: name -> (nodes now, nodes bound)
    bones: list = None   # Ride: the armature's bones whose skinning matrices the binding reads


FAT_BAKE_ID = "musclerig_fat_bake"  # the object's ID property holding its fat bake (npz bytes)

RUNTIME: dict = {}
SAID: dict = {}  # bound mesh name -> the note last printed for it (each note printed once)


def say(name: str, message: str) -> None:
    """A note on a bound mesh that does not stop it: in the panel, and printed once."""
    status.warn(name, message)
    if SAID.get(name) != message:
        SAID[name] = message
        print(f"MuscleRig: warning: {message}")


def changed(name: str | None = None) -> None:
    """A binding's settings or muscles changed: built again on the next frame."""
    if name is None:
        RUNTIME.clear()
        SAID.clear()
    else:
        RUNTIME.pop(name, None)
        status.resume(name)


def bound_objects(scene) -> list:
    return [o for o in scene.objects if o.type == "MESH" and o.musclerig_bound.enabled]


def running_muscles(obj, scene) -> dict:
    """The bound muscles running now (in the scene, on the armature, simulated): name -> handle.
    A muscle deleted or renamed since binding is not among them."""
    arm = obj.musclerig_bound.armature
    bound = obj.get("musclerig_binding", {}).get("muscles", {})
    here = {m.name for m in sources.muscles_of(scene, arm)} if arm is not None else set()
    return {n: muscle_runtime.RUNTIME[n].handle for n in sorted(bound.keys())
            if n in here and n in muscle_runtime.RUNTIME and not status.stopped(n)}


def structure(obj, scene) -> tuple:
    s = obj.musclerig_bound
    W = np.array(obj.matrix_world.to_3x3(), dtype=np.float64)
    metric = tuple(round(float(v), 9) for v in (W.T @ W).ravel())  # the push's unit factors: scale, not turns
    return (s.armature.name if s.armature else "", params.signature(s, which="bulge"),
            tuple(running_muscles(obj, scene).items()), len(obj.data.vertices), s.key_name,
            units.mm_per_unit(scene), metric, s.strength_group, s.thickness_group,
            len(obj.get(FAT_BAKE_ID) or b""))  # a fat bake made, freed or undone


def skinning_matrices(arm, mm: float, depsgraph=None, names=None) -> tuple[list, np.ndarray]:
    """(bone names, float64 [bones, 12]): each bone's skinning matrix now (pose x rest^-1, 3x4
    row-major) in the armature's space, translations in mm: what its Armature modifier applies."""
    ev = arm.evaluated_get(depsgraph) if depsgraph is not None else arm
    bones = ev.pose.bones
    n = len(bones)
    buf = np.empty(16 * n, dtype=np.float32)
    bones.foreach_get("matrix", buf)
    rest = np.empty(16 * n, dtype=np.float32)
    arm.data.bones.foreach_get("matrix_local", rest)
    P = buf.reshape(n, 4, 4).transpose(0, 2, 1).astype(np.float64)
    R = rest.reshape(n, 4, 4).transpose(0, 2, 1).astype(np.float64)
    S = P @ np.linalg.inv(R)
    all_names = [b.name for b in bones]
    if names is not None:
        index = {k: i for i, k in enumerate(all_names)}
        S = S[[index[k] for k in names]]
        all_names = list(names)
    S[:, :3, 3] *= mm
    return all_names, np.ascontiguousarray(S[:, :3, :].reshape(-1, 12))


def _weights(obj, bone_names: list) -> tuple:
    """The mesh's deform weights per vertex (CSR over bone_names, normalized as the Armature
    modifier does: over the groups that name a deforming bone)."""
    index = {n: i for i, n in enumerate(bone_names)}
    group_bone = {g.index: index.get(g.name, -1) for g in obj.vertex_groups}
    start, bone, weight = [0], [], []
    for v in obj.data.vertices:
        entries = [(group_bone.get(g.group, -1), g.weight) for g in v.groups]
        entries = [(b, w) for b, w in entries if b >= 0 and w > 0]
        total = sum(w for _, w in entries)
        for b, w in entries:
            bone.append(b)
            weight.append(w / total)
        start.append(len(bone))
    return (np.asarray(start, dtype=np.int32), np.asarray(bone, dtype=np.int32),
            np.asarray(weight, dtype=np.float64))


def painted_map(obj, group: str, what: str):
    """float64 [n]: a vertex group's weights (0 where a vertex is not in it), or None for no group.
    A group that is not on the mesh is refused by name."""
    if not group:
        return None
    vg = obj.vertex_groups.get(group)
    if vg is None:
        raise BoundError(f"bound mesh '{obj.name}': its {what} vertex group '{group}' is not on the mesh; "
                         f"paint a group of that name, or clear the {what} group in the Character Mesh panel")
    out = np.zeros(len(obj.data.vertices), dtype=np.float64)
    i = vg.index
    for v in obj.data.vertices:
        for g in v.groups:
            if g.group == i:
                out[v.index] = g.weight
                break
    return out


def fat_time(scene) -> dict:
    """The fat layer's clock: the integer frame, the chain's start (the scene's start frame) and
    the frame's length in seconds."""
    fps = scene.render.fps / (scene.render.fps_base or 1.0)
    return dict(frame=int(scene.frame_current), start=int(scene.frame_start), dt=1.0 / fps)


def load_fat_bake(obj, binding) -> None:
    """The mesh's fat bake (packed in it by Bake Fat), if any, into its binding."""
    data = obj.get(FAT_BAKE_ID)
    if not isinstance(data, bytes) or not data:
        return
    import io
    try:
        with np.load(io.BytesIO(data)) as z:
            frames, states, keys = z["frames"], z["states"], z["keys"]
    except (OSError, ValueError, KeyError) as exc:
        raise BoundError(f"bound mesh '{obj.name}': its fat bake cannot be read ({exc}); press Free Fat Bake, "
                         "then Bake Fat again") from None
    try:
        binding.set_fat_bake([int(f) for f in frames], states, keys)
    except native.native.MuscleRigError as exc:
        raise BoundError(str(exc) + " (press Free Fat Bake, then Bake Fat)") from None


def _reference(obj):
    keys = obj.data.shape_keys
    ref = keys.reference_key
    co = np.empty(3 * len(ref.data), dtype=np.float32)
    ref.data.foreach_get("co", co)
    no = np.empty(3 * len(obj.data.vertices), dtype=np.float32)
    obj.data.vertex_normals.foreach_get("vector", no)
    return co.reshape(-1, 3).astype(np.float64), no.reshape(-1, 3).astype(np.float64)


def build(obj, scene) -> BoundRuntime:
    from . import bind
    s = obj.musclerig_bound
    data = bind.stored(obj)
    if data is None:
        raise BoundError(f"bound mesh '{obj.name}': its binding data is missing; press Bind to Muscles again")
    V, Nm, nodes = data
    if len(V) != len(obj.data.vertices):
        raise BoundError(f"bound mesh '{obj.name}': it has {len(obj.data.vertices)} vertices but was bound with "
                         f"{len(V)}; press Bind to Muscles again")
    keys = obj.data.shape_keys
    if keys is None or keys.key_blocks.get(s.key_name) is None:
        raise BoundError(f"bound mesh '{obj.name}': its shape key '{s.key_name}' was removed; "
                         "press Bind to Muscles again")
    running = running_muscles(obj, scene)
    regrid = {}  # muscles resampled since binding (Slices or Points changed): their nodes are not the bound ones
    for n in list(running):
        now = muscle_runtime.RUNTIME[n].grid.node_count
        if now != len(nodes[n]):
            regrid[n] = (now, len(nodes[n]))
            del running[n]
    names = list(running)
    missing = [n for n in sorted(nodes) if n not in running and n not in regrid]
    mm = units.mm_per_unit(scene)
    basis, rest_normals = _reference(obj)
    # mm of push along the world normal -> object units along the rest normal (the object's scale).
    W = np.array(obj.matrix_world.to_3x3(), dtype=np.float64)
    stretch = np.linalg.norm(rest_normals @ W.T, axis=1)
    factors = 1.0 / (mm * np.maximum(stretch, 1e-12))
    N = native.native
    p = params.to_native(s, mm, "bulge")
    ride = {}
    bones = None
    if int(p.mode) == 1:
        stored_bones = bind.stored_bones(obj)
        arm = s.armature
        if stored_bones is None or arm is None or any(b not in arm.pose.bones for b in stored_bones[0]):
            raise BoundError(f"bound mesh '{obj.name}': it was bound before Ride mode (or its armature's bones "
                             "changed since); press Bind to Muscles again, or set Mode to 0 (Push)")
        bones, bind_bones = stored_bones
        start, bone, weight = _weights(obj, bones)
        edges = np.empty(2 * len(obj.data.edges), dtype=np.int32)
        obj.data.edges.foreach_get("vertices", edges)
        A = np.linalg.inv(np.array(arm.matrix_world, dtype=np.float64)) @ np.array(obj.matrix_world, dtype=np.float64)
        ride = dict(skin_start=start, skin_bone=bone, skin_weight=weight, bind_bones=bind_bones,
                    edges=edges.reshape(-1, 2), rest_from_bound=np.linalg.inv(A[:3, :3]) / mm)
    try:
        binding = N.BulgeBinding(obj.name, V, Nm, muscle_runtime.system(), [running[n] for n in names],
                                 [nodes[n] for n in names], p, basis, rest_normals, factors, **ride)
    except N.MuscleRigError as exc:
        raise BoundError(str(exc)) from None
    strength = painted_map(obj, s.strength_group, "strength")
    thickness = painted_map(obj, s.thickness_group, "fat thickness")
    if strength is not None or thickness is not None:
        binding.set_maps(strength, thickness)
    load_fat_bake(obj, binding)
    return BoundRuntime(binding, structure(obj, scene), np.empty((len(V), 3), dtype=np.float32),
                        np.empty(3 * len(V), dtype=np.float32), missing, regrid, bones)


def armature_problem(obj) -> str:
    """Why the bulge cannot be written now, or ''. The bulge is a shape key under the mesh's Armature
    modifier: without that modifier (or with it on another armature) the key would push a mesh that no
    longer follows the muscles' rig. The mesh waits, said once, and goes on when the modifier is back."""
    bound_to = obj.musclerig_bound.armature
    mods = [m for m in obj.modifiers if m.type == "ARMATURE"]
    using = next((m.object for m in mods if m.object is not None), None)
    name = f"armature '{bound_to.name}'" if bound_to is not None else "its armature"
    if not mods:
        return (f"bound mesh '{obj.name}': its Armature modifier was removed, so it no longer follows {name} and "
                f"the muscles' bulge is not written; add an Armature modifier on {name} back (it follows the "
                f"muscles again at once), or Unbind the mesh")
    if using is None:
        return (f"bound mesh '{obj.name}': its Armature modifier '{mods[0].name}' has no armature, so the muscles' "
                f"bulge is not written; set its Object to {name} again, or Unbind the mesh")
    if bound_to is not None and using != bound_to:
        return (f"bound mesh '{obj.name}': its Armature modifier now uses armature '{using.name}', not "
                f"'{bound_to.name}' it was bound to, so the muscles' bulge is not written; press Bind to Muscles "
                f"again to follow '{using.name}''s muscles")
    return ""


def runtime_for(obj, scene) -> BoundRuntime:
    rt = RUNTIME.get(obj.name)
    if rt is not None and rt.structure == structure(obj, scene):
        return rt
    rt = build(obj, scene)
    RUNTIME[obj.name] = rt
    return rt


@dataclass
class Timing(status.StageTiming):
    meshes: int = 0
    vertices: int = 0


LAST_TIMING = Timing()


def _ride_inputs(obj, rt, scene, depsgraph):
    """Ride's frame inputs: binding-space mm from world mm, and the bones' skinning matrices now."""
    if rt.bones is None:
        return None, None
    arm = obj.musclerig_bound.armature
    mm = units.mm_per_unit(scene)
    ev = arm.evaluated_get(depsgraph) if depsgraph is not None else arm
    T = np.linalg.inv(np.array(ev.matrix_world, dtype=np.float64))
    T[:3, 3] *= mm
    return T, skinning_matrices(arm, mm, depsgraph, rt.bones)[1]


def evaluate(objects, scene, on_error, write: bool = True, depsgraph=None) -> Timing:
    timing = Timing()
    N = native.native
    for obj in objects:
        t0 = time.perf_counter()
        problem = armature_problem(obj)
        if problem:
            say(obj.name, problem)
            continue
        try:
            rt = runtime_for(obj, scene)
            T, B = _ride_inputs(obj, rt, scene, depsgraph)
            rt.binding.evaluate_scene(muscle_runtime.system(), T, B, **(fat_time(scene) if rt.binding.fat_on else {}))
            keys = obj.data.shape_keys
            if keys is None or keys.key_blocks.get(obj.musclerig_bound.key_name) is None:
                raise BoundError(f"bound mesh '{obj.name}': its shape key '{obj.musclerig_bound.key_name}' was "
                                 "removed or renamed; press Bind to Muscles again")
            keys.reference_key.points.foreach_get("co", rt.reference)  # edits since binding are kept
            rt.binding.write(rt.scratch, rt.reference)
        except BoundError as exc:
            on_error(obj, str(exc))
            continue
        except N.MuscleRigError as exc:
            on_error(obj, f"bound mesh '{obj.name}': {exc}")
            continue
        notes = []
        if rt.regrid:
            notes.append("; ".join(
                f"bound mesh '{obj.name}': muscle '{n}' was resampled since binding (its Slices or Points changed: "
                f"{now} grid nodes, {was} when bound), so the mesh no longer follows it: set them back, or press "
                f"Bind to Muscles again on '{obj.name}' at the rest pose" for n, (now, was) in sorted(rt.regrid.items())))
        if rt.missing:
            notes.append(f"bound mesh '{obj.name}': muscles {', '.join(rt.missing)} are not running "
                         "(deleted, renamed or switched off since binding); it does not follow them: "
                         "bind it again to follow the muscles as they are")
        if rt.binding.fat_on and rt.binding.fat_decision == "rest":
            notes.append(f"bound mesh '{obj.name}': no jiggle at frame {scene.frame_current}: its fat layer is "
                         f"simulated from the start frame ({scene.frame_start}) on; play from there, or press Bake Fat")
        if rt.binding.fat_stale:
            notes.append(f"bound mesh '{obj.name}': its fat bake was made with another animation or other settings "
                         f"at frame {scene.frame_current} (shown as baked); press Bake Fat again")
        if notes:
            say(obj.name, "; ".join(notes))
        else:
            status.unwarn(obj.name)
            SAID.pop(obj.name, None)
        t1 = time.perf_counter()
        if write:
            try:
                key = obj.data.shape_keys.key_blocks[obj.musclerig_bound.key_name]
                key.points.foreach_set("co", rt.scratch.ravel())  # the bulk path (Blender 4.1+)
                obj.data.shape_keys.update_tag()
                obj.data.update_tag()
            except (RuntimeError, AttributeError, KeyError) as exc:
                on_error(obj, f"bound mesh '{obj.name}': its shape key could not be written ({exc})")
                continue
        t2 = time.perf_counter()
        timing.add(t0, t0, t1, t2)
        timing.meshes += 1
        timing.vertices += len(rt.scratch)
    global LAST_TIMING
    LAST_TIMING = timing
    return timing


class BoundStage:
    """The pipeline's bound stage (pipeline.py), after the skin stage."""
    name = "bound"

    def objects(self, scene) -> list:
        return [o for o in bound_objects(scene) if not o.musclerig_bound.error and not status.stopped(o.name)]

    def run(self, scene, depsgraph, on_error) -> Timing:
        return evaluate(self.objects(scene), scene, on_error, depsgraph=depsgraph)
