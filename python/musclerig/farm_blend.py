"""`musclerig farm`: reads a shot in the bpy module and writes its farm job (musclerig.farm makes the
graph and the files; this module only reads the .blend: frames, muscles, contact, output)."""

from __future__ import annotations

import os

from . import farm


def shot_of(blend: str, root: str, frames: str = "", bakes: str = "", renders: str = ""):
    """(farm.Shot, problem) for an opened .blend (bpy.data.filepath == blend): its muscles (the add-on's
    io.shot.farm_muscles), the frames, and the bake and render folders relative to `root`. A problem is
    bad input (exit 2), named."""
    import bpy
    from importlib import import_module
    from .blender import addon
    mr = addon()
    shot = import_module(mr.__name__ + ".io.shot")
    MuscleError = import_module(mr.__name__ + ".muscle.runtime").MuscleError
    scene = bpy.context.scene
    name = os.path.basename(blend)
    if scene.camera is None:
        return None, f"{name}: scene '{scene.name}' has no camera to render from; add one"
    if scene.render.is_movie_format:
        return None, (f"{name}: scene '{scene.name}' renders to a movie ({scene.render.image_settings.file_format}); "
                      f"render tasks write frames: choose an image format (PNG, EXR, ...) in Output Properties")
    try:
        first, last = shot.parse_frames(frames) if frames else (scene.frame_start, scene.frame_end)
    except MuscleError as exc:
        return None, str(exc)
    blend_rel = os.path.relpath(blend, root).replace(os.sep, "/")
    here = os.path.dirname(blend_rel)
    try:
        bakes_rel = farm.check_relative(bakes or (here + "/musclerig_cache" if here else "musclerig_cache"), "--bakes")
        renders_rel = farm.check_relative(renders or (here + "/frames" if here else "frames"), "--renders")
    except farm.FarmError as exc:
        return None, str(exc)
    # A fat layer's jiggle follows from frame to frame and its bake lives in the .blend, which farm
    # tasks do not save: render chunks can show it only from a fat bake made before the job.
    unbaked = shot.unbaked_fat(scene)
    if unbaked:
        return None, (f"{name}: the fat layer of {', '.join(repr(n) for n in unbaked)} has no bake, and render "
                      f"chunks cannot simulate it from the start frame: bake it first (`musclerig bake {name}` on one "
                      f"machine bakes the muscles and the fat and saves the .blend; or Bake Fat), or set its Fat to 0")
    muscles = tuple(farm.Muscle(n, dyn, touches) for n, dyn, touches in shot.farm_muscles(scene))
    # a dynamic muscle is simulated from the scene's start frame: its bake starts there (or earlier)
    return farm.Shot(blend_rel, first, last, muscles, bake_start=min(first, scene.frame_start), bakes=bakes_rel,
                     renders=renders_rel), ""


def farm_file(blend: str, engine: str, chunk: int = 10, out_dir: str = "", root: str = "", frames: str = "",
              bakes: str = "", renders: str = "", log=print, error=None) -> int:
    """`musclerig farm`: writes the job of SHOT.blend for `engine` ("openjd": a job template in a
    Deadline Cloud job bundle; "flamenco": the job type and the job) into `out_dir` (default
    `<shot>_<engine>` beside the .blend), and nowhere else. Returns the exit code: 0 written, 1 not
    written (a full disk), 2 bad input. Errors go to `error` (default: `log`)."""
    from .blender import _open_shot, _unwritable
    error = error or log

    def fail(message: str, code: int) -> int:
        error(f"musclerig farm: error: {message}")
        return code

    if engine not in farm.ENGINES:
        return fail(f"--engine {engine}: choose one of {', '.join(farm.ENGINES)}", 2)
    blend = os.path.abspath(blend)
    root = os.path.abspath(root) if root else os.path.dirname(blend)
    if not os.path.isdir(root):
        return fail(f"--root {root}: no such folder", 2)
    if os.path.isfile(blend) and os.path.commonpath([os.path.realpath(blend), os.path.realpath(root)]) \
            != os.path.realpath(root):
        return fail(f"{blend} is not inside the shot root {root}: every path of a job is relative to the root; give a "
                    f"--root that holds it", 2)
    stem = os.path.splitext(os.path.basename(blend))[0]
    out_dir = os.path.abspath(out_dir) if out_dir else os.path.join(os.path.dirname(blend), f"{stem}_{engine}")
    if chunk < 1:
        return fail(f"--chunk {chunk}: give a number of frames per render task, 1 or more", 2)
    mr, problem = _open_shot(blend, "")
    if problem:
        return fail(problem, 2)
    shot, problem = shot_of(blend, root, frames, bakes, renders)
    if problem:
        return fail(problem, 2)
    try:
        p = farm.plan(shot, chunk)
        files = farm.openjd_bundle(p, root, out_dir) if engine == "openjd" else farm.flamenco_files(p, root)
    except farm.FarmError as exc:
        return fail(str(exc), 2)
    problem = _unwritable(out_dir)
    if problem:
        return fail(f"--out {out_dir}: {problem}; give a folder you can write to", 2)
    log(f"musclerig farm: {os.path.basename(blend)}: {len(p.bakes)} bake task(s), {len(p.renders)} render task(s) "
        f"of frames {shot.frame_start}-{shot.frame_end}")
    for t in p.bakes:
        log(f"musclerig farm:   {t.name}")
    if p.solved_where_rendered:
        log(f"musclerig farm:   no bake task (quasi-static, solved where the frames render): "
            f"{', '.join(p.solved_where_rendered)}")
    from .bake_files import BakeFileError
    try:
        written = farm.write_files(files, out_dir)
    except BakeFileError as exc:
        return fail(str(exc), 1)
    for path in written:
        log(f"musclerig farm: wrote {path}")
    return 0
