"""Bind to Muscles: an artist's character mesh, deformed by its own Armature modifier, pushed out
where the muscles bulge (library functions; the operators are thin wrappers).

How it composes with the rig: binding adds one shape key ("MuscleRig Bulge", relative to the
mesh's reference key, value 1) that the bound stage rewrites every frame as the reference shape
plus the bulge along each vertex's rest normal. Shape keys act before modifiers, so the Armature
modifier (and whatever follows it) carries the bulge with the skinning, weights and modifiers
untouched. Unbinding removes the key (and the Basis key if binding made it): the mesh is as it
was, bit for bit.

What a binding remembers (so that a reopened file, or a bake, finds the same anchors): the mesh's
vertices and normals and each muscle's grid nodes as they were when it was bound, in the
armature's space (mm), and every bone's skinning matrix then (Ride mode undoes the bind pose's
skinning with them), in the object's ID properties.
"""

from __future__ import annotations

import numpy as np

import bpy

from .. import native, units
from ..muscle import runtime as muscle_runtime
from . import bound_stage, params, sources

DATA = "musclerig_binding"


class BindError(Exception):
    """A mesh that cannot be bound as things are; the message names it and what to change."""


def armature_of(obj):
    """The armature of the mesh's first Armature modifier (None if it has none)."""
    for m in obj.modifiers:
        if m.type == "ARMATURE" and m.object is not None and m.object.type == "ARMATURE":
            return m.object
    return None


def _running_muscles(scene, arm) -> list:
    return [m for m in sources.muscles_of(scene, arm) if m.name in muscle_runtime.RUNTIME]


def _bind_pose(obj, depsgraph, arm, mm: float):
    """The mesh's vertices and normals as its Armature modifier poses them now (its other
    modifiers held off, so the vertices are the mesh's own), in the armature's space, mm."""
    held = [m for m in obj.modifiers if m.type != "ARMATURE" and m.show_viewport]
    for m in held:
        m.show_viewport = False
    try:
        depsgraph.update()
        ev = obj.evaluated_get(depsgraph)
        me = ev.to_mesh()
        try:
            n = len(me.vertices)
            if n != len(obj.data.vertices):
                raise BindError(f"mesh '{obj.name}': its Armature modifier changes the vertex count; "
                                "bind the mesh before modifiers that add vertices")
            co = np.empty(3 * n, dtype=np.float32)
            no = np.empty(3 * n, dtype=np.float32)
            me.vertices.foreach_get("co", co)
            me.vertex_normals.foreach_get("vector", no)
        finally:
            ev.to_mesh_clear()
    finally:
        for m in held:
            m.show_viewport = True
    A = np.linalg.inv(np.array(arm.matrix_world, dtype=np.float64)) @ np.array(obj.matrix_world, dtype=np.float64)
    V = (co.reshape(-1, 3).astype(np.float64) @ A[:3, :3].T + A[:3, 3]) * mm
    Nm = no.reshape(-1, 3).astype(np.float64) @ np.linalg.inv(A[:3, :3])
    Nm /= np.maximum(np.linalg.norm(Nm, axis=1, keepdims=True), 1e-12)
    return V, Nm


def bind(context, obj) -> list[str]:
    """Binds the mesh to the muscles of the armature its Armature modifier uses; returns the names
    of the muscles it follows. Raises BindError naming the mesh and what to do."""
    scene = context.scene
    if obj is None or obj.type != "MESH":
        raise BindError("select the character mesh to bind (a mesh object)")
    if obj.musclerig_muscle.enabled or len(obj.musclerig_muscle.lines) or obj.musclerig_skin.enabled:
        raise BindError(f"'{obj.name}' is a muscle or a skin; bind the character mesh that covers them")
    arm = armature_of(obj)
    if arm is None:
        raise BindError(f"mesh '{obj.name}' has no Armature modifier with an armature: give it one "
                        "(Object > Parent > With Automatic Weights) before binding it to the muscles")
    if not len(obj.data.vertices):
        raise BindError(f"mesh '{obj.name}' has no vertices")
    keys = obj.data.shape_keys
    if keys is not None and not keys.use_relative:
        raise BindError(f"mesh '{obj.name}' has absolute shape keys; the muscles' push is a relative key: switch "
                        "its shape keys to Relative (Object Data > Shape Keys) to bind it")
    if "musclerig_shape_keys" in obj:  # muscle/shape_keys.py CHARACTER_DATA: the push baked as keys
        raise BindError(f"mesh '{obj.name}' holds muscle shape keys baked from its binding; binding it again would "
                        f"push it twice: Remove Shape Keys on it first (Muscle panel), then bind, then bake the "
                        f"shape keys again")
    if obj.musclerig_bound.enabled:
        unbind(obj)
    from .. import pipeline
    depsgraph = context.evaluated_depsgraph_get()
    pipeline.evaluate(scene, depsgraph)  # the muscles as this frame shows them
    muscles = _running_muscles(scene, arm)
    if not muscles:
        raise BindError(f"mesh '{obj.name}': armature '{arm.name}' has no running muscles to bind to; "
                        "add muscles (or turn Simulate on) first")
    mm = units.mm_per_unit(scene)
    params.scale_defaults(obj.musclerig_bound, mm, "bulge")
    V, Nm = _bind_pose(obj, depsgraph, arm, mm)
    to_arm = np.linalg.inv(np.array(arm.matrix_world, dtype=np.float64))
    nodes = {}
    for m in muscles:
        W = native.native.muscle_shown_nodes(muscle_runtime.system(), muscle_runtime.RUNTIME[m.name].handle)
        nodes[m.name] = ((W / mm) @ to_arm[:3, :3].T + to_arm[:3, 3]) * mm
    s = obj.musclerig_bound
    made_basis = obj.data.shape_keys is None
    if made_basis:
        obj.shape_key_add(name="Basis", from_mix=False)
    key = obj.shape_key_add(name=s.key_name or "MuscleRig Bulge", from_mix=False)
    key.relative_key = obj.data.shape_keys.reference_key
    key.value = 1.0
    s.key_name = key.name
    s.made_basis = made_basis
    s.armature = arm
    bone_names, bone_bind = bound_stage.skinning_matrices(arm, mm, depsgraph)
    obj[DATA] = {"co": V.ravel().tolist(), "no": Nm.ravel().tolist(),
                 "muscles": {name: X.ravel().tolist() for name, X in nodes.items()},
                 "bones": bone_names, "bone_bind": bone_bind.ravel().tolist()}
    s.error = ""
    s.enabled = True
    bound_stage.changed(obj.name)
    return [m.name for m in muscles]


def setup_warnings(obj) -> list[str]:
    """Set-ups that bind but do not do what an artist may expect: modifiers before the Armature
    modifier that make or mirror geometry carry the push onto what they make."""
    out = []
    for m in obj.modifiers:
        if m.type == "ARMATURE":
            break
        if m.type in ("MIRROR", "ARRAY", "SOLIDIFY", "SCREW"):
            out.append(f"mesh '{obj.name}': its {m.type.title()} modifier '{m.name}' comes before the Armature "
                       f"modifier, so the muscles' push on the mesh is copied onto what it makes (a mirrored half "
                       f"bulges with the other side's muscles); apply it or move it after the Armature modifier")
    return out


def unbind(obj) -> list[str]:
    """Removes the binding: its shape key (and the Basis key binding made) and what it stored.
    Returns warnings (a bulge key renamed by hand is not found: it is named for the artist)."""
    s = obj.musclerig_bound
    warnings = []
    keys = obj.data.shape_keys
    if keys is not None:
        key = keys.key_blocks.get(s.key_name)
        if key is not None and key != keys.reference_key:
            obj.shape_key_remove(key)
        elif key is None:
            warnings.append(f"mesh '{obj.name}': its bulge shape key '{s.key_name}' is not there (renamed or "
                            "deleted?); remove the renamed key by hand to take the last push off the mesh")
        keys = obj.data.shape_keys
        if s.made_basis and keys is not None and len(keys.key_blocks) == 1:
            obj.shape_key_remove(keys.key_blocks[0])
    if DATA in obj:
        del obj[DATA]
    if bound_stage.FAT_BAKE_ID in obj:
        del obj[bound_stage.FAT_BAKE_ID]
    s.enabled = False
    s.made_basis = False
    s.error = ""
    bound_stage.changed(obj.name)
    return warnings


def stored_bones(obj):
    """(bone names, float64 [bones, 12]: their skinning matrices at binding), or None for a binding
    made before Ride mode."""
    d = obj.get(DATA)
    if d is None or "bones" not in d:
        return None
    return list(d["bones"]), np.asarray(d["bone_bind"], dtype=np.float64).reshape(-1, 12)


def stored(obj):
    """(vertices [n, 3], normals [n, 3], {muscle: nodes [k, 3]}) as bound, armature space mm."""
    d = obj.get(DATA)
    if d is None:
        return None
    V = np.asarray(d["co"], dtype=np.float64).reshape(-1, 3)
    Nm = np.asarray(d["no"], dtype=np.float64).reshape(-1, 3)
    return V, Nm, {k: np.asarray(v, dtype=np.float64).reshape(-1, 3) for k, v in d["muscles"].items()}


def bake_fat(obj, scene, frame_start: int | None = None, frame_end: int | None = None, progress=None) -> int:
    """Bake Fat: plays the scene's range from its start frame (one frame_set per frame, the whole
    pipeline running as it does live, so the muscles' own bakes or live chains are what the fat
    sees) and packs the fat states the bound stage kept into the mesh (`musclerig_fat_bake`, npz
    bytes), so scrubbing, a reopened file and renders show exactly the played frames. Returns the
    frames baked; raises BindError naming the mesh and what to do."""
    import io
    s = obj.musclerig_bound
    if not s.enabled:
        raise BindError(f"mesh '{obj.name}' is not bound to muscles; bind it first")
    if int(s.mode) != 1 or s.fat <= 0:
        raise BindError(f"bound mesh '{obj.name}': its fat layer is off (Mode Ride and Fat above 0 turn it on); "
                        "without it every frame is solved alone and there is nothing to bake")
    start = scene.frame_start if frame_start is None else frame_start
    end = scene.frame_end if frame_end is None else frame_end
    if end < start:
        raise BindError(f"bound mesh '{obj.name}': the fat bake's range {start}..{end} is empty")
    if start != scene.frame_start:
        raise BindError(f"bound mesh '{obj.name}': the fat is simulated from the scene's start frame "
                        f"({scene.frame_start}); bake from there")
    free_fat_bake(obj)
    rt = bound_stage.runtime_for(obj, scene)
    rt.binding.clear_fat()
    here = scene.frame_current
    frames, states, keys = [], [], []
    try:
        for i, f in enumerate(range(start, end + 1)):
            scene.frame_set(f)  # the pipeline's handler runs every stage, the bound one last
            rt = bound_stage.RUNTIME.get(obj.name)
            got = rt.binding.fat_state(f) if rt is not None else None
            if got is None:
                err = s.error or f"frame {f} was not simulated"
                raise BindError(f"bound mesh '{obj.name}': the fat bake stopped at frame {f}: {err}")
            frames.append(f)
            states.append(got[0])
            keys.append(got[1])
            if progress:
                progress(i + 1, end - start + 1)
    finally:
        scene.frame_set(here)
    buf = io.BytesIO()
    np.savez_compressed(buf, frames=np.asarray(frames, np.int64), states=np.stack(states), keys=np.stack(keys))
    if bound_stage.FAT_BAKE_ID in obj:  # assigned anew: bytes over bytes keep only up to a zero byte
        del obj[bound_stage.FAT_BAKE_ID]
    obj[bound_stage.FAT_BAKE_ID] = buf.getvalue()
    bound_stage.changed(obj.name)
    scene.frame_set(here)
    return len(frames)


def free_fat_bake(obj) -> bool:
    """Removes the mesh's fat bake (the live chain is simulated again from the start frame)."""
    had = bound_stage.FAT_BAKE_ID in obj
    if had:
        del obj[bound_stage.FAT_BAKE_ID]
        bound_stage.changed(obj.name)
    return had
