"""WrapEllipsoid (native: native/src/osim/wrap_ellipsoid.cpp, through musclerig.osim) against
OpenSim 4.6: tests/data/opensim/small/wrap_ellipsoid (quadrant 'all', method hybrid, 25 samples of
theta), and the same model with other quadrants and methods against OpenSim's lengths in
tests/data/opensim/small/wrap_ellipsoid_variants.json (tools/opensim_wrap_ellipsoid.py).
The native unit tests (native/tests/osim/) check the kernel itself."""

import json
import math

import numpy as np
import pytest

from musclerig import osim

from conftest import ROOT

SMALL = ROOT / "tests" / "data" / "opensim" / "small"
MODEL = SMALL / "wrap_ellipsoid.osim"
REF = json.loads((SMALL / "wrap_ellipsoid.json").read_text())
SIDE_SWITCH_MARGIN = 0.02   # rad: moment arms are not compared this close to a length/moment-arm jump

# OpenSim 4.6's figures for wrap_ellipsoid.osim, computed by tools/opensim_wrap_ellipsoid.py (run with the
# `opensim` package in a private venv; see its docstring) into wrap_ellipsoid_variants.json:
# - OPENSIM_DL_DQ: OpenSim's own -dL/dq (mm per rad) at the committed file's wrapped samples, central
#   differences of Muscle.getLength with Coordinate.setValue(theta +- 1e-6). OpenSim's computeMomentArm
#   (the json's moment_arms_mm) is instead the torque of a unit tension along the path's segments with the
#   tangent points held fixed; for its ellipsoid heuristic that differs from -dL/dq by up to ~4 mm here,
#   because the wrap's tangent points are not where the length is stationary.
# - VARIANTS: OpenSim's lengths (mm) with <quadrant> and <method> changed, at THETAS (the committed file's
#   wrapped samples, theta -0.6, -0.5, ..., 0.0).
# - NAN_EDGE: quadrant -y, hybrid: OpenSim's length (mm, None for NaN) at theta -0.68 and -0.69.
OPENSIM = json.loads((SMALL / "wrap_ellipsoid_variants.json").read_text())
THETAS = OPENSIM["thetas"]
OPENSIM_DL_DQ = {float(k): v for k, v in OPENSIM["dl_dq_mm"].items()}
VARIANTS = {(v["quadrant"], v["method"]): v["length_mm"] for v in OPENSIM["variants"]}
NAN_EDGE = dict(zip(OPENSIM["nan_edge"]["theta"], OPENSIM["nan_edge"]["length_mm"]))


@pytest.fixture
def wired():
    """osim, with the ellipsoid among its wrap kinds (read_model keeps the wrap)."""
    assert "WrapEllipsoid" in osim.WRAPS_SUPPORTED
    return osim


def own_path(model, values):
    """(length m, the wrap's tangent points in ground or None): the path's polyline is its two
    points, with the tangent points and the surface path between them when it wraps."""
    mu = model.muscles[0]
    q = osim.resolve(model, values)
    frames = osim.body_frames(model, q)
    poly = osim.path_polyline(model, mu, frames, q, arc=16)
    length = osim.wrapped_length(model, mu, frames, q)
    return length, ((poly[1], poly[-2]) if len(poly) > 2 else None)


def opensim_style_moment_arm(model, values, r2, step=1e-6):
    """OpenSim's computeMomentArm for this path: the insertion's segment from the (ground-fixed)
    tangent point r2, r = -d|p - r2|/dq with r2 held still."""
    mu = model.muscles[0]

    def dist(v):
        q = osim.resolve(model, {"theta": v})
        return float(np.linalg.norm(osim.path_points(model, mu, osim.body_frames(model, q), q)[-1] - r2))
    th = values["theta"]
    return -(dist(th + step) - dist(th - step)) / (2 * step)


def near_side_switch(theta):
    return any(e["kind"] in ("length_jump", "moment_arm_jump") and abs(theta - e["theta"]) < SIDE_SWITCH_MARGIN
               for e in REF["events"])


def test_the_committed_file_is_quadrant_all_hybrid(wired):
    model = osim.read_model(str(MODEL))
    w = model.wrap_objects["ellipsoid"]
    assert (w.kind, w.sign, model.muscles[0].wraps[0].method) == ("WrapEllipsoid", 0, "hybrid")
    assert [pw.object for pw in model.muscles[0].wraps] == ["ellipsoid"]


def test_lengths_match_opensim_on_every_sample(wired):
    model = osim.read_model(str(MODEL))
    paths = osim.Paths(model)
    wrapped = 0
    for s in REF["samples"]:
        ref = s["muscles"]["muscle"]
        L, tangents = own_path(model, s["values"])
        assert (tangents is not None) == ref["wrapped"], s["values"]
        wrapped += ref["wrapped"]
        assert abs(1000 * L - ref["length_mm"]) < 0.5, (s["values"], 1000 * L, ref["length_mm"])
        # osim.Paths, with the ellipsoid patched in, agrees with the path computed here
        assert 1000 * paths.lengths(s["values"])[0] == pytest.approx(1000 * L, abs=1e-9)
    assert 0 < wrapped < len(REF["samples"])


def test_moment_arms(wired):
    """Unwrapped samples: osim.Paths' -dL/dq is OpenSim's moment arm. Wrapped ones: OpenSim reports the
    unit-tension torque of the segment from the tangent point (reproduced from our tangent point),
    and osim.Paths' -dL/dq matches OpenSim's own -dL/dq (OPENSIM_DL_DQ). Skipped: samples whose
    reference is missing or NaN, or within 0.02 rad of a length or moment-arm jump (none of the 25:
    the jumps at -0.3535/-0.3525 are 0.047 rad from the nearest samples)."""
    model = osim.read_model(str(MODEL))
    paths = osim.Paths(model)
    compared = 0
    for s in REF["samples"]:
        th = s["values"]["theta"]
        ref = s["muscles"]["muscle"].get("moment_arms_mm", {}).get("theta")
        if ref is None or not math.isfinite(ref) or near_side_switch(th):
            continue
        arm = 1000 * paths.moment_arms("theta", s["values"])[0]
        _, tangents = own_path(model, s["values"])
        if tangents is None:
            assert abs(arm - ref) < 0.5, (th, arm, ref)
        else:
            assert abs(1000 * opensim_style_moment_arm(model, s["values"], tangents[1]) - ref) < 0.5, th
            assert abs(arm - OPENSIM_DL_DQ[th]) < 0.5, (th, arm, OPENSIM_DL_DQ[th])
        compared += 1
    assert compared == len(REF["samples"])


@pytest.mark.parametrize("quadrant,method", list(VARIANTS))
def test_quadrants_and_methods(wired, tmp_path, quadrant, method):
    text = MODEL.read_text().replace("<quadrant>all</quadrant>", f"<quadrant>{quadrant}</quadrant>")
    text = text.replace("<method>hybrid</method>", f"<method>{method}</method>")
    path = tmp_path / "variant.osim"
    path.write_text(text)
    model = osim.read_model(str(path))
    for th, ref in zip(THETAS, VARIANTS[(quadrant, method)]):
        L, tangents = own_path(model, {"theta": th})
        assert tangents is not None
        assert abs(1000 * L - ref) < 0.5, (th, 1000 * L, ref)


def test_nan_where_opensim_gives_nan(wired, tmp_path):
    """Quadrant -y, hybrid, theta -0.68: the wrapping plane barely cuts the ellipsoid and the long-way
    path's sampling rays miss it; OpenSim 4.6 returns a NaN length, and so does this."""
    path = tmp_path / "minus_y.osim"
    path.write_text(MODEL.read_text().replace("<quadrant>all</quadrant>", "<quadrant>-y</quadrant>"))
    model = osim.read_model(str(path))
    assert (OPENSIM["nan_edge"]["quadrant"], OPENSIM["nan_edge"]["method"]) == ("-y", "hybrid")
    assert NAN_EDGE[-0.68] is None  # OpenSim's NaN
    assert math.isnan(own_path(model, {"theta": -0.68})[0])
    assert 1000 * own_path(model, {"theta": -0.69})[0] == pytest.approx(NAN_EDGE[-0.69], abs=0.01)
