"""MuscleRig's own OpenSim reader and kinematics against OpenSim 4.6 itself, on gait2392: body
frames, every muscle's length and its moment arms about the hips, knees and ankles, at poses that
span each coordinate's range, at combined poses and at frames of the walking trial. The reference
figures were computed by the `opensim` package (tools/opensim_reference.py) and committed."""

import json

import numpy as np
import pytest

from musclerig import osim

from conftest import ROOT, SHARED

MODEL = SHARED / "data" / "opensim" / "gait2392_millard2012muscle.osim"
REFERENCE = ROOT / "tests" / "data" / "opensim" / "gait2392_reference.json"

pytestmark = pytest.mark.skipif(not MODEL.exists(), reason="the OpenSim test data is not beside this checkout")


@pytest.fixture(scope="module")
def model():
    return osim.read_model(str(MODEL))


@pytest.fixture(scope="module")
def reference():
    return json.loads(REFERENCE.read_text())


def poses(reference):
    return [p["name"] for p in reference["poses"]]


def test_the_model_reads_whole(model, reference):
    assert [c.name for c in model.coordinates.values()] == [c["name"] for c in reference["coordinates"]]
    for c in reference["coordinates"]:
        mine = model.coordinates[c["name"]]
        assert mine.default == pytest.approx(c["default"]) and tuple(mine.range) == pytest.approx(c["range"])
        assert mine.locked == c["locked"]
        assert mine.motion_type == c["motion_type"], c["name"]
    assert sorted(m.name for m in model.muscles) == sorted(reference["muscle_properties"])
    assert model.unsupported == []
    for m in model.muscles:
        props = reference["muscle_properties"][m.name]
        assert m.max_isometric_force == pytest.approx(props["max_isometric_force"])
        assert 1000 * m.optimal_fiber_length == pytest.approx(props["optimal_fiber_length_mm"])
        assert 1000 * m.tendon_slack_length == pytest.approx(props["tendon_slack_length_mm"])


def test_body_frames_match_opensims(model, reference):
    worst_p = worst_r = 0.0
    for pose in reference["poses"]:
        frames = osim.body_frames(model, pose["values"])
        for body, ref in pose["bodies"].items():
            X = frames[body]
            worst_p = max(worst_p, np.abs(1000 * X[:3, 3] - ref["origin_mm"]).max())
            worst_r = max(worst_r, np.abs(X[:3, :3] - np.array(ref["rotation"])).max())
    assert worst_p < 0.01, worst_p   # mm
    assert worst_r < 1e-6, worst_r


def test_lengths_and_moment_arms_match_opensims(model, reference):
    paths = osim.Paths(model)
    worst_len = worst_arm = 0.0
    checked = 0
    for pose in reference["poses"]:
        lengths = dict(zip(paths.names, 1000 * paths.lengths(pose["values"])))
        arms = {c: dict(zip(paths.names, 1000 * paths.moment_arms(c, pose["values"])))
                for c in reference["moment_arm_coordinates"]}
        for name, ref in pose["muscles"].items():
            worst_len = max(worst_len, abs(lengths[name] - ref["length_mm"]))
            for coord, r in ref["moment_arms_mm"].items():
                if r is None:  # at a conditional point's switch: not defined there
                    continue
                worst_arm = max(worst_arm, abs(arms[coord][name] - r))
                checked += 1
    assert checked > 30000
    assert worst_len < 0.5, worst_len   # mm
    assert worst_arm < 0.5, worst_arm   # mm
    print(f"worst length {worst_len:.2e} mm, worst moment arm {worst_arm:.2e} mm over {checked} moment arms")


def test_one_muscle_at_a_time_agrees_with_all_at_once(model):
    paths = osim.Paths(model)
    pose = {"knee_angle_r": -1.2, "hip_flexion_r": 0.4}
    all_at_once = paths.lengths(pose)
    for i, m in enumerate(model.muscles):
        assert osim.length(model, m, pose) == pytest.approx(all_at_once[i], abs=1e-12)
