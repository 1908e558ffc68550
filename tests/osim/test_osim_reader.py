"""The OpenSim reader on small models written here: joint kinds, couplers, conditional and moving
points, motions in degrees or radians, the command line, and the messages for bad files."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from musclerig import osim

from conftest import ROOT, SHARED

GAIT = SHARED / "data" / "opensim" / "gait2392_millard2012muscle.osim"


def model_text(joint="PinJoint", coords=("q",), extra_joint="", constraint="", points=None, spline_points=3):
    coord_xml = "".join(f"<Coordinate name='{c}'><default_value>0</default_value><range>-2 2</range>"
                        f"<locked>false</locked></Coordinate>" for c in coords)
    xs = " ".join(str(x) for x in np.linspace(-2, 2, spline_points))
    ys = " ".join(str(0.1 + 0.01 * x) for x in np.linspace(-2, 2, spline_points))
    points = points or f"""
        <PathPoint name='a'><socket_parent_frame>/bodyset/upper</socket_parent_frame><location>0.02 -0.1 0</location></PathPoint>
        <ConditionalPathPoint name='c'><socket_parent_frame>/bodyset/upper</socket_parent_frame>
          <location>0.03 -0.25 0</location><socket_coordinate>/jointset/j/{coords[0]}</socket_coordinate><range>-2 -0.5</range></ConditionalPathPoint>
        <MovingPathPoint name='m'><socket_parent_frame>/bodyset/lower</socket_parent_frame>
          <socket_x_coordinate>/jointset/j/{coords[0]}</socket_x_coordinate><socket_y_coordinate>/jointset/j/{coords[0]}</socket_y_coordinate>
          <socket_z_coordinate>/jointset/j/{coords[0]}</socket_z_coordinate>
          <x_location><SimmSpline><x>{xs}</x><y>{ys}</y></SimmSpline></x_location>
          <y_location><Constant><value>-0.05</value></Constant></y_location>
          <z_location><LinearFunction><coefficients>0.01 0</coefficients></LinearFunction></z_location></MovingPathPoint>"""
    return f"""<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000"><Model name="tiny">
  <BodySet><objects><Body name="upper"><mass>1</mass></Body><Body name="lower"><mass>1</mass></Body></objects></BodySet>
  <JointSet><objects>
    <WeldJoint name="base"><socket_parent_frame>ground_offset</socket_parent_frame><socket_child_frame>upper_offset</socket_child_frame>
      <frames><PhysicalOffsetFrame name="ground_offset"><socket_parent>/ground</socket_parent><translation>0 1 0</translation><orientation>0 0 0.3</orientation></PhysicalOffsetFrame>
              <PhysicalOffsetFrame name="upper_offset"><socket_parent>/bodyset/upper</socket_parent><translation>0 0 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame></frames></WeldJoint>
    <{joint} name="j"><socket_parent_frame>upper_offset</socket_parent_frame><socket_child_frame>lower_offset</socket_child_frame>
      <coordinates>{coord_xml}</coordinates>
      <frames><PhysicalOffsetFrame name="upper_offset"><socket_parent>/bodyset/upper</socket_parent><translation>0 -0.3 0</translation><orientation>0.1 0 0</orientation></PhysicalOffsetFrame>
              <PhysicalOffsetFrame name="lower_offset"><socket_parent>/bodyset/lower</socket_parent><translation>0 0 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame></frames>
      {extra_joint}</{joint}>
  </objects></JointSet>
  <ConstraintSet><objects>{constraint}</objects></ConstraintSet>
  <ForceSet><objects><Millard2012EquilibriumMuscle name="flexor"><GeometryPath name="geometrypath"><PathPointSet><objects>{points}
  </objects></PathPointSet></GeometryPath><max_isometric_force>100</max_isometric_force><optimal_fiber_length>0.1</optimal_fiber_length>
  <tendon_slack_length>0.05</tendon_slack_length><pennation_angle_at_optimal>0</pennation_angle_at_optimal></Millard2012EquilibriumMuscle></objects></ForceSet>
</Model></OpenSimDocument>"""


def write(tmp_path, text, name="tiny.osim"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def test_a_pin_joint_turns_about_its_offset_frames_z(tmp_path):
    m = osim.read_model(write(tmp_path, model_text()))
    X = osim.body_frames(m, {"q": 0.7})
    base = osim.transform(osim.rot((0, 0, 1), 0.3), (0, 1, 0))
    joint = osim.transform(osim.rot((1, 0, 0), 0.1), (0, -0.3, 0))
    expected = base @ joint @ osim.transform(osim.rot((0, 0, 1), 0.7))
    assert np.allclose(X["lower"], expected, atol=1e-12)


def test_conditional_and_moving_points_follow_their_coordinate(tmp_path):
    m = osim.read_model(write(tmp_path, model_text()))
    mu = m.muscles[0]
    for q in (-1.5, -0.2, 0.9):
        frames = osim.body_frames(m, {"q": q})
        P = osim.path_points(m, mu, frames, {"q": q})
        assert len(P) == (3 if q <= -0.5 else 2)
        lower = frames["lower"]
        local = np.linalg.inv(lower) @ np.append(P[-1], 1)
        assert local[:3] == pytest.approx([0.1 + 0.01 * q, -0.05, 0.01 * q], abs=1e-12)
    # Moment arm = -dL/dq, by the definition, on either side of the switch.
    for q in (-1.0, 0.5):
        L = lambda v: osim.length(m, mu, {"q": v})  # noqa: E731
        assert osim.moment_arm(m, mu, "q", {"q": q}) == pytest.approx(-(L(q + 1e-4) - L(q - 1e-4)) / 2e-4, abs=1e-7)


def test_a_coupler_drives_its_dependent_coordinate(tmp_path):
    coupler = ("<CoordinateCouplerConstraint name='k'><isEnforced>true</isEnforced>"
               "<coupled_coordinates_function><LinearFunction><coefficients>0.5 0.1</coefficients></LinearFunction>"
               "</coupled_coordinates_function><independent_coordinate_names>q</independent_coordinate_names>"
               "<dependent_coordinate_name>r</dependent_coordinate_name></CoordinateCouplerConstraint>")
    m = osim.read_model(write(tmp_path, model_text(joint="UniversalJoint", coords=("q", "r"), constraint=coupler)))
    assert m.coordinates["r"].motion_type == "coupled" and m.coordinates["r"].motion == "rotational"
    q = osim.resolve(m, {"q": 0.8})
    assert q["r"] == pytest.approx(0.5)
    X = osim.body_frames(m, {"q": 0.8})["lower"]
    R = osim.rotation_xyz((0, 0, 0.3)) @ osim.rotation_xyz((0.1, 0, 0)) @ osim.rot((1, 0, 0), 0.8) @ osim.rot((0, 1, 0), 0.5)
    assert np.allclose(X[:3, :3], R, atol=1e-12)


@pytest.mark.parametrize("joint,coords,check", [
    ("BallJoint", ("a", "b", "c"), lambda v: osim.rot((1, 0, 0), v[0]) @ osim.rot((0, 1, 0), v[1]) @ osim.rot((0, 0, 1), v[2])),
    ("WeldJoint", (), lambda v: np.eye(3)),
])
def test_ball_and_weld_joints(tmp_path, joint, coords, check):
    pts = ("<PathPoint name='a'><socket_parent_frame>/bodyset/upper</socket_parent_frame><location>0 0 0</location></PathPoint>"
           "<PathPoint name='b'><socket_parent_frame>/bodyset/lower</socket_parent_frame><location>0 -0.1 0</location></PathPoint>")
    text = model_text(joint=joint, coords=coords or ("unused",), points=pts)
    if not coords:
        text = text.replace("<coordinates><Coordinate name='unused'><default_value>0</default_value><range>-2 2</range>"
                            "<locked>false</locked></Coordinate></coordinates>", "")
    m = osim.read_model(write(tmp_path, text))
    values = dict(zip(coords, (0.3, -0.4, 0.5)))
    X = osim.body_frames(m, values)["lower"]
    parent = osim.rotation_xyz((0, 0, 0.3)) @ osim.rotation_xyz((0.1, 0, 0))
    assert np.allclose(X[:3, :3], parent @ check([values.get(c, 0) for c in coords] + [0, 0, 0]), atol=1e-12)


def test_bad_files_are_named_with_their_line(tmp_path):
    with pytest.raises(osim.OsimError, match=r"bad.osim:2: malformed XML"):
        osim.read_model(write(tmp_path, "<OpenSimDocument>\n<Model><oops></Model>", "bad.osim"))
    text = model_text().replace("<socket_parent>/bodyset/lower</socket_parent>", "<socket_parent>/bodyset/shin</socket_parent>")
    with pytest.raises(osim.OsimError, match=r"tiny.osim:\d+: joint 'j' names body 'shin', which the model lacks"):
        osim.read_model(write(tmp_path, text))
    with pytest.raises(osim.OsimError, match=r"tiny.osim:\d+: <SimmSpline> needs at least 2 points, has 1"):
        osim.read_model(write(tmp_path, model_text(spline_points=1)))
    text = model_text().replace("<socket_coordinate>/jointset/j/q</socket_coordinate>",
                                "<socket_coordinate>/jointset/j/knee</socket_coordinate>")
    with pytest.raises(osim.OsimError, match=r"conditional point 'c' names coordinate 'knee'"):
        osim.read_model(write(tmp_path, text))


def test_unsupported_elements_are_listed_by_name(tmp_path):
    text = model_text().replace("<ConstraintSet><objects>", "<ConstraintSet><objects><PointConstraint name='pc'/>")
    m = osim.read_model(write(tmp_path, text))
    assert m.unsupported == ["constraint 'pc' (PointConstraint)"]


def test_a_motion_in_degrees_keys_radians(tmp_path):
    m = osim.read_model(write(tmp_path, model_text(joint="UniversalJoint", coords=("q", "t"))))
    m.coordinates["t"].motion = "translational"
    mot = tmp_path / "walk.mot"
    mot.write_text("Coordinates\nversion=1\nnRows=2\nnColumns=3\ninDegrees=yes\nendheader\n"
                   "time\tq\tt\n0.0\t90\t0.5\n0.1\t45\t0.25\n")
    motion = osim.read_motion(str(mot), m)
    assert motion.columns == ["q", "t"]
    assert motion.values[:, 0] == pytest.approx([math.pi / 2, math.pi / 4])
    assert motion.values[:, 1] == pytest.approx([0.5, 0.25])  # metres stay metres
    mot.write_text("Coordinates\ninDegrees=no\nendheader\ntime q\n0 1.0\n0.1 x\n")
    with pytest.raises(osim.OsimError, match=r"walk.mot:6: not numbers"):
        osim.read_motion(str(mot), m)


@pytest.mark.skipif(not GAIT.exists(), reason="the OpenSim test data is not beside this checkout")
def test_the_command_line_prints_lengths_and_moment_arms_in_mm():
    ref = json.loads((ROOT / "tests" / "data" / "opensim" / "gait2392_reference.json").read_text())
    pose = next(p for p in ref["poses"] if p["name"].startswith("knee_angle_r"))
    cmd = [sys.executable, "-m", "musclerig.cli", "osim", str(GAIT), "--json", "--moment-arms", "knee_angle_r",
           "hip_flexion_r"]
    for k, v in pose["values"].items():
        cmd += ["--pose", f"{k}={v!r}"]
    out = json.loads(subprocess.run(cmd, capture_output=True, text=True, check=True).stdout)
    assert out["unsupported"] == []
    by_name = {m["name"]: m for m in out["muscles"]}
    for name, r in pose["muscles"].items():
        assert by_name[name]["length"] == pytest.approx(r["length_mm"], abs=0.5)
        assert by_name[name]["moment_arms"]["knee_angle_r"] == pytest.approx(r["moment_arms_mm"]["knee_angle_r"], abs=0.5)
    bad = subprocess.run([sys.executable, "-m", "musclerig.cli", "osim", str(GAIT), "--pose", "knee=1"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "no coordinate 'knee'" in bad.stderr


@pytest.mark.parametrize("change,message", [
    (("<default_value>0</default_value>", "<default_value>abc</default_value>"), r"<default_value> .* is not a number: 'abc'"),
    (("<max_isometric_force>100</max_isometric_force>", "<max_isometric_force>lots</max_isometric_force>"),
     r"<max_isometric_force> .* is not a number"),
    (('Version="40000"', 'Version="4.0"'), r"Version '4.0' is not a number"),
    (("<y_location><Constant><value>-0.05</value></Constant></y_location>",
      "<y_location><MultiplierFunction><scale>2</scale></MultiplierFunction></y_location>"),
     r"<MultiplierFunction> has no function to multiply"),
])
def test_malformed_values_are_named_not_crashes(tmp_path, change, message):
    text = model_text().replace(*change)
    assert text != model_text()
    with pytest.raises(osim.OsimError, match=message):
        osim.read_model(write(tmp_path, text))


def test_chained_couplers_and_a_motion_of_a_coupled_translation(tmp_path):
    couplers = "".join(
        f"<CoordinateCouplerConstraint name='{n}'><coupled_coordinates_function><LinearFunction><coefficients>2 0"
        f"</coefficients></LinearFunction></coupled_coordinates_function><independent_coordinate_names>{i}"
        f"</independent_coordinate_names><dependent_coordinate_name>{d}</dependent_coordinate_name>"
        f"</CoordinateCouplerConstraint>" for n, i, d in (("second", "r", "s"), ("first", "q", "r")))
    m = osim.read_model(write(tmp_path, model_text(joint="BallJoint", coords=("q", "r", "s"), constraint=couplers)))
    q = osim.resolve(m, {"q": 0.25})
    assert (q["r"], q["s"]) == (0.5, 1.0)  # in dependency order, whatever the file's order
    m.coordinates["s"].motion = "translational"
    mot = tmp_path / "m.mot"
    mot.write_text("Coordinates\ninDegrees=yes\nendheader\ntime\tq\ts\n0\t90\t0.005\n")
    motion = osim.read_motion(str(mot), m)
    assert motion.values[0].tolist() == pytest.approx([math.pi / 2, 0.005])


@pytest.mark.skipif(not GAIT.exists(), reason="the OpenSim test data is not beside this checkout")
def test_the_command_line_refuses_non_finite_values():
    bad = subprocess.run([sys.executable, "-m", "musclerig.cli", "osim", str(GAIT), "--pose", "knee_angle_r=nan"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "not a finite number" in bad.stderr


def test_a_locked_coordinate_stays_at_its_default_and_an_unknown_joint_kind_is_named(tmp_path):
    text = model_text().replace("<locked>false</locked>", "<locked>true</locked>", 1)
    m = osim.read_model(write(tmp_path, text))
    assert m.coordinates["q"].locked and osim.resolve(m, {"q": 1.0})["q"] == 0.0
    text = model_text().replace("<PinJoint name=\"j\">", "<EllipsoidJoint name=\"j\">").replace("</PinJoint>",
                                                                                             "</EllipsoidJoint>")
    with pytest.raises(osim.OsimError, match=r"body 'lower' is placed by joint 'j', a EllipsoidJoint, which MuscleRig "
                                             r"does not read"):
        osim.read_model(write(tmp_path, text))


@pytest.mark.parametrize("kind", ["GCVSpline", "ExpressionBasedFunction", "MultivariatePolynomialFunction",
                                  "SomeFutureFunction"])
def test_a_function_kind_not_evaluated_is_refused_by_name_not_taken_as_the_identity(tmp_path, kind):
    axes = ("<SpatialTransform>"
            f"<TransformAxis name='rotation1'><coordinates>q</coordinates><axis>0 0 1</axis><{kind} name='function'>"
            f"<x>-1 0 1</x><y>0 0.1 0.2</y></{kind}></TransformAxis>"
            "<TransformAxis name='rotation2'><coordinates></coordinates><axis>1 0 0</axis></TransformAxis>"
            "<TransformAxis name='rotation3'><coordinates></coordinates><axis>0 1 0</axis></TransformAxis>"
            "<TransformAxis name='translation1'><coordinates></coordinates><axis>1 0 0</axis></TransformAxis>"
            "<TransformAxis name='translation2'><coordinates></coordinates><axis>0 1 0</axis></TransformAxis>"
            "<TransformAxis name='translation3'><coordinates></coordinates><axis>0 0 1</axis></TransformAxis>"
            "</SpatialTransform>")
    text = model_text(joint="CustomJoint", extra_joint=axes)
    with pytest.raises(osim.OsimError, match=rf"tiny.osim:\d+: function <{kind}> is not supported"):
        osim.read_model(write(tmp_path, text))


def test_sine_polynomial_and_step_evaluate_as_opensim_and_natively(tmp_path):
    """Each new kind as the Python reader evaluates it (couplers use these); the native model's frames
    against OpenSim's for the same kinds are test_small_models' more_functions case."""
    axes = ("<SpatialTransform>"
            "<TransformAxis name='rotation1'><coordinates>q</coordinates><axis>0 0 1</axis><Sine name='function'>"
            "<amplitude>0.8</amplitude><omega>1.7</omega><phase>0.3</phase><offset>0.1</offset></Sine></TransformAxis>"
            "<TransformAxis name='rotation2'><coordinates>q</coordinates><axis>1 0 0</axis>"
            "<PolynomialFunction name='function'><coefficients>0.3 -0.2 0.9 0.05</coefficients></PolynomialFunction>"
            "</TransformAxis>"
            "<TransformAxis name='rotation3'><coordinates></coordinates><axis>0 1 0</axis></TransformAxis>"
            "<TransformAxis name='translation1'><coordinates>q</coordinates><axis>1 0 0</axis>"
            "<StepFunction name='function'><transition_start_time>-0.3</transition_start_time>"
            "<transition_end_time>0.5</transition_end_time><start_value>-0.02</start_value>"
            "<end_value>0.04</end_value></StepFunction></TransformAxis>"
            "<TransformAxis name='translation2'><coordinates></coordinates><axis>0 1 0</axis></TransformAxis>"
            "<TransformAxis name='translation3'><coordinates></coordinates><axis>0 0 1</axis></TransformAxis>"
            "</SpatialTransform>")
    m = osim.read_model(write(tmp_path, model_text(joint="CustomJoint", extra_joint=axes)))
    sine, poly, step = (m.joints["lower"].axes[k].function for k in (0, 1, 3))
    assert sine(0.4) == pytest.approx(0.8 * math.sin(1.7 * 0.4 + 0.3) + 0.1, abs=1e-15)
    assert poly(0.7) == pytest.approx(0.3 * 0.7 ** 3 - 0.2 * 0.7 ** 2 + 0.9 * 0.7 + 0.05, abs=1e-15)
    assert step(-0.1) == pytest.approx(-0.0137890625, abs=1e-12)  # OpenSim 4.6's StepFunction there
    assert (step(-0.5), step(0.6)) == (-0.02, 0.04)
    step_el = "<transition_end_time>0.5</transition_end_time>"
    bad = model_text(joint="CustomJoint", extra_joint=axes.replace(step_el, "<transition_end_time>-0.3</transition_end_time>"))
    with pytest.raises(osim.OsimError, match=r"tiny.osim:\d+: <StepFunction>'s transition_end_time"):
        osim.read_model(write(tmp_path, bad))


def test_a_motion_whose_time_runs_backwards_or_repeats_is_refused_by_line(tmp_path):
    m = osim.read_model(write(tmp_path, model_text()))
    mot = tmp_path / "walk.mot"
    mot.write_text("Coordinates\ninDegrees=no\nendheader\ntime\tq\n0.0\t0.1\n0.1\t0.2\n0.05\t0.3\n")
    with pytest.raises(osim.OsimError, match=r"walk.mot:7:1: time 0.05 does not come after the row before it \(0.1\)"):
        osim.read_motion(str(mot), m)
    mot.write_text("Coordinates\ninDegrees=no\nendheader\ntime\tq\n0.0\t0.1\n0.0\t0.2\n")
    with pytest.raises(osim.OsimError, match=r"walk.mot:6:1: time 0 does not come after"):
        osim.read_motion(str(mot), m)
    mot.write_text("Coordinates\ninDegrees=no\nendheader\ntime\tq\n0.0\t0.1\n0.1\tnan\n")
    with pytest.raises(osim.OsimError, match=r"walk.mot:6:5: 'nan' is not a finite number"):
        osim.read_motion(str(mot), m)


def test_a_motion_is_sampled_between_its_rows():
    motion = osim.Motion("m", np.array([0.0, 0.1, 0.3]), ["a", "b"], np.array([[0.0, 1.0], [1.0, 1.0], [3.0, 0.0]]),
                         False)
    v = osim.sample_motion(motion, [-1.0, 0.05, 0.2, 0.3, 9.0])
    assert v[:, 0] == pytest.approx([0.0, 0.5, 2.0, 3.0, 3.0])
    assert v[:, 1] == pytest.approx([1.0, 1.0, 0.5, 0.0, 0.0])


def trc_text(rows, names=("a", "b"), units="mm", rate=60.0, n_frames=None):
    head = ["PathFileType\t4\t(X/Y/Z)\ttest.trc",
            "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
            f"{rate}\t{rate}\t{len(rows) if n_frames is None else n_frames}\t{len(names)}\t{units}\t{rate}\t1\t{len(rows)}",
            "Frame#\tTime\t" + "\t\t\t".join(names) + "\t\t",
            "\t\t" + "\t".join(f"X{i + 1}\tY{i + 1}\tZ{i + 1}" for i in range(len(names)))]
    return "\n".join(head + [""] + ["\t".join(str(c) for c in r) for r in rows]) + "\n"


def test_a_trc_marker_file_is_read_in_metres_with_unseen_markers_as_gaps(tmp_path):
    p = tmp_path / "trial.trc"
    p.write_text(trc_text([[1, 0.0, 10, 20, 30, 1, 2, 3], [2, 1 / 60, 11, 21, 31, "", "", ""],
                           [3, 2 / 60, 12, 22, 32, 4, 5, 6]]))
    t = osim.read_trc(str(p))
    assert t.names == ["a", "b"] and t.rate == 60.0 and t.time == pytest.approx([0, 1 / 60, 2 / 60])
    assert t.points[2, 0] == pytest.approx([0.012, 0.022, 0.032]) and t.points[0, 1] == pytest.approx([1e-3, 2e-3, 3e-3])
    assert np.isnan(t.points[1, 1]).all()
    p.write_text(trc_text([[1, 0.0, 1, 2, 3, 1, 2, 3], [2, 0.0, 1, 2, 3, 1, 2, 3]]))
    with pytest.raises(osim.OsimError, match=r"trial.trc:8: time 0 does not come after"):
        osim.read_trc(str(p))
    p.write_text(trc_text([[1, 0.0, 1, 2, 3, 1, 2, 3]], n_frames=0))
    with pytest.raises(osim.OsimError, match=r"trial.trc:7: more rows than NumFrames \(0\)"):
        osim.read_trc(str(p))
    p.write_text(trc_text([[1, 0.0, 1, 2, 3, 1, "", 3]]))
    with pytest.raises(osim.OsimError, match=r"trial.trc:7: marker 'b' has 2 of its 3 coordinates"):
        osim.read_trc(str(p))
    p.write_text(trc_text([[1, 0.0, 1, 2, 3, 1, 2, 3]], units="in"))
    with pytest.raises(osim.OsimError, match=r"trial.trc:3: Units 'in'"):
        osim.read_trc(str(p))


@pytest.mark.skipif(not GAIT.exists(), reason="the OpenSim test data is not beside this checkout")
def test_the_command_line_finds_bone_meshes_on_the_geometry_search_path(tmp_path):
    """gait2392 copied alone into a folder: its 19 meshes are missing (named, with where it looked);
    with --geometry pointing at its Geometry folder all are found there; a folder that does not
    exist is refused by name."""
    model = tmp_path / "gait.osim"
    model.write_bytes(GAIT.read_bytes())
    geometry = GAIT.parent / "Geometry"
    cmd = [sys.executable, "-m", "musclerig.cli", "osim", str(model)]
    alone = json.loads(subprocess.run(cmd + ["--json"], capture_output=True, text=True, check=True).stdout)
    assert len(alone["geometry"]) == 19 and not any(g["found"] for g in alone["geometry"])
    assert all("missing" in g["problem"] and "no --geometry folder" in g["problem"] for g in alone["geometry"])
    text = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    assert "bone meshes: 0 of 19 found" in text and "mesh of body 'femur_r': femur_r.vtp: missing" in text
    found = json.loads(subprocess.run(cmd + ["--geometry", str(geometry), "--json"], capture_output=True, text=True,
                                      check=True).stdout)
    assert [g["found"] for g in found["geometry"]] == [str(geometry / g["file"]) for g in found["geometry"]]
    assert all(g["problem"] == "" for g in found["geometry"])
    bad = subprocess.run(cmd + ["--geometry", str(tmp_path / "nowhere")], capture_output=True, text=True)
    assert bad.returncode == 2 and "--geometry" in bad.stderr and "no such folder" in bad.stderr


def test_bare_muscle_columns_are_what_the_table_says_it_holds(tmp_path):
    """A column named by a muscle alone: its force when the table's title or file name says Force,
    its fibre length for FiberLength, else its activation; MUSCLE|tendon_force is a force. Values a
    state cannot take are refused by file:line and column."""
    model = osim.read_model(write(tmp_path, model_text()))
    name = model.muscles[0].name

    def columns(text, file="t.sto"):
        return osim.motion_columns(osim.read_motion(write(tmp_path, text, file), model), model).muscle_states

    rows = f"inDegrees=no\nendheader\ntime\t{name}\n0\t0.25\n1\t0.75\n"
    assert columns(rows) == {(name, "activation"): 0}
    assert columns("ForceReporter\n" + rows) == {(name, "force"): 0}
    assert columns(rows, "trial_MuscleAnalysis_TendonForce.sto") == {(name, "force"): 0}
    assert columns("FiberLength\n" + rows) == {(name, "fiber_length"): 0}
    assert columns(f"inDegrees=no\nendheader\ntime\t{name}|tendon_force\n0\t10\n") == {(name, "force"): 0}
    assert columns("ForceReporter\n" + rows.replace("0.75", "250.0")) == {(name, "force"): 0}  # N: no 0-1 check
    with pytest.raises(osim.OsimError, match=r"t\.sto:5: column 2 .* activation 250 is outside 0-1"):
        columns(rows.replace("0.75", "250.0"))
    with pytest.raises(osim.OsimError, match=r"t\.sto:6: column 2 .* fiber length -0.1 is not a length"):
        columns("FiberLength\n" + rows.replace("0.75", "-0.1"))


def test_a_trc_with_fewer_rows_than_its_header_says_is_refused(tmp_path):
    """A .trc cut short (NumFrames 50, one row): refused by file and line, not read as a shorter trial."""
    p = tmp_path / "cut.trc"
    p.write_text("PathFileType\t4\t(X/Y/Z)\tcut.trc\nDataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\n"
                 "100\t100\t50\t1\tmm\nFrame#\tTime\tA\n\t\tX1\tY1\tZ1\n1\t0\t1\t2\t3\n")
    with pytest.raises(osim.OsimError, match=r"cut\.trc:3: NumFrames is 50 but the file has 1 rows"):
        osim.read_trc(str(p))
