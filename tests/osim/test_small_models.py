"""Small models built with the `opensim` package (tools/opensim_small_models.py) exercising what
gait2392 lacks: every joint kind, a coordinate coupler, every function kind, and the wrap
objects; MuscleRig's reader against OpenSim's own body frames and lengths over each sweep."""

import json

import numpy as np
import pytest

from musclerig import osim

from conftest import ROOT

SMALL = ROOT / "tests" / "data" / "opensim" / "small"


def check(name, lengths=True):
    ref = json.loads((SMALL / f"{name}.json").read_text())
    model = osim.read_model(str(SMALL / f"{name}.osim"))
    paths = osim.Paths(model)
    worst_p = worst_r = worst_l = 0.0
    for sample in ref["samples"]:
        given = {k: v for k, v in sample["values"].items() if not model.coordinates[k].coupled}
        q = osim.resolve(model, given)
        for k, v in sample["values"].items():
            assert q[k] == pytest.approx(v, abs=1e-6), k  # couplers give OpenSim's dependent values
        frames = osim.body_frames(model, q)
        for body, b in sample["bodies"].items():
            worst_p = max(worst_p, np.abs(1000 * frames[body][:3, 3] - b["origin_mm"]).max())
            worst_r = max(worst_r, np.abs(frames[body][:3, :3] - np.array(b["rotation"])).max())
        if lengths:
            L = dict(zip(paths.names, 1000 * paths.lengths(q)))
            for m, r in sample["muscles"].items():
                worst_l = max(worst_l, abs(L[m] - r["length_mm"]))
    return worst_p, worst_r, worst_l, model


def test_every_joint_kind_and_a_coupler():
    p, r, l, model = check("joints")
    assert {j.kind for j in model.joints.values()} >= {"FreeJoint", "PinJoint", "UniversalJoint", "BallJoint",
                                                       "WeldJoint"}
    # The one coupler OpenSim reports (joints.json), read as such: universal_y follows pin_angle.
    ref = json.loads((SMALL / "joints.json").read_text())
    assert [(c["dependent"], c["independent"]) for c in ref["couplers"]] == [("universal_y", ["pin_angle"])]
    assert [(c.dependent, c.independent) for c in model.couplers] == [("universal_y", ["pin_angle"])]
    assert model.coordinates["universal_y"].coupled and not model.coordinates["pin_angle"].coupled
    # Its SimmSpline passes through the knots tools/opensim_small_models.py built it on (COUPLER_X, COUPLER_Y).
    for x, y in zip([-1.0, -0.3, 0.4, 1.0], [-0.4, 0.05, 0.2, 0.6]):
        assert osim.resolve(model, {"pin_angle": x})["universal_y"] == pytest.approx(y, abs=1e-12), x
    # The sweep moves the dependent coordinate (so check() compared real coupled values with OpenSim's).
    ys = [s["values"]["universal_y"] for s in ref["samples"]]
    assert max(ys) - min(ys) > 0.5
    assert p < 0.01 and r < 1e-6 and l < 0.5, (p, r, l)


def test_every_function_kind():
    p, r, l, _ = check("custom_functions")
    assert p < 0.01 and r < 1e-6 and l < 0.5, (p, r, l)


@pytest.mark.parametrize("name", ["wrap_sphere", "wrap_cylinder", "wrap_cylinder_range", "wrap_torus"])
def test_wrap_lengths_and_moment_arms_over_a_sweep_that_engages_and_releases(name):
    ref = json.loads((SMALL / f"{name}.json").read_text())
    model = osim.read_model(str(SMALL / f"{name}.osim"))
    assert model.unsupported == []
    paths = osim.Paths(model)
    wrapped = [s for s in ref["samples"] if next(iter(s["muscles"].values()))["wrapped"]]
    assert 0 < len(wrapped) < len(ref["samples"])  # the sweep wraps and unwraps
    worst_l = worst_r = 0.0
    for s in ref["samples"]:
        r = next(iter(s["muscles"].values()))
        worst_l = max(worst_l, abs(1000 * paths.lengths(s["values"])[0] - r["length_mm"]))
        for coord, arm in r["moment_arms_mm"].items():
            worst_r = max(worst_r, abs(1000 * paths.moment_arms(coord, s["values"])[0] - arm))
    assert worst_l < 0.5 and worst_r < 0.5, (worst_l, worst_r)


def test_sine_polynomial_and_step_functions_path_forces_and_markers():
    """more_functions.osim: a CustomJoint driven by Sine, PolynomialFunction and StepFunction (once read
    as the identity), a Ligament and a PathActuator (once read as muscles) and three markers (once
    dropped), against OpenSim's own figures for the file."""
    p, r, l, model = check("more_functions")
    assert p < 0.01 and r < 1e-6 and l < 0.5, (p, r, l)
    ref = json.loads((SMALL / "more_functions.json").read_text())
    kinds = {f["name"]: f["class"] for f in ref["forces"]}
    assert kinds == {"muscle": "Thelen2003Muscle", "ligament": "Ligament", "actuator": "PathActuator"}
    # Only OpenSim's muscles are muscles; the other path forces are listed once, by name and class.
    assert [m.name for m in model.muscles] == ["muscle"]
    assert "ligament 'ligament' (Ligament): a path force, not a muscle" in model.unsupported
    assert "path actuator 'actuator' (PathActuator): a path force, not a muscle" in model.unsupported
    # The markers, on their bodies, where OpenSim puts them at every sample.
    assert [(mk.name, mk.body) for mk in model.markers] == [("m_ground", "ground"), ("m_link_a", "link"),
                                                            ("m_link_b", "link")]
    worst = 0.0
    for sample, markers in zip(ref["samples"], ref["markers_mm"]):
        frames = osim.body_frames(model, osim.resolve(model, sample["values"]))
        for mk in model.markers:
            X = frames[mk.body]
            worst = max(worst, np.abs(1000 * (X[:3, :3] @ mk.location + X[:3, 3]) - markers[mk.name]).max())
    assert worst < 1e-3, worst
    # The sweep moves what each function drives (so the figures test them, not their constants).
    xs = [s["bodies"]["link"]["origin_mm"][0] for s in ref["samples"]]
    assert max(xs) - min(xs) > 50


# Two and three wraps on one path (tools/opensim_small_models.py, MULTI_WRAP_CASES): the wrap objects
# of each, in PathWrapSet order.
MULTI_WRAPS = {
    "wrap_two_cylinders": ["cyl_pin", "cyl_link"],
    "wrap_sphere_cylinder": ["sphere", "cyl_link"],
    "wrap_cylinder_sphere": ["cyl_link", "sphere"],
    "wrap_ellipsoid_cylinder": ["ellipsoid", "cyl_link"],
    "wrap_three": ["sphere", "cyl_pin", "cyl_link"],
}


@pytest.mark.parametrize("name", sorted(MULTI_WRAPS))
def test_several_wraps_on_one_path_as_opensim_evaluates_them(name):
    """OpenSim's GeometryPath::applyWrapObjects over two and three wraps (each wrap seeing the
    tangent points the others left, up to 8 rounds stopped by OpenSim's own 0.5 mm rule, a cylinder's
    tangent points slid to the spiral): lengths within 0.01 mm of OpenSim's over a sweep that engages
    and releases each wrap, and -dL/dq within 0.01 mm of OpenSim's own -dL/dq (central differences
    of getLength with the same step; OpenSim's computeMomentArm is not -dL/dq on these paths)."""
    ref = json.loads((SMALL / f"{name}.json").read_text())
    model = osim.read_model(str(SMALL / f"{name}.osim"))
    assert model.unsupported == []
    assert [pw.object for pw in model.muscles[0].wraps] == MULTI_WRAPS[name]
    overs = [next(iter(s["muscles"].values()))["over"] for s in ref["samples"]]
    for w in MULTI_WRAPS[name]:  # each wrap engages and releases over the sweep
        assert any(w in o for o in overs) and any(w not in o for o in overs), w
    assert any(len(o) >= 2 for o in overs)  # and at some poses two of them hold the path at once
    paths = osim.Paths(model)
    step = ref["difference_step"]
    worst_l = worst_r = 0.0
    for s in ref["samples"]:
        r = next(iter(s["muscles"].values()))
        worst_l = max(worst_l, abs(1000 * paths.lengths(s["values"])[0] - r["length_mm"]))
        for coord, arm in r["minus_dl_dq_mm"].items():
            worst_r = max(worst_r, abs(1000 * paths.moment_arms(coord, s["values"], step=step)[0] - arm))
    assert worst_l < 0.01 and worst_r < 0.01, (worst_l, worst_r)
