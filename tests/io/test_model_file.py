"""The .M model file: parsing (native) and its meaning (pure Python)."""

import math

import pytest

import musclerig_native as native
from musclerig.model import ModelFileError, interpret

from thesis_text import thesis_extracts
from conftest import SAMPLES, SHARED

def dofs():
    from musclerig.skeleton import load_skeleton
    return load_skeleton(str(SAMPLES / "newton.tpl")).skeleton.dof_names


def test_the_thesis_figures_parse_and_mean_what_they_say():
    spec = interpret(native.parse_model_file(thesis_extracts(), "fig.M"), dofs())
    assert spec.skeleton["total_height"] == pytest.approx(1749.790039)
    assert spec.skeleton["high_lateral_scale"] == pytest.approx(0.95) and spec.skeleton["template"] == "newton.tpl"
    assert [b.name for b in spec.bones] == ["lhumerus", "lfemur"] and spec.bones[0].dof == "l_shoulder_twisting"
    (triceps,) = spec.muscles
    assert triceps.name == "right_triceps" and len(triceps.lines) == 3
    assert triceps.lines[1].tendon_insertion == 158.0
    assert triceps.lines[0].rotation == pytest.approx(math.radians(36.0))
    assert triceps.lines[0].origin.dof == "r_clav_abduct" and triceps.lines[0].origin.position == (-52.0, 117.0, -34.0)
    assert spec.mms[1].file == "triceps_Lportion.iv" and spec.mms[1].params["points"] == 10
    # The printed extract defines only mms 1: the other heads import without a shape, with a warning.
    assert [line.mms for line in triceps.lines] == [1, -1, -1] and len(spec.warnings) == 2


def test_write_and_read_back():
    m = native.parse_model_file(thesis_extracts(), "fig.M")
    again = native.parse_model_file(m.to_text(), "again.M")
    assert [(i.type, i.id, len(i.fields)) for i in again.instances] == [(i.type, i.id, len(i.fields)) for i in m.instances]
    assert again.to_text() == m.to_text()


@pytest.mark.parametrize("text,fragment,line", [
    ("inst skeleton 1 { high 1700 ,", "not closed", 1),
    ("inst bone x { }", "whole-number id", 1),
    ("\ninst bone 3e69 { }", "whole-number id", 2),  # found by fuzzing: beyond any integer
    ("inst bone 1 {\n name \"a , parent joint r_hip_flexion }", "never closed", 2),
    ("bone 1 { }", "expected 'inst", 1),
])
def test_malformed_model_files(text, fragment, line):
    with pytest.raises(native.ParseError) as info:
        native.parse_model_file(text, "bad.M")
    assert fragment in info.value.message and info.value.line == line, str(info.value)


@pytest.mark.parametrize("text,fragment", [
    ("inst bone 1 { name \"b\" , parent joint r_hip_flex , file \"b.iv\" , } ;", "unknown DOF 'r_hip_flex'"),
    ("inst model 2 { name \"m\" , type muscle , origin joint r_hip_flexion position 0 0 0 , } ;", "no insertion"),
    ("inst model 2 { name \"m\" , type muscle , origin joint r_hip_flexion position 0 0 , } ;", "joint DOF position"),
    ("inst bone 5 { name \"b\" , parent joint r_hip_flexion , file , } ;", "'file' needs a value"),  # found by fuzzing
])
def test_models_that_parse_but_do_not_make_sense(text, fragment):
    with pytest.raises(ModelFileError, match=fragment) as info:
        interpret(native.parse_model_file(text, "bad.M"), dofs())
    assert "bad.M" in str(info.value)


# ---- volume primitives, skin settings and groups (thesis 5.2.1, 5.2.3, 5.3.2) ------------------------

PRIMITIVES = """inst skeleton 1 { high 1749.79 , template "newton.tpl" , } ;
inst bone 5 { name "lhumerus" , parent joint l_shoulder_twisting , file "lhumerus.iv" ,
  group l_arm_upper l_shoulder , } ;
inst model 400 { name "r_upper_arm_fat" , type metaball , parent joint r_shoulder_twisting ,
  group r_arm_upper right_upper_arm , origin 0 -150 20 , axes 45 48 160 , rotation 2 0 0 0 , stiffness 3 , } ;
inst model 401 { name "r_biceps_blob" , type ellipsoid , parent joint r_shoulder_flexion , group R_ARM_UPPER ,
  origin 10 -120 30 , axes 30 35 90 , rotation 0.7071068 0.7071068 0 0 ,
  reference joint r_elbow_flexion , angles -20 5 140 ,
  at_max origin 10 -120 45 axes 40 45 70 ,
  at_min axes 28 33 95 , } ;
inst model 402 { name "tail" , type sm_surface , } ;
inst skin 1 { rays 20 , sections 5 , ray_length 350.5 , threshold 0.5 , } ;
"""


def test_primitives_and_skin_settings_mean_what_they_say():
    spec = interpret(native.parse_model_file(PRIMITIVES, "p.M"), dofs())
    assert spec.bones[0].groups == ["left_upper_arm", "left_shoulder"]  # the thesis's spellings, canonical
    fat, blob = spec.primitives
    assert (fat.id, fat.name, fat.kind, fat.dof) == (400, "r_upper_arm_fat", "metaball", "r_shoulder_twisting")
    assert fat.groups == ["right_upper_arm"]  # two spellings of one group
    assert fat.shape.centre == (0.0, -150.0, 20.0) and fat.shape.axes == (45.0, 48.0, 160.0)
    assert fat.shape.rotation == (1.0, 0.0, 0.0, 0.0)  # normalized
    assert fat.stiffness == 3.0 and not fat.deformable and fat.at_min is None
    assert blob.kind == "ellipsoid" and blob.deformable and blob.reference == "r_elbow_flexion"
    assert (blob.angle_min, blob.angle_default, blob.angle_max) == pytest.approx(
        (math.radians(-20), math.radians(5), math.radians(140)))
    assert blob.shape.rotation == pytest.approx((math.sqrt(0.5), math.sqrt(0.5), 0, 0))
    # A state's parts not given are the default shape's.
    assert blob.at_max.centre == (10.0, -120.0, 45.0) and blob.at_max.axes == (40.0, 45.0, 70.0)
    assert blob.at_max.rotation == blob.shape.rotation
    assert blob.at_min.centre == blob.shape.centre and blob.at_min.axes == (28.0, 33.0, 95.0)
    assert spec.skin.id == 1 and spec.skin.settings == {"rays": 20, "sections": 5, "ray_length": 350.5,
                                                        "threshold": 0.5}
    assert isinstance(spec.skin.settings["rays"], int)
    assert spec.ignored == ["model 402 (sm_surface)"]


def test_the_keys_come_from_the_native_tables():
    from musclerig.model import mms_keys, skin_keys
    assert mms_keys() == {r["model_key"]: r for r in native.muscle_parameters()}
    assert list(skin_keys()) == [r["model_key"] for r in native.skin_parameters()]


def test_primitives_and_skin_settings_write_and_read_back():
    from musclerig.model import model_file_text, primitive_instance, skin_instance, skin_params, skin_settings
    spec = interpret(native.parse_model_file(PRIMITIVES, "p.M"), dofs())
    settings = skin_settings(skin_params(spec.skin))  # every setting, the file's and the defaults
    text = model_file_text("again.M", [primitive_instance(p) for p in spec.primitives] + [skin_instance(settings, 3)])
    again = interpret(native.parse_model_file(text, "again.M"), dofs())
    assert again.primitives == spec.primitives
    assert again.skin.id == 3 and again.skin.settings == settings
    assert settings["rays"] == 20 and settings["torso_sections"] == native.SkinParams().torso_sections
    assert "angles -20 5 140" in text  # degrees in the file


def _bad(text, fragment, line):
    with pytest.raises(ModelFileError) as info:
        interpret(native.parse_model_file(text, "bad.M"), dofs())
    assert f"bad.M:{line}:" in str(info.value) and fragment in str(info.value), str(info.value)


def _prim(*rows):
    """A metaball instance, one field per line (line 1 is `inst model 9 {`)."""
    base = {"name": 'name "p"', "type": "type metaball", "parent": "parent joint r_elbow_flexion",
            "group": "group r_arm_lower", "origin": "origin 0 0 0", "axes": "axes 10 10 10"}
    for r in rows:
        key = r.split()[0]
        if r == key:  # a bare key: leave that field out
            base.pop(key)
        else:
            base[key] = r
    return "inst model 9 {\n" + "".join(f" {v} ,\n" for v in base.values()) + "} ;\n"


@pytest.mark.parametrize("text,fragment,line", [
    (_prim("parent joint r_elbow_flex"), "unknown DOF 'r_elbow_flex'", 4),
    (_prim("parent r_elbow_flexion"), "'parent' must read 'joint DOF'", 4),
    (_prim("group r_arm_lower r_forearm"), "unknown skin group 'r_forearm'", 5),
    (_prim("origin 0 0"), "'origin' needs 3 numbers, found '0 0'", 6),
    (_prim("axes 10 10 ten"), "'axes' needs 3 numbers", 7),
    (_prim("axes 10 0 10"), "semi-axes must be positive", 7),
    (_prim("origin"), "has no 'origin'", 1),
    (_prim("rotation 1 0 0"), "'rotation' needs 4 numbers", 8),
    (_prim("rotation 0 0 0 0"), "zero quaternion", 8),
    (_prim("stiffness 2 3"), "'stiffness' needs 1 numbers", 8),
    (_prim("stiffness -1"), "'stiffness' must be positive", 8),
    (_prim("colour red"), "has no 'colour'", 8),
    (_prim("at_min axes 5 5 5"), "'at_min' needs a 'reference joint DOF'", 8),
    (_prim("reference joint r_elbow_flexion"), "no 'angles min default max'", 8),
    (_prim("reference joint r_knee_flex"), "unknown DOF 'r_knee_flex'", 8),
    (_prim("reference joint r_elbow_flexion", "angles 0 150 140"), "min <= default <= max", 9),
    (_prim("reference joint r_elbow_flexion", "angles 0 10"), "'angles' needs 3 numbers", 9),
    (_prim("reference joint r_elbow_flexion", "angles 0 0 140", "at_max width 3"), "expected origin, axes or rotation", 10),
    (_prim("reference joint r_elbow_flexion", "angles 0 0 140", "at_max axes 3 3"), "'at_max axes' needs 3 numbers", 10),
    (_prim("reference joint r_elbow_flexion", "angles 0 0 140", "at_max axes 3 3 3 axes 4 4 4"), "gives 'axes' twice",
     10),
    ("\ninst bone 5 { name \"b\" , parent joint r_hip_flexion , file \"b.iv\" ,\n group r_leg_upper thigh , } ;",
     "unknown skin group 'thigh'", 3),
    ("inst model 2 { name \"m\" , type muscle ,\n group r_arm_upper upper_arm ,\n"
     " origin joint r_shoulder_flexion position 0 0 0 , insertion joint r_elbow_flexion position 0 0 0 , } ;",
     "unknown skin group 'upper_arm'", 2),
    ("inst skin 1 {\n rays 16 ,\n sections 1 , } ;", "'sections' = 1 is out of range (2 to 64)", 3),
    ("inst skin 1 {\n rays 16.5 , } ;", "'rays' must be a whole number", 2),
    ("inst skin 1 {\n ray_length 0 , } ;", "'ray_length' = 0 is out of range (1 to 100000 mm)", 2),
    ("inst skin 1 {\n ray_length , } ;", "'ray_length' needs 1 numbers, found 'nothing'", 2),
    ("inst skin 1 {\n rays 16 ,\n raise 3 , } ;", "unknown skin setting 'raise'", 3),
    ("inst skin 1 {\n rays 16 ,\n rays 18 , } ;", "'rays' is given twice", 3),
    ("inst skin 1 { rays 16 , } ;\n\ninst skin 2 { rays 16 , } ;", "a second 'inst skin'", 3),
])
def test_primitives_skin_and_groups_that_do_not_make_sense(text, fragment, line):
    _bad(text, fragment, line)
