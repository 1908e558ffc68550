"""The .tpl/.jts readers through Python: named exceptions with file, line and column."""

import pytest

import musclerig_native as native

@pytest.fixture(scope="module")
def tpl_text(request):
    from conftest import SAMPLES
    return (SAMPLES / "newton.tpl").read_text()


@pytest.fixture(scope="module")
def jts_text():
    from conftest import SAMPLES
    return (SAMPLES / "newton.jts").read_text()


def line_of(text, fragment):
    for i, line in enumerate(text.splitlines(), 1):
        if fragment in line:
            return i
    raise AssertionError(fragment)


def test_newton_reads_and_round_trips(tpl_text, jts_text):
    t = native.parse_template(tpl_text, "newton.tpl")
    assert t.name == "newton"
    assert t.total_height == pytest.approx(1749.790039)
    assert t.joint_file == "newton.jts"
    assert t.to_text() == tpl_text  # the sample is in canonical form
    assert native.parse_template(t.to_text()).to_text() == tpl_text
    lim = native.parse_joint_limits(jts_text, "newton.jts")
    assert lim.to_text() == jts_text


def test_the_appendix_text_itself_parses():
    """Appendix A as extracted from the thesis (page furniture removed) reads into the same template."""
    from conftest import SAMPLES, SHARED
    seed = SHARED / "seed" / "000_4124414fad4814a3.txt"
    if not seed.exists():
        pytest.skip("the thesis text is not beside this checkout")
    import re
    text = seed.read_text()
    start = text.index("A.1. Template File (newton.tpl)BODY{") + len("A.1. Template File (newton.tpl)")
    end = text.index("A.2. Joint Limits File (newton.jts)JOINT")
    raw = text[start:end]
    raw = re.sub(r"\s*\d+ Appendix A\. Template Definition Files\s*", "\n", raw)
    raw = re.sub(r"\s*A\.1\. Template File \(newton\.tpl\) \d+\s*", "\n", raw)
    assert native.parse_template(raw, "appendix").to_text() == (SAMPLES / "newton.tpl").read_text()


# (description, mutate(text) -> text, file kind, expected message fragment, line fragment or None)
TPL_CASES = [
    ("truncated", lambda t: t[: len(t) // 2], "tpl", "unexpected end of file", None),
    ("extra closing brace", lambda t: t + "}\n", "tpl", "unbalanced '}'", None),
    ("bad number", lambda t: t.replace("411.953033", "411.95x033"), "tpl", "bad number '411.95x033'", "411.95x033"),
    ("vector of two", lambda t: t.replace("[0.000046, 0.000008, 401.475861]", "[0.000046, 401.475861]"),
     "tpl", "must be a vector [x, y, z], found a vector of 2 numbers", "[0.000046, 401.475861]"),
    ("number where a vector belongs", lambda t: t.replace("[-1.212595, -1.176865, -1.189832]", "-1.212595"),
     "tpl", "must be a vector", "-1.212595, /* right knee orientation"),
    ("missing comment", lambda t: t.replace(" /* right knee orientation */", ""), "tpl", "comment", None),
    ("unterminated comment", lambda t: t.replace("/* left knee orientation */", "/* left knee orientation"),
     "tpl", "never closed", "left knee orientation"),
    ("entry missing", lambda t: t.replace("        [-0.038254, 2.006382, 2.330884], /* right elbow orientation */\n", ""),
     "tpl", "labelled 'left elbow orientation' where 'right elbow orientation' belongs", "left elbow orientation"),
    ("unknown block", lambda t: t.replace("RIGHT_HAND{", "RIGHT_PAW{"), "tpl", "unexpected block 'RIGHT_PAW'", "RIGHT_PAW"),
    ("non-integer mode", lambda t: t.replace("0 /* orientation_mode */", "0.5 /* orientation_mode */"),
     "tpl", "whole number", "orientation_mode"),
    ("infinite value", lambda t: t.replace("991.672302", "1e999"), "tpl", "not finite", "1e999"),
    ("value outside a block", lambda t: "stray /* x */\n" + t, "tpl", "outside any block", None),
    ("empty file", lambda t: "", "tpl", "empty", None),
]

JTS_CASES = [
    ("unknown DOF", lambda t: t.replace("/* r_knee_flexion */", "/* r_knee_flex */"), "jts",
     "unknown DOF 'r_knee_flex'", "r_knee_flex"),
    ("limits out of order", lambda t: t.replace("[-2.600000, 0.000000, 0.100000], /* r_knee_flexion */",
                                                "[0.600000, 0.000000, 0.100000], /* r_knee_flexion */"),
     "jts", "out of order", "r_knee_flexion"),
    ("duplicate DOF", lambda t: t.replace("/* l_toe_flexion */", "/* r_toe_flexion */"), "jts", "listed twice", None),
    ("limits of two", lambda t: t.replace("[-1.100000, 0.000000, 1.100000], /* r_knee_twisting */",
                                          "[-1.100000, 1.100000], /* r_knee_twisting */"),
     "jts", "[min, default, max]", "r_knee_twisting"),
    ("unbalanced bracket", lambda t: t.replace("[-0.500000, 0.000000, 0.300000], /* vl1_tilt */",
                                               "[-0.500000, 0.000000, 0.300000, /* vl1_tilt */"),
     "jts", "expected a number", "vl1_tilt"),
]


@pytest.mark.parametrize("name,mutate,kind,fragment,line_fragment", TPL_CASES + JTS_CASES,
                         ids=[c[0] for c in TPL_CASES + JTS_CASES])
def test_malformed_input_gives_one_clear_error(tmp_path, tpl_text, jts_text, name, mutate, kind, fragment,
                                               line_fragment):
    original = tpl_text if kind == "tpl" else jts_text
    text = mutate(original)
    assert text != original or name == "empty file"
    path = tmp_path / f"broken.{kind}"
    path.write_text(text)
    reader = native.read_template if kind == "tpl" else native.read_joint_limits
    with pytest.raises(native.ParseError) as info:
        reader(str(path))
    err = info.value
    assert isinstance(err, ValueError) and isinstance(err, native.MuscleRigError)
    assert err.file == str(path)
    assert err.line >= 1 and err.column >= 1
    assert fragment in err.message, str(err)
    assert str(err).startswith(f"{path}:{err.line}:{err.column}: ")
    if line_fragment:
        assert err.line == line_of(text, line_fragment), str(err)


def test_missing_file_is_a_parse_error_naming_it(tmp_path):
    with pytest.raises(native.ParseError, match="cannot open"):
        native.read_template(str(tmp_path / "nope.tpl"))
