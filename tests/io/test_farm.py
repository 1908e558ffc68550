"""Farm jobs for a shot (issue 23, items 3 and 4): `musclerig farm` writes an Open Job Description
job (template and Deadline Cloud job bundle) or a Flamenco job type and job; bake tasks per dynamic
muscle run in parallel and never save the .blend (`musclerig bake --objects ... --no-save`), render
chunks depend on them and find the bakes from the files (`musclerig render --bakes DIR`).

The graph is read back the way each farm reads it: the template through Open Job Description's own
model (openjd-model: the steps, every task's parameters and its command line resolved) and `openjd
check`; the Flamenco job type compiled by Node.js against a stand-in of the Manager's job-compiler
API (flamenco_manager.js). The shot (two dynamic muscles, one named like a shell injection, one
quasi-static, 8 frames, Workbench at 72x96) is run by `openjd run` and by the Flamenco job's commands
(through the docs' stand-in of Blender's executable), and every frame is compared, pixel for pixel,
with a single-machine `musclerig bake` then `musclerig render` of the same shot."""

import hashlib
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from musclerig import farm

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
BIN = Path(sys.executable).parent
STANDIN = HERE / "flamenco_manager.js"
BLENDER_STANDIN = ROOT / "tests" / "docs" / "blender_command.py"
TIMEOUT = 300

FRAMES = 8
CHUNK = 2
DYNAMIC = ("biceps", "l biceps; $(touch PWNED) 'x\"")  # spaces, quotes, a command substitution, a semicolon
STATIC = "forearm"


def tool(name: str) -> str:
    """A tool `make setup` installs: the venv's openjd (requirements*.txt), Node.js (APT_PACKAGES). Missing
    is a failure, not a skip."""
    found = shutil.which(name, path=f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}")
    assert found, (f"'{name}' is not installed: `make setup` installs it (openjd-cli in requirements.txt and "
                   f"requirements-bpy5.txt, nodejs in the Makefile's APT_PACKAGES)")
    return found


def run(args, timeout=TIMEOUT, **kw):
    return subprocess.run([str(a) for a in args], capture_output=True, text=True, timeout=timeout, **kw)


def a_shot(**kw) -> farm.Shot:
    """A shot description as `musclerig farm` reads it from a .blend: biceps and 'l biceps...' dynamic,
    quad quasi-static, and (in_contact) two more that touch: a dynamic one and a quasi-static one."""
    muscles = [farm.Muscle(DYNAMIC[0], True), farm.Muscle(DYNAMIC[1], True), farm.Muscle(STATIC, False)]
    if kw.pop("in_contact", False):
        muscles += [farm.Muscle("deltoid", True, ("pec",)), farm.Muscle("pec", False, ())]
    args = dict(blend="shots/sh ot.blend", frame_start=1, frame_end=FRAMES, muscles=tuple(muscles),
                bakes="shots/musclerig_cache", renders="shots/frames")
    args.update(kw)
    return farm.Shot(**args)


# ---- the graph as each farm reads it ------------------------------------------------------------------------

def openjd_graph(template_path: Path, root: str, musclerig: str = "musclerig") -> dict:
    """{"bakes": [(step, muscles baked, argv)], "renders": [(first, last, argv)], "deps": {step: [steps]}}
    from a job template, through openjd-model: the job made with these parameters, every task of every
    step with its command line resolved as a worker would run it."""
    from openjd.model import (SymbolTable, StepParameterSpaceIterator, create_job, decode_job_template,
                              preprocess_job_parameters)
    template = decode_job_template(template=json.loads(template_path.read_text()))
    values = preprocess_job_parameters(job_template=template, job_parameter_values={"ShotRoot": root,
                                                                                    "MuscleRig": musclerig},
                                       job_template_dir=template_path.parent, current_working_dir=Path.cwd())
    job = create_job(job_template=template, job_parameter_values=values)
    symbols = SymbolTable()
    for k, v in values.items():
        symbols[f"Param.{k}"] = v.value
    out = {"bakes": [], "renders": [], "deps": {}}
    for step in job.steps:
        out["deps"][step.name] = [d.dependsOn for d in step.dependencies or []]
        spaces = list(StepParameterSpaceIterator(space=step.parameterSpace)) if step.parameterSpace else [{}]
        for task in spaces:
            table = SymbolTable(source=symbols)
            for k, v in task.items():
                table[f"Task.Param.{k}"] = v.value
            action = step.script.actions.onRun
            argv = [action.command.resolve(symtab=table)] + [a.resolve(symtab=table) for a in action.args]
            if argv[1] == "bake":
                out["bakes"].append((step.name, tuple(a[len("--objects="):] for a in argv if a.startswith("--objects=")),
                                     argv))
            else:
                first, last = next(a for a in argv if a.startswith("--frames="))[len("--frames="):].split("-")
                out["renders"].append((int(first), int(last), argv))
    return out


def flamenco_graph(job_dir: Path) -> dict:
    """The job type in job_dir compiled for its job.json by Node.js against the stand-in Manager:
    {"bakes": [(uuid, muscles, argv)], "renders": [(first, last, argv, deps)], "tasks": [...]}; argv is what
    follows `--` in the blender-render command (MuscleRig's command line)."""
    proc = run([tool("node"), STANDIN, job_dir / farm.FLAMENCO_SCRIPT, job_dir / "job.json"])
    assert proc.returncode == 0, proc.stderr
    compiled = json.loads(proc.stdout)
    out = {"bakes": [], "renders": [], "tasks": compiled["tasks"], "job_type": compiled["job_type"]}
    for t in compiled["tasks"]:
        (command,) = t["commands"]
        assert command["name"] == "blender-render" and command["parameters"]["exe"] == "{blender}", command
        args = command["parameters"]["args"]
        argv = args[args.index("--") + 1:]
        assert args[:args.index("--")] == ["--python-exit-code", "1", "--python-expr", farm.BLENDER_EXPR]
        if argv[0] == "bake":
            assert not t["dependencies"], t
            out["bakes"].append((t["uuid"], tuple(a[len("--objects="):] for a in argv if a.startswith("--objects=")),
                                 argv))
        else:
            first, last = next(a for a in argv if a.startswith("--frames="))[len("--frames="):].split("-")
            out["renders"].append((int(first), int(last), argv, t["dependencies"]))
    return out


def assert_graph(g: dict, bake_sets, first: int, last: int, chunk: int) -> None:
    """Item 3's graph: one bake task per set in bake_sets (no quasi-static-only task), render chunks of
    at most `chunk` frames covering first..last exactly once."""
    assert sorted(m for _, m, _ in g["bakes"]) == sorted(bake_sets)
    covered = sorted(f for r in g["renders"] for f in range(r[0], r[1] + 1))
    assert covered == list(range(first, last + 1))  # every frame once
    assert all(r[1] - r[0] + 1 <= chunk for r in g["renders"])
    for _, _, argv in g["bakes"]:
        assert "--no-save" in argv and sum(a.startswith("--objects=") for a in argv) >= 1


# ---- the plan, without bpy -------------------------------------------------------------------------------------

@pytest.mark.parametrize("first,last,chunk", [(1, 8, 2), (1, 8, 3), (-5, 4, 4), (7, 7, 10), (1, 100, 1)])
def test_render_chunks_cover_the_range_once(first, last, chunk):
    chunks = farm.frame_chunks(first, last, chunk)
    frames = [f for a, b in chunks for f in range(a, b + 1)]
    assert frames == list(range(first, last + 1))
    assert all(1 <= b - a + 1 <= chunk for a, b in chunks)
    assert len(chunks) == math.ceil((last - first + 1) / chunk)


def test_bake_tasks_one_per_dynamic_muscle_and_one_per_set_in_contact():
    p = farm.plan(a_shot(in_contact=True), CHUNK)
    assert [t.muscles for t in p.bakes] == [(DYNAMIC[0],), (DYNAMIC[1],), ("deltoid", "pec")]
    assert p.solved_where_rendered == (STATIC,)  # no task for the quasi-static muscle
    assert [(t.first, t.last) for t in p.renders] == [(1, 2), (3, 4), (5, 6), (7, 8)]
    assert all(p.render_needs(t) == p.bakes for t in p.renders)
    # contact either way round, and through a chain: all in one set
    chain = (farm.Muscle("a", True), farm.Muscle("b", False, ("a",)), farm.Muscle("c", True, ("b",)),
             farm.Muscle("d", False))
    assert farm.contact_sets(chain) == [("a", "b", "c"), ("d",)]
    assert [t.muscles for t in farm.plan(a_shot(muscles=chain), 4).bakes] == [("a", "b", "c")]
    # no dynamic muscle: no bake task, and renders depend on nothing
    calm = farm.plan(a_shot(muscles=(farm.Muscle("q", False),)), 4)
    assert calm.bakes == () and calm.solved_where_rendered == ("q",)


def test_what_a_job_cannot_carry_is_refused_by_name(tmp_path):
    with pytest.raises(farm.FarmError, match="--chunk 0"):
        farm.plan(a_shot(), 0)
    with pytest.raises(farm.FarmError, match="the range is empty"):
        farm.plan(a_shot(frame_start=5, frame_end=4), 2)
    odd = a_shot(muscles=(farm.Muscle("biceps {{Param.ShotRoot}}", True),))
    with pytest.raises(farm.FarmError, match=r"muscle 'biceps \{\{Param.ShotRoot\}\}'.*Open Job Description"):
        farm.openjd_template(farm.plan(odd, 2))
    with pytest.raises(farm.FarmError, match=r"muscle 'biceps \{\{Param.ShotRoot\}\}'.*Flamenco"):
        farm.flamenco_job(farm.plan(odd, 2), "/shots")
    with pytest.raises(farm.FarmError, match=r"muscle 'x\{blender\}'.*Flamenco Manager replaces"):
        farm.flamenco_job(farm.plan(a_shot(muscles=(farm.Muscle("x{blender}", True),)), 2), "/shots")
    with pytest.raises(farm.FarmError, match="2000 render chunks: give a larger --chunk; an Open Job Description "
                                             "step holds at most 1024 tasks"):
        farm.openjd_template(farm.plan(a_shot(frame_end=2000), 1))
    for bad in ("/abs/cache", "../cache", "", "a/../../b", "C:/cache"):
        with pytest.raises(farm.FarmError, match="relative to the shot root"):
            farm.check_relative(bad, "--bakes")
    assert farm.check_relative("./a//b/", "--bakes") == "a/b"


def test_openjd_check_accepts_the_template_and_its_graph_is_the_plan(tmp_path):
    """A shot with muscles in contact (a 'Bake together' step) and hostile names: `openjd check`
    passes, and openjd-model's reading of the template is the plan, each name one whole argument."""
    p = farm.plan(a_shot(in_contact=True), 3)
    out = tmp_path / "job"
    farm.write_files(farm.openjd_bundle(p, str(tmp_path), str(out)), str(out))
    assert sorted(os.listdir(out)) == sorted(farm.OPENJD_FILES)
    proc = run([tool("openjd"), "check", out / "template.json"])
    assert proc.returncode == 0, proc.stdout + proc.stderr
    g = openjd_graph(out / "template.json", str(tmp_path))
    assert_graph(g, [(DYNAMIC[0],), (DYNAMIC[1],), ("deltoid", "pec")], 1, FRAMES, 3)
    assert g["deps"] == {"Bake": [], "Bake together 1": [], "Render": ["Bake", "Bake together 1"]}
    root = str(tmp_path)
    for _, muscles, argv in g["bakes"]:
        assert argv[:3] == ["musclerig", "bake", f"{root}/shots/sh ot.blend"]
        assert argv[3:] == [f"--objects={m}" for m in muscles] + [
            "--frames=1-8", f"--out={root}/shots/musclerig_cache", "--no-save"]
    for first, last, argv in g["renders"]:
        assert argv == ["musclerig", "render", f"{root}/shots/sh ot.blend", f"--frames={first}-{last}",
                        f"--bakes={root}/shots/musclerig_cache", f"--out={root}/shots/frames"]
    values = json.loads((out / "parameter_values.json").read_text())
    assert values == {"parameterValues": [{"name": "ShotRoot", "value": root}]}
    # the check is real: a template whose Render step depends on a step that is not there is refused
    broken = json.loads((out / "template.json").read_text())
    broken["steps"][-1]["dependencies"].append({"dependsOn": "Bake twice"})
    (tmp_path / "broken.json").write_text(json.dumps(broken))
    assert run([tool("openjd"), "check", tmp_path / "broken.json"]).returncode != 0


def test_the_flamenco_job_type_compiles_to_the_same_graph(tmp_path):
    p = farm.plan(a_shot(in_contact=True), 3)
    farm.write_files(farm.openjd_bundle(p, str(tmp_path), str(tmp_path / "ojd")), str(tmp_path / "ojd"))
    farm.write_files(farm.flamenco_files(p, str(tmp_path)), str(tmp_path / "fl"))
    fl = flamenco_graph(tmp_path / "fl")
    ojd = openjd_graph(tmp_path / "ojd" / "template.json", str(tmp_path))
    assert fl["job_type"]["label"] == "MuscleRig Shot"
    assert_graph(fl, [(DYNAMIC[0],), (DYNAMIC[1],), ("deltoid", "pec")], 1, FRAMES, 3)
    bake_ids = sorted(u for u, _, _ in fl["bakes"])
    assert all(sorted(deps) == bake_ids for *_, deps in fl["renders"])  # every chunk waits for every bake
    # the same commands as the Open Job Description job's, after the command itself
    assert sorted(tuple(a) for _, _, a in fl["bakes"]) == sorted(tuple(a[1:]) for _, _, a in ojd["bakes"])
    assert sorted(tuple(a[2]) for a in fl["renders"]) == sorted(tuple(a[1:]) for *_, a in ojd["renders"])
    # settings the job type cannot use are refused by the compile, named
    job = json.loads((tmp_path / "fl" / "job.json").read_text())
    for key, value, said in (("bake_groups", "biceps", "bake_groups is not JSON"),
                             ("shot_blend", "../elsewhere.blend", "shot_blend '../elsewhere.blend'"),
                             ("frame_end", 0, "the range is empty")):
        bad = dict(job, settings=dict(job["settings"], **{key: value}))
        (tmp_path / "fl" / "job.json").write_text(json.dumps(bad))
        proc = run([tool("node"), STANDIN, tmp_path / "fl" / farm.FLAMENCO_SCRIPT, tmp_path / "fl" / "job.json"])
        assert proc.returncode == 1 and said in proc.stderr, (key, proc.stderr)


# ---- a real shot: bpy, openjd run, the Flamenco job's commands ---------------------------------------------------

def test_a_shot_s_muscles_in_contact_bake_in_one_task(addon):
    """What `musclerig farm` reads of a .blend (the add-on's io/shot.farm_muscles): a dynamic biceps and
    a quasi-static brachialis with contact on in one collision group touch, so they bake in one task;
    a dynamic forearm muscle in another group, and a quasi-static one excluded by the biceps, alone."""
    import bpy
    from addon.io import shot
    from muscle_scenes import body_arm
    arm, _ = body_arm([(1, 0.0), (4, 1.0)], frames=4, name="biceps", mode="DYNAMIC")
    for name, bones, mode in (("brachialis", ("r_shoulder", "r_elbow"), "QUASI_STATIC"),
                              ("forearm", ("r_elbow", "r_wrist"), "DYNAMIC"),
                              ("coracobrachialis", ("r_shoulder", "r_elbow"), "QUASI_STATIC")):
        assert bpy.ops.musclerig.add_ellipsoid_muscle(armature=arm.name, origin_bone=bones[0], insertion_bone=bones[1],
                                                      radius=0.01, name=name) == {"FINISHED"}
        bpy.data.objects[name].musclerig_muscle.mode = mode
    for obj in bpy.data.objects:
        if obj.type == "MESH" and obj.musclerig_muscle.enabled:
            obj.musclerig_muscle.contact_thickness = 0.001
    bpy.data.objects["forearm"].musclerig_muscle.collision_groups = (False, True) + (False,) * (
        len(bpy.data.objects["forearm"].musclerig_muscle.collision_groups) - 2)
    from addon.muscle import contact
    contact.exclude(bpy.data.objects["biceps"], [bpy.data.objects["coracobrachialis"]])
    read = {n: (dyn, set(t)) for n, dyn, t in shot.farm_muscles(bpy.context.scene)}
    assert read == {"biceps": (True, {"brachialis"}), "brachialis": (False, {"biceps", "coracobrachialis"}),
                    "forearm": (True, set()), "coracobrachialis": (False, {"brachialis"})}
    p = farm.plan(farm.Shot("shot.blend", 1, 4, tuple(farm.Muscle(n, d, tuple(t)) for n, (d, t) in read.items())), 2)
    # the chain biceps - brachialis - coracobrachialis is one set: its muscles interact, so they bake together
    assert sorted(t.muscles for t in p.bakes) == [("biceps", "brachialis", "coracobrachialis"), ("forearm",)]


def build_shot(path: Path) -> None:
    """The BODY rig bending its right elbow over 8 frames with two dynamic muscles on the upper arm
    (one named DYNAMIC[1]) and a quasi-static one on the forearm, seen from the side by an orthographic
    camera, Workbench at 72x96."""
    import bpy
    from muscle_scenes import body_arm
    arm, _ = body_arm([(1, 0.0), (5, 1.5), (FRAMES, 0.6)], frames=FRAMES, name=DYNAMIC[0], mode="DYNAMIC",
                      jiggle=0.6)
    for name, bones, mode in ((DYNAMIC[1], ("r_shoulder", "r_elbow"), "DYNAMIC"),
                              (STATIC, ("r_elbow", "r_wrist"), "QUASI_STATIC")):
        assert bpy.ops.musclerig.add_ellipsoid_muscle(armature=arm.name, origin_bone=bones[0], insertion_bone=bones[1],
                                                      radius=0.015, name=name) == {"FINISHED"}
        bpy.data.objects[name].musclerig_muscle.mode = mode
    scene = bpy.context.scene
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    cam.data.type = "ORTHO"
    cam.data.ortho_scale = 0.55  # the arm and forearm, from the body's right side, over the whole bend
    cam.location = (-3.0, -0.12, 1.11)
    cam.rotation_euler = (math.pi / 2, 0.0, -math.pi / 2)
    scene.camera = cam
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.display.render_aa = "OFF"
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 72, 96, 100
    scene.render.image_settings.file_format = "PNG"
    scene.frame_set(1)
    bpy.ops.wm.save_as_mainfile(filepath=str(path))


@pytest.fixture(scope="module")
def shot(tmp_path_factory):
    """{"dir": a folder holding shot.blend and nothing else, "ref": the single-machine frames and bakes}."""
    from conftest import require_bpy
    require_bpy()
    from blender_env import registered_addon, reset_scene
    base = tmp_path_factory.mktemp("farm")
    (base / "shot").mkdir()
    reset_scene()
    with registered_addon():
        build_shot(base / "shot" / "shot.blend")
    reset_scene()
    ref = base / "ref"
    shutil.copytree(base / "shot", ref)
    env = clean_env(base)
    proc = run([tool("musclerig"), "bake", ref / "shot.blend"], env=env)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    proc = run([tool("musclerig"), "render", ref / "shot.blend", "--out", ref / "frames"], env=env)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return {"dir": base / "shot", "ref": ref, "env": env, "base": base}


def clean_env(base: Path) -> dict:
    """A fresh process's environment: the installed musclerig package, an empty Blender user folder."""
    user = base / "blender_user"
    user.mkdir(exist_ok=True)
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user))
    env.pop("PYTHONPATH", None)
    return env


def copy_shot(shot, name: str) -> Path:
    folder = shot["base"] / name
    shutil.copytree(shot["dir"], folder)
    return folder


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def pixels(path: Path):
    import bpy
    import numpy as np
    img = bpy.data.images.load(str(path))
    try:
        px = np.empty(len(img.pixels), dtype=np.float32)
        img.pixels.foreach_get(px)
        return px.reshape(img.size[1], img.size[0], -1)
    finally:
        bpy.data.images.remove(img)


def assert_frames_equal_reference(frames: Path, shot) -> None:
    import numpy as np
    names = [f"shot_{f:04d}.png" for f in range(1, FRAMES + 1)]
    assert sorted(os.listdir(frames)) == names
    ref = [pixels(shot["ref"] / "frames" / n) for n in names]
    assert not np.array_equal(ref[0], ref[4])  # the elbow bends: the frames differ, so equality means something
    for n, r in zip(names, ref):
        got = pixels(frames / n)
        assert got.shape == r.shape == (96, 72, 4)
        assert np.array_equal(got, r), (n, float(np.abs(got - r).max()), int((got != r).any(axis=2).sum()))


def assert_bakes_equal_reference(bakes: Path, shot) -> None:
    """Exactly the dynamic muscles' bake files (none for the quasi-static one), each holding every
    frame, their states those of the single-machine bake."""
    from musclerig import bake_files, naming
    names = sorted(f"shot.{naming.file_stem(n)}.npz" for n in DYNAMIC)
    assert sorted(p for p in os.listdir(bakes) if not p.startswith(".")) == names
    assert not [p for p in os.listdir(bakes) if p.startswith(".")]  # no temporary file left
    for n in names:
        got = bake_files.read(str(bakes / n), n)
        ref = bake_files.read(str(shot["ref"] / "musclerig_cache" / n), n)
        assert list(got.frames) == list(range(1, FRAMES + 1))
        assert got.signature == ref.signature
        assert (got.states == ref.states).all() and (got.keys == ref.keys).all(), n


def openjd_job(shot, label):
    """A copy of the shot (its own root) and its Open Job Description job written by `musclerig farm`:
    (root, the .blend's digest before anything ran, the job's folder, the farm command's result)."""
    root = copy_shot(shot, label)
    blend_digest = digest(root / "shot.blend")
    out = shot["base"] / f"{label}_job"
    proc = run([tool("musclerig"), "farm", root / "shot.blend", "--engine", "openjd", "--chunk", CHUNK, "--out", out],
               env=shot["env"])
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return root, blend_digest, out, proc


def test_openjd_run_of_the_job_renders_the_single_machine_frames(shot):
    """`musclerig farm --engine openjd`, `openjd check`, then `openjd run` of the whole job: the bake
    tasks, then the four render chunks; the frames equal the single-machine bake and render pixel for
    pixel, the .blend is as it was, and nothing reads a name as shell code."""
    root, blend_digest, out, proc = openjd_job(shot, "openjd")
    assert "2 bake task(s), 4 render task(s) of frames 1-8" in proc.stdout
    assert f"no bake task (quasi-static, solved where the frames render): {STATIC}" in proc.stdout
    assert sorted(os.listdir(out)) == sorted(farm.OPENJD_FILES) and os.listdir(root) == ["shot.blend"]
    proc = run([tool("openjd"), "check", out / "template.json"])
    assert proc.returncode == 0, proc.stdout + proc.stderr
    g = openjd_graph(out / "template.json", str(root))
    assert_graph(g, [(n,) for n in DYNAMIC], 1, FRAMES, CHUNK)
    assert len(g["renders"]) == 4 and g["deps"] == {"Bake": [], "Render": ["Bake"]}

    proc = run([tool("openjd"), "run", out / "template.json", "-p", f"ShotRoot={root}",
                "-p", f"MuscleRig={tool('musclerig')}"], env=shot["env"], cwd=shot["base"], timeout=900)
    assert proc.returncode == 0, proc.stdout[-6000:] + proc.stderr[-3000:]
    log = proc.stdout
    assert log.count("musclerig bake: shot.blend: 1 muscle(s)") == 2  # one task per dynamic muscle, no more
    assert log.count("not saved (--no-save)") == 2 and log.count("musclerig render: shot.blend: frames") == 4
    assert_bakes_equal_reference(root / "musclerig_cache", shot)
    assert_frames_equal_reference(root / "frames", shot)
    assert digest(root / "shot.blend") == blend_digest and not (root / "shot.blend1").exists()
    assert not list(shot["base"].rglob("PWNED"))


def test_two_bake_tasks_of_one_shot_at_once_leave_both_bakes_whole(shot):
    """The template's two bake tasks started together (as two farm workers would); before them, a render
    that finds no bakes is refused by name and writes nothing."""
    root, blend_digest, out, proc = openjd_job(shot, "together")
    (root / "musclerig_cache").mkdir()
    proc = run([tool("musclerig"), "render", root / "shot.blend", "--frames", "1-2", "--bakes", root / "musclerig_cache",
                "--out", root / "frames"], env=shot["env"])
    assert proc.returncode == 2, proc.stdout[-3000:] + proc.stderr[-3000:]
    for name in DYNAMIC:
        assert f"muscle '{name}' is dynamic and has no bake in" in proc.stderr, proc.stderr
    assert not (root / "frames").exists() or not os.listdir(root / "frames")  # --out is checked (made), no frame
    tasks = [subprocess.Popen([tool("openjd"), "run", str(out / "template.json"), "--step", "Bake", "--task-param",
                               f"Muscle={name}", "--no-run-dependencies", "-p", f"ShotRoot={root}",
                               "-p", f"MuscleRig={tool('musclerig')}"], env=shot["env"], cwd=shot["base"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for name in DYNAMIC]
    logs = [t.communicate(timeout=TIMEOUT) for t in tasks]
    for t, (stdout, stderr), name in zip(tasks, logs, DYNAMIC):
        assert t.returncode == 0, stdout[-4000:] + stderr[-2000:]
        assert f"musclerig bake: shot.blend: 1 muscle(s) ({name}), frames 1-{FRAMES}" in stdout, stdout[-4000:]
    assert_bakes_equal_reference(root / "musclerig_cache", shot)
    assert digest(root / "shot.blend") == blend_digest and not (root / "shot.blend1").exists()


def test_the_flamenco_job_renders_the_single_machine_frames(shot):
    """`musclerig farm --engine flamenco`: the job type compiled by Node.js for job.json has the graph of
    the Open Job Description job; its commands, run in the graph's order by the docs' stand-in of the
    Worker's Blender (the bpy module taking Blender's options), give the single-machine frames."""
    root = copy_shot(shot, "flamenco")
    out = shot["base"] / "flamenco_job"
    proc = run([tool("musclerig"), "farm", root / "shot.blend", "--engine", "flamenco", "--chunk", CHUNK, "--out", out],
               env=shot["env"])
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert sorted(os.listdir(out)) == sorted([farm.FLAMENCO_SCRIPT, "job.json"]) and os.listdir(root) == ["shot.blend"]
    job = json.loads((out / "job.json").read_text())
    assert job["type"] == farm.FLAMENCO_JOB_TYPE == "musclerig-shot"  # the Manager names it after the file
    assert job["settings"]["shot_root"] == str(root) and job["settings"]["shot_blend"] == "shot.blend"
    fl = flamenco_graph(out)
    assert_graph(fl, [(n,) for n in DYNAMIC], 1, FRAMES, CHUNK)
    bake_ids = sorted(u for u, _, _ in fl["bakes"])
    assert len(fl["renders"]) == 4 and all(sorted(deps) == bake_ids for *_, deps in fl["renders"])

    done = set()
    for t in fl["tasks"]:  # the Manager's order is a topological one: every dependency comes first
        assert set(t["dependencies"]) <= done, t["name"]
        params = t["commands"][0]["parameters"]
        assert params["blendfile"] == "" and params["argsBefore"] == []
        argv = [sys.executable, BLENDER_STANDIN, "-b", "-y", *params["args"]]  # {blenderArgs}: Flamenco's -b -y
        proc = run(argv, env=shot["env"], cwd=shot["base"])
        assert proc.returncode == 0, (t["name"], proc.stdout[-3000:] + proc.stderr[-3000:])
        done.add(t["uuid"])
    assert_bakes_equal_reference(root / "musclerig_cache", shot)
    assert_frames_equal_reference(root / "frames", shot)
    assert not list(shot["base"].rglob("PWNED"))


def test_bad_input_is_named_and_writes_nothing(shot, tmp_path):
    """`musclerig farm`, `bake --no-save` and `render --bakes` on bad input: exit 2, the file or option
    named on stderr, no job folder, the shot untouched."""
    root = copy_shot(shot, "bad")
    blend = root / "shot.blend"
    before = digest(blend)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    out = shot["base"] / "bad_job"
    for args, said in (((root / "none.blend", "--engine", "openjd"), "none.blend: no such file"),
                       ((blend, "--engine", "openjd", "--root", elsewhere), "is not inside the shot root"),
                       ((blend, "--engine", "flamenco", "--chunk", 0), "--chunk 0"),
                       ((blend, "--engine", "openjd", "--bakes", "../cache"), "--bakes '../cache': give a folder "
                                                                               "relative to the shot root")):
        proc = run([tool("musclerig"), "farm", *args, "--out", out], env=shot["env"])
        assert proc.returncode == 2 and f"musclerig farm: error: " in proc.stderr and said in proc.stderr, (
            args, proc.stdout[-2000:], proc.stderr[-2000:])
        assert not out.exists()
    proc = run([tool("musclerig"), "bake", blend, "--no-save", "--pack"], env=shot["env"])
    assert proc.returncode == 2 and "--pack keeps the bakes in the .blend" in proc.stderr, proc.stderr[-2000:]
    proc = run([tool("musclerig"), "render", blend, "--frames", "1", "--bakes", root / "no_bakes"], env=shot["env"])
    assert proc.returncode == 2 and "no such folder" in proc.stderr, proc.stderr[-2000:]
    assert digest(blend) == before and sorted(os.listdir(root)) == ["shot.blend"]
