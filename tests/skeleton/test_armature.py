"""The add-on's skeleton layer in the real bpy: BODY armature, DOF channels, mapping."""


import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="bpy (Blender as a module) is part of the dev environment; see make setup")

from musclerig.skeleton import load_skeleton, pose_state  # noqa: E402

from blender_env import enable_rigify  # noqa: E402
from conftest import SAMPLES  # noqa: E402



def add_body(**kwargs):
    result = bpy.ops.musclerig.add_body_skeleton(template_path=str(SAMPLES / "newton.tpl"), **kwargs)
    assert result == {"FINISHED"}
    return bpy.context.active_object


POSE = {
    "pelvic_tilt": 0.2, "pelvic_roll": -0.1, "pelvic_torsion": 0.15,
    "r_hip_flexion": 0.7, "r_hip_abduct": -0.3, "r_hip_twisting": 0.4, "r_knee_flexion": -1.1,
    "r_knee_twisting": 0.2, "r_ankle_flexion": 0.3, "r_ankle_subtalar": -0.2, "r_toe_flexion": 0.5,
    "l_cp_pelvic_tilt": 0.1, "l_hip_flexion": -0.4, "l_hip_abduct": 0.5, "l_knee_flexion": -0.6,
    "vl1_tilt": 0.2, "vl2_roll": 0.1, "vt4_torsion": 0.15, "vt5_roll": -0.2, "vt6_tilt": 0.2,
    "vc7_torsion": -0.3, "vc8_tilt": 0.4,
    "r_clav_abduct": -0.5, "r_clav_rotate": 0.2, "r_scap_rotate": 0.3, "r_shoulder_flexion": 1.1,
    "r_shoulder_abduct": -0.6, "r_shoulder_twisting": 0.5, "r_elbow_flexion": 1.4, "r_elbow_twisting": -0.4,
    "r_wrist_flexion": 0.5, "r_wrist_pivot": 0.3,
    "l_clav_abduct": 0.6, "l_scap_abduct": 0.3, "l_shoulder_flexion": 0.8, "l_shoulder_abduct": 0.9,
    "l_elbow_flexion": 2.0, "l_wrist_pivot": -0.4,
    "tr_lateral": 120.0, "tr_frontal": -40.0, "tr_vertical": 15.0, "rt_body_turn": 0.7, "rt_body_tilt": 0.1,
}


def test_body_armature_has_the_body_joints(addon):
    obj = add_body()
    bones = obj.data.bones
    sk = load_skeleton(str(SAMPLES / "newton.tpl")).skeleton
    assert set(bones.keys()) == set(sk.joint_names) - {"virtual_floor"}
    assert bones["r_knee"].parent.name == "r_hip"
    assert bones["r_hip"].parent.name == "r_cp_pelvic"
    assert obj.data.musclerig.is_body_skeleton
    assert len(obj.data.musclerig.dofs) == sk.ndof - 1  # all but virtual_floor
    assert obj.data.musclerig.unmapped() == []
    # Each bone turns only in its joint's DOFs.
    pb = obj.pose.bones["r_knee"]
    assert sum(not locked for locked in pb.lock_rotation) == 2
    assert sum(not locked for locked in obj.pose.bones["r_ankle"].lock_rotation) == 1
    assert all(obj.pose.bones["vt4"].lock_rotation[i] is False for i in range(3))


def test_same_dofs_give_the_same_joint_positions(addon):
    from addon.skeleton.armature import joint_positions_mm, set_dofs
    obj = add_body()
    loaded = load_skeleton(str(SAMPLES / "newton.tpl"))
    sk = loaded.skeleton
    state, clamped = pose_state(sk, POSE)
    assert clamped == []
    set_dofs(obj, POSE)
    bpy.context.view_layer.update()
    got = joint_positions_mm(obj)
    worst = 0.0
    for j, name in enumerate(sk.joint_names):
        if name == "virtual_floor":
            continue
        worst = max(worst, float(np.linalg.norm(np.array(got[name]) - state.joint_origin[j])))
    assert worst < 0.01, f"largest joint position difference {worst:.5f} mm"


def test_zero_pose_rest_matches_native_fk(addon):
    obj = add_body()
    sk = load_skeleton(str(SAMPLES / "newton.tpl")).skeleton
    st = sk.state()
    for j, name in enumerate(sk.joint_names):
        if name != "virtual_floor":
            head = np.array(obj.data.bones[name].head_local) * 1000.0
            assert np.linalg.norm(head - st.joint_origin[j]) < 0.01, name
    # The object turns BODY (+Y front) to Blender's front (-Y): the right hip is at world -X.
    world_hip = obj.matrix_world @ obj.data.bones["r_hip"].head_local
    assert world_hip.x < -0.05


def test_limits_hold_the_armature(addon):
    from addon.skeleton.armature import set_dofs
    obj = add_body()
    sk = load_skeleton(str(SAMPLES / "newton.tpl")).skeleton
    set_dofs(obj, {"r_knee_flexion": -3.0})  # below the .jts minimum of -2.6
    bpy.context.view_layer.update()
    got = np.array(obj.pose.bones["r_ankle"].head) * 1000.0
    clamped_state, clamped = pose_state(sk, {"r_knee_flexion": -3.0})
    assert clamped == ["r_knee_flexion"]
    expected = clamped_state.joint_origin[sk.joint_names.index("r_ankle")]
    assert np.linalg.norm(got - expected) < 0.05


def test_normalization_reaches_the_armature(addon):
    obj = add_body(total_height=1850.0, spine_ratio=1.05)
    assert obj.data.musclerig.total_height == pytest.approx(1850.0)
    sk = load_skeleton(str(SAMPLES / "newton.tpl"), total_height=1850.0, spine_ratio=1.05).skeleton
    st = sk.state()
    head = np.array(obj.data.bones["pelvic"].head_local) * 1000.0
    assert np.linalg.norm(head - st.joint_origin[sk.joint_names.index("pelvic")]) < 0.01


def test_bad_template_is_reported_not_raised(addon, tmp_path):
    bad = tmp_path / "bad.tpl"
    bad.write_text((SAMPLES / "newton.tpl").read_text().replace("[0.000000, 0.000000, 411.953033]", "[0, 1]"))
    with pytest.raises(RuntimeError, match=r"bad\.tpl:\d+:\d+: .*vector \[x, y, z\]"):
        # bpy.ops turns an operator's ERROR report into RuntimeError for scripts; the UI shows it.
        bpy.ops.musclerig.add_body_skeleton(template_path=str(bad), joint_limits_path=str(SAMPLES / "newton.jts"))
    assert not [o for o in bpy.data.objects if o.type == "ARMATURE"]


RIGIFY_EXPECTED = {
    "pelvic": "spine", "vl1": "spine.001", "vt4": "spine.002", "vt5": "spine.003", "vc7": "spine.004",
    "vc8": "spine.006",  # the head's bone, as for every convention (rigmap.py)
    **{f"{s}_{j}": f"{b}.{s.upper()}" for s in "rl" for j, b in (
        ("hip", "thigh"), ("knee", "shin"), ("ankle", "foot"), ("toe", "toe"), ("clav", "shoulder"),
        ("shoulder", "upper_arm"), ("elbow", "forearm"), ("wrist", "hand"))},
}


def test_rigify_metarig_maps_automatically(addon):
    assert enable_rigify()
    bpy.ops.object.armature_human_metarig_add()
    obj = bpy.context.active_object
    assert bpy.ops.musclerig.map_armature() == {"FINISHED"}
    settings = obj.data.musclerig
    mapping = {item.name: item.bone for item in settings.joint_map if item.bone}
    assert mapping == RIGIFY_EXPECTED
    # The joints the metarig has no bone for are listed as unmapped.
    assert set(settings.unmapped()) == {"r_subtalar", "r_mid_foot", "r_scap", "l_subtalar", "l_mid_foot", "l_scap",
                                        "vl2", "vl3", "vt6"}
    # Editable: assign by hand, and a re-run keeps it.
    assert bpy.ops.musclerig.set_joint_bone(joint="vt6", bone="spine.003") == {"FINISHED"}
    bpy.ops.musclerig.set_joint_bone(joint="vt5", bone="")
    bpy.ops.musclerig.map_armature()
    assert settings.joint_bone("vt6") == "spine.003"


def test_mapping_is_saved_in_the_blend(addon, tmp_path):
    obj = add_body()
    bpy.ops.musclerig.set_joint_bone(joint="vt6", bone="vt5")
    path = tmp_path / "saved.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=str(path))
    arm = bpy.data.objects["BODY"].data
    assert arm.musclerig.joint_bone("vt6") == "vt5"
    assert arm.musclerig.dofs["r_knee_flexion"].bone == "r_knee"
