"""Farm jobs for a shot (no bpy): the task graph, and the job files of Open Job Description (a job
template, and a job bundle for AWS Deadline Cloud) and of Flamenco (a job type and a job).

A shot's dynamic muscles follow from frame to frame, so they are baked before anything renders;
their quasi-static muscles, skins and bound meshes are each a function of the frame and are computed
where the frames render. `plan` makes the graph:

- **bake tasks**: one per dynamic muscle, all independent (they run in parallel). Muscles that can
  touch (contact, `touches`) are simulated together, so each set of muscles in contact with one
  another is one task (quasi-static partners of a dynamic muscle included: a single machine bakes
  them together too). A muscle set with no dynamic muscle has no bake task. A bake task writes only
  its own muscles' bake files (atomically, under the bake folder's lock: `musclerig bake --objects ...
  --no-save`) and never saves the .blend, so parallel tasks never touch each other's output.
- **render tasks**: the frame range in chunks of `chunk` frames, each frame in exactly one chunk;
  every chunk depends on every bake task (each frame shows every muscle) and finds the bakes from
  their files (`musclerig render --bakes DIR`).

Every path in a job is relative to a *shot root* that the farm maps (an Open Job Description PATH
parameter, which path mapping rules rewrite; Flamenco's `shot_root` setting, which its two-way
variables rewrite). Names go into jobs as whole arguments (never through a shell); the few
characters a job format itself would read are refused by name (`check_openjd`, `check_flamenco`).
"""

from __future__ import annotations

import json
import os
import posixpath
import re
from dataclasses import dataclass, field

ENGINES = ("openjd", "flamenco")
FLAMENCO_JOB_TYPE = "musclerig-shot"  # the job type's name: its file's stem with '_' as '-' (Flamenco's rule)
FLAMENCO_SCRIPT = "musclerig_shot.js"
OPENJD_FILES = ("template.json", "parameter_values.json", "asset_references.json")
OPENJD_MAX_TASKS = 1024  # values of one task parameter (jobtemplate-2023-09)
# What Flamenco bake and render commands run inside the farm's Blender: MuscleRig's own command line
# (the same `musclerig bake` / `render` as the Open Job Description job), its arguments after `--`.
# A constant: no name or path is ever part of the Python code.
BLENDER_EXPR = "import sys; from musclerig.cli import main; sys.exit(main(sys.argv[sys.argv.index('--') + 1:]))"


class FarmError(ValueError):
    """A shot or option a farm job cannot be made for; the message names it and says what to do."""


@dataclass(frozen=True)
class Muscle:
    name: str
    dynamic: bool
    touches: tuple[str, ...] = ()  # the muscles it can touch (contact), either way round


@dataclass(frozen=True)
class Shot:
    """What a farm job needs of a shot: its .blend relative to the shot root (POSIX separators),
    the frames to render, the frames bakes cover (a dynamic muscle is simulated from the scene's
    start), its muscles, and the folders (relative to the root) for bakes and rendered frames."""
    blend: str
    frame_start: int
    frame_end: int
    muscles: tuple[Muscle, ...]
    bake_start: int | None = None  # default: frame_start
    bakes: str = "musclerig_cache"
    renders: str = "frames"

    @property
    def stem(self) -> str:
        return posixpath.splitext(posixpath.basename(self.blend))[0]

    @property
    def bake_range(self) -> tuple[int, int]:
        return (self.frame_start if self.bake_start is None else self.bake_start), self.frame_end


@dataclass(frozen=True)
class BakeTask:
    muscles: tuple[str, ...]  # baked together, in one process

    @property
    def name(self) -> str:
        return "bake " + ", ".join(self.muscles)


@dataclass(frozen=True)
class RenderTask:
    first: int
    last: int

    @property
    def frames(self) -> str:
        return f"{self.first}-{self.last}"

    @property
    def name(self) -> str:
        return f"render {self.frames}"


@dataclass(frozen=True)
class Plan:
    shot: Shot
    bakes: tuple[BakeTask, ...]
    renders: tuple[RenderTask, ...]
    solved_where_rendered: tuple[str, ...] = field(default=())  # quasi-static muscles with no bake task

    def render_needs(self, task: RenderTask) -> tuple[BakeTask, ...]:
        """The bake tasks a render chunk waits for: all of them (every frame shows every muscle)."""
        return self.bakes


# ---- the graph -----------------------------------------------------------------------------------------

def frame_chunks(first: int, last: int, chunk: int) -> list[tuple[int, int]]:
    """first..last in consecutive chunks of `chunk` frames (the last one may be shorter)."""
    if chunk < 1:
        raise FarmError(f"--chunk {chunk}: give a number of frames per render task, 1 or more")
    if last < first:
        raise FarmError(f"frames {first}-{last}: the range is empty (the end comes before the start)")
    return [(a, min(a + chunk - 1, last)) for a in range(first, last + 1, chunk)]


def contact_sets(muscles) -> list[tuple[str, ...]]:
    """The muscles in sets that touch one another (connected through `touches`, either way round),
    each in the shot's order, the sets in the order of their first muscle."""
    order = [m.name for m in muscles]
    parent = {n: n for n in order}

    def find(n):
        while parent[n] != n:
            parent[n] = parent[parent[n]]
            n = parent[n]
        return n

    for m in muscles:
        for other in m.touches:
            if other in parent:
                a, b = find(m.name), find(other)
                if a != b:
                    parent[max(a, b, key=order.index)] = min(a, b, key=order.index)
    sets: dict[str, list[str]] = {}
    for n in order:
        sets.setdefault(find(n), []).append(n)
    return [tuple(s) for s in sets.values()]


def plan(shot: Shot, chunk: int) -> Plan:
    """The task graph of the module's docstring."""
    names = [m.name for m in shot.muscles]
    if len(set(names)) != len(names):
        raise FarmError("two muscles share a name: " + ", ".join(sorted({n for n in names if names.count(n) > 1})))
    renders = tuple(RenderTask(a, b) for a, b in frame_chunks(shot.frame_start, shot.frame_end, chunk))
    dynamic = {m.name for m in shot.muscles if m.dynamic}
    bakes = tuple(BakeTask(s) for s in contact_sets(shot.muscles) if dynamic.intersection(s))
    baked = {n for t in bakes for n in t.muscles}
    return Plan(shot, bakes, renders, tuple(n for n in names if n not in baked))


# ---- checks --------------------------------------------------------------------------------------------

def check_relative(path: str, what: str) -> str:
    """A path inside the shot root, as POSIX: relative, no '..', not empty; else FarmError."""
    p = path.replace("\\", "/")
    parts = [x for x in p.split("/") if x not in ("", ".")]
    if not parts or p.startswith("/") or re.match(r"^[A-Za-z]:", p) or ".." in parts or "\0" in p:
        raise FarmError(f"{what} '{path}': give a folder relative to the shot root, inside it (no '..', not "
                        f"absolute)")
    return "/".join(parts)


def _all_texts(shot: Shot):
    yield "the shot's file", shot.blend
    yield "the bake folder", shot.bakes
    yield "the render folder", shot.renders
    for m in shot.muscles:
        yield f"muscle '{m.name}'", m.name


def check_openjd(shot: Shot) -> None:
    """Open Job Description reads '{{' and '}}' anywhere in a template's strings as an expression,
    and has no way to write them otherwise: a name or path holding either is refused by name."""
    for what, text in _all_texts(shot):
        if "{{" in text or "}}" in text:
            raise FarmError(f"{what}: '{text}' holds '{{{{' or '}}}}', which an Open Job Description template "
                            f"reads as an expression; rename it")


def check_flamenco(shot: Shot) -> None:
    """The Flamenco Manager replaces '{name}' in commands with its variables (`{blender}`): a name or
    relative path holding '{...}' is refused by name."""
    for what, text in _all_texts(shot):
        if re.search(r"\{[^{}]*\}", text):
            raise FarmError(f"{what}: '{text}' holds '{{...}}', which the Flamenco Manager replaces with its "
                            f"variables; rename it")


# ---- Open Job Description --------------------------------------------------------------------------------

def _ojd_args(kind: str, shot: Shot, *rest: str) -> list[str]:
    return [kind, "{{Param.ShotRoot}}/" + shot.blend, *rest]


def openjd_template(p: Plan, root_default: str = ".") -> dict:
    """The job template (jobtemplate-2023-09) of a plan: a Bake step (one task per muscle that bakes
    alone, a task parameter `Muscle`), one step per set of muscles in contact (named 'Bake together
    N'), and a Render step (a task per chunk, task parameter `Frames`) that depends on every bake
    step. `root_default`: the ShotRoot parameter's default, relative to the template's folder."""
    shot = p.shot
    check_openjd(shot)
    single = [t for t in p.bakes if len(t.muscles) == 1]
    together = [t for t in p.bakes if len(t.muscles) > 1]
    for n, what in ((len(p.renders), "render chunks: give a larger --chunk"),
                    (len(single), "dynamic muscles baking alone: submit them in two jobs, or to Flamenco")):
        if n > OPENJD_MAX_TASKS:
            raise FarmError(f"{n} {what}; an Open Job Description step holds at most {OPENJD_MAX_TASKS} tasks")
    first, last = shot.bake_range
    root = "{{Param.ShotRoot}}/"

    def bake_args(objects: list[str]) -> list[str]:
        return _ojd_args("bake", shot, *objects, f"--frames={first}-{last}", f"--out={root}{shot.bakes}",
                         "--no-save")

    steps = []
    if single:
        steps.append({
            "name": "Bake",
            "description": "Bakes one dynamic muscle a task (the tasks run in parallel); each writes only its own "
                           "bake file and does not save the .blend.",
            "parameterSpace": {"taskParameterDefinitions": [
                {"name": "Muscle", "type": "STRING", "range": [t.muscles[0] for t in single]}]},
            "script": {"actions": {"onRun": {"command": "{{Param.MuscleRig}}",
                                             "args": bake_args(["--objects={{Task.Param.Muscle}}"])}}},
        })
    for i, t in enumerate(together, 1):
        steps.append({
            "name": f"Bake together {i}",
            "description": ("Bakes muscles that touch one another, together: " + ", ".join(t.muscles))[:2000],
            "script": {"actions": {"onRun": {"command": "{{Param.MuscleRig}}",
                                             "args": bake_args([f"--objects={n}" for n in t.muscles])}}},
        })
    render_args = ["--frames={{Task.Param.Frames}}", f"--out={root}{shot.renders}"]
    if p.bakes:
        render_args.insert(1, f"--bakes={root}{shot.bakes}")
    render = {
        "name": "Render",
        "description": "Renders the frames in chunks; quasi-static muscles, skins and bound meshes are computed "
                       "here, baked muscles read their bake files.",
        "parameterSpace": {"taskParameterDefinitions": [
            {"name": "Frames", "type": "STRING", "range": [t.frames for t in p.renders]}]},
        "script": {"actions": {"onRun": {"command": "{{Param.MuscleRig}}",
                                         "args": _ojd_args("render", shot, *render_args)}}},
    }
    if steps:
        render["dependencies"] = [{"dependsOn": s["name"]} for s in steps]
    steps.append(render)
    return {
        "specificationVersion": "jobtemplate-2023-09",
        "name": f"MuscleRig {shot.stem}"[:128],
        "description": f"MuscleRig shot {shot.blend}: bakes its dynamic muscles, then renders frames "
                       f"{shot.frame_start}-{shot.frame_end} (written by `musclerig farm`).",
        "parameterDefinitions": [
            {"name": "ShotRoot", "type": "PATH", "objectType": "DIRECTORY", "dataFlow": "INOUT",
             "default": root_default,
             "description": "The shot root as the workers see it; every path of the job is relative to it.",
             "userInterface": {"control": "CHOOSE_DIRECTORY", "label": "Shot Root"}},
            {"name": "MuscleRig", "type": "STRING", "default": "musclerig",
             "description": "The musclerig command on the workers (MuscleRig's package with the bpy module).",
             "userInterface": {"control": "LINE_EDIT", "label": "musclerig Command"}},
        ],
        "steps": steps,
    }


def openjd_bundle(p: Plan, root: str, out_dir: str) -> dict[str, bytes]:
    """The files of a Deadline Cloud job bundle (the template, its parameter values, its assets),
    by name; `root`: the shot root here (absolute), `out_dir`: where the bundle goes."""
    shot = p.shot
    rel = os.path.relpath(root, out_dir).replace(os.sep, "/")
    template = openjd_template(p, rel)
    values = {"parameterValues": [{"name": "ShotRoot", "value": root}]}
    assets = {"assetReferences": {
        "inputs": {"filenames": [os.path.join(root, *shot.blend.split("/"))], "directories": []},
        "outputs": {"directories": [os.path.join(root, *shot.bakes.split("/")),
                                    os.path.join(root, *shot.renders.split("/"))]},
        "referencedPaths": []}}
    return {name: (json.dumps(doc, indent=2, ensure_ascii=False) + "\n").encode()
            for name, doc in zip(OPENJD_FILES, (template, values, assets))}


# ---- Flamenco ---------------------------------------------------------------------------------------------

def flamenco_script() -> str:
    """The job type (a JavaScript file for the Flamenco Manager's `scripts/` folder)."""
    with open(os.path.join(os.path.dirname(os.path.abspath(__file__)), FLAMENCO_SCRIPT), encoding="utf-8") as f:
        return f.read()


def flamenco_job(p: Plan, root: str, platform: str = "linux", priority: int = 50) -> dict:
    """The job to submit to the Manager (`POST /api/v3/jobs`) for the job type: the plan's bake
    sets and chunk size as settings; `root`: the shot root as the submitter sees it."""
    shot = p.shot
    check_flamenco(shot)
    chunk = max((t.last - t.first + 1 for t in p.renders), default=1)
    first, _ = shot.bake_range
    return {
        "name": f"MuscleRig {shot.stem}",
        "type": FLAMENCO_JOB_TYPE,
        "priority": priority,
        "submitter_platform": platform,
        "settings": {
            "shot_root": root,
            "shot_blend": shot.blend,
            "frame_start": shot.frame_start,
            "frame_end": shot.frame_end,
            "bake_start": first,
            "chunk_size": chunk,
            "bake_groups": json.dumps([list(t.muscles) for t in p.bakes], ensure_ascii=False),
            "bakes_dir": shot.bakes,
            "renders_dir": shot.renders,
        },
        "metadata": {"musclerig.solved_where_rendered": ", ".join(p.solved_where_rendered)},
    }


def flamenco_files(p: Plan, root: str) -> dict[str, bytes]:
    return {FLAMENCO_SCRIPT: flamenco_script().encode(),
            "job.json": (json.dumps(flamenco_job(p, root), indent=2, ensure_ascii=False) + "\n").encode()}


# ---- writing ----------------------------------------------------------------------------------------------

def write_files(files: dict[str, bytes], out_dir: str) -> list[str]:
    """Writes each file into out_dir (and nowhere else: plain names only), atomically."""
    from .bake_files import write_atomic
    written = []
    for name, data in files.items():
        if name != os.path.basename(name) or name.startswith("."):
            raise FarmError(f"'{name}' is not a plain file name")  # never: the names are this module's
        path = os.path.join(out_dir, name)
        write_atomic(path, data, f"the job file {name}", kind="job file",
                     advice="Free some disk space or choose another --out folder, then run musclerig farm again")
        written.append(path)
    return written
