"""The default body's skin (musclerig.skin, no Blender) at the poses of a walk and a jump: closed
and free of self-intersections where the legs swing, flex and land (the legs' junctions crease
rather than fold), and at the newton limits of the elbows and knees."""

import numpy as np
import pytest

import musclerig_native as N
from musclerig import skeleton as loader
from musclerig import skin as skin_mod

from conftest import SAMPLES

POSES = {
    "rest": {},
    "elbows and knees at their limits": {"r_elbow_flexion": 2.5, "l_elbow_flexion": 2.5,
                                         "r_knee_flexion": -2.6, "l_knee_flexion": -2.6},
    "a stride": {"r_hip_flexion": 0.4, "l_hip_flexion": -0.3, "r_knee_flexion": -0.6, "l_knee_flexion": -0.2},
    "the other stride": {"r_hip_flexion": -0.3, "l_hip_flexion": 0.5, "l_knee_flexion": -1.0},
    "a jump's crouch": {"r_hip_flexion": 0.7, "l_hip_flexion": 0.7, "r_knee_flexion": -1.4, "l_knee_flexion": -1.4},
    "legs apart, arms raised sideways": {"r_hip_abduct": -0.3, "l_hip_abduct": 0.3, "r_shoulder_abduct": -1.2,
                                         "l_shoulder_abduct": 1.2},  # the left mirrors the right
    "arms forward": {"r_shoulder_flexion": 0.6, "l_shoulder_flexion": 0.3},
    "the chest turned one way": {"vt5_torsion": 0.2},
    "the chest turned the other way": {"vt5_torsion": -0.2},
}


@pytest.fixture(scope="module")
def body():
    sk = loader.load_skeleton(str(SAMPLES / "newton.tpl")).skeleton
    return sk, skin_mod.skin_at_rest(sk)


@pytest.mark.parametrize("name", list(POSES))
def test_the_skin_is_closed_and_uncut(body, name):
    sk, skin = body
    F = np.asarray(skin.layout.faces)
    assert N.mesh_edge_report(F)["closed"]
    state, clamped = loader.pose_state(sk, POSES[name])
    assert clamped == [], clamped  # within newton's limits
    V = np.asarray(skin_mod.evaluate(skin, sk, state))
    cuts = N.mesh_self_intersections(V, F, 50)
    assert len(cuts) == 0, f"{name}: {len(cuts)} pairs of faces cut each other"
    assert skin.miss_report() == ""
