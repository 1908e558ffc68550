"""Bone-name mapping (pure Python, no bpy)."""

from addon.skeleton.rigmap import BODY_JOINTS, detect_mapping, parse_bone_name, unmapped_joints


def test_parse_sides_and_prefixes():
    assert parse_bone_name("thigh.L").side == "l"
    assert parse_bone_name("upper_arm.R").base == "upperarm"
    assert parse_bone_name("DEF-forearm.L").prefix == "def"
    p = parse_bone_name("mixamorig:LeftForeArm")
    assert (p.prefix, p.side, p.base) == ("mixamo", "l", "forearm")
    assert parse_bone_name("calf_r").side == "r"
    assert parse_bone_name("left_hand").side == "l"
    assert parse_bone_name("RightUpLeg").base == "upleg"
    assert parse_bone_name("spine.001").side == ""


MIXAMO = ["mixamorig:Hips", "mixamorig:Spine", "mixamorig:Spine1", "mixamorig:Spine2", "mixamorig:Neck",
          "mixamorig:Head", "mixamorig:HeadTop_End"] + [
    f"mixamorig:{side}{part}" for side in ("Left", "Right") for part in (
        "Shoulder", "Arm", "ForeArm", "Hand", "HandIndex1", "UpLeg", "Leg", "Foot", "ToeBase", "Toe_End")]


def test_mixamo_rig():
    m = detect_mapping(MIXAMO)
    assert m["pelvic"] == "mixamorig:Hips"
    assert m["vl1"] == "mixamorig:Spine" and m["vt4"] == "mixamorig:Spine1" and m["vt5"] == "mixamorig:Spine2"
    assert m["vc7"] == "mixamorig:Neck" and m["vc8"] == "mixamorig:Head"
    for s, side in (("r", "Right"), ("l", "Left")):
        assert m[f"{s}_clav"] == f"mixamorig:{side}Shoulder"
        assert m[f"{s}_shoulder"] == f"mixamorig:{side}Arm"
        assert m[f"{s}_elbow"] == f"mixamorig:{side}ForeArm"
        assert m[f"{s}_wrist"] == f"mixamorig:{side}Hand"
        assert m[f"{s}_hip"] == f"mixamorig:{side}UpLeg"
        assert m[f"{s}_knee"] == f"mixamorig:{side}Leg"
        assert m[f"{s}_ankle"] == f"mixamorig:{side}Foot"
        assert m[f"{s}_toe"] == f"mixamorig:{side}ToeBase"


def test_rigify_generated_rig_prefers_deform_bones():
    bones = []
    for base in ("thigh", "shin", "foot", "toe", "shoulder", "upper_arm", "forearm", "hand"):
        for s in "LR":
            bones += [f"ORG-{base}.{s}", f"DEF-{base}.{s}", f"DEF-{base}.{s}.001", f"MCH-{base}_parent.{s}",
                      f"{base}_fk.{s}"]
    bones += ["ORG-spine", "DEF-spine", "DEF-spine.001", "DEF-spine.002", "DEF-spine.003", "DEF-spine.004",
              "DEF-spine.005", "DEF-spine.006", "ORG-spine.001", "torso", "root", "MCH-spine.001"]
    m = detect_mapping(bones)
    assert m["l_hip"] == "DEF-thigh.L" and m["r_knee"] == "DEF-shin.R" and m["l_clav"] == "DEF-shoulder.L"
    assert m["pelvic"] == "DEF-spine" and m["vt5"] == "DEF-spine.003"
    assert m["vc7"] == "DEF-spine.004" and m["vc8"] == "DEF-spine.006"  # the neck's bone and the head's, as Mixamo's


def test_common_suffix_conventions():
    m = detect_mapping(["pelvis", "spine", "chest", "neck", "head", "thigh_l", "calf_l", "foot_l", "ball_l",
                        "clavicle_l", "upperarm_l", "lowerarm_l", "hand_l", "Thigh-R", "Shin-R"])
    assert m["pelvic"] == "pelvis" and m["vl1"] == "spine" and m["vt5"] == "chest"
    assert m["l_knee"] == "calf_l" and m["l_toe"] == "ball_l" and m["l_shoulder"] == "upperarm_l"
    assert m["r_hip"] == "Thigh-R" and m["r_knee"] == "Shin-R"
    assert "r_wrist" not in m


def test_unmapped_lists_every_body_joint_without_a_bone():
    assert unmapped_joints({}) == list(BODY_JOINTS)
    assert len(BODY_JOINTS) == 31
    assert "r_hip" not in unmapped_joints({"r_hip": "thigh.R"})


UNREAL = ["root", "pelvis", "spine_01", "spine_02", "spine_03", "neck_01", "head"] + [
    f"{part}_{side}" for side in "lr" for part in (
        "clavicle", "upperarm", "lowerarm", "hand", "thigh", "calf", "foot", "ball", "index_01")]


def test_unreal_mannequin():
    m = detect_mapping(UNREAL)
    assert (m["pelvic"], m["vl1"], m["vt4"], m["vt5"], m["vc7"], m["vc8"]) == (
        "pelvis", "spine_01", "spine_02", "spine_03", "neck_01", "head")
    for s in "lr":
        assert (m[f"{s}_clav"], m[f"{s}_shoulder"], m[f"{s}_elbow"], m[f"{s}_wrist"]) == (
            f"clavicle_{s}", f"upperarm_{s}", f"lowerarm_{s}", f"hand_{s}")
        assert (m[f"{s}_hip"], m[f"{s}_knee"], m[f"{s}_ankle"], m[f"{s}_toe"]) == (
            f"thigh_{s}", f"calf_{s}", f"foot_{s}", f"ball_{s}")
    assert len(m) == 22


def test_the_neck_and_head_follow_one_rule_in_every_convention():
    rigify = detect_mapping([f"spine.{k:03d}" for k in range(1, 7)] + ["spine"])
    mixamo = detect_mapping(MIXAMO)
    assert rigify["vc8"] == "spine.006" and mixamo["vc8"] == "mixamorig:Head"  # the bone that turns the head
    assert rigify["vc7"] == "spine.004" and mixamo["vc7"] == "mixamorig:Neck"  # the neck's lowest bone
