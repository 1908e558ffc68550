"""The `musclerig` command-line tool, run as a user would run it."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import SAMPLES

EXE = shutil.which("musclerig", path=str(Path(sys.executable).parent))


def run(*args, check=True):
    assert EXE, "the musclerig entry point is not installed in this environment"
    proc = subprocess.run([EXE, *args], capture_output=True, text=True)
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


def skeleton_json(*args):
    return json.loads(run("skeleton", str(SAMPLES / "newton.tpl"), *args, "--json").stdout)


def by_name(items):
    return {item["name"]: item for item in items}


def test_skeleton_json_shape_and_counts():
    data = skeleton_json()
    assert data["counts"]["joints"] == 31 and data["counts"]["dofs"] == 62
    joints, dofs, sites = by_name(data["joints"]), by_name(data["dofs"]), by_name(data["sites"])
    assert set(joints["r_hip"]) >= {"name", "parent", "position", "dofs"}
    assert joints["r_hip"]["parent"] == "r_cp_pelvic"
    assert joints["r_hip"]["dofs"] == ["r_hip_flexion", "r_hip_abduct", "r_hip_twisting"]
    assert set(dofs["r_knee_flexion"]) == {"name", "joint", "min", "default", "max", "value"}
    assert dofs["r_knee_flexion"]["min"] == pytest.approx(-2.6)
    assert sites["head_top"]["position"][2] == pytest.approx(1749.79, abs=0.01)
    assert abs(sites["r_heel_extr"]["position"][2]) < 7.0  # z = 0 at the virtual floor


def test_pose_and_clamping_are_reported():
    data = skeleton_json("--pose", "r_knee_flexion=-1.0", "r_hip_flexion=9")
    dofs = by_name(data["dofs"])
    assert dofs["r_knee_flexion"]["value"] == pytest.approx(-1.0)
    assert dofs["r_hip_flexion"]["value"] == pytest.approx(2.0)  # the .jts maximum
    assert data["clamped"] == ["r_hip_flexion"]


def test_normalization_options_scale_the_instance():
    data = skeleton_json("--height", "1600", "--spine-ratio", "1.05")
    sites = by_name(data["sites"])
    assert sites["head_top"]["position"][2] == pytest.approx(1600.0, abs=0.01)
    assert data["normalization"]["spine_ratio"] == pytest.approx(1.05)


def test_errors_are_one_line_with_file_and_position(tmp_path):
    bad = tmp_path / "bad.tpl"
    bad.write_text((SAMPLES / "newton.tpl").read_text().replace("411.953033", "4x1"))
    proc = run("skeleton", str(bad), "--jts", str(SAMPLES / "newton.jts"), check=False)
    assert proc.returncode == 2
    assert proc.stderr.startswith(f"musclerig: error: {bad}:")
    assert "bad number '4x1'" in proc.stderr
    proc = run("skeleton", str(SAMPLES / "newton.tpl"), "--pose", "r_knee_flex=1", check=False)
    assert proc.returncode == 2 and "unknown DOF 'r_knee_flex'" in proc.stderr
    proc = run("skeleton", str(SAMPLES / "newton.tpl"), "--spine-ratio", "3", check=False)
    assert proc.returncode == 2 and "spine_ratio" in proc.stderr


def test_missing_joint_file_is_named(tmp_path):
    tpl = tmp_path / "alone.tpl"
    shutil.copy(SAMPLES / "newton.tpl", tpl)
    proc = run("skeleton", str(tpl), check=False)
    assert proc.returncode == 2 and "newton.jts" in proc.stderr


def test_convert_round_trips(tmp_path):
    out = tmp_path / "n.tpl"
    run("convert", str(SAMPLES / "newton.tpl"), "-o", str(out))
    assert out.read_text() == (SAMPLES / "newton.tpl").read_text()


def test_repeated_pose_flags_accumulate():
    data = skeleton_json("--pose", "r_knee_flexion=-1.0", "--pose", "l_hip_flexion=0.5", "r_elbow_flexion=1.0")
    dofs = by_name(data["dofs"])
    assert dofs["r_knee_flexion"]["value"] == pytest.approx(-1.0)
    assert dofs["l_hip_flexion"]["value"] == pytest.approx(0.5)
    assert dofs["r_elbow_flexion"]["value"] == pytest.approx(1.0)
    proc = run("skeleton", str(SAMPLES / "newton.tpl"), "--pose", "r_knee_flexion=-1", "--pose",
               "r_knee_flexion=-2", check=False)
    assert proc.returncode == 2 and "r_knee_flexion is given twice" in proc.stderr


def test_a_reader_that_goes_away_ends_the_output_quietly():
    proc = subprocess.run(f"'{EXE}' skeleton '{SAMPLES / 'newton.tpl'}' --json | head -c 20", shell=True,
                          capture_output=True, text=True)
    assert proc.stdout.startswith("{") and "Broken pipe" not in proc.stderr and "Traceback" not in proc.stderr, \
        proc.stderr


def test_simulate_settings_override_the_mms_by_parameter_name():
    """--set NAME=VALUE goes through the .mms reader: the thesis's Figure 4.25 fact (with the
    thesis's approximate volume, a stiffer elasticity deforms more: a larger mid cross-section at 30%
    compression) holds, and a wrong name or value is refused naming it."""
    def mid_area(elasticity):
        out = run("simulate", str(SAMPLES / "muscles" / "biceps.mms"), "--strain", "-0.3", "--json",
                  "--set", "volume=approx", "--set", f"elasticity_h={elasticity}", "--set", f"elasticity_v={elasticity}")
        return json.loads(out.stdout)["frames"][-1]["mid_area_ratio"]
    areas = [mid_area(e) for e in (0.5, 1.0, 5.0)]
    assert areas[0] < areas[1] < areas[2], areas
    bad = run("simulate", str(SAMPLES / "muscles" / "biceps.mms"), "--set", "curvatur=1", check=False)
    assert bad.returncode == 2 and "--set curvatur: not a muscle parameter" in bad.stderr and "curvature_h" in bad.stderr
    bad = run("simulate", str(SAMPLES / "muscles" / "biceps.mms"), "--set", "volume=foo", check=False)
    assert bad.returncode == 2 and "'VOLUME' must be approx or exact, found 'foo'" in bad.stderr
