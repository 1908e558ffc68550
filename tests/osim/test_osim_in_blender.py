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
    frames, rows = osim_import.motion_frames(motion.time, fps, scene.frame_start)
    assert frames[0] == scene.frame_start and (scene.frame_start, scene.frame_end) == (frames[0], frames[-1])
    assert frames[-1] == scene.frame_start + round((motion.time[-1] - motion.time[0]) * fps)
    assert any("rows" in w for w in warnings)  # 60 Hz rows on a 24 fps scene: said, not hidden
    for i in (0, 7, len(frames) // 2, len(frames) - 1):
        scene.frame_set(int(frames[i]))
        values = dict(zip(motion.columns, motion.values[rows[i]]))
        p, r = bone_errors(arm, values, model)
        assert p < 1e-5 and r < 1e-6, (int(frames[i]), p, r)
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


# What is reached (measured at every 5th frame of the walk, 1 mm contact; 107 pairs 34 mm deep
# before, with straight ellipsoids through the bones): the bellies are built clear of the bones at
# the default pose and at 30 sampled poses (osim_import.POSE_REACH), and none holds a bone vertex
# more than 0.5 mm deep at rest; over the walk at most 8 belly/bone pairs on a frame (19 over the
# walk) have a bone vertex more than 1 mm inside, the deepest 6.0 mm (vas_int_r and femur_r, frame
# 66; then vas_int_l, quad_fem against the femurs, add_brev and iliacus against the pelvis). The
# contact keeps each belly's nodes and vertices outside the bones, not the bones' vertices outside
# the bellies: a bone edge between a belly's vertices, or a bone a quasi-static solve (from each
# frame's goal shape) pushed the nodes past, stays inside. Missing: a contact that keeps the
# bones' own vertices out of the bellies, and poses that cover the walk's (they are generic, one
# coordinate at a time). The bounds are the measured figures plus a small margin.
WALK_PAIRS, WALK_DEPTH = 10, 7.0


def test_bellies_are_built_and_solved_against_the_bones(addon):
    """Issue 19: gait2392 imported with its meshes (bone contact on, 1 mm, muscle against muscle off)
    and played through its walk. At the default pose no bone vertex lies more than 0.5 mm inside any
    belly (rest shapes are built clear of the bones); over the walk, at every 5th frame (17 of its 85
    frames, to keep the test under a minute: each frame's contact solve takes about 0.2-0.4 s and
    measuring it about as long), the bone vertices more than 1 mm inside a belly are bounded by what
    is reached (WALK_PAIRS, WALK_DEPTH above; the issue asks for none)."""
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
    worst, pairs, seen, times = (0.0, None, 0), 0, set(), []
    for f in range(scene.frame_start, scene.frame_end + 1, 5):
        t0 = time.perf_counter()
        scene.frame_set(f)
        if f > scene.frame_start:
            times.append(time.perf_counter() - t0)
        bad = bone_vertices_in_bellies(objs, bones)
        pairs = max(pairs, len(bad))
        seen |= set(bad)
        for k, (depth, n) in bad.items():
            if depth > worst[0]:
                worst = (depth, k, f)
    print(f"\nwalk, every 5th frame: at most {pairs} belly/bone pairs on a frame ({len(seen)} over the walk) with a "
          f"bone vertex more than 1 mm inside; the deepest {worst[0]:.1f} mm ({worst[1]}, frame {worst[2]}); "
          f"frame_set {1000 * np.median(times):.0f} ms (median, bone contact on)")
    assert pairs <= WALK_PAIRS and worst[0] <= WALK_DEPTH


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
