"""Muscles in Blender with the real bpy: rigs, time semantics, bakes, files, broken set-ups."""

import math

import numpy as np
import pytest

from conftest import require_bpy  # noqa: E402

bpy = require_bpy()  # bpy is part of the environment: its absence is an error (MUSCLERIG_NO_BPY=1: a skip)

from blender_env import reset_scene  # noqa: E402
from addon.muscle import drive  # noqa: E402
from addon import compat  # noqa: E402  (F-Curves of Blender 4.5 and 5.x alike)
from muscle_scenes import body_biceps, mesh_coords, render_in_subprocess, rigify_biceps, stage_render  # noqa: E402



def play(obj, frames):
    """frame_set through `frames`; per frame: (decision, belly ratio, mid-area ratio, volume ratio, vertices)."""
    from addon.muscle import runtime
    out = []
    for f in frames:
        bpy.context.scene.frame_set(f)
        rt = runtime.RUNTIME[obj.name]
        m = rt.muscle
        out.append((rt.last_decision, m.belly_length / m.rest_belly_length, m.mid_slice_area / m.rest_mid_slice_area,
                    m.volume / m.rest_volume, mesh_coords(obj).copy()))
    return out


@pytest.mark.parametrize("rig", [rigify_biceps, body_biceps], ids=["rigify_metarig", "body_skeleton"])
def test_elbow_flexion_shortens_and_bulges_the_biceps(addon, rig):
    arm, obj = rig()
    rest = mesh_coords(obj).copy()
    rows = play(obj, range(1, 61))
    assert [r[0] for r in rows] == ["seed"] + ["step"] * 59
    belly = [r[1] for r in rows]
    assert belly[-1] < 0.85                       # the muscle shortened
    assert all(b <= a + 1e-3 for a, b in zip(belly, belly[1:]))
    assert rows[-1][2] > 1.15                     # its middle cross-section grew
    assert max(abs(r[3] - 1.0) for r in rows) < 0.01  # exact volume mode: within 1%
    assert np.abs(rows[-1][4] - rest).max() > 0.005   # the artist's mesh was written (metres)
    assert obj.musclerig_muscle.error == ""


def test_scrub_back_jump_ahead_and_replay(addon):
    from addon.muscle import runtime
    arm, obj = rigify_biceps(frames=80)
    first = play(obj, range(1, 41))
    # Scrubbing back shows the cached frames exactly; no step is taken.
    steps = runtime.RUNTIME[obj.name].muscle.steps_taken
    back = play(obj, [30, 20, 35])
    assert [b[0] for b in back] == ["cached"] * 3
    assert np.array_equal(back[0][4], first[29][4]) and np.array_equal(back[2][4], first[34][4])
    assert runtime.RUNTIME[obj.name].muscle.steps_taken == steps
    # Handlers firing again at one frame (view layers, subframes) change nothing.
    again = play(obj, [35, 35])
    assert np.array_equal(again[0][4], again[1][4])
    # A jump ahead invents no motion: the rest shape on the line, nothing cached.
    jump = play(obj, [70])
    assert jump[0][0] == "rest" and 70 not in runtime.RUNTIME[obj.name].cache.frames
    assert runtime.RUNTIME[obj.name].muscle.kinetic_energy == 0.0  # at rest: no motion invented
    # On frame 70's line: the elbow's last key (120 degrees at frame 36) holds, so its belly is frame 40's,
    # and the rest shape keeps the rest volume.
    assert jump[0][1] == pytest.approx(first[39][1], abs=1e-6) and jump[0][1] < 0.85
    assert jump[0][3] == pytest.approx(1.0, abs=1e-9)
    # Continuing from the end of the chain simulates again.
    assert play(obj, [41])[0][0] == "step"
    # A fresh replay from the start reproduces the first run bit for bit.
    runtime.clear()
    replay = play(obj, range(1, 41))
    assert all(np.array_equal(a[4], b[4]) for a, b in zip(first, replay))


def test_changing_parameters_or_rig_drops_the_cache(addon):
    from addon.muscle import runtime
    arm, obj = rigify_biceps()
    play(obj, range(1, 21))
    obj.musclerig_muscle.damping = 2.0
    assert play(obj, [10])[0][0] == "rest"  # the cache no longer applies
    fc = compat.fcurve(arm, 'pose.bones["forearm.R"].rotation_euler', 0)
    for k in fc.keyframe_points:
        k.interpolation = "LINEAR"
    fc.keyframe_points.insert(10, fc.evaluate(10)).interpolation = "LINEAR"
    fc.update()
    runtime.clear()
    play(obj, range(1, 21))
    fc.keyframe_points[-1].co[1] = math.radians(90)  # the animator edits the last elbow key
    fc.update()
    decisions = [r[0] for r in play(obj, [5, 10, 15])]
    # Frames up to 10 are driven as before; frame 15 is not, so it and later frames were dropped,
    # and with frame 14 gone too it cannot be stepped: it shows the rest shape.
    assert decisions == ["cached", "cached", "rest"]


def test_save_reload_replay_is_identical(addon, tmp_path):
    from addon.muscle import runtime
    arm, obj = rigify_biceps()
    first = play(obj, range(1, 31))
    path = tmp_path / "muscle.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.open_mainfile(filepath=str(path))
    assert not runtime.RUNTIME  # load_post dropped the runtime; it rebuilds from saved data
    obj = bpy.data.objects["biceps"]
    replay = play(obj, range(1, 31))
    assert all(np.array_equal(a[4], b[4]) for a, b in zip(first, replay))


def test_broken_set_ups_give_messages_not_exceptions(addon):
    from addon.muscle import runtime
    arm, obj = rigify_biceps()
    play(obj, range(1, 5))
    # A renamed bone.
    bone = arm.data.bones["forearm.R"]
    bone.name = "forearm_renamed.R"
    target = obj.musclerig_muscle.lines[0].points[1].target
    target.parent_bone = "forearm.R"  # the empty still names the old bone
    bpy.context.scene.frame_set(5)
    msg = obj.musclerig_muscle.error
    assert "forearm.R" in msg and arm.name in msg and "missing" in msg, msg
    bone.name = "forearm.R"
    target.parent_bone = "forearm.R"
    bpy.context.scene.frame_set(1)
    assert obj.musclerig_muscle.error == msg  # the rig is mended, but a stopped muscle waits for Retry
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.musclerig.retry() == {"FINISHED"}
    assert obj.musclerig_muscle.error == ""  # Retry cleared the message...
    bpy.context.scene.frame_set(1)
    # ...and the muscle runs again from a fresh start: its start frame is seeded, not shown from a cache.
    assert obj.musclerig_muscle.error == "" and runtime.RUNTIME[obj.name].last_decision == "seed"
    # A deleted attachment point.
    bpy.data.objects.remove(obj.musclerig_muscle.lines[0].points[0].target)
    bpy.context.scene.frame_set(2)
    assert "deleted" in obj.musclerig_muscle.error and "biceps" in obj.musclerig_muscle.error
    before = mesh_coords(obj).copy()
    bpy.context.scene.frame_set(3)  # a stopped muscle leaves the mesh alone
    assert np.array_equal(before, mesh_coords(obj))


def test_mesh_edited_after_binding_and_removed_armature(addon):
    arm, obj = rigify_biceps()
    play(obj, range(1, 3))
    import bmesh
    bm = bmesh.new()
    bm.from_mesh(obj.data)
    bm.verts.new((0, 0, 0))
    bm.to_mesh(obj.data)
    bm.free()
    bpy.context.scene.frame_set(3)
    assert "edited after binding" in obj.musclerig_muscle.error
    # The sculpt is safe: the rest attribute still holds it.
    assert obj.data.attributes.get("musclerig_rest") is not None

    reset_scene()
    arm, obj = rigify_biceps()
    bpy.data.objects.remove(arm)
    bpy.context.scene.frame_set(2)
    assert "armature" in obj.musclerig_muscle.error


def test_absurd_parameters_are_reported(addon):
    arm, obj = rigify_biceps()
    s = obj.musclerig_muscle
    s.elasticity_v = 1e9  # allowed by the field, absurd for RK4 at this step
    s.integrator = "RK4"
    s.volume = "APPROX"
    for f in range(1, 8):
        bpy.context.scene.frame_set(f)
    # Reset as unstable on every frame: stopped, with the remedy (not a count of recoveries).
    assert "unstable on 3 frames in a row" in s.error and "lower the time step" in s.error, s.error
    assert "Implicit integrator" in s.error and "'biceps'" in s.error
    assert np.all(np.isfinite(mesh_coords(obj)))
    # A grid and step that would take minutes per frame: stopped with a message, Blender stays responsive.
    s.elasticity_v, s.error = 5.0, ""
    bpy.context.scene.frame_set(8)
    assert s.error == ""
    before = mesh_coords(obj).copy()
    s.slices, s.points, s.time_step, s.substeps = 1000, 1000, 1e-5, 0
    bpy.context.scene.frame_set(9)
    assert "1,000,002 particles x 4,167 RK4 steps per frame" in s.error and "raise the time step" in s.error
    assert np.array_equal(mesh_coords(obj), before)


def test_blender_presets_ship_save_and_apply(addon, tmp_path, monkeypatch):
    from addon.ui import presets as muscle_presets
    monkeypatch.setenv("BLENDER_USER_SCRIPTS", str(tmp_path / "scripts"))  # the user's preset folder
    arm, obj = rigify_biceps()
    bpy.context.view_layer.objects.active = obj
    s = obj.musclerig_muscle
    assert {"fusiform_biceps_like", "stiff_large_steps", "thesis_figure_4_19"} <= set(muscle_presets.preset_files())
    # A shipped preset through Blender's own preset operator, as the menu runs it.
    path = muscle_presets.preset_files()["thesis_figure_4_19"]
    assert bpy.ops.script.execute_preset(filepath=path, menu_idname="MUSCLERIG_MT_muscle_presets") == {"FINISHED"}
    assert (s.points, s.slices, s.time_step, s.volume) == (8, 7, pytest.approx(0.4), "APPROX")
    # Saved as a preset file in the user's folder, then applied to another muscle by name.
    s.total_mass, s.integrator = 7.5, "IMPLICIT"
    assert bpy.ops.musclerig.add_muscle_preset(name="Light Implicit") == {"FINISHED"}
    saved = tmp_path / "scripts" / "presets" / "musclerig" / "muscle" / "Light_Implicit.py"
    assert saved.exists() and "s.total_mass = 7.5" in saved.read_text()
    arm2, other = rigify_biceps(name="other")
    bpy.context.view_layer.objects.active = other
    assert bpy.ops.musclerig.apply_preset(preset="Light_Implicit") == {"FINISHED"}
    o = other.musclerig_muscle
    assert (o.total_mass, o.integrator, o.points) == (pytest.approx(7.5), "IMPLICIT", 8)
    bad = saved.with_name("broken.py")
    bad.write_text("s = bpy.context.active_object.musclerig_muscle\ns.no_such_parameter = 1\n")
    with pytest.raises(RuntimeError, match="broken.py"):
        bpy.ops.musclerig.apply_preset(preset="broken")


def test_mms_files_and_operators_are_scriptable(addon, tmp_path):
    arm, obj = rigify_biceps()
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.musclerig.apply_preset(preset="thesis_figure_4_19") == {"FINISHED"}
    assert obj.musclerig_muscle.points == 8 and obj.musclerig_muscle.volume == "APPROX"
    path = tmp_path / "b.mms"
    assert bpy.ops.musclerig.save_mms(filepath=str(path)) == {"FINISHED"}
    text = path.read_text()
    assert "DEGREE OF SUBDIVISION IN X = 8" in text and "TIME STEP FOR THE SIMULATION = 0.4" in text
    obj.musclerig_muscle.total_mass = 3.0
    assert bpy.ops.musclerig.load_mms(filepath=str(path)) == {"FINISHED"}
    assert obj.musclerig_muscle.total_mass == pytest.approx(16.0)
    bad = tmp_path / "bad.mms"
    bad.write_text(".IV FILE NAME = x.obj\nCOLOR = red\n")
    with pytest.raises(RuntimeError, match=r"bad\.mms:2:1: unknown key"):
        bpy.ops.musclerig.load_mms(filepath=str(bad))


def _render(blend, start, end, out, still=False):
    return render_in_subprocess(blend, start, end, out, still)[0]


def test_bake_then_render_sequentially_and_in_reversed_chunks(addon, tmp_path):
    arm, obj = rigify_biceps(frames=16, flex_end=12)
    scene = bpy.context.scene
    stage_render(scene, tmp_path)
    blend = tmp_path / "shot.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    assert bpy.ops.musclerig.bake() == {"FINISHED"}
    assert obj.musclerig_muscle.baked and (tmp_path / "musclerig_cache" / "shot.biceps.npz").exists()
    # What the bake shows, frame by frame, in this process.
    expected = {}
    for f in range(1, 17):
        scene.frame_set(f)
        expected[f] = mesh_coords(obj).copy()
    assert np.abs(expected[16] - expected[1]).max() > 0.005  # it moves
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))

    sequential = _render(blend, 1, 16, tmp_path / "all.npz")
    late = _render(blend, 9, 16, tmp_path / "late.npz")   # a farm renders the later chunk first
    early = _render(blend, 1, 8, tmp_path / "early.npz")
    assert sorted(sequential) == list(range(1, 17))
    for f in range(1, 17):
        assert np.array_equal(sequential[f], expected[f]), f"frame {f}: render differs from the bake"
        chunk = late if f >= 9 else early
        assert np.array_equal(chunk[f], sequential[f]), f"frame {f}: chunked render differs"
    assert (tmp_path / "frames" / "f_0016.png").exists()
    # F12 (a still render of the current frame, in a fresh process) shows the baked frame too.
    still = _render(blend, 7, 7, tmp_path / "still.npz", still=True)
    assert list(still) == [7] and np.array_equal(still[7], expected[7])
    assert not np.array_equal(still[7], expected[1])  # a posed frame, not the rest shape


def test_free_bake_goes_back_to_live(addon, tmp_path):
    arm, obj = rigify_biceps(frames=10)
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "b.blend"))
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.musclerig.bake() == {"FINISHED"}
    assert play(obj, [5])[0][0] == "baked"
    assert bpy.ops.musclerig.free_bake() == {"FINISHED"}
    assert not (tmp_path / "musclerig_cache" / "shot.biceps.npz").exists()
    assert play(obj, [5])[0][0] == "rest"   # no live chain yet
    assert play(obj, [1])[0][0] == "seed"


def test_bake_of_an_unsaved_file_is_refused(addon):
    arm, obj = rigify_biceps(frames=10)
    bpy.context.view_layer.objects.active = obj
    with pytest.raises(RuntimeError, match="save the .blend first") as refused:
        bpy.ops.musclerig.bake()
    assert "Traceback" not in str(refused.value), str(refused.value)  # cancelled, not crashed


def test_control_point_bends_the_action_line(addon):
    from addon.muscle import runtime
    arm, obj = rigify_biceps(frames=10)
    bpy.context.view_layer.objects.active = obj
    play(obj, [1])
    ends = [p.target.matrix_world.translation.copy() for p in obj.musclerig_muscle.lines[0].points]
    mid = (ends[0] + ends[1]) / 2
    from mathutils import Vector
    assert bpy.ops.musclerig.add_control_point(bone="upper_arm.R", use_location=True,
                                               location=mid + Vector((0, 0, 0.05))) == {"FINISHED"}
    names = [p.target.name for p in obj.musclerig_muscle.lines[0].points]
    assert names[0].endswith(".origin") and names[-1].endswith(".insertion") and len(names) == 3
    play(obj, [1])
    pose = drive.inspect(obj, bpy.context.evaluated_depsgraph_get())[2][0]
    assert len(pose.segment_lengths) == 2 and pose.length > (ends[1] - ends[0]).length * 1000


def test_model_file_export_then_import_round_trips(addon, tmp_path):
    from addon.muscle import runtime
    assert bpy.ops.musclerig.add_body_skeleton(total_height=1800.0, high_lateral_scale=0.95) == {"FINISHED"}
    arm = bpy.context.active_object
    assert bpy.ops.musclerig.add_ellipsoid_muscle(armature=arm.name, origin_bone="r_shoulder", insertion_bone="r_elbow",
                                                  radius=0.02, name="biceps") == {"FINISHED"}
    obj = bpy.data.objects["biceps"]
    s = obj.musclerig_muscle
    s.lines[0].tendon_origin, s.lines[0].tendon_insertion = 0.012, 0.020  # 12 and 20 mm
    s.total_mass, s.damping = 14.0, 0.8
    ends = [p.target.matrix_world.translation.copy() for p in s.lines[0].points]
    rest = runtime.rest_local(obj) @ np.array(obj.matrix_world)[:3, :3].T + np.array(obj.matrix_world)[:3, 3]
    path = tmp_path / "arm.M"
    assert bpy.ops.musclerig.export_model(filepath=str(path)) == {"FINISHED"}
    text = path.read_text()
    assert "inst skeleton 1" in text and "high 1800" in text and "origin joint r_shoulder_twisting position" in text
    assert (tmp_path / "biceps.obj").exists()

    reset_scene()
    assert bpy.ops.musclerig.import_model(filepath=str(path)) == {"FINISHED"}
    arm2 = next(o for o in bpy.data.objects if o.type == "ARMATURE")
    assert arm2.data.musclerig.total_height == pytest.approx(1800.0)
    assert arm2.data.musclerig.high_lateral_scale == pytest.approx(0.95)
    obj2 = bpy.data.objects["biceps"]
    s2 = obj2.musclerig_muscle
    assert s2.total_mass == pytest.approx(14.0) and s2.damping == pytest.approx(0.8)
    assert s2.lines[0].tendon_insertion == pytest.approx(0.020)
    ends2 = [p.target.matrix_world.translation for p in s2.lines[0].points]
    assert max((a - b).length for a, b in zip(ends, ends2)) < 1e-5  # metres: 0.01 mm
    rest2 = runtime.rest_local(obj2) @ np.array(obj2.matrix_world)[:3, :3].T + np.array(obj2.matrix_world)[:3, 3]
    assert np.abs(rest2 - rest).max() < 1e-5
    assert [p.target.parent_bone for p in s2.lines[0].points] == ["r_shoulder", "r_elbow"]
    bpy.context.scene.frame_set(1)
    assert s2.error == "" and runtime.RUNTIME["biceps"].last_decision == "static"


def test_importing_the_thesis_figures(addon, tmp_path):
    from thesis_text import thesis_extracts
    path = tmp_path / "fig.M"
    path.write_text(thesis_extracts())
    assert bpy.ops.musclerig.import_model(filepath=str(path)) == {"FINISHED"}
    arm = next(o for o in bpy.data.objects if o.type == "ARMATURE")
    assert arm.data.musclerig.high_lateral_scale == pytest.approx(0.95)
    # The shape file is not here: an ellipsoid stands in, on the first head's action line.
    tri = bpy.data.objects["right_triceps"]
    assert len(tri.musclerig_muscle.lines) == 3
    assert tri.musclerig_muscle.lines[0].tendon_insertion == pytest.approx(0.036)  # 36 mm in metres
    assert [p.target.parent_bone for p in tri.musclerig_muscle.lines[0].points] == ["r_clav", "r_shoulder"]
    bad = tmp_path / "bad.M"
    bad.write_text("inst bone 1 { name \"b\" , parent joint r_hip_flex , file \"b.iv\" , } ;")
    with pytest.raises(RuntimeError, match=r"bad\.M:1: unknown DOF 'r_hip_flex'"):
        bpy.ops.musclerig.import_model(filepath=str(bad))
    # Absurd mms parameters (found by fuzzing): that muscle is skipped with a message naming them.
    from addon.io import model_io
    absurd = tmp_path / "absurd.M"
    absurd.write_text(thesis_extracts().replace("degree_of_subdivision_on_x 10", "degree_of_subdivision_on_x 1e12"))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    warnings = model_io.import_model(bpy.context, str(absurd))
    assert any("right_triceps" in w and "mms 1" in w and "DEGREE OF SUBDIVISION IN X" in w and "1e+12" in w
               for w in warnings), warnings
    assert "right_triceps" not in bpy.data.objects


def test_wrap_surface_on_a_bone_lengthens_the_line(addon):
    from addon.muscle import runtime
    from mathutils import Vector
    arm, obj = rigify_biceps(frames=10)
    bpy.context.view_layer.objects.active = obj
    play(obj, [1])
    depsgraph = bpy.context.evaluated_depsgraph_get()
    straight = drive.inspect(obj, depsgraph)[2][0].length
    ends = [p.target.matrix_world.translation.copy() for p in obj.musclerig_muscle.lines[0].points]
    mid = (ends[0] + ends[1]) / 2
    across = (ends[1] - ends[0]).cross(Vector((0, 0, 1))).normalized()
    # A 30 mm cylinder centred on the line, its axis across it: the line goes round it. Analytically
    # the detour is 2 sqrt(h^2 - r^2) + r (pi - 2 acos(r / h)) - 2 h for half-length h: about 6 mm.
    assert bpy.ops.musclerig.add_wrap_surface(bone="upper_arm.R", kind="CYLINDER", radius=0.030,
                                              location=mid, axis=across) == {"FINISHED"}
    play(obj, [1])
    depsgraph = bpy.context.evaluated_depsgraph_get()
    wrapped = drive.inspect(obj, depsgraph)[2][0].length
    h, r = straight / 2, 30.0
    detour = 2 * math.sqrt(h * h - r * r) + r * (math.pi - 2 * math.acos(r / h)) - 2 * h
    assert wrapped - straight == pytest.approx(detour, rel=0.02)
    bpy.data.objects.remove(obj.musclerig_muscle.lines[0].wraps[0].target)
    bpy.context.scene.frame_set(2)
    assert "wrap surface 1" in obj.musclerig_muscle.error


def test_undo_does_not_corrupt_the_simulation(addon):
    from addon.muscle import runtime
    arm, obj = rigify_biceps()
    first = play(obj, range(1, 16))
    bpy.ops.ed.undo_push(message="simulated")
    bpy.data.objects.remove(obj.musclerig_muscle.lines[0].points[1].target)  # a destructive edit
    bpy.ops.ed.undo_push(message="deleted the insertion")
    bpy.ops.ed.undo()
    assert not runtime.RUNTIME  # undo dropped the runtime state; it rebuilds from the restored data
    obj = bpy.data.objects["biceps"]
    assert obj.musclerig_muscle.lines[0].points[1].target is not None
    replay = play(obj, range(1, 16))
    assert obj.musclerig_muscle.error == ""
    assert all(np.array_equal(a[4], b[4]) for a, b in zip(first, replay))


def _line_belly_starts(obj):
    """Each shape-driving line's belly start (world mm), evaluated on its own."""
    _, lines, poses = drive.inspect(obj, bpy.context.evaluated_depsgraph_get())
    return [pose.belly(line)[0].reshape(3) for line, pose in zip(lines, poses)]


def test_a_second_head_moves_the_shape_with_the_first(addon):
    from addon.muscle import runtime
    arm, obj = rigify_biceps()
    s = obj.musclerig_muscle
    first = [p.target.matrix_world.translation.copy() for p in s.lines[0].points]
    side = (first[-1] - first[0]).orthogonal().normalized() * 0.008
    assert bpy.ops.musclerig.add_head(origin=first[0] + side, insertion=first[-1], use_location=True) == {"FINISHED"}
    assert len(s.lines) == 2 and s.lines[1].drives_shape
    assert [p.target.parent_bone for p in s.lines[1].points] == ["upper_arm.R", "forearm.R"]
    rows = play(obj, range(1, 31))
    assert s.error == "" and [r[0] for r in rows] == ["seed"] + ["step"] * 29
    rt = runtime.RUNTIME[obj.name]
    # The rest axis runs between the mean of the two rest lines' ends.
    mean_origin = (np.array(first[0]) + np.array(first[0] + side)) / 2 * 1000
    assert np.allclose(rt.grid.origin.reshape(3), mean_origin, atol=1e-2)
    # At the elbow's 100 degrees the belly starts at the mean of the heads' belly starts.
    starts = _line_belly_starts(obj)
    x = rt.muscle.world_positions()
    assert np.allclose(x[0], np.mean(starts, axis=0), atol=1e-3)
    assert np.linalg.norm(x[0] - starts[0]) > 3.0  # 8 mm apart: the mean is 4 mm from the first head
    assert rows[-1][1] < 0.95 and rows[-1][2] > 1.05  # and the muscle still shortens and bulges

    s.lines[1].drives_shape = False  # mechanical only: the first line alone moves the shape
    assert obj.name not in runtime.RUNTIME
    play(obj, range(1, 31))
    rt = runtime.RUNTIME[obj.name]
    assert len(drive.inspect(obj)[1]) == 1  # the second line is not read
    assert np.allclose(rt.muscle.world_positions()[0], _line_belly_starts(obj)[0], atol=1e-3)


def test_add_head_and_control_points_on_heads_report_bad_input(addon):
    arm, obj = rigify_biceps()
    with pytest.raises(RuntimeError, match="armature 'metarig' has no bone 'no_such_bone'"):
        bpy.ops.musclerig.add_head(origin_bone="no_such_bone")
    with pytest.raises(RuntimeError, match="has 1 action line.*no line 4"):
        bpy.ops.musclerig.add_control_point(bone="upper_arm.R", line=4)  # lines count from 1, as messages do
    assert bpy.ops.musclerig.add_head() == {"FINISHED"}  # defaults: the first line's bones and points
    s = obj.musclerig_muscle
    assert bpy.ops.musclerig.add_control_point(bone="upper_arm.R", line=2) == {"FINISHED"}
    assert len(s.lines[1].points) == 3 and s.lines[1].points[1].target.name == "biceps.head2.control1"
    assert len(s.lines[0].points) == 2


def test_overlay_draws_lines_particles_and_forces(addon):
    from addon.ui import overlay
    from addon.muscle import runtime
    arm, obj = rigify_biceps()
    s = obj.musclerig_muscle
    s.display, s.show_forces, s.show_action_lines = "PARTICLES", "RESULTANT", True
    play(obj, range(1, 20))
    geometry = overlay.overlay_geometry(bpy.context.scene)
    rt = runtime.RUNTIME[obj.name]
    n = rt.muscle.node_count
    ends = [tuple(p.target.matrix_world.translation) for p in s.lines[0].points]
    assert geometry["lines"] == ends  # one segment: origin to insertion
    assert np.allclose(geometry["particles"], rt.shown_nodes / 1000)
    pairs = np.array(geometry["forces"]).reshape(n, 2, 3)
    assert np.allclose(pairs[:, 0], rt.shown_nodes / 1000)
    drawn = pairs[:, 1] - pairs[:, 0]
    force = rt.muscle.forces(2).astype(np.float64)
    assert np.linalg.norm(drawn, axis=1).max() == pytest.approx(overlay.FORCE_LENGTH)
    moving = np.linalg.norm(force, axis=1) > 1e-6 * np.linalg.norm(force, axis=1).max()
    cos = np.sum(drawn[moving] * force[moving], axis=1) / (
        np.linalg.norm(drawn[moving], axis=1) * np.linalg.norm(force[moving], axis=1))
    assert np.all(cos > 0.999)  # each vector along its node's force
    s.display, s.show_forces, s.show_action_lines = "SHADED", "NONE", False
    assert overlay.overlay_geometry(bpy.context.scene) == {"lines": [], "particles": [], "forces": [], "contact": []}


def test_messages_name_things_once_and_clearly(addon):
    arm, obj = rigify_biceps()
    with pytest.raises(RuntimeError, match="no armature object named 'Nope'"):
        bpy.ops.musclerig.add_ellipsoid_muscle(armature="Nope", origin_bone="upper_arm.R", insertion_bone="forearm.R")
    with pytest.raises(RuntimeError, match="name a bone of armature 'metarig'"):
        bpy.ops.musclerig.add_ellipsoid_muscle(armature=arm.name, origin_bone="", insertion_bone="forearm.R")
    bpy.ops.mesh.primitive_plane_add()  # an open mesh cannot be a muscle
    plane = bpy.context.active_object
    with pytest.raises(RuntimeError) as err:
        bpy.ops.musclerig.make_muscle(armature=arm.name, origin_bone="upper_arm.R", insertion_bone="forearm.R")
    assert f"mesh '{plane.name}'" in str(err.value) and "''" not in str(err.value), str(err.value)


def test_every_property_and_operator_option_has_a_tooltip(addon):
    from addon.muscle import properties as muscle_props
    from addon.skeleton import properties as skeleton_props
    missing = []
    for cls in muscle_props.CLASSES + skeleton_props.CLASSES:
        for p in cls.bl_rna.properties:
            if p.identifier not in ("rna_type", "name") and not p.is_hidden and not p.description:
                missing.append(f"{cls.__name__}.{p.identifier}")
    for name in dir(bpy.ops.musclerig):
        rna = getattr(bpy.ops.musclerig, name).get_rna_type()
        for p in rna.properties:
            if p.identifier not in ("rna_type",) and not p.is_hidden and not p.description:
                missing.append(f"musclerig.{name}({p.identifier})")
    assert not missing, missing


def test_rotation_and_subdivisions_rebuild_the_muscle_and_stale_its_bake(addon, tmp_path):
    from addon.muscle import runtime
    arm, obj = rigify_biceps(frames=8)
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "shot.blend"))
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.musclerig.bake() == {"FINISHED"}
    from addon import status
    s = obj.musclerig_muscle
    for change, shown in ((lambda: setattr(s.lines[0], "rotation", 0.4), True), (lambda: setattr(s, "slices", 9), False),
                          (lambda: setattr(s, "points", 10), False)):
        bpy.context.scene.frame_set(4)
        assert obj.name in runtime.RUNTIME and not runtime.RUNTIME[obj.name].bake_stale
        change()
        assert obj.name not in runtime.RUNTIME  # the set-up changed: rebuilt on the next frame
        bpy.context.scene.frame_set(5)
        rt = runtime.RUNTIME[obj.name]
        assert s.error == "" and rt.bake_stale  # said to be stale
        if shown:  # still shown, as Blender shows a protected cache
            assert rt.last_decision == "baked"
        else:  # a bake of another grid cannot be shown: bake again
            assert rt.last_decision != "baked" and "bake it again" in status.WARNINGS[obj.name]
        assert bpy.ops.musclerig.bake() == {"FINISHED"}


def test_a_stop_that_cannot_be_written_still_stops_the_muscle(addon):
    """Under a render's locked interface writing the error can be refused: the muscle must stay
    stopped (not rebuilt and failed again on every frame)."""
    from addon import status
    from addon.muscle import runtime
    arm, obj = rigify_biceps()
    bpy.context.scene.frame_set(1)
    status.ERRORS[obj.name] = "stopped where the message could not be written"  # as pipeline.stop leaves it
    runtime.drop(obj.name)
    for f in (2, 3):
        bpy.context.scene.frame_set(f)
        assert obj.name not in runtime.RUNTIME
    obj.musclerig_muscle.error = "x"
    obj.musclerig_muscle.error = ""  # clearing the message (Retry) starts it again
    bpy.context.scene.frame_set(1)
    assert obj.name in runtime.RUNTIME


def test_importing_a_model_reads_its_template_once(addon, tmp_path, monkeypatch):
    from addon import native
    from thesis_text import thesis_extracts
    path = tmp_path / "fig.M"
    path.write_text(thesis_extracts())
    calls = []
    load = native.skeleton_loader.load_skeleton
    monkeypatch.setattr(native.skeleton_loader, "load_skeleton", lambda *a, **k: calls.append(a) or load(*a, **k))
    assert bpy.ops.musclerig.import_model(filepath=str(path)) == {"FINISHED"}
    assert len(calls) == 1, calls


def test_reload_scripts_reloads_every_module():
    import pathlib
    import addon
    root = pathlib.Path(addon.__file__).parent
    found = {".".join(p.relative_to(root).with_suffix("").parts) for p in root.rglob("*.py")}
    found = {m[:-len(".__init__")] if m.endswith(".__init__") else m for m in found} - {"__init__"}
    found -= {m for m in found if m.startswith("presets")}  # preset files are data, run by the preset menu
    packages = {m for m in found if (root / m.replace(".", "/") / "__init__.py").exists()} - {"operators"}
    assert {"skeleton", "muscle", "skin", "io", "ui"} <= packages
    assert found - packages <= set(addon.MODULES), sorted(found - packages - set(addon.MODULES))


def test_a_bake_from_an_earlier_version_is_reported_by_name(addon, tmp_path):
    from addon import status
    arm, obj = rigify_biceps(frames=8)
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "shot.blend"))
    (tmp_path / "musclerig_cache").mkdir()
    np.savez(tmp_path / "musclerig_cache" / "biceps.npz", frames=np.arange(1, 9), nodes=np.zeros((8, 10, 3)),
             drives=np.zeros((8, 3, 3)), signature=np.array("old"))  # the first version's format: no states
    obj.musclerig_muscle.baked = True
    bpy.context.scene.frame_set(1)
    assert obj.musclerig_muscle.error == ""
    assert "bake of 'biceps' was made by an earlier version" in status.WARNINGS["biceps"]
    assert "bake it again" in status.WARNINGS["biceps"]
