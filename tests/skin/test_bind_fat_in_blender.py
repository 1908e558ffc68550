"""Bind to Muscles, the fat layer, in the real bpy: a character that walks 100 mm and stops
jiggles (the fat overshoots, bounded), and settles below 0.01 mm per frame within a second; with
the fat off the result is Ride's, frame by frame in any order; painted strength 0 does not move;
a mesh with no muscle within reach does not move; scrubbed, baked, reopened and rendered frames
are the played ones; Unbind restores the mesh exactly."""

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="bpy (Blender as a module) is part of the dev environment; see make setup")

from muscle_scenes import body_arm, render_in_subprocess, sleeve, stage_render  # noqa: E402

FRAMES, STOP = 60, 13  # the armature walks 100 mm along X from frame 1 to STOP (linear keys), then stands


def walking_arm_and_sleeve():
    arm, biceps = body_arm([(1, 0.0), (FRAMES, 0.0)], frames=FRAMES, travel=(1, STOP, 0.1, 0.0), radius=0.03,
                           mode="QUASI_STATIC")
    bpy.context.scene.frame_set(1)
    char = sleeve(arm, "Character", rings=24, around=32)
    # Strength painted: the first six rings 0 (they must not move at all), the others 1.
    g = char.vertex_groups.new(name="Strength")
    g.add(list(range(6 * 32)), 0.0, "REPLACE")
    g.add(list(range(6 * 32, 24 * 32)), 1.0, "REPLACE")
    from test_bind_ride_in_blender import ring_round_the_shin
    far = ring_round_the_shin(arm)
    return arm, biceps, char, far


def bind(obj):
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.musclerig.bind_to_muscles() == {"FINISHED"}
    assert obj.musclerig_bound.error == "", obj.musclerig_bound.error


def key_of(obj):
    kb = obj.data.shape_keys.key_blocks
    co = np.empty(3 * len(obj.data.vertices), dtype=np.float32)
    kb[obj.musclerig_bound.key_name].data.foreach_get("co", co)
    return co.reshape(-1, 3).astype(np.float64)


def reference_of(obj):
    co = np.empty(3 * len(obj.data.vertices), dtype=np.float32)
    obj.data.shape_keys.reference_key.data.foreach_get("co", co)
    return co.reshape(-1, 3).astype(np.float64)


def play(objs, frames):
    out = {o.name: {} for o in objs}
    for f in frames:
        bpy.context.scene.frame_set(f)
        for o in objs:
            out[o.name][f] = key_of(o)
    return out


def test_the_fat_jiggles_when_the_rig_stops_and_settles_within_a_second(addon, tmp_path):
    arm, biceps, char, far = walking_arm_and_sleeve()
    scene = bpy.context.scene
    rest_co = np.array([v.co[:] for v in char.data.vertices])
    for o in (char, far):
        bind(o)
    char.musclerig_bound.strength_group = "Strength"
    # Fat off first: Ride, history-free.
    ride = play([char], range(1, FRAMES + 1))["Character"]
    for o in (char, far):
        o.musclerig_bound.fat = 1.0
    fps = scene.render.fps / scene.render.fps_base
    got = play([char, far], range(1, FRAMES + 1))
    fat, still = got["Character"], got[far.name]
    from addon import status
    from addon.skin import bound_stage
    rt = bound_stage.RUNTIME[char.name]
    assert rt.binding.fat_on and rt.binding.fat_decision == "step"
    lag = {f: np.linalg.norm(fat[f] - ride[f], axis=1).max() * 1000 for f in fat}  # mm (1 unit = 1 m)
    step = {f: np.linalg.norm(fat[f] - fat[f - 1], axis=1).max() * 1000 for f in range(2, FRAMES + 1)}
    peak = max(lag[f] for f in range(STOP + 1, FRAMES + 1))
    settled = next(f for f in range(STOP + 1, FRAMES + 1) if all(step[g] < 0.01 for g in range(f, FRAMES + 1)))
    print(f"fat: peak lag after the stop {peak:.2f} mm; below 0.01 mm per frame from frame {settled} "
          f"({(settled - STOP) / fps:.2f} s after the stop); last step {step[FRAMES]:.2e} mm")
    # Jiggle: the stop throws the fat on (a real overshoot), bounded by the fat limit.
    assert peak > 0.5, peak
    assert peak < char.musclerig_bound.fat_limit * 1000, peak
    # Settled within a second of the stop.
    assert (settled - STOP) / fps <= 1.0, (settled, STOP)
    # Painted strength 0: not moved at all, any frame. No muscle within reach: nothing, fat or not.
    ref, ref_far = reference_of(char), reference_of(far)
    for f in fat:
        assert np.array_equal(fat[f][:6 * 32], ref[:6 * 32]), f
        assert np.abs(still[f] - ref_far).max() * 1000 < 1e-4, f
    assert max(np.abs(fat[f][6 * 32:] - ref[6 * 32:]).max() for f in fat) > 0.0005  # the others move
    # Scrubbed back: the kept frames, exactly.
    for f in (20, 5, STOP + 2, FRAMES):
        scene.frame_set(f)
        assert np.array_equal(key_of(char), fat[f]), f
    # Fat off again: Ride's, frame by frame in any order (no history left).
    char.musclerig_bound.fat = 0.0
    for f in (40, 3, STOP + 1, 22):
        scene.frame_set(f)
        assert np.array_equal(key_of(char), ride[f]), f
    char.musclerig_bound.fat = 1.0
    # A jump ahead of the chain invents no jiggle (Ride's shape, said in the panel), until played.
    scene.frame_set(STOP + 3)
    assert np.array_equal(key_of(char), ride[STOP + 3])
    assert "fat layer is simulated from the start frame" in status.WARNINGS.get(char.name, "")
    # Baked, saved, reopened: the played frames, in any order; rendered in a fresh process too.
    bpy.context.view_layer.objects.active = char
    assert bpy.ops.musclerig.bake_fat() == {"FINISHED"}
    for f in (30, STOP + 2, 2):
        scene.frame_set(f)
        assert np.array_equal(key_of(char), fat[f]), f
    stage_render(scene, tmp_path)
    scene.frame_end = 24
    blend = tmp_path / "shot.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    scene = bpy.context.scene
    char = bpy.data.objects["Character"]
    for f in (STOP + 5, 45, STOP + 1, 1):
        scene.frame_set(f)
        assert np.abs(key_of(char) - fat[f]).max() < 1e-9, f
    assert bound_stage.RUNTIME[char.name].binding.fat_decision == "baked"
    rendered, _ = render_in_subprocess(blend, 1, 24, tmp_path / "r.npz",
                                       extra=("--object", "Character", "--shape-key", char.musclerig_bound.key_name))
    for f in (1, STOP, STOP + 1, 24):
        assert np.abs(rendered[f] - fat[f]).max() < 1e-9, f
    # Unbind: the mesh as it was, bit for bit.
    bpy.context.view_layer.objects.active = char
    assert bpy.ops.musclerig.unbind_from_muscles() == {"FINISHED"}
    assert char.data.shape_keys is None and "musclerig_fat_bake" not in char
    assert np.array_equal(np.array([v.co[:] for v in char.data.vertices]), rest_co)


def test_the_command_line_bake_bakes_the_fat_with_the_muscles(addon, tmp_path):
    """`musclerig bake SHOT.blend` (a farm's or CI's single bake): the fat layer of a bound mesh is
    baked after the muscles, packed in the saved .blend, and the reopened shot shows the played
    frames in any order; a bake of only some frames says why the fat is not baked, and a farm job
    of the shot is refused until the fat is baked."""
    import subprocess
    import sys
    arm, biceps, char, far = walking_arm_and_sleeve()
    scene = bpy.context.scene
    scene.frame_end = 30
    bind(char)
    char.musclerig_bound.fat = 1.0
    played = play([char], range(1, 31))["Character"]
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    scene.camera = cam  # a farm job renders from it
    blend = tmp_path / "shot.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    cmd = [sys.executable, "-m", "musclerig.cli", "bake", str(blend)]
    part = subprocess.run(cmd + ["--frames", "1-10"], capture_output=True, text=True, timeout=600)
    assert part.returncode == 0, part.stdout + part.stderr
    assert "the fat of 'Character' is not baked" in part.stderr and "not the scene's range" in part.stderr
    # A farm job of the shot is refused while its fat has no bake (render chunks cannot simulate it).
    farm = [sys.executable, "-m", "musclerig.cli", "farm", str(blend), "--engine", "openjd", "--out", str(tmp_path / "job")]
    refused = subprocess.run(farm, capture_output=True, text=True, timeout=600)
    assert refused.returncode == 2 and "the fat layer of 'Character' has no bake" in refused.stderr, refused.stderr
    assert not (tmp_path / "job").exists()
    whole = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert whole.returncode == 0 and "is not baked" not in whole.stderr, whole.stdout + whole.stderr
    assert "baked the fat of 'Character' over 30 frames" in whole.stdout, whole.stdout + whole.stderr
    made = subprocess.run(farm, capture_output=True, text=True, timeout=600)  # baked: the job is written
    assert made.returncode == 0 and (tmp_path / "job").is_dir(), made.stdout + made.stderr
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    scene = bpy.context.scene
    char = bpy.data.objects["Character"]
    assert "musclerig_fat_bake" in char
    from addon.skin import bound_stage
    for f in (25, 14, 3, 30, 1):
        scene.frame_set(f)
        assert np.abs(key_of(char) - played[f]).max() < 1e-9, f
    assert bound_stage.RUNTIME[char.name].binding.fat_decision == "baked"
