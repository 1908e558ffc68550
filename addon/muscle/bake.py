"""Bakes: a muscle's frames simulated ahead, outside any handler, and kept next to the .blend.

A bake runs the same native frame step as live playback, for every baking muscle at once (one
frame_set per frame), and saves exactly the states the native frame cache kept
(`<bake folder>/<shot>.<object>.npz`: frames, states, drive keys, the set-up's signature; the folder is
relative to the .blend by default, `//musclerig_cache`). A bake can be packed into the .blend (the
same bytes, kept in the object), so a one-file shot renders the same frames anywhere; a packed bake
is used before any file, and unpacking writes it back to its file. Loaded, it sits
in the native system ahead of live frames. A bake made with another set-up, or whose drive at a
frame no longer matches, is shown and reported stale; a bake from an earlier version (which kept
no states) is reported by name and not used.
"""

from __future__ import annotations

import io
import os

import bpy
import numpy as np

from .. import status
from . import runtime, stage

FORMAT = 2  # bake files with states (1: the first version's world nodes)
PACKED = "musclerig_packed_bake"  # the object's ID property holding a packed bake's file bytes


def is_packed(obj) -> bool:
    return isinstance(obj.get(PACKED), bytes)


def bake_path(obj, new: bool = False) -> str:
    """The bake's file: the one recorded when it was made (so a renamed object keeps it), or for a
    new bake one named after the shot and the object (`<shot>.<object>.npz`), so two shots saved in
    one folder keep their own bakes. A bake recorded without its file name is the first versions'
    `<object>.npz`."""
    s = obj.musclerig_muscle
    folder = bpy.path.abspath(s.bake_directory)
    if s.bake_directory.startswith("//") and not bpy.data.filepath:
        raise runtime.MuscleError("save the .blend first: the bake is stored next to it")
    if s.bake_file and not new:
        name = s.bake_file
    elif new and bpy.data.filepath:
        shot = os.path.splitext(os.path.basename(bpy.data.filepath))[0]
        name = f"{bpy.path.clean_name(shot)}.{bpy.path.clean_name(obj.name)}.npz"
    else:
        name = bpy.path.clean_name(obj.name) + ".npz"
    return os.path.join(folder, name)


def load_into(obj, rt) -> None:
    """Puts the object's bake, if any, into its native runtime (called when the runtime is built)."""
    s = obj.musclerig_muscle
    rt.extra.pop("bake_warning", None)
    if not s.baked:
        return
    if obj.name in runtime.STALE_BAKES:  # set aside: the rig moves otherwise than when it was baked
        rt.extra["bake_warning"] = stale_message(obj)
        return
    if is_packed(obj):
        source = io.BytesIO(obj[PACKED])
    else:
        try:
            source = bake_path(obj)
        except runtime.MuscleError:
            return
        if not os.path.exists(source):
            rt.extra["bake_warning"] = (f"the bake of '{obj.name}' is missing ({source}) and not packed; copy the "
                                        f"bake folder with the .blend, or bake it again")
            return
    with np.load(source) as data:
        if "states" not in data:
            rt.extra["bake_warning"] = (f"the bake of '{obj.name}' was made by an earlier version of MuscleRig and "
                                        f"holds no states; bake it again")
            rt.bake_stale = True
            return
        frames, states, keys, sig = data["frames"], data["states"], data["keys"], str(data["signature"])
    system = runtime.system()
    if states.shape[1] != system.muscle(rt.handle).state_size:
        rt.extra["bake_warning"] = f"the bake of '{obj.name}' was made on another grid; bake it again"
        rt.extra["bake_signature"] = ""  # stale, and not shown
        return
    system.set_bake(rt.handle, frames, states, keys)
    rt.extra["bake_signature"] = sig
    rt.bake_stale = sig != rt.signature


def stale_message(obj) -> str:
    if obj.musclerig_muscle.mode == "QUASI_STATIC":
        return (f"the bake of '{obj.name}' was made with another rig motion or set-up (changed after baking): it is "
                f"not used, the muscle is solved live at every frame; bake it again, or free the bake")
    return (f"the bake of '{obj.name}' no longer matches its rig or set-up (changed after baking): the baked shapes "
            f"are shown, off the rig where it moved otherwise; bake it again")


def bake(objects, scene, frame_start: int, frame_end: int, progress=None) -> list[str]:
    """Simulates frames start..end of these muscles together and stores each next to the .blend.
    A muscle that fails stops with its message and writes nothing; the others are baked."""
    if frame_end < frame_start:
        raise runtime.MuscleError(f"bake range {frame_start}..{frame_end} is empty")
    paths = {obj.name: bake_path(obj, new=True) for obj in objects}
    kept = {obj.name: ([], [], []) for obj in objects}
    failed = {}

    def on_error(obj, message):
        failed[obj.name] = message

    start = scene.frame_start
    for obj in objects:  # a fresh chain from the bake's first frame, nothing else ahead of it
        obj.musclerig_muscle.baked = False
        runtime.STALE_BAKES.discard(obj.name)
        runtime.STALE_SAID.discard(obj.name)
        runtime.drop(obj.name)
    try:
        scene.frame_start = frame_start
        with status.suspended():
            for i, f in enumerate(range(frame_start, frame_end + 1)):
                scene.frame_set(f)
                alive = [o for o in objects if o.name not in failed]
                stage.evaluate(alive, scene, bpy.context.evaluated_depsgraph_get(), on_error, write=False)
                system = runtime.system()
                for obj in alive:
                    rt = runtime.RUNTIME.get(obj.name)
                    if obj.name in failed or rt is None:
                        continue
                    got = system.cached_state(rt.handle, f)
                    if got is None:
                        on_error(obj, f"muscle '{obj.name}': frame {f} was not simulated")
                        continue
                    for store, value in zip(kept[obj.name], (f, got[0], got[1])):
                        store.append(value)
                if progress:
                    progress(i + 1, frame_end - frame_start + 1)
    finally:
        scene.frame_start = start
    written = []
    for obj in objects:
        if obj.name in failed:
            continue
        frames, states, keys = kept[obj.name]
        rt = runtime.RUNTIME[obj.name]
        path = paths[obj.name]
        os.makedirs(os.path.dirname(path), exist_ok=True)
        np.savez(path, format=np.array(FORMAT), frames=np.array(frames), states=np.stack(states),
                 keys=np.stack(keys), signature=np.array(rt.signature))
        if is_packed(obj):  # a packed bake stays packed: the new one replaces it
            obj[PACKED] = _read(path)
        s = obj.musclerig_muscle
        s.baked = True
        s.bake_file = os.path.basename(path)
        s.bake_start, s.bake_end = frame_start, frame_end
        runtime.drop(obj.name)  # rebuilt with the bake loaded and the scene's own start frame
        written.append(path)
    for name, message in failed.items():
        status.ERRORS[name] = message
    return written, failed


def _read(path: str) -> bytes:
    with open(path, "rb") as f:
        return f.read()


def pack(obj) -> int:
    """Packs the muscle's bake into the .blend (the file's bytes in the object); returns the size.
    The file stays where it is; the packed copy is used first."""
    s = obj.musclerig_muscle
    if not s.baked:
        raise runtime.MuscleError(f"muscle '{obj.name}' has no bake to pack: bake it first")
    if not is_packed(obj):
        path = bake_path(obj)
        if not os.path.exists(path):
            raise runtime.MuscleError(f"the bake of '{obj.name}' is missing ({path}); bake it again")
        obj[PACKED] = _read(path)
    return len(obj[PACKED])


def unpack(obj) -> str:
    """Writes a packed bake back to its file in the bake folder and removes it from the .blend;
    returns the file's path. An existing file there is replaced by the packed bake."""
    if not is_packed(obj):
        raise runtime.MuscleError(f"muscle '{obj.name}' has no packed bake")
    path = bake_path(obj)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "wb") as f:
        f.write(obj[PACKED])
    del obj[PACKED]
    runtime.drop(obj.name)
    return path


def free_bake(obj) -> None:
    settings = obj.musclerig_muscle
    try:
        path = bake_path(obj)
        if os.path.exists(path):
            os.remove(path)
    except runtime.MuscleError:
        pass
    if PACKED in obj:
        del obj[PACKED]
    runtime.STALE_BAKES.discard(obj.name)
    runtime.STALE_SAID.discard(obj.name)
    settings.baked = False
    settings.bake_file = ""
    runtime.drop(obj.name)
