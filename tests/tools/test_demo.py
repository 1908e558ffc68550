"""`make demo` end to end: a picture and the pose JSON, in a separate background-Blender process."""

import json
import subprocess
import sys

import pytest

from conftest import ROOT

pytest.importorskip("bpy", reason="bpy (Blender as a module) is part of the dev environment; see make setup")


def test_demo_writes_picture_and_pose(tmp_path):
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / "demo.py"), "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    png = tmp_path / "newton.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    data = json.loads((tmp_path / "newton_pose.json").read_text())
    assert data["counts"] == {"joints": 31, "dofs": 62, "all_joints": 35 + 38, "all_dofs": 75 + 38}  # + the hands
    assert data["blender_max_difference_mm"] < 0.01
    joints = {j["name"]: j for j in data["joints"]}
    # The posed right knee is forward of the left one (r_hip_flexion > 0 > l_hip_flexion).
    assert joints["r_knee"]["position"][1] > joints["l_knee"]["position"][1] + 100
    # The muscle job: a baked biceps that shortens and bulges at constant volume, and its pictures.
    biceps = json.loads((tmp_path / "biceps.json").read_text())
    last = biceps["frames"][-1]
    assert last["belly_length_ratio"] < 0.85 and last["mid_area_ratio"] > 1.2
    assert abs(last["volume_ratio"] - 1) < 0.01
    for name in ("biceps_01.png", "biceps_40.png", "biceps.blend"):
        assert (tmp_path / name).stat().st_size > 1000
