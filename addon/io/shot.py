"""A whole shot baked in one call: what the command-line bake (`musclerig bake`), farms and the
*Bake Shot* operator run.

`bake_shot` bakes the chosen muscles over a frame range (muscle/bake.py: every muscle in one pass,
a failing muscle stops alone and writes nothing), optionally packs the bakes into the .blend,
optionally exports the baked objects as an Alembic or USD cache (io/cache_export.py), and returns
a `ShotReport` saying what was written and what failed. Saving the .blend is the caller's choice.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import bpy

from ..muscle import bake, runtime
from ..muscle.runtime import MuscleError

EXPORT_FORMATS = {"abc": "ABC", "usd": "USD"}  # command-line name -> the exporter's format


@dataclass
class ShotReport:
    frame_start: int
    frame_end: int
    baked: list[str] = field(default_factory=list)          # muscles baked
    bake_files: list[str] = field(default_factory=list)     # their bake files
    failed: dict[str, str] = field(default_factory=dict)    # muscle -> message (nothing written for it)
    packed: list[str] = field(default_factory=list)         # muscles whose bake is packed in the .blend
    export: str = ""                                         # the cache written, if any
    exported: list[str] = field(default_factory=list)       # the objects in it
    skipped: dict[str, str] = field(default_factory=dict)   # object -> why it was left out of the cache
    fat: dict[str, int] = field(default_factory=dict)       # bound mesh -> frames of its fat baked (packed in it)
    fat_skipped: dict[str, str] = field(default_factory=dict)  # bound mesh with fat on -> why its fat was not baked

    @property
    def ok(self) -> bool:
        return not self.failed


def parse_frames(text: str) -> tuple[int, int]:
    """'A-B' (or a single frame 'A') as (A, B); negative frames are allowed ('-10--1')."""
    import re
    m = re.fullmatch(r"\s*(-?\d+)\s*(?:-\s*(-?\d+)\s*)?", text or "")
    if not m:
        raise MuscleError(f"frames '{text}': give a range as A-B, e.g. 1-48")
    a = int(m.group(1))
    b = int(m.group(2)) if m.group(2) is not None else a
    if b < a:
        raise MuscleError(f"frames '{text}': the range is empty (the end comes before the start)")
    return a, b


def shot_muscles(scene, names=None) -> list:
    """The scene's muscles, or those named (each name checked: an unknown or non-muscle object is
    refused by name)."""
    muscles = runtime.muscle_objects(scene)
    if not names:
        return muscles
    by_name = {o.name: o for o in muscles}
    out = []
    for name in names:
        if name not in by_name:
            obj = bpy.data.objects.get(name)
            what = "is not in the scene" if obj is None or scene not in obj.users_scene else "is not a muscle"
            raise MuscleError(f"object '{name}' {what}; muscles in scene '{scene.name}': "
                              f"{', '.join(sorted(by_name)) or 'none'}")
        out.append(by_name[name])
    return out


def set_bake_folder(objects, folder: str) -> str:
    """Points these muscles' bakes at a folder, relative to the .blend where it can be (`//...`)."""
    folder = os.path.abspath(folder)
    path = folder
    if bpy.data.filepath:
        try:
            path = bpy.path.relpath(folder)
        except ValueError:  # another drive: stays absolute
            pass
    for obj in objects:
        obj.musclerig_muscle.bake_directory = path
    return path


def bake_shot(scene, objects=None, frames=None, export: str = "", out_dir: str = "", pack: bool = False,
              progress=None, fat: bool = True) -> ShotReport:
    """Bakes the shot's muscles (all, or `objects`) over `frames` (default: the scene's range).

    out_dir: the bake files and the cache go there (default: each muscle's bake folder, next to
    the .blend, and the cache beside the .blend). export: "", "abc" or "usd". progress(i, n) per
    frame. fat: also bake the fat layers (bake_fat_layers; False for a caller that will not save the
    .blend, where a fat bake lives). Muscles that fail are reported in `failed` with nothing written for them; a cache then
    holds only the muscles that baked (skins and bound meshes, which read every muscle, are left
    out and listed in `skipped`)."""
    if not bpy.data.filepath:
        raise MuscleError("save the .blend first: bakes are kept next to it")
    fmt = ""
    if export:
        fmt = EXPORT_FORMATS.get(export.lower())
        if fmt is None:
            raise MuscleError(f"export '{export}': choose one of {', '.join(EXPORT_FORMATS)}")
    start, end = frames if frames else (scene.frame_start, scene.frame_end)
    muscles = list(objects) if objects is not None else shot_muscles(scene)
    if not muscles:
        raise MuscleError(f"scene '{scene.name}' has no muscles to bake")
    if out_dir:
        set_bake_folder(muscles, out_dir)
    report = ShotReport(start, end)
    current = scene.frame_current
    try:
        written, failed = bake.bake(muscles, scene, start, end, progress=progress)
    finally:
        scene.frame_set(current)
    report.bake_files = list(written)
    report.failed = dict(failed)
    report.baked = [o.name for o in muscles if o.name not in failed]
    if pack:
        for obj in muscles:
            if obj.name not in failed:
                bake.pack(obj)
                report.packed.append(obj.name)
    if fat:
        bake_fat_layers(scene, report,
                        whole=objects is None or {o.name for o in muscles} >= {o.name for o in shot_muscles(scene)})
    else:
        for obj in fat_meshes(scene):
            report.fat_skipped[obj.name] = ("a fat bake lives in the .blend, which is not saved here (--no-save); bake "
                                            "it where the .blend is saved")
    if fmt:
        _export(scene, report, muscles, fmt, out_dir)
    return report


def fat_meshes(scene) -> list:
    """The scene's bound meshes whose fat layer is on (Mode Ride and Fat above 0): each frame of
    their jiggle follows from the one before, so a shot bakes it with its muscles."""
    from ..skin import bound_stage
    return [o for o in bound_stage.bound_objects(scene) if int(o.musclerig_bound.mode) == 1 and
            o.musclerig_bound.fat > 0]


def unbaked_fat(scene) -> list[str]:
    """The fat_meshes with no fat bake packed in them."""
    from ..skin import bound_stage
    return [o.name for o in fat_meshes(scene) if bound_stage.FAT_BAKE_ID not in o]


def bake_fat_layers(scene, report: ShotReport, whole: bool = True) -> None:
    """After the muscles: every fat layer baked over the scene's range, played through the muscles'
    new bakes (skin/bind.bake_fat, packed in the mesh: saved with the .blend), so renders in any
    order and on any machine show the played jiggle. Not baked, and said in `fat_skipped`: when a
    muscle failed (the fat would ride on its old shapes), when not all the shot's muscles were baked
    (`whole` False: a farm's per-muscle task), or when the frames baked are not the scene's range
    (the fat is simulated from its start; bake the whole range, or Bake Fat)."""
    from ..skin import bind
    meshes = fat_meshes(scene)
    if not meshes:
        return
    why = ""
    if not whole:
        why = ("only some of the shot's muscles were baked (--objects): the fat rides on all of them; bake it with "
               "all (musclerig bake without --objects, or Bake Fat)")
    elif report.failed:
        why = "a muscle's bake failed (" + ", ".join(sorted(report.failed)) + "): its jiggle would ride on old shapes"
    elif report.frame_start != scene.frame_start or report.frame_end < scene.frame_end:
        why = (f"the frames baked ({report.frame_start}-{report.frame_end}) are not the scene's range "
               f"({scene.frame_start}-{scene.frame_end}), which the fat is simulated over from its start")
    current = scene.frame_current
    try:
        for obj in meshes:
            if why:
                report.fat_skipped[obj.name] = why + "; its earlier fat bake, if any, is kept"
                continue
            try:
                report.fat[obj.name] = bind.bake_fat(obj, scene)
            except bind.BindError as exc:
                report.fat_skipped[obj.name] = str(exc)
    finally:
        scene.frame_set(current)


def _export(scene, report: ShotReport, muscles, fmt: str, out_dir: str) -> None:
    from . import cache_export
    ok = {o.name for o in muscles if o.name not in report.failed}
    objects = []
    for obj in cache_export.cache_objects(scene):
        if obj.musclerig_muscle.enabled:
            if obj.name in ok:
                objects.append(obj)
            elif obj.name in report.failed:
                report.skipped[obj.name] = "its bake failed"
            else:
                report.skipped[obj.name] = "not among the muscles baked"
        elif report.failed:
            report.skipped[obj.name] = "it reads the muscles, and one failed: " + ", ".join(sorted(report.failed))
        else:
            objects.append(obj)
    if not objects:
        return
    stem = os.path.splitext(os.path.basename(bpy.data.filepath))[0]
    folder = os.path.abspath(out_dir) if out_dir else os.path.dirname(bpy.data.filepath)
    path = os.path.join(folder, f"{stem}.{fmt.lower()}")
    os.makedirs(folder, exist_ok=True)
    report.export = cache_export.export_cache(scene, objects, path, fmt, report.frame_start, report.frame_end)
    report.exported = [o.name for o in objects]


# ---- farms (musclerig farm, musclerig render --bakes) --------------------------------------------------------

def farm_muscles(scene) -> list[tuple[str, bool, tuple[str, ...]]]:
    """The scene's muscles as a farm job needs them: [(name, dynamic, names of the muscles it can
    touch)] (contact: muscle/contact.py's rule, whatever the colliders), in the scene's order."""
    from ..muscle import contact
    muscles = shot_muscles(scene)
    touches = contact.wanted_in_scene(scene, [(o, None, None) for o in muscles])
    return [(o.name, o.musclerig_muscle.mode != "QUASI_STATIC", tuple(touches[o.name][1])) for o in muscles]


def use_bakes(scene, folder: str, frames: tuple[int, int]) -> list[tuple[str, str]]:
    """What a farm's render task does first (`musclerig render --bakes DIR`): each muscle uses the
    bake in `folder` that a bake task wrote (`musclerig bake --objects NAME --out DIR --no-save`: the
    .blend does not record it, the file is the record), under the name its bake has
    (`<shot>.<object>.npz`). The shot is not saved. Returns [(muscle, bake file)].

    Refused by name (MuscleError), before anything renders: a folder that is not there, a dynamic
    muscle with no bake there (nor one its .blend records) or whose bake does not cover `frames` or
    was made with another set-up (the shot changed after its bake task ran), a bake that is not a
    bake. A quasi-static muscle without a usable bake there is solved at each frame, as always."""
    from musclerig import bake_files
    folder = os.path.abspath(folder)
    if not os.path.isdir(folder):
        raise MuscleError(f"--bakes {folder}: no such folder; give the folder the bake tasks wrote to (their --out)")
    first, last = frames
    used, problems = [], []
    for obj in shot_muscles(scene):
        s = obj.musclerig_muscle
        dynamic = s.mode != "QUASI_STATIC"
        recorded = (s.bake_directory, s.bake_file, s.baked, s.bake_start, s.bake_end)
        set_bake_folder([obj], folder)
        path = bake.bake_path(obj, new=True)
        found = None
        if os.path.lexists(path):
            try:
                found = bake_files.read(path, f"the bake of '{obj.name}' ({path})")
            except bake_files.BakeFileError as exc:
                problems.append(f"{exc}; bake it again")
                continue
            if found.signature != runtime.signature(obj):
                if dynamic:
                    problems.append(f"the bake of '{obj.name}' ({path}) was made with another set-up (the shot changed "
                                    f"after its bake task ran); bake it again")
                    continue
                found = None
            elif dynamic and (found.span[0] > first or found.span[1] < last):
                problems.append(f"the bake of '{obj.name}' ({path}) holds frames {found.span[0]}-{found.span[1]}, not "
                                f"every frame of {first}-{last}; bake frames {first}-{last} (from the scene's start)")
                continue
        if found is None:
            s.bake_directory, s.bake_file, s.baked, s.bake_start, s.bake_end = recorded  # as the .blend has it
            if dynamic and not (s.baked and s.bake_start <= first and s.bake_end >= last):
                problems.append(f"muscle '{obj.name}' is dynamic and has no bake in {folder} ({os.path.basename(path)}); "
                                f"run its bake task (musclerig bake SHOT --objects NAME --out {folder} --no-save) first")
            continue
        s.baked, s.bake_file = True, os.path.basename(path)
        s.bake_start, s.bake_end = found.span
        if bake.is_packed(obj):  # the packed copy would be read first: this file is the newer bake
            del obj[bake.PACKED]
        runtime.STALE_BAKES.discard(obj.name)
        runtime.drop(obj.name)
        used.append((obj.name, path))
    if problems:
        raise MuscleError("; ".join(problems))
    return used
