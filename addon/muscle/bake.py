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

The files themselves are musclerig.bake_files' (no bpy): names that are never paths, folders
confined to the shot, atomic writes, chunks merged under a lock, every file checked before use.
A bake that fails, or a file that cannot be written, leaves the muscle's earlier bake as it was.
"""

from __future__ import annotations

import os

import numpy as np

import bpy

from musclerig import bake_files
from musclerig.bake_files import BakeFileError

from .. import status
from . import runtime, stage

FORMAT = bake_files.FORMAT
PACKED = "musclerig_packed_bake"  # the object's ID property holding a packed bake's file bytes
FREED = ".freed"  # a freed bake is set aside as `.<file>.freed`, so Undo of Free Bake finds it again
CHOSEN: set[str] = set()  # bake folders the user set in this session (Python or the panel): writable
BAKING: set[str] = set()  # muscles being baked: their runtime is built without their old bake


def is_packed(obj) -> bool:
    return isinstance(obj.get(PACKED), bytes)


def _set_packed(obj, data: bytes) -> None:
    """Packs these bytes in the object. The property is made anew: assigning bytes over an existing
    one keeps them only up to the first zero byte (Blender 4.5), which would cut a bake to 5 bytes."""
    if PACKED in obj:
        del obj[PACKED]
    obj[PACKED] = data


def folder_chosen(settings, context=None) -> None:
    """The Bake Folder's update: a folder the user sets (never one only read from a file) may be
    written to in this session."""
    if settings.bake_directory and (bpy.data.filepath or not settings.bake_directory.startswith("//")):
        CHOSEN.add(os.path.abspath(bpy.path.abspath(settings.bake_directory)))


def _folder(obj) -> str:
    s = obj.musclerig_muscle
    if s.bake_directory.startswith("//") and not bpy.data.filepath:
        raise runtime.MuscleError(f"muscle '{obj.name}': save the .blend first: its bake is stored next to it")
    return os.path.abspath(bpy.path.abspath(s.bake_directory))


def bake_path(obj, new: bool = False) -> str:
    """The bake's file: the one recorded when it was made (so a renamed object keeps it), or for a
    new bake one named after the shot and the object (`<shot>.<object>.npz`, one to one: no two
    objects share a file), so two shots saved in one folder keep their own bakes. A bake recorded
    without its file name is the first versions' `<object>.npz`. A recorded name that is not a
    plain bake file name (a path, `..`) is refused by name."""
    s = obj.musclerig_muscle
    folder = _folder(obj)
    if s.bake_file and not new:
        try:
            name = bake_files.check_name(s.bake_file, f"muscle '{obj.name}'")
        except BakeFileError as exc:
            raise runtime.MuscleError(str(exc)) from None
    elif new:
        shot = os.path.splitext(os.path.basename(bpy.data.filepath))[0] if bpy.data.filepath else ""
        name = bake_files.bake_name(shot, obj.name)
        # names that differ only in case ('Biceps', 'biceps') are one file on macOS and Windows:
        # the later one by name gets '~2', '~3', ...
        same = sorted(o.name for o in bpy.data.objects if o.type == "MESH" and o.musclerig_muscle.enabled
                      and bake_files.bake_name(shot, o.name).casefold() == name.casefold())
        if obj.name in same and same.index(obj.name):
            name = f"{name[:-4]}~{same.index(obj.name) + 1}.npz"  # "~" + a digit: no name's stem (file_stem)
    else:  # the first versions recorded no file name: theirs was `<object>.npz`
        name = bpy.path.clean_name(obj.name) + ".npz"
    return os.path.join(folder, name)


def writable_path(obj, new: bool = False) -> str:
    """bake_path, refused unless its folder is one MuscleRig may write, delete, pack and unpack in:
    inside the .blend's folder, chosen by the user in this session, or in MUSCLERIG_BAKE_ROOTS."""
    path = bake_path(obj, new)
    blend_folder = os.path.dirname(bpy.data.filepath) if bpy.data.filepath else ""
    try:
        bake_files.check_folder(os.path.dirname(path), bake_files.roots(blend_folder, CHOSEN), f"muscle '{obj.name}'")
    except BakeFileError as exc:
        raise runtime.MuscleError(str(exc)) from None
    return path


def _freed(path: str) -> str:
    return os.path.join(os.path.dirname(path), "." + os.path.basename(path) + FREED)


def load_into(obj, rt) -> None:
    """Puts the object's bake, if any, into its native runtime (called when the runtime is built).
    A bake that cannot be used as it is (not a bake, another grid, NaN states) stops this muscle
    alone, naming it and the file."""
    s = obj.musclerig_muscle
    rt.extra.pop("bake_warning", None)
    if not s.baked or obj.name in BAKING:
        return
    if obj.name in runtime.STALE_BAKES:  # set aside: the rig moves otherwise than when it was baked
        rt.extra["bake_warning"] = stale_message(obj)
        return
    if is_packed(obj):
        source, where = obj[PACKED], "packed in the .blend"
    else:
        try:
            source = bake_path(obj)
        except runtime.MuscleError as exc:  # a recorded name that is a path: said, the muscle solved live
            if bpy.data.filepath or not str(exc).endswith("stored next to it"):
                rt.extra["bake_warning"] = f"{exc}; it is solved live"
            return
        where = source
        if not os.path.lexists(source) and os.path.isfile(_freed(source)):
            _undo_free(obj, source, rt)
        if not os.path.exists(source):
            rt.extra["bake_warning"] = (f"the bake of '{obj.name}' is missing ({source}) and not packed; copy the "
                                        f"bake folder with the .blend, or bake it again")
            return
    system = runtime.system()
    state_size = system.muscle(rt.handle).state_size
    try:
        data = bake_files.read(source, f"the bake of '{obj.name}' ({where})")
    except BakeFileError as exc:
        if "earlier version" in str(exc):
            rt.extra["bake_warning"] = f"the bake of '{obj.name}' was made by an earlier version of MuscleRig and " \
                                       f"holds no states; bake it again"
            rt.bake_stale = True
            return
        raise runtime.MuscleError(f"{exc} (or Free Bake to solve it live)") from None
    if data.states.shape[1] != state_size:
        rt.extra["bake_warning"] = f"the bake of '{obj.name}' was made on another grid; bake it again"
        rt.extra["bake_signature"] = ""  # stale, and not shown
        return
    system.set_bake(rt.handle, data.frames.astype(np.int32), data.states, data.keys)
    rt.extra["bake_signature"] = data.signature
    rt.bake_stale = data.signature != rt.signature


def _undo_free(obj, path: str, rt) -> None:
    """Free Bake was undone (the muscle says baked again): its file, set aside, comes back, where
    MuscleRig may write."""
    try:
        writable_path(obj)
        os.replace(_freed(path), path)
    except (runtime.MuscleError, OSError) as exc:
        rt.extra["bake_warning"] = f"the freed bake of '{obj.name}' could not be put back ({exc})"


def stale_message(obj) -> str:
    if obj.musclerig_muscle.mode == "QUASI_STATIC":
        return (f"the bake of '{obj.name}' was made with another rig motion or set-up (changed after baking): it is "
                f"not used, the muscle is solved live at every frame; bake it again, or free the bake")
    return (f"the bake of '{obj.name}' no longer matches its rig or set-up (changed after baking): the baked shapes "
            f"are shown, off the rig where it moved otherwise; bake it again")


def _existing(path: str, obj):
    """The bake already in the file a new bake goes to, or None (none, or not usable: replaced)."""
    if not os.path.exists(path):
        return None
    try:
        return bake_files.read(path, f"the bake of '{obj.name}' ({path})")
    except BakeFileError:
        return None


def _continuation(obj, path: str, frame_start: int, scene_start: int):
    """For a dynamic muscle whose bake starts after the scene's start frame: (chain start, state
    and key at frame_start - 1) from its bake so far, which the new frames follow from. Raises
    MuscleError when there is none: a dynamic frame follows from the one before it."""
    old = _existing(path, obj)
    before = old.state_at(frame_start - 1) if old is not None else None
    if before is None or old.signature != runtime.signature(obj):
        raise runtime.MuscleError(
            f"muscle '{obj.name}' is dynamic: frame {frame_start} follows from frame {frame_start - 1}, which is not in "
            f"its bake ({path}); bake frames {scene_start}-{frame_start - 1} first (this chunk then continues "
            f"from them), or bake from the scene's start frame {scene_start}")
    return old.span[0], before


def bake(objects, scene, frame_start: int, frame_end: int, progress=None) -> list[str]:
    """Simulates frames start..end of these muscles together and stores each next to the .blend.
    A muscle that fails stops with its message and writes nothing, keeping its earlier bake; the
    others are baked. A range that starts after the scene's start frame is a chunk: it merges into
    the muscle's bake (quasi-static: any chunk, in any order; dynamic: continuing from the frame
    before it, which must be baked)."""
    if frame_end < frame_start:
        raise runtime.MuscleError(f"bake range {frame_start}..{frame_end} is empty")
    kept = {obj.name: ([], [], []) for obj in objects}
    failed = {}
    paths, seeds = {}, {}
    chain_start = frame_start

    def on_error(obj, message):
        failed[obj.name] = message

    for obj in objects:
        try:
            paths[obj.name] = writable_path(obj, new=True)
            if obj.musclerig_muscle.mode != "QUASI_STATIC" and frame_start > scene.frame_start:
                first, seed = _continuation(obj, paths[obj.name], frame_start, scene.frame_start)
                seeds[obj.name] = seed
                chain_start = min(chain_start, first)
        except runtime.MuscleError as exc:
            failed[obj.name] = str(exc)
    if seeds and chain_start < frame_start:
        # every continued chain starts before this chunk; a fresh one (no seed) would start at rest there
        fresh = [o.name for o in objects if o.name not in seeds and o.name not in failed
                 and o.musclerig_muscle.mode != "QUASI_STATIC"]
        for name in fresh:
            failed[name] = f"muscle '{name}': bake it in its own chunk (others here continue earlier bakes)"
    start = scene.frame_start
    BAKING.update(o.name for o in objects)
    for obj in objects:  # a fresh chain, its bake (if any) kept on disk but not in the way
        runtime.STALE_BAKES.discard(obj.name)
        runtime.STALE_SAID.discard(obj.name)
        runtime.drop(obj.name)
    try:
        scene.frame_start = chain_start
        system = runtime.system()
        for obj in objects:
            if obj.name in seeds and obj.name not in failed:
                try:
                    rt = runtime.runtime_for(obj, scene)
                    state, key = seeds[obj.name]
                    system.seed_frame(rt.handle, frame_start - 1, state, key)
                except runtime.MuscleError as exc:
                    failed[obj.name] = str(exc)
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
        BAKING.difference_update(o.name for o in objects)
    written = []
    for obj in objects:
        if obj.name in failed:
            runtime.drop(obj.name)  # rebuilt with its earlier bake, if it had one
            continue
        frames, states, keys = kept[obj.name]
        rt = runtime.RUNTIME[obj.name]
        path = paths[obj.name]
        new = bake_files.Bake(np.array(frames, np.int64), np.stack(states), np.stack(keys), rt.signature)
        what = f"muscle '{obj.name}'"
        try:
            bake_files.validate_bake_arrays({"frames": new.frames, "states": new.states, "keys": new.keys,
                                             "signature": np.array(new.signature)}, what)
            with bake_files.locked(path):
                merged, note = bake_files.merge(_existing(path, obj), new,
                                                history_free=obj.musclerig_muscle.mode == "QUASI_STATIC")
                data = bake_files.to_bytes(merged)
                bake_files.write_atomic(path, data, what)
                if os.path.isfile(_freed(path)):  # a freed bake's copy, kept for Undo, is superseded
                    os.remove(_freed(path))
        except (BakeFileError, OSError) as exc:
            failed[obj.name] = str(exc)
            runtime.drop(obj.name)
            continue
        if note:
            print(f"MuscleRig: the bake of '{obj.name}': {note}")
        if is_packed(obj):  # a packed bake stays packed: the new one replaces it
            _set_packed(obj, data)
        s = obj.musclerig_muscle
        s.baked = True
        s.bake_file = os.path.basename(path)
        s.bake_start, s.bake_end = merged.span
        runtime.drop(obj.name)  # rebuilt with the bake loaded and the scene's own start frame
        written.append(path)
    for name, message in failed.items():
        status.ERRORS[name] = message
    return written, failed


def files_locked(objects):
    """The locks of these muscles' bake folders, all held (in one order, so two processes never
    wait on each other): held while a shot that baked chunks records what its files now hold."""
    import contextlib
    stack = contextlib.ExitStack()
    folders = set()
    for obj in objects:
        try:
            folders.add(os.path.dirname(writable_path(obj)))
        except runtime.MuscleError:
            pass
    for folder in sorted(folders):
        stack.enter_context(bake_files.locked(os.path.join(folder, "x.npz")))
    return stack


def record_files(objects, others=()) -> None:
    """Records in each baked muscle what its bake file holds now (its frames, and a packed copy
    replaced by the file's bytes): another process baking a chunk of the same shot may have merged
    frames into it since this one wrote. `others`: the shot's muscles this process did not bake; one
    not recorded as baked whose new bake file (`<shot>.<object>.npz` in its bake folder) holds a
    bake of its set-up as it is now is recorded as baked with it (another process baking other
    muscles of the shot at once, `musclerig bake --objects`, wrote it: whichever saves last records
    both). Call it under files_locked (of both), just before saving."""
    for obj in others:
        s = obj.musclerig_muscle
        if s.baked:
            continue
        try:
            path = writable_path(obj, new=True)
            if not os.path.isfile(path):
                continue
            found = bake_files.read(_read(path), f"the bake of '{obj.name}' ({path})")
        except (runtime.MuscleError, BakeFileError, OSError):
            continue
        if found.signature == runtime.signature(obj):
            s.baked, s.bake_file = True, os.path.basename(path)
            s.bake_start, s.bake_end = found.span
            runtime.drop(obj.name)
    for obj in objects:
        s = obj.musclerig_muscle
        if not s.baked:
            continue
        try:
            path = writable_path(obj)
            data = _read(path)
            bake = bake_files.read(data, f"the bake of '{obj.name}' ({path})")
        except (runtime.MuscleError, BakeFileError, OSError):
            continue
        s.bake_start, s.bake_end = bake.span
        if is_packed(obj) and bytes(obj[PACKED]) != data:
            _set_packed(obj, data)


def _read(path: str) -> bytes:
    with open(path, "rb") as f:
        return f.read()


def pack(obj) -> int:
    """Packs the muscle's bake into the .blend (the file's bytes in the object); returns the size.
    The file stays where it is; the packed copy is used first. Only a MuscleRig bake in a bake
    folder MuscleRig may use is packed: nothing else leaves with the .blend."""
    s = obj.musclerig_muscle
    if not s.baked:
        raise runtime.MuscleError(f"muscle '{obj.name}' has no bake to pack: bake it first")
    if not is_packed(obj):
        path = writable_path(obj)
        if not os.path.exists(path):
            raise runtime.MuscleError(f"the bake of '{obj.name}' is missing ({path}); bake it again")
        data = _read(path)
        try:
            bake_files.read(data, f"the bake of '{obj.name}' ({path})")
        except BakeFileError as exc:
            raise runtime.MuscleError(f"{exc}; it is not packed") from None
        _set_packed(obj, data)
    return len(obj[PACKED])


def unpack_conflict(obj) -> str:
    """The path where unpacking this muscle's bake would replace a different bake ("" if none)."""
    try:
        path = writable_path(obj)
    except runtime.MuscleError:
        return ""
    if is_packed(obj) and os.path.isfile(path) and bake_files.is_bake(path) and _read(path) != bytes(obj[PACKED]):
        return path
    return ""


def unpack(obj, overwrite: bool = False) -> str:
    """Writes a packed bake back to its file in the bake folder and removes it from the .blend;
    returns the file's path. A different file already there is replaced only with `overwrite`,
    and only if it is a MuscleRig bake."""
    if not is_packed(obj):
        raise runtime.MuscleError(f"muscle '{obj.name}' has no packed bake")
    path = writable_path(obj)
    data = obj[PACKED]
    what = f"the packed bake of '{obj.name}'"
    try:
        bake_files.read(data, what)
    except BakeFileError as exc:
        raise runtime.MuscleError(f"{exc}; it is not unpacked") from None
    if os.path.lexists(path) and not (os.path.isfile(path) and _read(path) == data):
        if not bake_files.own_bake(path):
            raise runtime.MuscleError(f"{what}: {path} exists and is not a MuscleRig bake; it is left alone, and the "
                                      f"bake stays packed")
        if not overwrite:
            raise runtime.MuscleError(f"{what}: a different bake is already at {path}; unpack with Overwrite to "
                                      f"replace it, or keep the bake packed")
    try:
        bake_files.write_atomic(path, data, what)
    except BakeFileError as exc:
        raise runtime.MuscleError(f"{exc}; the bake stays packed") from None
    del obj[PACKED]
    runtime.drop(obj.name)
    return path


def free_bake(obj) -> None:
    """Frees the muscle's bake: its file is set aside (`.<file>.freed` beside it, where Undo finds
    it again) and a packed copy removed. Only a MuscleRig bake in a folder MuscleRig may use is
    touched; anything else at the recorded path is left alone, and said."""
    settings = obj.musclerig_muscle
    try:
        path = writable_path(obj)
    except runtime.MuscleError as exc:
        if settings.bake_file:
            print(f"MuscleRig: {exc}; the bake file is left where it is")
        path = None
    if path:
        try:
            bake_files.remove(path, f"the bake of '{obj.name}'", keep_as=_freed(path))
        except BakeFileError as exc:
            print(f"MuscleRig: {exc}")
    if PACKED in obj:
        del obj[PACKED]
    runtime.STALE_BAKES.discard(obj.name)
    runtime.STALE_SAID.discard(obj.name)
    settings.baked = False
    settings.bake_file = ""
    runtime.drop(obj.name)
