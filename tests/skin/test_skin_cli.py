"""`musclerig skin MODEL.M`: a model file's skin at a pose without Blender, run as a user runs it."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import musclerig_native as N
from musclerig import model, skin
from musclerig.skeleton import load_skeleton, pose_state

from conftest import SAMPLES

EXE = shutil.which("musclerig", path=str(Path(sys.executable).parent))
ELBOW = 1.5  # r_elbow_flexion, radians


def run(*args, check=True):
    assert EXE, "the musclerig entry point is not installed in this environment"
    proc = subprocess.run([EXE, "skin", *map(str, args)], capture_output=True, text=True, timeout=120)
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


def read_obj(path):
    V, F = [], []
    for line in Path(path).read_text().splitlines():
        if line.startswith("v "):
            V.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("f "):
            F.append([int(x.split("/")[0]) - 1 for x in line.split()[1:4]])
    return np.array(V), np.array(F, dtype=np.int32)


@pytest.fixture(scope="module")
def newton():
    return load_skeleton(str(SAMPLES / "newton.tpl")).skeleton


def to_dof_node(sk, state, p, dof):
    """A native Primitive on its joint's frame as a model.PrimitiveSpec on one of that joint's DOF nodes."""
    d = sk.dof_index(dof)
    assert sk.dof_joint[d] == p.frame
    M = np.asarray(state.dof_frame[d]).T @ np.asarray(state.joint_frame[p.frame])  # joint frame -> DOF node frame

    def shape(s):
        R = M @ skin._quat_matrix(s.rotation)
        return model.ShapeSpec(tuple(M @ s.centre), tuple(s.axes), skin._matrix_quat(R))

    return model.PrimitiveSpec(0, p.name, p.kind, dof, N.skin_groups_text(p.groups).split(", "), shape(p.shape),
                               stiffness=p.stiffness)


def body_model(tmp_path, sk, settings=None, edit=None, extra=()):
    """A .M with the default body's primitives, each on its joint's FIRST DOF node (whose frame is not
    the joint's frame), and skin settings; `edit(spec)` may change a primitive."""
    state = sk.state()
    sk.forward(state)
    specs = []
    for k, p in enumerate(skin.default_primitives(sk, state)):
        first = sk.joint_dof_adr[p.frame]
        spec = to_dof_node(sk, state, p, sk.dof_names[first])
        spec.id = 400 + k
        if edit:
            edit(spec)
        specs.append(spec)
    instances = [model.make_instance("skeleton", 1, [model.make_field("high", 1749.79),
                                                      model.make_field("template", model.Quoted("newton.tpl"))])]
    instances += [model.primitive_instance(s) for s in specs] + list(extra)
    instances.append(model.skin_instance(settings or {"rays": 12, "sections": 5}, 1))
    path = tmp_path / "body.M"
    path.write_text(model.model_file_text(str(path), instances))
    shutil.copy(SAMPLES / "newton.tpl", tmp_path / "newton.tpl")
    shutil.copy(SAMPLES / "newton.jts", tmp_path / "newton.jts")
    return path


def test_skin_of_a_model_at_an_elbow_pose(tmp_path, newton):
    path = body_model(tmp_path, newton)
    rest_obj, bent_obj = tmp_path / "rest.obj", tmp_path / "bent.obj"
    line = run(path, "--out", rest_obj).stdout
    assert f"{rest_obj}:" in line and "vertices" in line and "faces" in line and "not simulated" in line
    data = json.loads(run(path, "--pose", f"r_elbow_flexion={ELBOW}", "--out", bent_obj, "--json").stdout)
    V0, F0 = read_obj(rest_obj)
    V1, F1 = read_obj(bent_obj)
    assert data["vertices"] == len(V1) == len(V0) and data["faces"] == len(F1) and np.array_equal(F0, F1)
    assert data["primitives"] == len(skin.default_primitives(newton, newton.state())) and not data["default_body"]
    assert data["muscles_simulated"] is False and data["missed_rays"] == 0 and data["misses"] == []
    assert data["settings"]["rays"] == 12 and data["settings"]["sections"] == 5  # the file's settings
    report = N.mesh_edge_report(F1)
    assert report["closed"] and report["degenerate_faces"] == 0, report

    # The same skin as the default body's from the Python API: the DOF nodes' frames were carried
    # into the joints' frames (on the first DOF node they differ by a quarter or third turn).
    p = N.SkinParams()
    p.rays, p.sections = 12, 5
    ref = skin.skin_at_rest(newton, params=p)
    state, _ = pose_state(newton, {"r_elbow_flexion": ELBOW})
    assert np.abs(skin.evaluate(ref, newton, state) - V1).max() < 1e-3

    # The bent elbow moved the right hand and nothing on the left.
    rest_state = newton.state()
    newton.forward(rest_state)
    sites = {n: np.asarray(rest_state.site_pos[i]) for i, n in enumerate(newton.site_names)}
    r_hand = np.linalg.norm(V0 - sites["r_hand_center"], axis=1) < 60
    l_hand = np.linalg.norm(V0 - sites["l_hand_center"], axis=1) < 60
    assert r_hand.sum() > 20 and l_hand.sum() > 20
    assert np.linalg.norm(V1[r_hand] - V0[r_hand], axis=1).min() > 100  # mm
    assert np.abs(V1[l_hand] - V0[l_hand]).max() < 1e-9


def test_scale_and_settings(tmp_path, newton):
    path = body_model(tmp_path, newton, settings={"rays": 8, "sections": 3, "tessellation": 1})
    mm = json.loads(run(path, "--out", tmp_path / "mm.obj", "--json").stdout)
    m = json.loads(run(path, "--out", tmp_path / "m.obj", "--scale", "0.001", "--json").stdout)
    V_mm, _ = read_obj(tmp_path / "mm.obj")
    V_m, _ = read_obj(tmp_path / "m.obj")
    assert np.abs(V_m - V_mm / 1000).max() < 1e-6 and mm["vertices"] == m["vertices"]
    assert mm["vertices"] < 0.5 * skin.skin_at_rest(newton).vertex_count  # fewer rays and sections


def test_deformable_primitive_follows_its_reference_dof(tmp_path, newton):
    """A forearm that thickens by 30% at full elbow flexion: bent there, the forearm's skin stands off
    its axis by more than the rigid forearm's."""
    def thicken(spec):
        if spec.name == "r_forearm":
            spec.reference = "r_elbow_flexion"
            spec.angle_min, spec.angle_default, spec.angle_max = -0.5, 0.0, ELBOW
            spec.at_min = model.ShapeSpec(spec.shape.centre, spec.shape.axes, spec.shape.rotation)
            a = spec.shape.axes
            spec.at_max = model.ShapeSpec(spec.shape.centre, (1.3 * a[0], 1.3 * a[1], a[2]), spec.shape.rotation)

    rigid = body_model(tmp_path, newton)
    run(rigid, "--pose", f"r_elbow_flexion={ELBOW}", "--out", tmp_path / "rigid.obj")
    deform = body_model(tmp_path, newton, edit=thicken)
    assert "reference joint r_elbow_flexion" in deform.read_text()
    run(deform, "--pose", f"r_elbow_flexion={ELBOW}", "--out", tmp_path / "deform.obj")
    run(deform, "--out", tmp_path / "deform_rest.obj")
    state, _ = pose_state(newton, {"r_elbow_flexion": ELBOW})
    e = np.asarray(state.joint_origin[newton.joint_index("r_elbow")])
    w = np.asarray(state.joint_origin[newton.joint_index("r_wrist")])
    axis = (w - e) / np.linalg.norm(w - e)

    def radius(path):
        V, _ = read_obj(path)
        t = (V - e) @ axis
        mid = (t > 0.35 * np.linalg.norm(w - e)) & (t < 0.65 * np.linalg.norm(w - e))
        r = np.linalg.norm((V - e) - np.outer(t, axis), axis=1)
        mid &= r < 80  # the forearm's contour, not the torso's
        return np.median(r[mid])

    assert radius(tmp_path / "deform.obj") > 1.15 * radius(tmp_path / "rigid.obj")
    V_rest, _ = read_obj(tmp_path / "deform_rest.obj")  # at its default angle: the default shape
    rigid_rest = tmp_path / "rigid_rest.obj"
    run(rigid, "--out", rigid_rest)
    assert np.abs(V_rest - read_obj(rigid_rest)[0]).max() < 1e-6


def test_bone_meshes_are_hit_and_muscles_are_counted_not_simulated(tmp_path, newton):
    """A bone standing out of the forearm pushes the skin out there; a muscle is reported, unsimulated."""
    state = newton.state()
    newton.forward(state)
    d = newton.dof_index("r_elbow_twisting")
    j = newton.dof_joint[d]
    wrist = np.asarray(state.joint_origin[newton.joint_index("r_wrist")])
    mid = (np.asarray(state.joint_origin[j]) + wrist) / 2
    V, F = N.ellipsoid(65.0, 65.0, 90.0, 12, 16)  # wider than the forearm (about 40 mm)
    local = (np.asarray(V, dtype=np.float64) + (mid - state.joint_origin[j])) @ np.asarray(state.dof_frame[d])
    N.write_obj(str(tmp_path / "radius.obj"), local, F)
    bone = model.make_instance("bone", 7, [model.make_field("name", model.Quoted("radius")),
                                           model.make_field("parent", "joint", "r_elbow_twisting"),
                                           model.make_field("file", model.Quoted("radius.obj")),
                                           model.make_field("group", "r_arm_lower")])
    muscle = model.make_instance("model", 300, [
        model.make_field("name", model.Quoted("biceps")), model.make_field("type", "muscle"),
        model.make_field("origin", "joint", "r_shoulder_twisting", "position", 0, 0, 0),
        model.make_field("insertion", "joint", "r_elbow_twisting", "position", 0, 0, 0)])
    path = body_model(tmp_path, newton, extra=[bone, muscle])
    with_bone = json.loads(run(path, "--out", tmp_path / "bone.obj", "--json").stdout)
    without = json.loads(run(path, "--out", tmp_path / "nobone.obj", "--no-bones", "--json").stdout)
    assert with_bone["bones"] == 1 and without["bones"] == 0
    assert with_bone["muscles"] == 1 and with_bone["muscles_simulated"] is False
    A, _ = read_obj(tmp_path / "bone.obj")
    B, _ = read_obj(tmp_path / "nobone.obj")
    near = np.linalg.norm(B - mid, axis=1) < 120
    assert np.linalg.norm(A - B, axis=1)[near].max() > 10  # pushed out by the bone
    assert np.abs(A - B)[np.linalg.norm(B - mid, axis=1) > 400].max() < 1e-9  # nothing else moved
    line = run(path, "--out", tmp_path / "x.obj").stdout
    assert "1 bones; 1 muscles not simulated" in line


def test_without_primitives_the_default_body_and_the_bundled_template(tmp_path, newton):
    path = tmp_path / "bare.M"
    path.write_text('inst skeleton 1 { high 1749.79 , template "newton.tpl" , } ;\n')
    data = json.loads(run(path, "--out", tmp_path / "bare.obj", "--json").stdout)
    assert data["default_body"] and data["vertices"] == skin.skin_at_rest(newton).vertex_count
    assert any("bundled newton.tpl" in w for w in data["warnings"])  # no template beside the file


def test_bad_input_names_the_dof_or_the_line(tmp_path, newton):
    path = body_model(tmp_path, newton)
    proc = run(path, "--pose", "r_elbow_flex=1.0", "--out", tmp_path / "x.obj", check=False)
    assert proc.returncode != 0 and "r_elbow_flex" in proc.stderr and "unknown DOF" in proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "x.obj").exists()

    lines = path.read_text().splitlines()
    k = next(i for i, t in enumerate(lines) if "parent joint" in t)
    lines[k] = "  parent joint r_elbow_flex ,"
    bad = tmp_path / "bad.M"
    bad.write_text("\n".join(lines) + "\n")
    proc = run(bad, "--out", tmp_path / "x.obj", check=False)
    assert proc.returncode != 0 and f"bad.M:{k + 1}: unknown DOF 'r_elbow_flex'" in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr

    bad.write_text('inst skin 1 {\n rays 3 , } ;\n')
    proc = run(bad, "--out", tmp_path / "x.obj", check=False)
    assert proc.returncode != 0 and "bad.M:2: 'rays' = 3 is out of range" in proc.stderr, proc.stderr

    bad.write_text('inst skeleton 1 { high 1749.79 ,\n')  # not closed
    proc = run(bad, "--out", tmp_path / "x.obj", check=False)
    assert proc.returncode != 0 and "bad.M:" in proc.stderr and "Traceback" not in proc.stderr

    proc = run(tmp_path / "missing.M", check=False)
    assert proc.returncode != 0 and "missing.M" in proc.stderr and "Traceback" not in proc.stderr

    # A model whose primitives leave a group the skin samples empty: the group is named.
    only = tmp_path / "torso.M"
    only.write_text('inst model 1 { name "chest" , type metaball , parent joint vt4_tilt , group upper_torso ,\n'
                    ' origin 0 0 0 , axes 100 100 100 , } ;\n')
    proc = run(only, "--out", tmp_path / "x.obj", check=False)
    assert proc.returncode != 0 and "group" in proc.stderr and "Traceback" not in proc.stderr, proc.stderr


def test_help_says_muscles_are_not_simulated():
    proc = subprocess.run([EXE, "skin", "--help"], capture_output=True, text=True)
    assert proc.returncode == 0 and "not simulated" in " ".join(proc.stdout.split())
