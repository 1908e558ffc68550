"""Left/right names in the conventions riggers use (musclerig.naming, no Blender)."""

import pytest

from musclerig.naming import mirror_name


@pytest.mark.parametrize("name,other", [
    ("upper_arm.R", "upper_arm.L"), ("forearm.L.001", "forearm.R.001"), ("thigh_l", "thigh_r"),
    ("Shin_R", "Shin_L"), ("hand-L", "hand-R"), ("mixamorig:LeftForeArm", "mixamorig:RightForeArm"),
    ("mixamorig:RightUpLeg", "mixamorig:LeftUpLeg"), ("r_elbow", "l_elbow"), ("l_shoulder", "r_shoulder"),
    ("L_biceps", "R_biceps"), ("right_knee", "left_knee"),
])
def test_each_convention_swaps_its_side(name, other):
    assert mirror_name(name) == other and mirror_name(other) == name


@pytest.mark.parametrize("name", ["spine", "Hips", "biceps", "pelvis", "vl2"])
def test_names_without_a_side(name):
    assert mirror_name(name) is None
