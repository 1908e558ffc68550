"""OpenSim models and motions in the real bpy: File > Import > OpenSim Model builds gait2392's armature,
bone meshes and 92 muscles; the pre-frame stage poses the bones exactly as musclerig.osim's
kinematics (and the CLI) at the coordinates' values, moving and conditional points included, so
each muscle's action line is as long as OpenSim's path; a motion keys every coordinate it names."""

import json
import math
import os
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import require_bpy  # noqa: E402

bpy = require_bpy()  # bpy is part of the environment: its absence is an error (MUSCLERIG_NO_BPY=1: a skip)

from musclerig import osim  # noqa: E402

from conftest import ROOT, SHARED  # noqa: E402
from addon import compat  # noqa: E402  (F-Curves of Blender 4.5 and 5.x alike)

DATA = SHARED / "data" / "opensim"
MODEL = DATA / "gait2392_millard2012muscle.osim"
MOTION = DATA / "subject01_walk1_ik.mot"

pytestmark = pytest.mark.skipif(not MODEL.exists(), reason="the OpenSim test data is not beside this checkout")

FLEXED = {"knee_angle_r": -1.0, "hip_flexion_r": 0.5}


def import_gait(meshes=True, muscles=True, path=MODEL):
    from addon.io import osim_import
    t0 = time.perf_counter()
    arm, warnings = osim_import.import_model(bpy.context, str(path), meshes=meshes, muscles=muscles)
    return arm, warnings, time.perf_counter() - t0


def scaled(X, u):
    Y = np.array(X, dtype=np.float64)
    Y[:3, 3] *= u
    return Y


def bone_errors(arm, values, model):
    """Worst differences between every bone's world matrix and the body's frame from musclerig.osim
    at these values: (position in metres, rotation)."""
    u = arm.musclerig_osim.units_per_metre
    frames = osim.body_frames(model, values)
    mw = np.array(arm.matrix_world, dtype=np.float64)
    worst_p = worst_r = 0.0
    for body in model.bodies[1:]:
        pb = arm.pose.bones[body]
        got = mw @ np.array(pb.matrix, dtype=np.float64)
        want = mw @ scaled(frames[body], u)
        worst_p = max(worst_p, np.abs(got[:3, 3] - want[:3, 3]).max() / u)
        worst_r = max(worst_r, np.abs(got[:3, :3] - want[:3, :3]).max())
    return worst_p, worst_r


def muscle_objects(arm):
    return {o["musclerig_osim_muscle"]: o for o in bpy.data.objects
            if o.type == "MESH" and o.get("musclerig_osim_muscle") and o.musclerig_muscle.armature == arm}


def line_lengths(objs):
    """Each muscle's action-line length (mm) as the muscle stage drives it (drive.inspect)."""
    from addon.muscle import drive
    depsgraph = bpy.context.evaluated_depsgraph_get()
    return {name: drive.inspect(obj, depsgraph)[2][0].length for name, obj in objs.items()}


def set_coordinates(arm, values):
    s = arm.musclerig_osim
    for name, v in values.items():
        s.coordinates[name].value = v


# ---- the import ---------------------------------------------------------------------------------

def test_gait2392_imports_bones_coordinates_meshes_and_muscles(addon):
    arm, warnings, _ = import_gait()  # its time is measured by make bench (tools/bench_blender.py)
    assert warnings == []
    model = osim.read_model(str(MODEL))
    s = arm.musclerig_osim
    assert arm.name == model.name and s.is_model
    assert [b.name for b in arm.data.bones] == model.bodies[1:]
    assert len(arm.data.bones) == 12
    for body in model.bodies[1:]:
        parent = model.joints[body].parent_body
        bone = arm.data.bones[body]
        assert (bone.parent.name if bone.parent else "ground") == parent
    # The armature's space is OpenSim's ground: turned +90 degrees about X, Y up.
    assert np.allclose(np.array(arm.matrix_world.to_3x3()), [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-7)
    # Rest matrices are the bodies' frames at the default pose.
    frames = osim.body_frames(model)
    for body in model.bodies[1:]:
        assert np.abs(np.array(arm.data.bones[body].matrix_local) - frames[body]).max() < 1e-6
    assert len(s.coordinates) == 23
    assert [c.name for c in s.coordinates] == list(model.coordinates)
    for c in s.coordinates:
        ref = model.coordinates[c.name]
        assert c.value == pytest.approx(ref.default) and c.default == pytest.approx(ref.default)
        assert (c.range_min, c.range_max) == pytest.approx(ref.range)
        assert c.motion == ref.motion.upper() and c.locked == ref.locked
    assert os.path.samefile(bpy.path.abspath(s.source), MODEL)
    # Bone meshes: every file of every body, on its bone, its vertices in the body's frame.
    bones = [o for o in bpy.data.objects if o.get("musclerig_osim_body")]
    assert sorted(o.name for o in bones) == sorted(os.path.splitext(f)[0] for fs in model.meshes.values()
                                                    for f, *_ in fs)
    for o in bones:
        assert o.parent == arm and o.parent_type == "BONE" and o.parent_bone == o["musclerig_osim_body"]
    # 92 muscles, quasi-static, each with its path's points in order on their bodies' bones.
    objs = muscle_objects(arm)
    assert len(objs) == 92
    from addon.io import osim_import
    lengthened, split = [], []
    for m in model.muscles:
        obj = objs[m.name]
        ms = obj.musclerig_muscle
        assert ms.enabled and ms.mode == "QUASI_STATIC" and ms.error == ""
        pts = ms.lines[0].points
        assert len(pts) == len(m.points)
        assert [p.target.parent_bone for p in pts] == [p.body for p in m.points]
        line = ms.lines[0]
        # The tendons are the tendon slack length, less where a thick belly runs into them (at most
        # SLENDER as wide as long), half at each end unless a bone lies on that belly's chord (then
        # one of osim_import.TENDON_SPLITS).
        tendons = line.tendon_origin + line.tendon_insertion
        assert tendons <= m.tendon_slack_length * (1 + 1e-6)
        assert any(line.tendon_origin == pytest.approx(f * tendons, abs=1e-6) for f in osim_import.TENDON_SPLITS)
        split.append(line.tendon_origin == pytest.approx(line.tendon_insertion, abs=1e-6))
        if tendons < m.tendon_slack_length * (1 - 1e-6):
            lengthened.append(m.name)
    assert "soleus_r" in lengthened and "sar_r" not in lengthened  # thick and short / long and slender
    assert sum(split) >= 60  # most bellies sit in the middle of their paths (66 of 92)
    moved = {(p.muscle, p.index) for p in s.moved_points}
    assert moved == {(m.name, k) for m in model.muscles for k, p in enumerate(m.points)
                     if p.moving is not None or p.condition is not None}
    # Rest volume from physiology: force / 0.3 MPa x optimal fibre length, held by the mesh.
    import musclerig_native as N
    for m in model.muscles:
        obj = objs[m.name]
        V = np.array([obj.matrix_world @ v.co for v in obj.data.vertices], dtype=np.float64)
        obj.data.calc_loop_triangles()
        F = np.array([t.vertices[:] for t in obj.data.loop_triangles], dtype=np.int32)
        assert N.mesh_volume(V, F) == pytest.approx(m.max_isometric_force / 0.3e6 * m.optimal_fiber_length,
                                                    rel=1e-4), m.name


def test_the_operator_imports_and_reports(addon):
    assert bpy.ops.musclerig.import_osim(filepath=str(MODEL), import_muscles=False) == {"FINISHED"}
    arm = bpy.context.active_object
    assert arm.type == "ARMATURE" and arm.musclerig_osim.is_model
    assert any(o.get("musclerig_osim_body") == "femur_r" for o in bpy.data.objects)
    # The motion operator keys the active OpenSim armature.
    assert bpy.ops.musclerig.import_osim_motion(filepath=str(MOTION)) == {"FINISHED"}
    assert len(compat.fcurves(arm)) == 23


# ---- posing ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("scale_length", [1.0, 0.001], ids=["metres", "millimetres"])
def test_coordinates_pose_the_bones_as_opensims_kinematics(addon, scale_length):
    bpy.context.scene.unit_settings.scale_length = scale_length
    arm, _, _ = import_gait(muscles=False)
    model = osim.read_model(str(MODEL))
    u = arm.musclerig_osim.units_per_metre
    assert u == pytest.approx(1.0 / scale_length)
    assert bone_errors(arm, {}, model) == pytest.approx((0.0, 0.0), abs=1e-6)
    # Set in the panel (the update callback poses at once) ...
    set_coordinates(arm, FLEXED)
    bpy.context.view_layer.update()
    p, r = bone_errors(arm, FLEXED, model)
    assert p < 1e-5 and r < 1e-6, (p, r)
    # ... and on a frame change (the pre-frame stage), with other coordinates too.
    pose = dict(FLEXED, pelvis_tx=0.3, pelvis_ty=1.0, pelvis_rotation=0.4, lumbar_extension=-0.3,
                ankle_angle_l=0.3, subtalar_angle_r=0.2, mtp_angle_l=0.4, hip_adduction_l=-0.2)
    set_coordinates(arm, pose)
    bpy.context.scene.frame_set(3)
    p, r = bone_errors(arm, pose, model)
    assert p < 1e-5 and r < 1e-6, (p, r)
    # The bone meshes follow their bones exactly: vertices in their body's frame.
    frames = osim.body_frames(model, pose)
    femur = next(o for o in bpy.data.objects if o.name == "femur_r")
    from musclerig import vtp
    V, _ = vtp.read_vtp(str(DATA / "Geometry" / "femur_r.vtp"))
    X = np.array(arm.matrix_world) @ scaled(frames["femur_r"], u)
    want = V * u @ X[:3, :3].T + X[:3, 3]
    got = np.array([femur.matrix_world @ v.co for v in femur.data.vertices])
    assert np.abs(got - want).max() / u < 1e-5


def test_the_stage_evaluates_the_coordinates_fcurves_at_the_new_frame(addon):
    arm, _, _ = import_gait(meshes=False, muscles=False)
    model = osim.read_model(str(MODEL))
    s = arm.musclerig_osim
    path = s.coordinates["knee_angle_r"].path_from_id("value")
    for frame, value in ((1, 0.0), (11, -1.5)):
        s.coordinates["knee_angle_r"].value = value
        arm.keyframe_insert(path, frame=frame)
    scene = bpy.context.scene
    for frame in (6, 11, 3):
        scene.frame_set(frame)
        fc = compat.fcurves(arm)[0]
        want = {"knee_angle_r": fc.evaluate(frame)}
        assert s.coordinates["knee_angle_r"].value == pytest.approx(want["knee_angle_r"], abs=1e-6)
        p, r = bone_errors(arm, want, model)
        assert p < 1e-5 and r < 1e-6, (frame, p, r)
    scene.frame_set(5, subframe=0.5)
    p, r = bone_errors(arm, {"knee_angle_r": fc.evaluate(5.5)}, model)
    assert p < 1e-5 and r < 1e-6


def test_a_saved_file_poses_again_after_loading(addon, tmp_path):
    blend = tmp_path / "gait.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))  # saved first: the model's path is kept relative
    arm, _, _ = import_gait(meshes=False, muscles=False)
    assert arm.musclerig_osim.source.startswith("//")
    assert os.path.samefile(bpy.path.abspath(arm.musclerig_osim.source), MODEL)
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    arm = bpy.data.objects["3DGaitModel2392"]
    set_coordinates(arm, FLEXED)
    bpy.context.scene.frame_set(2)
    p, r = bone_errors(arm, FLEXED, osim.read_model(str(MODEL)))
    assert p < 1e-5 and r < 1e-6
    assert arm.musclerig_osim.error == ""


# ---- motions ----------------------------------------------------------------------------------------

def test_a_motion_keys_every_coordinate_and_frames_match_the_kinematics(addon):
    from addon.io import osim_import
    arm, _, _ = import_gait(muscles=False)
    model = osim.read_model(str(MODEL))
    scene = bpy.context.scene
    fps = scene.render.fps / scene.render.fps_base
    keyed, warnings = osim_import.import_motion(bpy.context, arm, str(MOTION))
    motion = osim.read_motion(str(MOTION), model)
    assert sorted(keyed) == sorted(motion.columns) and len(keyed) == 23
    curves = {fc.data_path: fc for fc in compat.fcurves(arm)}
    for name in motion.columns:
        k = arm.musclerig_osim.coordinates.find(name)
        fc = curves[f"musclerig_osim.coordinates[{k}].value"]
        assert all(kp.interpolation == "LINEAR" for kp in fc.keyframe_points)
    # Keys at each row's own time: every row is a key, none moved to the nearest frame.
    fc = curves[f"musclerig_osim.coordinates[{arm.musclerig_osim.coordinates.find('knee_angle_r')}].value"]
    assert len(fc.keyframe_points) == len(motion.time)
    keys = np.array([kp.co[0] for kp in fc.keyframe_points])
    assert np.abs(keys - osim_import.motion_keys(motion.time, fps, scene.frame_start)).max() < 1e-3
    first, last = osim_import.motion_frame_range(motion.time, fps, scene.frame_start)
    assert (scene.frame_start, scene.frame_end) == (first, last)
    assert last == scene.frame_start + int((motion.time[-1] - motion.time[0]) * fps + 1e-6)
    assert not any("rows" in w for w in warnings)  # 60 Hz rows on a 24 fps scene: nothing dropped, nothing to say
    # Each frame is the motion interpolated at the frame's time (rows at 60 Hz fall between frames).
    for f in (first, first + 7, (first + last) // 2, last):
        scene.frame_set(f)
        t = motion.time[0] + (f - scene.frame_start) / fps
        values = dict(zip(motion.columns, osim.sample_motion(motion, [t])[0]))
        p, r = bone_errors(arm, values, model)
        assert p < 1e-5 and r < 1e-6, (f, p, r)
        assert arm.musclerig_osim.coordinates["knee_angle_r"].value == pytest.approx(values["knee_angle_r"],
                                                                                    abs=1e-6)
    # Degrees in the file, radians in the model: the knee's flexion is in radians.
    assert -1.5 < min(motion.values[:, motion.columns.index("knee_angle_r")]) < -0.5


def test_a_motion_column_the_model_lacks_is_named(addon, tmp_path):
    from addon.io import osim_import
    arm, _, _ = import_gait(meshes=False, muscles=False)
    text = MOTION.read_text().splitlines()
    end = next(i for i, line in enumerate(text) if line.strip().lower() == "endheader")
    text[end + 1] += "\telbow_flexion_r"
    for i in range(end + 2, len(text)):
        if text[i].strip():
            text[i] += "\t10.0"
    mot = tmp_path / "extra.mot"
    mot.write_text("\n".join(text) + "\n")
    keyed, warnings = osim_import.import_motion(bpy.context, arm, str(mot))
    assert "elbow_flexion_r" not in keyed and len(keyed) == 23
    assert any("elbow_flexion_r" in w for w in warnings)


STATES = ROOT / "tests" / "data" / "opensim" / "gait2392_walk_states.sto"  # tools/opensim_states.py


def test_a_states_file_drives_every_muscles_activation_frame_by_frame(addon):
    """OpenSim's own states file (30 Hz rows, the scene at 24 fps): every muscle's activation, as the
    muscle stage reads it, is the file's interpolated at every frame's time within 1e-6; fibre
    lengths and the coordinates come with it; the speeds are said, not keyed."""
    from addon.io import osim_import
    arm, _, _ = import_gait(meshes=False)
    model = osim.read_model(str(MODEL))
    keyed, warnings = osim_import.import_motion(bpy.context, arm, str(STATES))
    motion = osim.read_motion(str(STATES), model)
    cols = osim.motion_columns(motion, model)
    assert len(cols.coordinates) == 23 and len(cols.speeds) == 23 and not cols.unknown
    assert {m for m, st in cols.muscle_states if st == "activation"} == {m.name for m in model.muscles}
    assert sum(1 for k in keyed if k.endswith("/activation")) == 92
    assert any("speed" in w for w in warnings) and not any("keep their values" in w for w in warnings)
    objs = osim_import.model_muscle_objects(arm)
    assert len(objs) == 92
    scene = bpy.context.scene
    fps = scene.render.fps / scene.render.fps_base
    first, last = scene.frame_start, scene.frame_end
    assert last - first == int((motion.time[-1] - motion.time[0]) * fps + 1e-6)
    worst_a = worst_f = 0.0
    moved = 0.0
    for f in range(first, last + 1):
        scene.frame_set(f)
        t = motion.time[0] + (f - first) / fps
        row = osim.sample_motion(motion, [t])[0]
        depsgraph = bpy.context.evaluated_depsgraph_get()
        for (muscle, state), c in cols.muscle_states.items():
            ev = objs[muscle].evaluated_get(depsgraph)
            if state == "activation":
                worst_a = max(worst_a, abs(ev.musclerig_muscle.activation - row[c]))
            else:
                worst_f = max(worst_f, abs(objs[muscle][osim_import.FIBER_LENGTH_PROP] - 1000.0 * row[c]))
        moved = max(moved, abs(objs["soleus_r"].musclerig_muscle.activation - motion.values[0, cols.muscle_states[
            ("soleus_r", "activation")]]))
    assert worst_a < 1e-6, worst_a
    assert worst_f < 1e-3, worst_f   # mm
    assert moved > 0.1  # the activations change over the shot (the comparison is not of constants)


def test_an_activation_outside_0_1_is_refused_by_line_and_column(addon, tmp_path):
    from addon.io import osim_import
    arm, _, _ = import_gait(meshes=False, muscles=False)
    text = STATES.read_text().splitlines()
    end = next(i for i, line in enumerate(text) if line.strip().lower() == "endheader")
    names = text[end + 1].split("\t")
    c = names.index("/forceset/soleus_r/activation")
    row = text[end + 4].split("\t")
    row[c] = "1.7"
    text[end + 4] = "\t".join(row)
    bad = tmp_path / "bad_states.sto"
    bad.write_text("\n".join(text) + "\n")
    with pytest.raises(osim_import.OsimImportError,
                       match=rf"bad_states.sto:{end + 5}: column {c + 1} \('/forceset/soleus_r/activation'\): muscle "
                             r"'soleus_r's activation 1.7 is outside 0-1"):
        osim_import.import_motion(bpy.context, arm, str(bad))


def test_markers_ride_on_their_bodies(addon, tmp_path):
    """A model's markers become empties on their bodies' bones, where OpenSim puts them at every pose
    of a sweep (tests/data/opensim/small/more_functions.json, from tools/opensim_small_models.py)."""
    small = ROOT / "tests" / "data" / "opensim" / "small"
    ref = json.loads((small / "more_functions.json").read_text())
    arm, warnings = None, None
    from addon.io import osim_import
    arm, warnings = osim_import.import_model(bpy.context, str(small / "more_functions.osim"), meshes=False)
    assert any("ligament 'ligament' (Ligament): a path force, not a muscle" in w for w in warnings)
    assert any("path actuator 'actuator' (PathActuator)" in w for w in warnings)
    markers = {o.name: o for o in bpy.data.objects if o.get("musclerig_osim_marker") is not None
               and o.parent == arm}
    assert sorted(markers) == ["m_ground", "m_link_a", "m_link_b"]
    u = arm.musclerig_osim.units_per_metre
    worst = 0.0
    for sample, where in list(zip(ref["samples"], ref["markers_mm"]))[::4]:
        set_coordinates(arm, sample["values"])
        bpy.context.scene.frame_set(bpy.context.scene.frame_current)
        bpy.context.view_layer.update()
        # OpenSim's ground is the armature's space (Y up there, Z up in the scene).
        inv = np.linalg.inv(np.array(arm.matrix_world, dtype=np.float64))
        for n, obj in markers.items():
            p = inv @ np.append(np.array(obj.matrix_world.translation, dtype=np.float64), 1.0)
            worst = max(worst, np.abs(p[:3] / u * 1000.0 - where[n]).max())
    assert worst < 0.01, worst   # mm


def test_a_trc_file_shows_its_markers_on_the_motions_clock(addon, tmp_path):
    """Experimental markers keyed on the motion's clock: a .trc whose markers sit where the model's
    own markers are at each row's coordinates (made from OpenSim's figures) shows them there at every
    frame, the row between frames interpolated; an unseen row is bridged and said."""
    from addon.io import osim_import
    small = ROOT / "tests" / "data" / "opensim" / "small"
    ref = json.loads((small / "more_functions.json").read_text())
    arm, _ = osim_import.import_model(bpy.context, str(small / "more_functions.osim"), meshes=False)
    names = ["m_link_a", "m_link_b"]
    times = 0.3 + np.arange(len(ref["samples"])) / 30.0          # 30 Hz on the 24 fps scene
    lines = ["PathFileType\t4\t(X/Y/Z)\ttrial.trc",
             "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
             f"30\t30\t{len(times)}\t2\tmm\t30\t1\t{len(times)}",
             "Frame#\tTime\t" + "\t\t\t".join(names) + "\t\t", "\t\tX1\tY1\tZ1\tX2\tY2\tZ2", ""]
    mot = ["Coordinates", "inDegrees=no", "endheader", "time\tq1\tq2"]
    for i, (t, sample, where) in enumerate(zip(times, ref["samples"], ref["markers_mm"])):
        b = "\t".join(f"{x:.6f}" for x in where["m_link_b"]) if i != 5 else "\t\t"
        lines.append(f"{i + 1}\t{t:.9f}\t" + "\t".join(f"{x:.6f}" for x in where["m_link_a"]) + "\t" + b)
        mot.append(f"{t:.9f}\t{sample['values']['q1']!r}\t{sample['values']['q2']!r}")
    (tmp_path / "trial.trc").write_text("\n".join(lines) + "\n")
    (tmp_path / "trial.mot").write_text("\n".join(mot) + "\n")
    osim_import.import_motion(bpy.context, arm, str(tmp_path / "trial.mot"))
    made, warnings = osim_import.import_markers(bpy.context, arm, str(tmp_path / "trial.trc"))
    assert len(made) == 2 and any("m_link_b (1 rows)" in w for w in warnings)
    scene = bpy.context.scene
    fps = scene.render.fps / scene.render.fps_base
    u = arm.musclerig_osim.units_per_metre
    inv = np.linalg.inv(np.array(arm.matrix_world, dtype=np.float64))
    trc = {o["musclerig_osim_trc_marker"]: o for o in made}
    own = {o.name: o for o in bpy.data.objects if o.get("musclerig_osim_marker") is not None and o.parent == arm}
    pts = np.array([w["m_link_a"] for w in ref["markers_mm"]])
    worst_interp = worst_model = 0.0
    for f in range(scene.frame_start, scene.frame_end + 1):
        scene.frame_set(f)
        t = times[0] + (f - scene.frame_start) / fps
        want = np.array([np.interp(t, times, pts[:, k]) for k in range(3)])
        got = inv @ np.append(np.array(trc["m_link_a"].matrix_world.translation), 1.0)
        worst_interp = max(worst_interp, np.abs(got[:3] / u * 1000 - want).max())
        k = np.argmin(np.abs(times - t))
        if abs(times[k] - t) < 1e-6:  # a frame on a row: the experimental marker is on the model's marker
            model_p = inv @ np.append(np.array(own["m_link_a"].matrix_world.translation), 1.0)
            worst_model = max(worst_model, np.abs((got - model_p)[:3] / u * 1000).max())
    assert worst_interp < 0.01, worst_interp   # mm
    assert worst_model < 0.01, worst_model


# ---- muscles -----------------------------------------------------------------------------------------

POSES = {
    "default": {},
    "knee flexed": {"knee_angle_r": -1.0, "hip_flexion_r": 0.5, "knee_angle_l": -1.9, "ankle_angle_l": 0.4},
    "deep flexion": {"knee_angle_r": -2.0, "hip_flexion_r": 1.4, "knee_angle_l": -0.3, "hip_flexion_l": -0.4},
}


def test_action_lines_are_as_long_as_opensims_paths(addon):
    arm, _, _ = import_gait()
    model = osim.read_model(str(MODEL))
    paths = osim.Paths(model)
    objs = muscle_objects(arm)
    conditional_states = set()
    for k, (label, pose) in enumerate(POSES.items()):
        set_coordinates(arm, dict(model.default_values(), **pose))
        bpy.context.scene.frame_set(k + 1)
        q = osim.resolve(model, pose)
        _, active = paths.points(osim.body_frames(model, q), q)
        for c in paths.conditions:
            conditional_states.add(bool(active[c[0]]))
        want = dict(zip(paths.names, 1000 * paths.lengths(pose)))
        got = line_lengths(objs)
        worst = max(abs(got[n] - want[n]) for n in want)
        print(f"\n{label}: worst action-line length difference {worst:.2e} mm over 92 muscles")
        assert worst < 0.5, label
        for name in ("semimem_r", "rect_fem_r", "vas_med_r", "vas_int_r", "vas_lat_r"):
            assert abs(got[name] - want[name]) < 0.5, (label, name)
    assert conditional_states == {True, False}  # conditional points met both active and inactive
    errors = {o.name: o.musclerig_muscle.error for o in objs.values() if o.musclerig_muscle.error}
    assert errors == {}


def test_walking_frames_run_the_muscles_without_errors(addon):
    from addon import status
    from addon.io import osim_import
    from addon.muscle import stage
    from addon.skeleton import osim_rig
    arm, _, _ = import_gait()
    osim_import.import_motion(bpy.context, arm, str(MOTION))
    scene = bpy.context.scene
    objs = muscle_objects(arm)
    scene.frame_set(scene.frame_start)  # builds the 92 runtimes
    walls, kin, muscles = [], [], []
    for f in list(range(scene.frame_start + 1, scene.frame_start + 12)) + [scene.frame_end, scene.frame_start + 20]:
        t0 = time.perf_counter()
        scene.frame_set(f)
        walls.append(1000 * (time.perf_counter() - t0))
        kin.append(osim_rig.LAST_TIMING.total)
        muscles.append(stage.LAST_TIMING)
    errors = {o.name: o.musclerig_muscle.error or status.ERRORS.get(o.name, "") for o in objs.values()}
    assert {k: v for k, v in errors.items() if v} == {}
    assert arm.musclerig_osim.error == ""
    t = sorted(muscles, key=lambda x: x.total)[len(muscles) // 2]
    print(f"\nwalking frame, 92 quasi-static muscles: frame_set {np.median(walls):.1f} ms (median); kinematics stage "
          f"{np.median(kin):.2f} ms; muscle stage read {t.read:.2f} / solve {t.solve:.2f} / write {t.write:.2f} ms")
    assert all(m.muscles == 92 for m in muscles)
    # The lengths at a walking frame equal the CLI's (python -m musclerig.cli osim --json --pose ...).
    f = scene.frame_start + 20
    scene.frame_set(f)
    values = {c.name: c.value for c in arm.musclerig_osim.coordinates}
    args = [sys.executable, "-m", "musclerig.cli", "osim", str(MODEL), "--json"]
    for k, v in values.items():
        args += ["--pose", f"{k}={v!r}"]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "python"), os.environ.get("PYTHONPATH", "")]))
    out = subprocess.run(args, capture_output=True, text=True, env=env, check=True).stdout
    cli = {m["name"]: m["length"] for m in json.loads(out)["muscles"]}
    got = line_lengths(objs)
    assert max(abs(got[n] - cli[n]) for n in cli) < 0.5


def bone_vertices_in_bellies(objs, bones, tolerance_mm=1.0):
    """{(belly, bone): (deepest mm, how many)} for the bone vertices more than `tolerance_mm` inside
    a belly (winding number over 0.5 and signed distance below -tolerance)."""
    import musclerig_native as N
    from addon.muscle import runtime

    def world_mm(o):
        M = np.array(o.matrix_world, dtype=np.float64)
        co = np.empty(3 * len(o.data.vertices), dtype=np.float32)
        o.data.vertices.foreach_get("co", co)
        return co.reshape(-1, 3).astype(np.float64) @ M[:3, :3].T * 1000.0 + M[:3, 3] * 1000.0

    B = {b.name: world_mm(b) for b in bones}
    out = {}
    for obj in objs.values():
        V = world_mm(obj)
        c = N.RigidCollider(V, runtime.mesh_triangles(obj.data), obj.name)
        lo, hi = V.min(0), V.max(0)
        for name, P in B.items():
            near = np.ascontiguousarray(P[np.all((P > lo) & (P < hi), axis=1)])
            if not len(near):
                continue
            _, _, d = c.closest_points(near)
            inside = (c.winding_numbers(near) > 0.5) & (d < -tolerance_mm)
            if inside.any():
                out[(obj.name, name)] = (float(-d[inside].min()), int(inside.sum()))
    return out


# What is reached (measured at every 5th frame of the walk, 1 mm contact): the bellies are built
# clear of the bones at the default pose and at 30 sampled poses (osim_import.POSE_REACH); contact
# keeps each belly's nodes and mesh vertices out of the bones, and (collider_points.h) the bones'
# own vertices out of each belly's mesh, so a bone's end or crest between a belly's vertices no
# longer stays inside. Before that: 8 pairs on a frame, 19 over the walk, 6.0 mm deep (vas_int_r and
# the femur; quad_fem, add_brev, iliacus). Now none at these frames: the rule, asserted as it
# is (over all 85 frames one pair is left: frame 45, vas_int_l and femur_l, 1.6 mm).


def test_bellies_are_built_and_solved_against_the_bones(addon):
    """Issue 19: gait2392 imported with its meshes (bone contact on, 1 mm, muscle against muscle off)
    and played through its walk. At the default pose no bone vertex lies more than 0.5 mm inside any
    belly (rest shapes are built clear of the bones); over the walk, at every 5th frame (17 of its 85
    frames, to keep the test near a minute; tools/osim_bellies_bones.py --step 1 measures them all),
    no bone vertex lies more than 1 mm inside any belly (winding number and signed distance of the
    belly's mesh as Blender shows it)."""
    from addon.io import osim_import
    arm, warnings, _ = import_gait()
    assert warnings == []
    objs = muscle_objects(arm)
    bones = [o for o in bpy.data.objects if o.get("musclerig_osim_body") and o.musclerig_collider.enabled]
    assert len(objs) == 92 and len(bones) == 19
    mm = 1000.0 * bpy.context.scene.unit_settings.scale_length
    for obj in objs.values():
        s = obj.musclerig_muscle
        assert s.contact_thickness * mm == pytest.approx(osim_import.CONTACT_THICKNESS_MM) and not s.collide_muscles
    at_rest = bone_vertices_in_bellies(objs, bones, tolerance_mm=0.5)
    assert at_rest == {}
    osim_import.import_motion(bpy.context, arm, str(MOTION))
    scene = bpy.context.scene
    worst, pairs, seen, times = (0.0, None, 0), 0, {}, []
    for f in range(scene.frame_start, scene.frame_end + 1, 5):
        t0 = time.perf_counter()
        scene.frame_set(f)
        if f > scene.frame_start:
            times.append(time.perf_counter() - t0)
        bad = bone_vertices_in_bellies(objs, bones)
        pairs = max(pairs, len(bad))
        for k, (depth, n) in bad.items():
            seen[(k, f)] = (round(depth, 2), n)
            if depth > worst[0]:
                worst = (depth, k, f)
    print(f"\nwalk, every 5th frame: at most {pairs} belly/bone pairs on a frame with a bone vertex more than 1 mm "
          f"inside; the deepest {worst[0]:.1f} mm ({worst[1]}, frame {worst[2]}); frame_set "
          f"{1000 * np.median(times):.0f} ms (median, bone contact on)")
    assert seen == {}  # {((belly, bone), frame): (deepest mm, bone vertices)}


# ---- errors ---------------------------------------------------------------------------------------------

def test_a_missing_mesh_is_named_and_the_rest_imports(addon, tmp_path):
    shutil.copy(MODEL, tmp_path / MODEL.name)
    shutil.copytree(DATA / "Geometry", tmp_path / "Geometry")
    (tmp_path / "Geometry" / "femur_r.vtp").unlink()
    shutil.move(tmp_path / "Geometry" / "pelvis.vtp", tmp_path / "pelvis.vtp")  # beside the model: found too
    arm, warnings, _ = import_gait(path=tmp_path / MODEL.name)
    assert len(warnings) == 1 and "femur_r.vtp" in warnings[0] and "'femur_r'" in warnings[0]
    names = {o.name for o in bpy.data.objects if o.get("musclerig_osim_body")}
    assert "femur_r" not in names and {"pelvis", "tibia_r", "femur_l"} <= names
    assert len(muscle_objects(arm)) == 92


def test_a_malformed_model_is_an_operator_error_naming_file_and_line(addon, tmp_path):
    text = MODEL.read_text().splitlines()
    text[40] = text[40] + " <broken"
    bad = tmp_path / "broken.osim"
    bad.write_text("\n".join(text))
    with pytest.raises(RuntimeError, match=r"broken\.osim:4[12]: malformed XML"):
        bpy.ops.musclerig.import_osim(filepath=str(bad))
    assert not [o for o in bpy.data.objects if o.type == "ARMATURE"]


def test_a_lost_model_file_stops_the_armature_with_a_message(addon, tmp_path):
    shutil.copy(MODEL, tmp_path / MODEL.name)
    arm, _, _ = import_gait(path=tmp_path / MODEL.name, meshes=False, muscles=False)
    (tmp_path / MODEL.name).unlink()
    from addon.skeleton import osim_rig
    osim_rig.clear()
    bpy.context.scene.frame_set(4)  # raises nothing into Blender
    assert "missing" in arm.musclerig_osim.error and MODEL.name in arm.musclerig_osim.error


# ---- the panel ------------------------------------------------------------------------------------------

def test_the_panel_shows_coordinates_errors_and_source(addon):
    from recording_layout import RecordingLayout, draw
    from addon.ui import osim_panels
    arm, _, _ = import_gait(meshes=False, muscles=False)
    bpy.context.view_layer.objects.active = arm
    log = draw(osim_panels.MUSCLERIG_PT_osim)
    assert ("list", "coordinates") in log and ("prop", "source") in log
    assert ("operator", "musclerig.osim_default_pose") in log and ("operator", "musclerig.import_osim_motion") in log
    s = arm.musclerig_osim
    row = []
    knee = s.coordinates["knee_angle_r"]
    knee.value = -1.0
    osim_panels.MUSCLERIG_UL_osim_coordinates.draw_item(None, bpy.context, RecordingLayout(row), s, knee, 0, None,
                                                         "", 0)
    assert row[0] == ("prop", "value") and row[1] == ("label", f"{math.degrees(-1.0):7.1f}\u00b0")
    s.error = "OpenSim armature 'x': its model file 'y.osim' is missing; put it back or point Model File at it"
    log = draw(osim_panels.MUSCLERIG_PT_osim)
    assert ("operator", "musclerig.osim_retry") in log and ("icon", "ERROR") in log
    # Posing from the panel's buttons: Default Pose puts every coordinate back.
    assert bpy.ops.musclerig.osim_retry() == {"FINISHED"} and s.error == ""
    assert bpy.ops.musclerig.osim_default_pose() == {"FINISHED"}
    assert s.coordinates["knee_angle_r"].value == 0.0
    p, r = bone_errors(arm, {}, osim.read_model(str(MODEL)))
    assert p < 1e-5 and r < 1e-6


@pytest.mark.parametrize("name", ["wrap_sphere", "wrap_cylinder", "wrap_cylinder_range", "wrap_torus",
                                  "wrap_ellipsoid"])
def test_wrapping_paths_are_as_long_as_opensims_over_a_sweep(addon, name):
    """A muscle over each wrap kind (small models built with OpenSim, tests/data/opensim/small): the
    action line through the stage's slots (tangent points and the surface path) is as long as
    OpenSim's path while the joint sweeps the wrap on and off, and the surface is shown."""
    import json
    from conftest import ROOT
    small = ROOT / "tests" / "data" / "opensim" / "small"
    ref = json.loads((small / f"{name}.json").read_text())
    arm, warnings, _ = import_gait(path=small / f"{name}.osim")
    assert not [w for w in warnings if "wrap" in w], warnings
    objs = muscle_objects(arm)
    assert len(objs) == 1
    surfaces = [o for o in bpy.data.objects if o.get("musclerig_osim_wrap")]
    assert len(surfaces) == 1 and surfaces[0].hide_render and surfaces[0].parent == arm
    worst, wrapped = 0.0, set()
    for k, sample in enumerate(ref["samples"][::3]):
        set_coordinates(arm, sample["values"])
        bpy.context.scene.frame_set(k + 1)
        r = next(iter(sample["muscles"].values()))
        wrapped.add(r["wrapped"])
        worst = max(worst, abs(next(iter(line_lengths(objs).values())) - r["length_mm"]))
    assert wrapped == {True, False}
    assert worst < 0.5, worst


def test_meshes_are_found_in_the_geometry_folders_after_the_models_own(addon, tmp_path):
    """OpenSim's geometry search path: beside the model, its Geometry folder, then the folders the
    user lists (the add-on preferences); a model kept without its meshes finds them there."""
    from addon.io import osim_import
    shutil.copy(MODEL, tmp_path / MODEL.name)
    arm, warnings = osim_import.import_model(bpy.context, str(tmp_path / MODEL.name), muscles=False,
                                             geometry_folders=[])
    missing = [w for w in warnings if "is missing" in w]
    assert len(missing) >= 10 and "(none set)" in missing[0]
    bones = lambda a: [o for o in bpy.data.objects if o.parent == a and o.get("musclerig_osim_body")]  # noqa: E731
    assert bones(arm) == []
    arm2, warnings = osim_import.import_model(bpy.context, str(tmp_path / MODEL.name), muscles=False,
                                              geometry_folders=[str(DATA / "Geometry")])
    assert not any("is missing" in w for w in warnings), warnings[:2]
    assert len(bones(arm2)) == len(missing)


@pytest.mark.parametrize("state,title,column,values", [
    ("activation", "", "/forceset/muscle/activation", (0.0, 1.0)),      # a states file
    ("force", "ForceReporter", "muscle", (0.0, 1.0)),                   # forces, x max isometric force
    ("fiber_length", "MuscleAnalysis_FiberLength", "muscle", (0.5, 1.5)),  # x optimal fibre length
])
def test_a_files_muscle_states_colour_the_muscles_in_a_render(addon, tmp_path, state, title, column, values):
    """With a states or analysis file keyed, a belly's colour is its activation, force (of its
    maximum isometric force) or fibre length (of its optimal one) at the frame, as the Colour By
    choice says (set to what the file brings): rendered (Cycles), the first frame shows the ramp's
    low end and the last its high end; the keyed values are the file's."""
    from addon.io import osim_import
    small = ROOT / "tests" / "data" / "opensim" / "small"
    arm, _ = osim_import.import_model(bpy.context, str(small / "more_functions.osim"), meshes=False)
    design = next(m for m in osim.read_model(str(small / "more_functions.osim")).muscles if m.name == "muscle")
    scale = {"activation": 1.0, "force": design.max_isometric_force, "fiber_length": design.optimal_fiber_length}[state]
    sto = tmp_path / "states.sto"
    sto.write_text((f"{title}\n" if title else "") + f"inDegrees=no\nendheader\ntime\t{column}\n"
                   f"0\t{values[0] * scale!r}\n0.5\t{values[1] * scale!r}\n")
    keyed, _ = osim_import.import_motion(bpy.context, arm, str(sto))
    assert keyed == [f"muscle/{state}"]
    assert arm.musclerig_osim.colour_by == state.upper()
    muscle = osim_import.model_muscle_objects(arm)["muscle"]
    shown = osim_import.SHOWN_STATES[state]
    assert muscle.data.materials[0].name == shown.material
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.samples = 4
    scene.cycles.device = "CPU"
    scene.render.resolution_x, scene.render.resolution_y = 24, 96
    scene.render.film_transparent = True
    world = bpy.data.worlds.new("w")
    compat.use_nodes(world)
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (1, 1, 1, 1)
    scene.world = world
    for o in scene.objects:  # only the muscle in the picture
        o.hide_render = o is not muscle
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    scene.camera = cam
    cam.data.type = "ORTHO"
    scene.frame_set(scene.frame_start)
    V = np.array([muscle.matrix_world @ v.co for v in muscle.data.vertices])
    c, extent = 0.5 * (V.min(0) + V.max(0)), float((V.max(0) - V.min(0)).max())
    cam.location = (c[0], c[1] - 3.0 * extent, c[2])
    cam.rotation_euler = (math.radians(90), 0, 0)
    cam.data.ortho_scale = 1.1 * extent
    direction = np.subtract(shown.colors[-1], shown.colors[0])
    direction /= np.linalg.norm(direction)
    toward = []
    for f in (scene.frame_start, scene.frame_end):
        scene.frame_set(f)
        scene.render.filepath = str(tmp_path / f"act_{f}.png")
        bpy.ops.render.render(write_still=True)
        img = bpy.data.images.load(scene.render.filepath)
        px = np.array(img.pixels[:], dtype=np.float64).reshape(-1, 4)
        on = px[px[:, 3] > 0.9]
        assert len(on) > 10, len(on)  # the muscle is in the picture
        toward.append(float(np.mean(on[:, :3], axis=0) @ direction))
    if state == "activation":
        assert muscle.musclerig_muscle.activation == pytest.approx(1.0, abs=1e-6)
    else:
        fraction = osim_import.FORCE_FRACTION_PROP if state == "force" else osim_import.FIBER_FRACTION_PROP
        value = osim_import.FORCE_PROP if state == "force" else osim_import.FIBER_LENGTH_PROP
        assert muscle[fraction] == pytest.approx(values[1], abs=1e-6)
        assert muscle[value] == pytest.approx(values[1] * scale * (1.0 if state == "force" else 1000.0), rel=1e-6)
    # Along the ramp's low -> high colours (in the picture: display-transformed, so a margin)
    assert toward[1] > toward[0] + 0.1, toward
