"""MuscleRig's Blender side from any Python: a stable way to reach the add-on and to load it.

In Blender the add-on's package is named by where it is installed (`bl_ext.user_default.musclerig`
for an extension, `addon` in a source checkout), so scripts reach it through this module instead:

    from musclerig.blender import addon
    mr = addon()                       # the registered add-on package
    mr.skeleton.armature.set_dofs(bpy.data.objects["BODY"], {"r_elbow_flexion": 1.2})

`load_addon()` registers one when none is (Python with the `bpy` module, e.g. the command-line
bake): the MuscleRig extension installed in this Blender's user repositories if there is one, else
the copy installed with this package (`musclerig/addon`, made from the same sources).
Importing this module needs no bpy; calling its functions does.
"""

from __future__ import annotations

import importlib
import os
import sys

from . import blend_files


class AddonMissing(RuntimeError):
    """The MuscleRig add-on is not registered (and, for load_addon, could not be loaded)."""


def registered():
    """The registered MuscleRig add-on package, or None."""
    for module in list(sys.modules.values()):
        if getattr(module, "MUSCLERIG_ADDON", False) is True and getattr(module, "is_registered", lambda: False)():
            return module
    return None


def addon():
    """The registered MuscleRig add-on package (whatever its module name)."""
    module = registered()
    if module is None:
        raise AddonMissing("the MuscleRig add-on is not enabled: enable it in Preferences > Add-ons (or "
                           "Get Extensions), or call musclerig.blender.load_addon() in a bpy script")
    return module


def installed_extension() -> str:
    """The module name of a MuscleRig extension installed in this Blender's user repositories
    (`bl_ext.<repository>.musclerig`), or ""."""
    import bpy  # noqa: F401 - addon_utils is importable once bpy is
    import addon_utils
    for module in addon_utils.modules(refresh=True):
        name = module.__name__
        if name.startswith("bl_ext.") and name.endswith(".musclerig"):
            return name
    return ""


def load_addon():
    """The registered add-on; when none is, enables the MuscleRig extension installed in this
    Blender if there is one, else registers the copy installed with this package. Imports bpy
    itself, so it may come first in a script. The add-on it registers unregisters itself when the
    script ends, so a `python` script that loaded it exits by itself, with its own exit status."""
    try:
        import bpy  # noqa: F401 - Blender's own modules (addon_utils) are importable once bpy is
    except ImportError as exc:
        raise AddonMissing(f"the bpy module does not import ({exc}): run this in Blender, or in a Python with "
                           f"the bpy module (`make setup` installs it into .venv)") from exc
    module = registered()
    if module is not None:
        return module
    extension = installed_extension()
    if extension:
        import addon_utils
        addon_utils.enable(extension, default_set=False)
        module = registered()
        if module is not None:
            return module
    try:
        module = importlib.import_module("musclerig.addon")
    except ImportError as exc:
        raise AddonMissing(f"no MuscleRig add-on to load: this musclerig package has no add-on copy "
                           f"({exc}); reinstall it (`make setup` in a checkout)") from exc
    module.register()
    return module


def addon_folder() -> str:
    """The folder of the add-on copy installed with this package."""
    return os.path.join(os.path.dirname(os.path.abspath(__file__)), "addon")


def bake_file(blend: str, frames: str = "", objects=(), export: str = "", out_dir: str = "", pack: bool = False,
              log=print, error=None, save: bool = True) -> int:
    """`musclerig bake`: opens SHOT.blend in the bpy module, bakes its muscles, saves it (Blender keeps
    the previous version as SHOT.blend1) and optionally exports a cache. Returns the exit code: 0 all
    baked, 1 some muscle failed (named; the others are baked and saved) or the .blend could not be
    saved, 2 bad input. Errors go to `error` (default: `log`). With save=False (`--no-save`, farm bake
    tasks) the .blend is left as it is: see _end_unsaved."""
    error = error or log

    def fail(message: str, code: int) -> int:
        error(f"musclerig bake: error: {message}")
        return code

    if pack and not save:
        return fail("--pack keeps the bakes in the .blend, which --no-save leaves unsaved: give one of them", 2)
    blend = os.path.abspath(blend)
    mr, problem = _open_shot(blend, out_dir)
    if problem:
        return fail(problem, 2)
    import bpy
    from importlib import import_module
    shot = import_module(mr.__name__ + ".io.shot")
    MuscleError = import_module(mr.__name__ + ".muscle.runtime").MuscleError
    scene = bpy.context.scene
    try:
        span = shot.parse_frames(frames) if frames else None
        muscles = shot.shot_muscles(scene, list(objects))
        names = ", ".join(o.name for o in muscles)
        first, last = span or (scene.frame_start, scene.frame_end)
        log(f"musclerig bake: {os.path.basename(blend)}: {len(muscles)} muscle(s) ({names}), frames {first}-{last}")

        def progress(i, n):
            if i == n or i == 1 or i % max(1, n // 10) == 0:
                log(f"musclerig bake: frame {first + i - 1} ({i}/{n})")

        report = shot.bake_shot(scene, muscles, span, export, out_dir, pack, progress=progress, fat=save)
    except MuscleError as exc:
        return fail(str(exc), 2)
    for path in report.bake_files:
        log(f"musclerig bake: wrote {path}")
    for name in report.packed:
        log(f"musclerig bake: packed the bake of '{name}' into the .blend")
    if report.export:
        log(f"musclerig bake: wrote {report.export} ({len(report.exported)} objects)")
    for name, why in report.skipped.items():
        log(f"musclerig bake: not exported: '{name}': {why}")
    for name, n in report.fat.items():
        log(f"musclerig bake: baked the fat of '{name}' over {n} frames (packed in the .blend)")
    for name, why in report.fat_skipped.items():
        error(f"musclerig bake: warning: the fat of '{name}' is not baked: {why}")
    if not save:  # --no-save (farm bake tasks): nothing below runs; the bake files are the record
        return _end_unsaved(blend, report, log, error)
    code = 0
    bake = import_module(mr.__name__ + ".muscle.bake")
    try:
        # another process baking a chunk of this shot may have merged frames since: record what the
        # files hold, and save, while no one else writes them
        everyone = shot.shot_muscles(scene)
        others = [o for o in everyone if o not in muscles]
        with bake.files_locked(everyone):
            bake.record_files(muscles, others)
            save_blend(blend)
        log(f"musclerig bake: saved {blend}")
    except blend_files.BlendSaveError as exc:
        code = fail(f"{exc}; the bake files written are kept. Free some disk space and bake again", 1)
    return 1 if _said_failures(report, error) else code


def save_blend(blend: str) -> None:
    """Saves the open file over `blend` with blend_files.save_atomic: written aside (compressed if
    the file on disk is), checked whole, the previous file kept as `blend`1 (Blender's Save Versions), renamed over. Raises BlendSaveError
    (the file on disk as it was)."""
    import bpy

    compress = blend_files.compressed(blend)

    def write(tmp):
        bpy.ops.wm.save_as_mainfile(filepath=tmp, copy=True, check_existing=False, compress=compress)
    blend_files.save_atomic(blend, write, bpy.context.preferences.filepaths.save_version)


def _open_shot(blend: str, out_dir: str):
    """What `musclerig bake` and `render` do first: check their input, open the .blend in the bpy
    module and load MuscleRig. (the add-on, "") or (None, why not: bad input, exit 2)."""
    if not os.path.isfile(blend):
        return None, f"{blend}: no such file"
    if out_dir:
        problem = _unwritable(out_dir)
        if problem:
            return None, f"--out {out_dir}: {problem}; give a folder you can write to"
    try:
        import bpy
    except ImportError as exc:
        return None, f"the bpy module is missing ({exc}); `make setup` installs it"
    try:
        bpy.ops.wm.open_mainfile(filepath=blend, load_ui=False)
    except RuntimeError as exc:
        return None, f"{blend}: not a .blend Blender can open ({str(exc).strip()})"
    try:
        return load_addon(), ""
    except AddonMissing as exc:
        return None, str(exc)


def _unwritable(folder: str) -> str:
    """Why bake files cannot be written in `folder` (made if missing), or ""."""
    import tempfile
    try:
        os.makedirs(folder, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        return exc.strerror or str(exc)
    return ""


def render_file(blend: str, frames: str = "", out_dir: str = "", log=print, error=None, bakes: str = "") -> int:
    """`musclerig render`: opens SHOT.blend in the bpy module with MuscleRig loaded and renders its
    frames as `blender -b SHOT.blend -a` does (the scene's engine and settings; baked muscles read
    their bake, quasi-static ones are solved on each frame). Writes the scene's output path, or
    DIR/<shot>_NNNN.<ext> with `out_dir`. Does not save the .blend. Returns the exit code: 0 every
    frame written, 1 a frame not written or a muscle, skin or bound mesh stopped by an error
    (named), 2 bad input. Errors go to `error` (default: `log`). With `bakes` (`--bakes DIR`, farm
    render tasks) the muscles use the bake files in that folder, which `musclerig bake --no-save`
    wrote without recording them in the .blend (add-on io/shot.py, use_bakes)."""
    error = error or log

    def fail(message: str, code: int) -> int:
        error(f"musclerig render: error: {message}")
        return code

    blend = os.path.abspath(blend)
    out_dir = os.path.abspath(out_dir) if out_dir else out_dir
    mr, problem = _open_shot(blend, out_dir)
    if problem:
        return fail(problem, 2)
    import bpy
    from importlib import import_module
    shot = import_module(mr.__name__ + ".io.shot")
    status = import_module(mr.__name__ + ".status")
    MuscleError = import_module(mr.__name__ + ".muscle.runtime").MuscleError
    scene = bpy.context.scene
    if scene.camera is None:
        return fail(f"{os.path.basename(blend)}: scene '{scene.name}' has no camera to render from", 2)
    try:
        first, last = shot.parse_frames(frames) if frames else (scene.frame_start, scene.frame_end)
    except MuscleError as exc:
        return fail(str(exc), 2)
    if bakes:
        try:
            for name, path in shot.use_bakes(scene, bakes, (first, last)):
                log(f"musclerig render: '{name}' reads its bake {_shown(path)}")
        except MuscleError as exc:
            return fail(str(exc), 2)
    if out_dir:
        scene.render.filepath = os.path.join(out_dir, os.path.splitext(os.path.basename(blend))[0] + "_")
    log(f"musclerig render: {os.path.basename(blend)}: frames {first}-{last}, {scene.render.engine}, "
        f"{scene.render.resolution_x}x{scene.render.resolution_y}")
    missing, stopped = [], {}
    for frame in range(first, last + 1):
        # As `blender -f N`: one frame rendered as an animation of that frame, numbered by the output path.
        scene.frame_start = scene.frame_end = frame
        path = bpy.path.abspath(scene.render.frame_path(frame=frame))
        try:
            bpy.ops.render.render(animation=True, scene=scene.name)
        except RuntimeError as exc:
            return fail(f"frame {frame}: the render failed ({str(exc).strip()})", 1)
        for name, message in status.ERRORS.items():
            stopped.setdefault(name, (frame, message))
        if os.path.isfile(path):
            log(f"musclerig render: wrote {_shown(path)}")
        else:
            missing.append(frame)
            error(f"musclerig render: error: frame {frame}: {path} was not written")
    for name, (frame, message) in stopped.items():
        error(f"musclerig render: error: from frame {frame}: {message}")
    if missing or stopped:
        return 1
    return 0


def _shown(path: str) -> str:
    """A path as said to the user: relative to the current folder when it is inside it."""
    rel = os.path.relpath(path)
    return path if rel.startswith("..") else rel


# ---- `musclerig bake --no-save` (farm bake tasks) -------------------------------------------------------------

def _end_unsaved(blend: str, report, log, error) -> int:
    """How `musclerig bake --no-save` ends: the .blend is neither saved nor recorded in, so bake tasks of
    one shot run at once never overwrite each other's record of what they baked (each writes only its
    own muscles' bake files, atomically and under the bake folder's lock); renders find the bakes from
    the files (`musclerig render --bakes DIR`). The exit code as bake_file's."""
    log(f"musclerig bake: {blend} not saved (--no-save): the bake files are the record (musclerig render --bakes)")
    return 1 if _said_failures(report, error) else 0


def _said_failures(report, error) -> bool:
    """Names each muscle whose bake failed, then how many; whether any did."""
    for name, message in report.failed.items():
        error(f"musclerig bake: error: {message}")
    if report.failed:
        error(f"musclerig bake: {len(report.failed)} muscle(s) failed: {', '.join(sorted(report.failed))}; "
              f"the other {len(report.baked)} are baked")
    return bool(report.failed)
