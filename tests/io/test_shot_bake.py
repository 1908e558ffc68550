"""Shots baked for farms and CI: `musclerig bake` in a fresh process, packed bakes, relative bake
folders, and the Blender-side *Bake Shot* operator.

The shot: the BODY rig walking off (the armature object moves 1.5 m and turns 90 degrees) while the
right elbow bends, an ellipsoid biceps on each arm, and a thigh muscle that is broken on purpose
(its insertion point's object deleted) in the tests that need one. A baked frame must equal the
frame simulated live from the start, to float rounding, wherever the .blend is opened."""

import math
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="bpy (Blender as a module) is part of the dev environment; see make setup")

from blender_env import reset_scene  # noqa: E402
from muscle_scenes import body_arm, world_vertices  # noqa: E402

FRAMES = 12
MUSCLES = ("biceps", "l_biceps")


def musclerig_command():
    """The installed console script (the venv's bin beside this Python)."""
    path = os.path.join(os.path.dirname(sys.executable), "musclerig")
    assert os.path.exists(path), f"{path}: install the package (make setup)"
    return path


def build_shot(path, broken=False):
    """Saves the shot at `path`; returns {muscle: {frame: world vertices}} played live from frame 1."""
    reset_scene()
    arm, _ = body_arm([(1, 0.0), (8, 1.4), (FRAMES, 0.4)], frames=24, travel=(1, FRAMES, 1.5, math.pi / 2))
    assert bpy.ops.musclerig.add_ellipsoid_muscle(armature=arm.name, origin_bone="l_shoulder",
                                                  insertion_bone="l_elbow", radius=0.02,
                                                  name="l_biceps") == {"FINISHED"}
    if broken:
        assert bpy.ops.musclerig.add_ellipsoid_muscle(armature=arm.name, origin_bone="r_hip",
                                                      insertion_bone="r_knee", radius=0.03,
                                                      name="broken") == {"FINISHED"}
    scene = bpy.context.scene
    live = {name: {} for name in MUSCLES}
    for f in range(1, FRAMES + 1):
        scene.frame_set(f)
        for name in MUSCLES:
            live[name][f] = world_vertices(bpy.data.objects[name])
    scene.frame_set(1)
    if broken:
        muscle = bpy.data.objects["broken"]
        bpy.data.objects.remove(muscle.musclerig_muscle.lines[0].points[-1].target)
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return live


def played(path, frames=range(1, FRAMES + 1)):
    """Opens the .blend in this process and returns ({muscle: {frame: world vertices}}, warnings),
    frames visited backwards (a bake does not depend on the order frames are shown)."""
    bpy.ops.wm.open_mainfile(filepath=str(path))
    scene = bpy.context.scene
    out = {name: {} for name in MUSCLES}
    for f in reversed(list(frames)):
        scene.frame_set(f)
        for name in MUSCLES:
            out[name][f] = world_vertices(bpy.data.objects[name])
    from addon import status
    return out, dict(status.WARNINGS)


def assert_same(a, b, frames=range(1, FRAMES + 1)):
    for name in MUSCLES:
        for f in frames:
            assert np.abs(a[name][f] - b[name][f]).max() < 1e-6, (name, f)


def run_bake(*args):
    proc = subprocess.run([musclerig_command(), "bake", *map(str, args)], capture_output=True, text=True,
                          timeout=600)
    return proc.returncode, proc.stdout + proc.stderr


def test_command_line_bake_names_the_broken_muscle_and_bakes_the_others(addon, tmp_path):
    shot = tmp_path / "shot.blend"
    live = build_shot(shot, broken=True)
    code, out = run_bake(shot, "--frames", f"1-{FRAMES}")
    assert code == 1, out
    assert "muscle 'broken', action line 1, point 2: its object was deleted" in out
    assert f"frame {FRAMES} ({FRAMES}/{FRAMES})" in out  # progress lines
    cache = tmp_path / "musclerig_cache"
    assert sorted(os.listdir(cache)) == ["shot.biceps.npz", "shot.l_biceps.npz"]  # nothing for the broken one
    for name in MUSCLES:
        with np.load(cache / f"shot.{name}.npz") as data:
            assert list(data["frames"]) == list(range(1, FRAMES + 1))
    assert (tmp_path / "shot.blend1").exists()  # Blender kept the version before the bake

    baked, _ = played(shot)
    for name in MUSCLES:
        s = bpy.data.objects[name].musclerig_muscle
        assert s.baked and (s.bake_start, s.bake_end) == (1, FRAMES)
    assert not bpy.data.objects["broken"].musclerig_muscle.baked
    assert_same(baked, live)


def test_command_line_bad_input_is_named(addon, tmp_path):
    code, out = run_bake(tmp_path / "missing.blend")
    assert code == 2 and "missing.blend: no such file" in out
    shot = tmp_path / "shot.blend"
    build_shot(shot)
    code, out = run_bake(shot, "--objects", "biceps", "triceps")
    assert code == 2 and "object 'triceps' is not in the scene" in out and "biceps, l_biceps" in out
    code, out = run_bake(shot, "--frames", "9-3")
    assert code == 2 and "frames '9-3'" in out
    assert not (tmp_path / "musclerig_cache").exists()  # bad input writes nothing


def test_packed_bake_renders_the_same_frames_from_the_one_file(addon, tmp_path):
    shot = tmp_path / "shot.blend"
    live = build_shot(shot)
    code, out = run_bake(shot, "--frames", f"1-{FRAMES}", "--pack")
    assert code == 0, out
    assert "packed the bake of 'biceps' into the .blend" in out
    farm = tmp_path / "farm"
    farm.mkdir()
    shutil.copy(shot, farm / "shot.blend")  # the .blend alone: no bake folder beside it
    baked, _ = played(farm / "shot.blend")
    assert not (farm / "musclerig_cache").exists()
    assert_same(baked, live)
    # Unpacked, the bake is a file again, next to this copy, and still gives the same frames.
    assert bpy.ops.musclerig.unpack_bakes() == {"FINISHED"}
    assert sorted(os.listdir(farm / "musclerig_cache")) == ["shot.biceps.npz", "shot.l_biceps.npz"]
    bpy.ops.wm.save_mainfile()
    again, _ = played(farm / "shot.blend")
    assert_same(again, live)
    from addon.muscle import bake
    assert not any(bake.is_packed(bpy.data.objects[n]) for n in MUSCLES)


def test_a_shot_folder_moved_elsewhere_keeps_its_bakes(addon, tmp_path):
    shot = tmp_path / "a" / "shot.blend"
    shot.parent.mkdir()
    live = build_shot(shot)
    # The Blender-side bake (what `blender -b SHOT.blend --python-expr ...` runs), into a folder of its own.
    result = bpy.ops.musclerig.bake_shot(frames=f"1-{FRAMES}", directory=str(tmp_path / "a" / "bakes"))
    assert result == {"FINISHED"}
    assert bpy.data.objects["biceps"].musclerig_muscle.bake_directory == "//bakes"
    bpy.ops.wm.save_mainfile()
    moved = tmp_path / "elsewhere"
    shutil.copytree(tmp_path / "a", moved)
    shutil.rmtree(tmp_path / "a")
    baked, _ = played(moved / "shot.blend")
    assert_same(baked, live)
    # Without its bake folder (and not packed) the muscle says which bake is missing.
    shutil.rmtree(moved / "bakes")
    bpy.ops.wm.open_mainfile(filepath=str(moved / "shot.blend"))
    bpy.context.scene.frame_set(3)
    from addon import status
    warning = status.WARNINGS.get("biceps", "")
    assert "the bake of 'biceps' is missing" in warning and "not packed" in warning


def test_scripts_reach_the_add_on_by_one_import_path(addon):
    from musclerig import blender
    assert blender.addon() is addon  # the checkout's package here; bl_ext.<repo>.musclerig when installed
    assert blender.load_addon() is addon  # registered already: not loaded twice
    addon.unregister()
    try:
        with pytest.raises(blender.AddonMissing, match="not enabled"):
            blender.addon()
    finally:
        addon.register()


def test_command_line_export_holds_the_muscles_that_baked(addon, tmp_path):
    """`--export abc` after a failure: the cache holds the baked muscles (their frames equal the live
    ones), nothing of the broken one."""
    from test_cache_export import _read_back
    shot = tmp_path / "shot.blend"
    live = build_shot(shot, broken=True)
    code, out = run_bake(shot, "--frames", f"1-{FRAMES}", "--export", "abc")
    assert code == 1, out
    assert f"wrote {tmp_path / 'shot.abc'} (2 objects)" in out
    back = _read_back(tmp_path / "shot.abc", "alembic_import", list(MUSCLES))
    assert "broken" not in bpy.data.objects
    for name in MUSCLES:
        for f in range(1, FRAMES + 1):
            assert np.abs(back[name][f] - live[name][f]).max() < 1e-5 * 0.3, (name, f)  # 1e-5 of a 0.3 m muscle


def test_two_shots_in_one_folder_keep_their_own_bakes(addon, tmp_path):
    """A variant of a shot saved beside it and baked does not overwrite the first shot's bake."""
    first = tmp_path / "shot.blend"
    live = build_shot(first)
    assert run_bake(first, "--frames", f"1-{FRAMES}")[0] == 0
    bpy.ops.wm.open_mainfile(filepath=str(first))
    bpy.data.objects["BODY"].location.x += 2.0  # the variant stands elsewhere
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "variant.blend"))
    assert run_bake(tmp_path / "variant.blend", "--frames", f"1-{FRAMES}")[0] == 0
    assert {"shot.biceps.npz", "variant.biceps.npz"} <= set(os.listdir(tmp_path / "musclerig_cache"))
    baked, _ = played(first)
    assert_same(baked, live)
