"""The .M model file: parsing (native) and its meaning (pure Python)."""

import math

import pytest

import musclerig_native as native
from addon.io.model_schema import ModelFileError, interpret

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
