"""The muscle layer from Python and the `musclerig resample` / `simulate` tools."""

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import musclerig_native as native
from musclerig.muscles import load_mms_muscle

from conftest import SAMPLES

MUSCLES = SAMPLES / "muscles"
EXE = shutil.which("musclerig", path=str(Path(sys.executable).parent))


def run(*args, check=True):
    proc = subprocess.run([EXE, *args], capture_output=True, text=True)
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


def test_arrays_have_the_documented_dtypes_and_shapes():
    V, F = native.ellipsoid(10, 12, 40)
    assert V.dtype == np.float32 and V.shape[1] == 3 and F.dtype == np.int32 and F.shape[1] == 3
    grid = native.resample(V, F, 7, 8, [0, 0, -40], [0, 0, 40])
    assert grid.nodes.shape == (58, 3) and grid.nodes.dtype == np.float32
    m = native.Muscle(grid, native.thesis_params(), "e")
    out = np.zeros((58, 3), np.float32)
    m.positions_into(out)
    assert np.array_equal(out, grid.nodes)
    with pytest.raises(native.ValidationError, match=r"shape \(58, 3\)"):
        m.positions_into(np.zeros((10, 3), np.float32))


def test_simulate_json_compresses_and_bulges():
    data = json.loads(run("simulate", str(MUSCLES / "biceps.mms"), "--strain", "-0.3", "--frames", "60", "--json").stdout)
    assert data["particles"] == 16 * 12 + 2
    assert data["stable"] is True and data["reached_target"] is True
    frames = data["frames"]
    assert len(frames) == 60 and frames[0]["frame"] == 1
    assert set(frames[0]) == {"frame", "length_ratio", "volume_ratio", "mid_area_ratio", "max_radius_ratio",
                              "kinetic_energy"}
    last = frames[-1]
    assert last["length_ratio"] == pytest.approx(0.7)
    assert last["mid_area_ratio"] > 1.2              # the belly bulges
    assert last["volume_ratio"] == pytest.approx(1.0, abs=0.01)  # biceps.mms asks for exact volume
    lengths = [f["length_ratio"] for f in frames]
    assert all(b <= a + 1e-12 for a, b in zip(lengths, lengths[1:]))  # LENGTH STEPSIZE moves it steadily


def test_simulate_overrides_and_activation():
    data = json.loads(run("simulate", str(MUSCLES / "biceps.mms"), "--strain", "0", "--activation", "1",
                          "--integrator", "implicit", "--frames", "48", "--json").stdout)
    last = data["frames"][-1]
    assert last["length_ratio"] == pytest.approx(1.0)
    assert last["mid_area_ratio"] > 1.2
    assert data["stable"]


def test_length_stepsize_can_forbid_reaching_the_target():
    data = json.loads(run("simulate", str(MUSCLES / "triceps_longhead.mms"), "--frames", "10", "--json").stdout)
    # 0.4 s steps at 24 fps: one iteration per frame, 0.5 mm each: 5 mm of the 72 mm asked for.
    assert data["reached_target"] is False
    assert data["frames"][-1]["length_ratio"] == pytest.approx(1 - 5.0 / 240.0, abs=1e-6)


def test_simulate_writes_the_deformed_mesh_per_frame(tmp_path):
    run("simulate", str(MUSCLES / "biceps.mms"), "--frames", "3", "--out", str(tmp_path))
    files = sorted(p.name for p in tmp_path.iterdir())
    assert files == ["frame_0001.obj", "frame_0002.obj", "frame_0003.obj"]
    V, F = native.read_mesh(str(tmp_path / "frame_0003.obj"))
    V0, F0 = native.read_mesh(str(MUSCLES / "biceps.obj"))
    assert V.shape == V0.shape and np.array_equal(F, F0)
    assert np.abs(V - V0).max() > 0.1  # it moved


def test_resample_tool(tmp_path):
    out = tmp_path / "grid.obj"
    data = json.loads(run("resample", str(MUSCLES / "biceps.obj"), "--slices", "10", "--points", "8",
                          "-o", str(out), "--json").stdout)
    assert data["nodes"] == 82
    V, F = native.read_mesh(str(out))
    assert V.shape == (82, 3)
    native.validate_closed_mesh(V, F, "grid")
    proc = run("resample", str(MUSCLES / "biceps.obj"), "--slices", "10", "--points", "8", "-o", str(out),
               "--origin", "100,0,0", "--insertion", "100,0,160", check=False)
    assert proc.returncode == 2 and "slice 0" in proc.stderr and "outside" in proc.stderr


@pytest.mark.parametrize("text,line,fragment", [
    ("COLOR = red\n", 1, "unknown key 'COLOR'"),
    ("TOTAL MASS = lots\n", 1, "needs a number"),
    ("DAMPING\n", 1, "KEY = value"),
    ("TOTAL MASS = 1\nTOTAL MASS = 2\n", 2, "given twice"),
    ("DEGREE OF SUBDIVISION IN Y = 0\n", 1, "out of range"),
    ("INTEGRATOR = euler\n", 1, "rk4 or implicit"),
])
def test_malformed_mms_names_the_line(tmp_path, text, line, fragment):
    path = tmp_path / "bad.mms"
    path.write_text(".IV FILE NAME = biceps.obj\n" + text)
    with pytest.raises(native.ParseError) as info:
        native.read_mms(str(path))
    assert info.value.line == line + 1 and fragment in info.value.message, str(info.value)
    proc = run("simulate", str(path), check=False)
    assert proc.returncode == 2 and f"{path}:{line + 1}:" in proc.stderr


def test_broken_meshes_are_named(tmp_path):
    V, F = native.ellipsoid(10, 10, 30, 8, 10)
    open_mesh = tmp_path / "open.obj"
    native.write_obj(str(open_mesh), V, F[:-3])
    (tmp_path / "m.mms").write_text(".IV FILE NAME = open.obj\n")
    proc = run("simulate", str(tmp_path / "m.mms"), check=False)
    assert proc.returncode == 2 and "open.obj" in proc.stderr and "not closed" in proc.stderr
    # Three faces on one edge: not manifold.
    extra = np.vstack([F, F[:1]])
    with pytest.raises(native.ValidationError, match="not manifold|inconsistently"):
        native.validate_closed_mesh(V, extra, "fin")
    with pytest.raises(native.ValidationError, match="non-finite"):
        bad = V.copy()
        bad[0, 0] = np.nan
        native.validate_closed_mesh(bad, F, "nan")
    (tmp_path / "missing.mms").write_text(".IV FILE NAME = nowhere.obj\n")
    proc = run("simulate", str(tmp_path / "missing.mms"), check=False)
    assert proc.returncode == 2 and "nowhere.obj" in proc.stderr


def test_the_thesis_parameter_file_round_trips():
    text = (MUSCLES / "triceps_longhead.mms").read_text()
    assert native.read_mms(str(MUSCLES / "triceps_longhead.mms")).to_text() == text
    loaded = load_mms_muscle(str(MUSCLES / "triceps_longhead.mms"))
    assert loaded.grid.node_count == 8 * 7 + 2
    assert loaded.mesh_path.endswith("triceps_longhead.iv")


def test_muscle_system_steps_in_parallel_and_matches_serial():
    def run_system(threads):
        system = native.MuscleSystem(threads)
        muscles = []
        for k in range(4):
            V, F = native.ellipsoid(8 + k, 9, 40, 16, 20)
            grid = native.resample(V, F, 7, 8, [0, 0, -40], [0, 0, 40])
            p = native.thesis_params()
            p.time_step = 0.02
            m = native.Muscle(grid, p, f"m{k}")
            system.add(m)
            muscles.append(m)
        for f in range(20):
            for m in muscles:
                m.set_belly([0, 0, -40 + f], [0, 0, 40 - f])
            system.step(1 / 24)
        return np.concatenate([m.positions() for m in muscles])
    assert np.array_equal(run_system(1), run_system(2))


def test_deform_batch_matches_one_by_one_and_names_a_bad_job():
    system = native.MuscleSystem(2)
    jobs, expected = [], []
    for k in range(5):
        V, F = native.ellipsoid(10 + k, 9, 40, 12, 16)
        grid = native.resample(V, F, 6, 8, [0, 0, -40], [0, 0, 40])
        binding = native.bind_surface(grid, V)
        nodes = grid.nodes.astype(np.float64) * (1.0 + 0.05 * k)  # a moved grid
        affine = np.eye(4)
        affine[:3, :3] /= 1000.0
        affine[:3, 3] = (k, 0, 0)
        one = np.empty((len(V), 3), dtype=np.float32)
        binding.deform_nodes_into(grid, nodes, one, affine)
        expected.append(one)
        jobs.append((binding, nodes, np.zeros_like(one), affine))
    system.deform_batch(jobs)
    for (_, _, out, _), one in zip(jobs, expected):
        assert np.array_equal(out, one)
    broken = list(jobs)
    broken[3] = (jobs[3][0], jobs[3][1][:-1], jobs[3][2], None)
    with pytest.raises(native.ValidationError, match="job 3: nodes must be float64"):
        system.deform_batch(broken)


def test_action_line_api_on_the_skeleton():
    from musclerig.skeleton import load_skeleton
    sk = load_skeleton(str(SAMPLES / "newton.tpl")).skeleton
    st = sk.state()
    line = native.ActionLine()
    line.name = "biceps"
    line.add_point(sk.joint_index("r_shoulder"), [0, 0, 0])
    line.add_point(sk.joint_index("r_elbow"), [0, 20, 30])
    line.wraps = [native.WrapSurface("sphere", sk.joint_index("r_elbow"), [0, 0, 0], 5.0)]
    pose = native.evaluate_line_on_skeleton(line, st)
    assert pose.path.dtype == np.float32
    # Expected from the skeleton's own frames: the shoulder's centre and the elbow point in the world.
    js, je = sk.joint_index("r_shoulder"), sk.joint_index("r_elbow")
    p0 = st.joint_origin[js]
    p1 = st.joint_origin[je] + st.joint_frame[je] @ np.array([0.0, 20.0, 30.0])
    u = (p1 - p0) / np.linalg.norm(p1 - p0)
    # The 5 mm sphere at the elbow's centre lies off the straight line, which is the path.
    c = st.joint_origin[je]
    s = np.clip((c - p0) @ u, 0, np.linalg.norm(p1 - p0))
    assert np.linalg.norm(p0 + s * u - c) > 5.0
    assert len(pose.path) == 2 and np.allclose(pose.path, [p0, p1], atol=1e-3)
    assert pose.length == pytest.approx(np.linalg.norm(p1 - p0), abs=1e-9)
    # Moment arm of a straight line about a hinge: r = -u . (z x (p1 - c)), z the DOF's axis (its frame's
    # third column) through the elbow's centre, u the line's direction toward the insertion.
    d = sk.dof_index("r_elbow_flexion")
    z = st.dof_frame[d][:, 2]
    expected = -u @ np.cross(z, p1 - c)
    arm = native.moment_arm(line, sk, st, d)
    assert abs(expected) > 10 and arm == pytest.approx(expected, abs=1e-4)
    # A 20 mm sphere across the line (2 mm off it): the shortest path round a sphere, in closed form:
    # the two tangents plus the arc between the tangent points, theta - acos(r/a) - acos(r/b).
    n = np.cross(p1 - p0, [1.0, 0.0, 0.0])
    centre, r = (p0 + p1) / 2 + 2.0 * n / np.linalg.norm(n), 20.0
    line.wraps = [native.WrapSurface("sphere", je, st.joint_frame[je].T @ (centre - c), r)]
    wrapped = native.evaluate_line_on_skeleton(line, st)
    a, b = np.linalg.norm(p0 - centre), np.linalg.norm(p1 - centre)
    theta = math.acos((p0 - centre) @ (p1 - centre) / (a * b))
    length = math.sqrt(a * a - r * r) + math.sqrt(b * b - r * r) + r * (theta - math.acos(r / a) - math.acos(r / b))
    assert wrapped.length == pytest.approx(length, abs=1e-6)
    assert len(wrapped.path) > 2 and np.allclose(np.linalg.norm(wrapped.path[1:-1] - centre, axis=1), r, atol=1e-3)
    with pytest.raises(native.ValidationError, match="frame 99"):
        bad = native.ActionLine()
        bad.add_point(0, [0, 0, 0])
        bad.add_point(99, [0, 0, 0])
        native.evaluate_line_on_skeleton(bad, st)


def test_line_tool_reports_length_segments_and_moment_arms():
    common = ["line", str(SAMPLES / "newton.tpl"), "--point", "r_shoulder:0,0,30", "--point", "r_scap:0,0,0",
              "--point", "r_elbow:0,30,-20", "--dof", "r_elbow_flexion", "--json"]
    a = json.loads(run(*common, "--pose", "r_elbow_flexion=0.5").stdout)
    b = json.loads(run(*common, "--pose", "r_elbow_flexion=0.5001").stdout)
    assert len(a["segment_lengths"]) == 2 and a["length"] == pytest.approx(sum(a["segment_lengths"]))
    arm = a["moment_arms"]["r_elbow_flexion"]
    assert arm == pytest.approx(-(b["length"] - a["length"]) / 1e-4, rel=1e-3)
    proc = run("line", str(SAMPLES / "newton.tpl"), "--point", "r_shoulderr:0,0,0", "--point", "r_elbow:0,0,0",
               check=False)
    assert proc.returncode == 2 and "'r_shoulderr' is not a joint" in proc.stderr


def test_zonal_constraint_from_python():
    V, F = native.ellipsoid(10, 10, 40, 16, 20)
    grid = native.resample(V, F, 7, 8, [0, 0, -40], [0, 0, 40])
    p = native.thesis_params()
    p.elasticity_h = p.curvature_h = 1.0
    p.time_step = 0.02
    m = native.Muscle(grid, p, "held")
    origin = np.zeros((1, 3))
    rot = np.eye(3).reshape(1, 3, 3)
    region = [1 + 3 * 8 + k for k in range(8)]  # slice 3
    zc = native.bind_zonal(m, origin, rot, 0, region, 40.0)
    before = m.positions()
    origin[0, 1] = 4.0
    for _ in range(150):
        native.apply_zonal(m, [zc], origin, rot)
        m.step(0.05)
    moved = m.positions() - before
    assert np.allclose(moved[region, 1], 4.0, atol=0.4)


def test_every_output_buffer_must_be_the_callers_own_writable_float32_array():
    V, F = native.ellipsoid(10, 12, 40)
    grid = native.resample(V, F, 7, 8, [0, 0, -40], [0, 0, 40])
    m = native.Muscle(grid, native.thesis_params(), "e")
    binding = native.bind_surface(grid, V)
    frozen = np.zeros((58, 3), np.float32)
    frozen.flags.writeable = False
    with pytest.raises(native.ValidationError, match="writable"):
        m.positions_into(frozen)
    out = np.zeros((len(V), 3), np.float32)
    out.flags.writeable = False
    with pytest.raises(native.ValidationError, match="writable"):
        binding.deform_into(m, out)
    with pytest.raises(native.ValidationError, match="float32"):
        binding.deform_into(m, np.zeros((len(V), 3)))  # float64: a converted copy would be written and dropped
    mine = np.zeros((len(V), 3), np.float32)
    binding.deform_into(m, mine)
    assert np.abs(mine - V).max() < 1e-4  # at rest the binding reproduces the mesh


# The thesis's Figure 4.19 (triceps_longhead.mms, section 4.7.2), typed from the thesis.
FIGURE_4_19 = {"TIME STEP FOR THE SIMULATION": 0.4, "DEGREE OF SUBDIVISION IN X": 8, "DEGREE OF SUBDIVISION IN Y": 7,
               "ELASTICITY CONSTANT (H)": 0.0, "ELASTICITY CONSTANT (V)": 5.0, "CURVATURE CONSTANT (H)": 0.0,
               "CURVATURE CONSTANT (V)": 5.0, "TOTAL MASS": 16.0, "DAMPING": 0.5, "LENGTH STEPSIZE": 0.5}
# The thesis's model has none of MuscleRig's extensions: dynamic, stepped by its fourth-order Runge-Kutta
# (section 4.6), volume kept by the angular springs only, no activation, fibre, shape or jiggle forces.
THESIS_MODEL = {"integrator": 0, "volume": 0, "mode": 0, "activation": 0.0, "substeps": 0, "fiber_stiffness": 0.0,
                "shape_stiffness": 0.0, "jiggle": 0.0, "max_contraction": 0.3, "contact_thickness": 0.0,
                "contact_friction": 0.0}
# The defaults of a new muscle, as documented (docs/parameters.md; README: "New muscles are quasi-static";
# docs/muscles-in-blender.md: exact volume). Changing one changes every artist's new muscles: do it here too.
DEFAULTS = {"time_step": 0.01, "points": 12, "slices": 12, "elasticity_h": 2.0, "elasticity_v": 5.0,
            "curvature_h": 2.0, "curvature_v": 5.0, "total_mass": 20.0, "damping": 3.0, "length_stepsize": 5.0,
            "integrator": 0, "volume": 1, "activation": 0.0, "max_contraction": 0.3, "substeps": 0,
            "fiber_stiffness": 2.0, "mode": 1, "shape_stiffness": 50.0, "jiggle": 0.0,
            "contact_thickness": 0.0, "contact_friction": 0.0}  # contact is off until colliders are given
FIGURE_FLAG = 1  # kFigure in native/include/musclerig/muscle/params.h


def _figure_values(text, keys):
    """KEY = value pairs of an .mms text (the thesis's extract runs them together on one line)."""
    import re
    out = {}
    for key in keys:
        m = re.search(re.escape(key) + r" = ([0-9]+(?:\.[0-9]+)?)", text)
        if m:
            out[key] = float(m.group(1))
    return out


def test_the_parameter_table_is_complete_and_consistent():
    from conftest import SHARED
    rows = native.muscle_parameters()
    names = [r["name"] for r in rows]
    p, thesis = native.MuscleParams(), native.thesis_params()
    assert len(set(names)) == len(names) and len({r["mms_key"] for r in rows}) == len(rows)
    # Figure 4.19's keys are exactly the rows flagged as the figure's, in its order.
    assert [r["mms_key"] for r in rows if r["flags"] & FIGURE_FLAG] == list(FIGURE_4_19)
    # The figure as committed (samples/muscles/triceps_longhead.mms) and, where it is beside the checkout,
    # as printed in the thesis text, say the same.
    assert _figure_values((MUSCLES / "triceps_longhead.mms").read_text(), FIGURE_4_19) == FIGURE_4_19
    seed = SHARED / "seed" / "000_4124414fad4814a3.txt"
    if seed.exists():
        text = seed.read_text()
        start = text.index(".IV FILE NAME = triceps_longhead.iv")
        assert _figure_values(text[start:text.index("Figure 4.19", start)], FIGURE_4_19) == FIGURE_4_19
    assert set(DEFAULTS) == set(names)
    assert {r["name"] for r in rows if not r["flags"] & FIGURE_FLAG} == set(THESIS_MODEL)  # the extensions
    for r in rows:
        value = getattr(p, r["name"])
        value = int(value) if r["kind"] == "enum" else value
        assert value == pytest.approx(DEFAULTS[r["name"]]), r["name"]  # MuscleParams() holds the documented defaults
        t = getattr(thesis, r["name"])
        t = int(t) if r["kind"] == "enum" else t
        expected = FIGURE_4_19[r["mms_key"]] if r["flags"] & FIGURE_FLAG else THESIS_MODEL[r["name"]]
        assert t == pytest.approx(expected), r["name"]  # thesis_params() is Figure 4.19's model
        assert r["min"] <= r["default"] <= r["max"] and r["doc"] and r["label"], r["name"]
        if r["kind"] == "enum":
            assert len(r["choices"]) == len(r["choice_docs"]) == int(r["max"]) + 1 and all(r["choice_docs"])
    p.validate("defaults")
    thesis.validate("thesis")
