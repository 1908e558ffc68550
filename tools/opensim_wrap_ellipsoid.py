"""OpenSim's own figures for tests/data/opensim/small/wrap_ellipsoid.osim with its <quadrant> and <method>
changed, committed as reference data for tests/osim/test_wrap_ellipsoid.py.

Runs with a Python that has the `opensim` package (4.6 from PyPI); `opensim` is NOT a dependency of
MuscleRig, of the add-on or of `make test` -- only of this script (see docs/opensim.md):

    python3.11 -m venv /tmp/osimvenv && /tmp/osimvenv/bin/pip install opensim numpy
    /tmp/osimvenv/bin/python tools/opensim_wrap_ellipsoid.py [OUT.json]

It reads the committed wrap_ellipsoid.osim (written by tools/opensim_small_models.py: a pin joint
`theta` about z, one muscle over a WrapEllipsoid fixed in ground, quadrant 'all', method hybrid) and
writes (default tests/data/opensim/small/wrap_ellipsoid_variants.json):

- `dl_dq_mm`: for the committed file, OpenSim's -dL/dq (mm per rad) at the wrapped thetas, central
  differences of Muscle.getLength with Coordinate.setValue(theta +- DQ, False). (OpenSim's
  computeMomentArm, the moment_arms_mm of wrap_ellipsoid.json, is the torque of a unit tension with the
  tangent points held fixed, which differs from -dL/dq over an ellipsoid.)
- `variants`: for each (quadrant, method) in VARIANTS, the file with those two tags replaced, reloaded,
  and Muscle.getLength (mm) at each of THETAS.
- `nan_edge`: quadrant -y, method hybrid, at theta -0.68 and -0.69: OpenSim's length (mm; null where
  OpenSim gives a NaN: at -0.68 the wrapping plane barely cuts the ellipsoid and the long-way path's
  sampling rays miss it).

Values are set with Coordinate.setValue(state, v, False) and the state realized to position, as in
tools/opensim_small_models.py. These are MuscleRig's own test fixtures (no third-party data).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from reference_json import compact_json, r6  # noqa: E402

try:
    import opensim as osim
except ImportError:  # pragma: no cover - the tool is run by hand in a private venv
    sys.exit("tools/opensim_wrap_ellipsoid.py needs the `opensim` package (pip install opensim); "
             "see docs/opensim.md. It is not a MuscleRig dependency.")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMALL = os.path.join(ROOT, "tests", "data", "opensim", "small")
MODEL = os.path.join(SMALL, "wrap_ellipsoid.osim")
DEFAULT_OUT = os.path.join(SMALL, "wrap_ellipsoid_variants.json")

THETAS = [-0.6, -0.5, -0.4, -0.3, -0.2, -0.1, 0.0]  # the committed file's wrapped samples
VARIANTS = [("-y", "hybrid"), ("+y", "hybrid"), ("+x", "midpoint"), ("+z", "midpoint"), ("all", "midpoint"),
            ("-z", "axial"), ("-x", "axial"), ("all", "axial")]
NAN_EDGE = ("-y", "hybrid", [-0.68, -0.69])
DQ = 1e-6  # rad, the central difference's half step


def variant_text(quadrant: str, method: str) -> str:
    with open(MODEL, encoding="utf-8") as f:
        text = f.read()
    for tag, value in (("quadrant", quadrant), ("method", method)):
        old = {"quadrant": "<quadrant>all</quadrant>", "method": "<method>hybrid</method>"}[tag]
        if text.count(old) != 1:
            raise SystemExit(f"{MODEL}: expected one {old}")
        text = text.replace(old, f"<{tag}>{value}</{tag}>")
    return text


class Lengths:
    """Muscle.getLength (m) of the model's one muscle as a function of theta."""

    def __init__(self, path: str):
        self.model = osim.Model(path)
        self.state = self.model.initSystem()
        self.theta = self.model.getCoordinateSet().get("theta")
        self.muscle = self.model.getMuscles().get(0)

    def __call__(self, theta: float) -> float:
        self.theta.setValue(self.state, float(theta), False)
        self.model.realizePosition(self.state)
        return self.muscle.getLength(self.state)


def mm_or_none(length_m: float):
    return r6(1000.0 * length_m) if math.isfinite(length_m) else None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", nargs="?", default=DEFAULT_OUT)
    args = ap.parse_args(argv)
    osim.Logger.setLevelString("warn")
    base = Lengths(MODEL)
    dl_dq = {f"{th:g}": r6(-1000.0 * (base(th + DQ) - base(th - DQ)) / (2 * DQ)) for th in THETAS}
    variants = []
    with tempfile.TemporaryDirectory() as tmp:
        for quadrant, method in VARIANTS:
            path = os.path.join(tmp, f"variant_{quadrant}_{method}.osim".replace("+", "p").replace("-", "m"))
            with open(path, "w", encoding="utf-8") as f:
                f.write(variant_text(quadrant, method))
            L = Lengths(path)
            variants.append({"quadrant": quadrant, "method": method,
                             "length_mm": [mm_or_none(L(th)) for th in THETAS]})
        quadrant, method, thetas = NAN_EDGE
        path = os.path.join(tmp, "nan_edge.osim")
        with open(path, "w", encoding="utf-8") as f:
            f.write(variant_text(quadrant, method))
        L = Lengths(path)
        nan_edge = {"quadrant": quadrant, "method": method, "theta": thetas,
                    "length_mm": [mm_or_none(L(th)) for th in thetas]}
    doc = {
        "generator": "tools/opensim_wrap_ellipsoid.py", "opensim_version": osim.GetVersion(),
        "model": "wrap_ellipsoid.osim (the committed file, <quadrant> and <method> replaced per variant)",
        "units": {"length": "mm", "angle": "rad", "dl_dq": "mm per rad, -dL/dq"},
        "notes": [f"Coordinate.setValue(state, theta, False), state realized to position, Muscle.getLength. "
                  f"dl_dq_mm: central differences of the committed file's length, theta +- {DQ:g}. "
                  f"length_mm null where OpenSim gives NaN."],
        "thetas": THETAS, "dl_dq_mm": dl_dq, "variants": variants, "nan_edge": nan_edge,
    }
    with open(args.out, "w", encoding="utf-8") as f:
        f.write(compact_json(doc, width=200) + "\n")
    print(f"{args.out}: {len(variants)} variants at {len(THETAS)} thetas; dL/dq {dl_dq}; nan edge {nan_edge}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
