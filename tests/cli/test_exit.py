"""A plain bpy script that loads MuscleRig leaves by itself, with its own exit status (issue 18).

The bpy module shuts Blender down only when the `bpy` module object is freed as the interpreter
finalizes; while Blender holds the add-on's classes and handlers (whose functions' globals hold
`bpy`) it is never freed, WM_exit never runs, and the process blocked for ever in exit() (on the
audio device's delayed-close thread). The add-on now unregisters itself at exit and removes its
handlers (addon/__init__.py, `_at_exit`). Each script here runs in a fresh Python
with the bpy module, as a reader runs one, without os._exit, and must end within TIMEOUT seconds.
`musclerig render` is such a script too."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("bpy")

TIMEOUT = int(os.environ.get("MUSCLERIG_EXIT_TIMEOUT", "180"))  # seconds; a hang is a failure
EXE = shutil.which("musclerig", path=str(Path(sys.executable).parent))

ONE_LINER = "import bpy; from musclerig.blender import load_addon; load_addon()"

MUSCLE_AND_FRAME = """\
import bpy
from musclerig.blender import load_addon

mr = load_addon()
bpy.ops.musclerig.add_body_skeleton()
body = bpy.context.active_object
bpy.ops.musclerig.add_ellipsoid_muscle(armature=body.name, origin_bone="r_shoulder",
                                       insertion_bone="r_elbow", radius=0.03, name="biceps")
mr.skeleton.armature.key_dofs(body, {"r_elbow_flexion": 0.0}, frame=1)
mr.skeleton.armature.key_dofs(body, {"r_elbow_flexion": 1.6}, frame=2)
bpy.context.scene.frame_set(2)
assert not bpy.data.objects["biceps"].musclerig_muscle.error
bpy.context.view_layer.objects.active = body
bpy.ops.musclerig.add_body_primitives()
bpy.ops.musclerig.make_skin()  # the skin's native thread pool too
bpy.context.scene.frame_set(1)
print("stepped")
"""


@pytest.fixture
def env(tmp_path):
    """A fresh process's environment: no PYTHONPATH (the installed musclerig package), an empty
    Blender user folder (so load_addon registers the add-on copy installed with the package)."""
    folder = tmp_path / "blender_user"
    folder.mkdir()
    out = dict(os.environ, BLENDER_USER_RESOURCES=str(folder))
    out.pop("PYTHONPATH", None)
    return out


def run(args, env, cwd, timeout=TIMEOUT):
    try:
        return subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired as exc:  # subprocess.run has killed it
        out = (exc.stdout or b"").decode(errors="replace") + (exc.stderr or b"").decode(errors="replace")
        pytest.fail(f"{args[1:]!r} did not exit by itself within {timeout} s (it hangs at interpreter exit):\n"
                    f"{out[-2000:]}")


def python(code, env, cwd, *args):
    script = Path(cwd) / "script.py"
    script.write_text(code)
    return run([sys.executable, str(script), *args], env, cwd)


def test_the_one_liner_exits_by_itself(env, tmp_path):
    proc = run([sys.executable, "-c", ONE_LINER], env, tmp_path)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr, proc.stderr[-2000:]


def test_load_addon_before_import_bpy(env, tmp_path):
    """load_addon imports bpy itself, so it may come first (as install.md shows)."""
    proc = run([sys.executable, "-c", "from musclerig.blender import load_addon; print('loaded', load_addon().__name__)"],
               env, tmp_path)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "loaded musclerig.addon" in proc.stdout


def test_a_script_that_builds_a_muscle_and_steps_frames_exits_by_itself(env, tmp_path):
    proc = python(MUSCLE_AND_FRAME, env, tmp_path)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "stepped" in proc.stdout and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    # Unregistered at exit without marking the (unsaved) file as one whose muscles are not live.
    assert "not running" not in proc.stdout + proc.stderr, proc.stdout[-2000:]


def test_a_script_keeps_its_exit_status(env, tmp_path):
    proc = python(MUSCLE_AND_FRAME + "import sys\nsys.exit(3)\n", env, tmp_path)
    assert proc.returncode == 3, proc.stdout[-2000:] + proc.stderr[-2000:]
    proc = python(ONE_LINER + "\nraise SystemExit('stopped: no shot given')\n", env, tmp_path)
    assert proc.returncode == 1 and "stopped: no shot given" in proc.stderr, proc.stderr[-2000:]


def test_a_script_that_fails_exits_1_with_its_traceback(env, tmp_path):
    proc = python(ONE_LINER + "\nimport bpy\nbpy.ops.musclerig.add_ellipsoid_muscle(armature='nothing')\n", env, tmp_path)
    assert proc.returncode == 1, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "Traceback" in proc.stderr and "nothing" in proc.stderr, proc.stderr[-2000:]


def test_registering_again_or_disabling_musclerig_in_the_script_exits_too(env, tmp_path):
    """A script that disables MuscleRig itself, enables it again, or disables it with live muscles (the
    text 'MuscleRig README' then arms a handler of its own) exits too, unregistering nothing twice."""
    code = ONE_LINER + ("\nfrom musclerig.blender import addon\nmr = addon()\nmr.unregister()\nmr.register()\n"
                        "mr.unregister()\nmr.register()\n")
    proc = python(code, env, tmp_path)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stdout[-2000:] + proc.stderr[-2000:]
    proc = python(MUSCLE_AND_FRAME + "from musclerig.blender import addon\naddon().unregister()\n", env, tmp_path)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "MuscleRig: warning: this file's muscles" in proc.stdout  # the README's warning, as designed


def test_the_installed_extension_exits_by_itself(installed_extension, tmp_path):
    """load_addon enabling the extension installed in Blender's user folder (as an artist has it)."""
    env = dict(installed_extension)
    env.pop("PYTHONPATH", None)
    proc = run([sys.executable, "-c", ONE_LINER + "; print('loaded', load_addon().__name__)"], env, tmp_path)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "loaded bl_ext.user_default.musclerig" in proc.stdout
    # Disabled once at exit (addon_utils enabled it, and bpy's own exit hook disables what it enabled).
    assert "Traceback" not in proc.stderr and "Exception in module unregister" not in proc.stdout, proc.stderr[-2000:]
    proc = python(MUSCLE_AND_FRAME + "import sys\nsys.exit(3)\n", env, tmp_path)
    assert proc.returncode == 3 and "Traceback" not in proc.stderr, proc.stdout[-2000:] + proc.stderr[-2000:]
    proc = python(MUSCLE_AND_FRAME + "import addon_utils\naddon_utils.disable(mr.__name__)\n", env, tmp_path)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stdout[-2000:] + proc.stderr[-2000:]


# ---- musclerig render ---------------------------------------------------------------------------

SHOT = """\
import os
import bpy
from musclerig.blender import load_addon

mr = load_addon()
bpy.ops.musclerig.add_body_skeleton()
body = bpy.context.active_object
bpy.ops.musclerig.add_ellipsoid_muscle(armature=body.name, origin_bone="r_shoulder",
                                       insertion_bone="r_elbow", radius=0.03, name="biceps")
scene = bpy.context.scene
scene.frame_start, scene.frame_end = 1, 3
mr.skeleton.armature.key_dofs(body, {"r_elbow_flexion": 0.0}, frame=1)
mr.skeleton.armature.key_dofs(body, {"r_elbow_flexion": 1.6}, frame=3)
scene.render.engine = "BLENDER_WORKBENCH"
scene.render.resolution_x, scene.render.resolution_y = 64, 36
bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath("shot.blend"))
"""


@pytest.fixture
def shot(env, tmp_path):
    proc = python(SHOT, env, tmp_path)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    return tmp_path / "shot.blend"


def render(env, cwd, *args):
    assert EXE, "the musclerig entry point is not installed in this environment"
    return run([EXE, "render", *args], env, cwd)


def test_render_writes_the_frames_and_exits_0(env, shot, tmp_path):
    proc = render(env, tmp_path, str(shot), "--frames", "2-3", "--out", "frames")
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert sorted(os.listdir(tmp_path / "frames")) == ["shot_0002.png", "shot_0003.png"]
    assert "musclerig render: wrote frames/shot_0003.png" in proc.stdout  # relative to where it runs
    assert "musclerig render: error" not in proc.stderr and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    proc = render(env, tmp_path, str(shot), "--frames", "1", "--out", "one")
    assert proc.returncode == 0 and os.listdir(tmp_path / "one") == ["shot_0001.png"], proc.stderr[-2000:]


def test_render_bad_input_exits_2_on_stderr(env, shot, tmp_path):
    for args, said in (((str(tmp_path / "none.blend"),), "no such file"),
                       ((str(shot), "--frames", "3-1"), "the range is empty"),
                       ((str(shot), "--frames", "x"), "give a range as A-B"),
                       ((str(shot), "--out", str(shot)), "--out")):
        proc = render(env, tmp_path, *args)
        assert proc.returncode == 2, (args, proc.stdout[-2000:], proc.stderr[-2000:])
        assert f"musclerig render: error: " in proc.stderr and said in proc.stderr, (args, proc.stderr[-2000:])
    (tmp_path / "junk.blend").write_text("not a blend file")
    proc = render(env, tmp_path, str(tmp_path / "junk.blend"))
    assert proc.returncode == 2 and "not a .blend Blender can open" in proc.stderr, proc.stderr[-2000:]


def test_render_names_a_muscle_that_failed_and_exits_1(env, shot, tmp_path):
    broken = tmp_path / "broken.blend"
    code = ("import bpy\nfrom musclerig.blender import load_addon\n"
            f"bpy.ops.wm.open_mainfile(filepath={str(shot)!r})\nload_addon()\n"
            "muscle = bpy.data.objects['biceps']\n"
            "bpy.data.objects.remove(muscle.musclerig_muscle.lines[0].points[-1].target)\n"
            f"bpy.ops.wm.save_as_mainfile(filepath={str(broken)!r})\n")
    proc = python(code, env, tmp_path)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    proc = render(env, tmp_path, str(broken), "--frames", "2", "--out", "frames")
    assert proc.returncode == 1, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "musclerig render: error: from frame 2: muscle 'biceps'" in proc.stderr, proc.stderr[-2000:]
    assert "its object was deleted" in proc.stderr, proc.stderr[-2000:]
