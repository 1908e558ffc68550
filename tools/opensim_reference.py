"""OpenSim's own figures for gait2392, committed as reference data for MuscleRig's OpenSim importer tests.

Runs with a Python that has the `opensim` package (4.6 from PyPI); `opensim` is NOT a dependency of
MuscleRig, of the add-on or of `make test` -- only of this script (see docs/opensim.md):

    python3.11 -m venv /tmp/osimvenv && /tmp/osimvenv/bin/pip install opensim numpy
    /tmp/osimvenv/bin/python tools/opensim_reference.py [OUT.json]

For ../shared/data/opensim/gait2392_millard2012muscle.osim it writes (default
tests/data/opensim/gait2392_reference.json) the model's coordinates, each muscle's properties, the
ConditionalPathPoint switches, and a list of poses. A pose holds the value of EVERY coordinate in model
units (rad for rotational coordinates, m for translational ones), each body's frame in ground
(origin in mm, rotation matrix row-major) from `Body.getTransformInGround`, and each muscle's length
(`Muscle.getLength`, mm) and moment arms (`Muscle.computeMomentArm`, mm per rad, OpenSim's sign
r = -dL/dq) about the hip, knee and ankle coordinates of both legs. Values are set with
`Coordinate.setValue(state, v, False)` (no assembly; the model has no constraints) and the state is
realized to position. A moment arm is null where the pose lies within SWITCH_MARGIN of a
ConditionalPathPoint switch of that muscle on that coordinate (dL/dq is not defined at the switch).

Poses: the default pose; 5 values (5%, 27.5%, 50%, 72.5%, 95% of the range) of each of hip_flexion,
hip_adduction, knee_angle, ankle_angle (both sides) with the others at default; 4 seeded random poses
within 10%-90% of every unlocked coordinate's range; 6 evenly spread rows of subject01_walk1_ik.mot
(degrees converted to radians for rotational coordinates, translations in m).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from reference_json import compact_json, r6, r9  # noqa: E402

try:
    import opensim as osim
except ImportError:  # pragma: no cover - the tool is run by hand in a private venv
    sys.exit("tools/opensim_reference.py needs the `opensim` package (pip install opensim); "
             "see docs/opensim.md. It is not a MuscleRig dependency.")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DATA = os.path.normpath(os.path.join(ROOT, "..", "shared", "data", "opensim"))
DEFAULT_OUT = os.path.join(ROOT, "tests", "data", "opensim", "gait2392_reference.json")

CREDIT = (
    "Derived from gait2392_millard2012muscle.osim and subject01_walk1_ik.mot of the public "
    "opensim-org/opensim-models repository (commit 20a888b9655e73fb84963d6e03eee3752cf6074b), figures "
    "computed with OpenSim. Credits (from the model file): Delp S.L., Loan J.P., Hoy M.G., Zajac F.E., "
    "Topp E.L., Rosen J.M., Thelen D.G., Anderson F.C., Seth A. 3D, 23 DOF gait model created by "
    "D.G. Thelen (Univ. of Wisconsin-Madison) and Ajay Seth, Frank C. Anderson and Scott L. Delp "
    "(Stanford University); lower extremity joint definitions after Delp et al. (1990); low back joint "
    "and anthropometry after Anderson and Pandy (1999, 2001); planar knee model of Yamaguchi and Zajac "
    "(1989). License (stated in the model file): Creative Commons Attribution 3.0 (CC BY 3.0): free to "
    "distribute, remix and build upon, even commercially, with credit to the original authors."
)

MOMENT_ARM_COORDS = [f"{c}_{s}" for s in ("r", "l")
                     for c in ("hip_flexion", "hip_adduction", "hip_rotation", "knee_angle", "ankle_angle")]
SWEEP_COORDS = [f"{c}_{s}" for s in ("r", "l")
                for c in ("hip_flexion", "hip_adduction", "knee_angle", "ankle_angle")]
SWEEP_FRACTIONS = [0.05, 0.275, 0.5, 0.725, 0.95]
N_COMBINED = 4
COMBINED_SEED = 2392
N_WALK = 6
SWITCH_MARGIN = 0.01      # rad: moment arms about a coordinate this close to a conditional switch -> null
WARN_MARGIN = 1e-3        # rad: poses this close to a switch are reported (lengths there are still fine)
FD_STEP = 1e-6            # rad: central difference used only to cross-check computeMomentArm
MOTION_TYPES = {1: "rotational", 2: "translational", 3: "coupled"}


def read_mot(path: str):
    """(column names, rows, in_degrees) of an OpenSim .mot/.sto storage file."""
    with open(path, encoding="utf-8") as f:
        lines = f.read().splitlines()
    in_degrees = False
    for i, line in enumerate(lines):
        key, _, val = line.partition("=")
        if key.strip().lower() == "indegrees":
            in_degrees = val.strip().lower() == "yes"
        if line.strip().lower() == "endheader":
            break
    else:
        raise ValueError(f"{path}: no endheader line")
    names = lines[i + 1].split()
    rows = [[float(v) for v in ln.split()] for ln in lines[i + 2:] if ln.strip()]
    return names, rows, in_degrees


class Reference:
    def __init__(self, model_path: str):
        self.model = osim.Model(model_path)
        self.state = self.model.initSystem()
        if self.model.getConstraintSet().getSize():
            raise SystemExit("model has constraints: setting coordinates without assembly would be wrong")
        cs = self.model.getCoordinateSet()
        self.coords = [cs.get(i) for i in range(cs.getSize())]
        self.coord = {c.getName(): c for c in self.coords}
        ms = self.model.getMuscles()
        self.muscles = [ms.get(i) for i in range(ms.getSize())]
        bs = self.model.getBodySet()
        self.bodies = [bs.get(i) for i in range(bs.getSize())]
        self.default = {c.getName(): c.getValue(self.state) for c in self.coords}
        # ConditionalPathPoint switches: muscle -> coordinate -> [lo, hi, ...]
        self.switches: dict[str, dict[str, list[float]]] = {}
        self.conditional = []
        for m in self.muscles:
            pps = m.getGeometryPath().getPathPointSet()
            for j in range(pps.getSize()):
                cp = osim.ConditionalPathPoint.safeDownCast(pps.get(j))
                if cp is None:
                    continue
                cname = cp.getCoordinate().getName()
                lo, hi = cp.get_range(0), cp.get_range(1)
                self.conditional.append({"muscle": m.getName(), "point": cp.getName(), "coordinate": cname,
                                         "range": [lo, hi]})
                self.switches.setdefault(m.getName(), {}).setdefault(cname, []).extend([lo, hi])

    def set_pose(self, values: dict[str, float]) -> dict[str, float]:
        for c in self.coords:
            c.setValue(self.state, values[c.getName()], False)
        self.model.realizePosition(self.state)
        return {c.getName(): c.getValue(self.state) for c in self.coords}

    def lengths(self) -> list[float]:
        return [m.getLength(self.state) for m in self.muscles]

    def near_switch(self, muscle: str, coord: str, value: float, margin: float) -> bool:
        return any(abs(value - b) < margin for b in self.switches.get(muscle, {}).get(coord, []))

    def pose(self, name: str, values: dict[str, float], stats: dict, **extra) -> dict:
        values = {k: r9(v) for k, v in values.items()}
        used = self.set_pose(values)
        for k in values:
            if used[k] != values[k]:
                print(f"warning: pose {name}: {k} set to {values[k]} reads back {used[k]}", file=sys.stderr)
        bodies = {}
        for b in self.bodies:
            t = b.getTransformInGround(self.state)
            bodies[b.getName()] = {
                "origin_mm": [r6(1000.0 * t.p().get(i)) for i in range(3)],
                "rotation": [[r9(t.R().get(i, j)) for j in range(3)] for i in range(3)],
            }
        lengths = self.lengths()
        arms = [{} for _ in self.muscles]
        for k, m in enumerate(self.muscles):
            for cname in MOMENT_ARM_COORDS:
                if self.near_switch(m.getName(), cname, used[cname], SWITCH_MARGIN):
                    arms[k][cname] = None
                    stats["null"] += 1
                else:
                    arms[k][cname] = 1000.0 * m.computeMomentArm(self.state, self.coord[cname])
                if self.near_switch(m.getName(), cname, used[cname], WARN_MARGIN):
                    print(f"note: pose {name}: {m.getName()} within {WARN_MARGIN} rad of a switch of {cname}")
        # cross-check against a central difference of OpenSim's own lengths (not stored)
        for cname in MOMENT_ARM_COORDS:
            c = self.coord[cname]
            q0 = used[cname]
            c.setValue(self.state, q0 + FD_STEP, False)
            self.model.realizePosition(self.state)
            lp = self.lengths()
            c.setValue(self.state, q0 - FD_STEP, False)
            self.model.realizePosition(self.state)
            lm = self.lengths()
            c.setValue(self.state, q0, False)
            for k in range(len(self.muscles)):
                r = arms[k][cname]
                if r is not None:
                    fd = -1000.0 * (lp[k] - lm[k]) / (2 * FD_STEP)
                    stats["fd_max_mm"] = max(stats["fd_max_mm"], abs(fd - r))
        self.model.realizePosition(self.state)
        muscles = {m.getName(): {"length_mm": r6(1000.0 * lengths[k]),
                                 "moment_arms_mm": {c: (None if r is None else r6(r)) for c, r in arms[k].items()}}
                   for k, m in enumerate(self.muscles)}
        stats["poses"] += 1
        return {"name": name, **extra, "values": used, "bodies": bodies, "muscles": muscles}


def build(model_path: str, motion_path: str) -> tuple[dict, dict]:
    ref = Reference(model_path)
    stats = {"poses": 0, "null": 0, "fd_max_mm": 0.0}
    coords = []
    for c in ref.coords:
        mt = MOTION_TYPES.get(int(c.getMotionType()), str(c.getMotionType()))
        coords.append({"name": c.getName(), "default": c.getDefaultValue(),
                       "unit": "m" if mt == "translational" else "rad",
                       "range": [c.getRangeMin(), c.getRangeMax()], "motion_type": mt,
                       "locked": bool(c.getDefaultLocked()), "clamped": bool(c.getDefaultClamped()),
                       "joint": c.getJoint().getName()})
    props = {}
    for m in ref.muscles:
        pps = m.getGeometryPath().getPathPointSet()
        points = []
        for j in range(pps.getSize()):
            p = pps.get(j)
            points.append([p.getName(), p.getConcreteClassName(), p.getParentFrame().getName()])
        props[m.getName()] = {
            "class": m.getConcreteClassName(),
            "max_isometric_force": m.getMaxIsometricForce(),
            "optimal_fiber_length_mm": r6(1000.0 * m.getOptimalFiberLength()),
            "tendon_slack_length_mm": r6(1000.0 * m.getTendonSlackLength()),
            "pennation_angle_at_optimal": m.getPennationAngleAtOptimalFiberLength(),
            "path_points": points,
        }

    poses = [ref.pose("default", dict(ref.default), stats, kind="default")]
    for cname in SWEEP_COORDS:
        c = ref.coord[cname]
        lo, hi = c.getRangeMin(), c.getRangeMax()
        for f in SWEEP_FRACTIONS:
            vals = dict(ref.default)
            vals[cname] = lo + f * (hi - lo)
            poses.append(ref.pose(f"{cname}@{f:g}", vals, stats, kind="sweep", coordinate=cname, fraction=f))
    rng = np.random.default_rng(COMBINED_SEED)
    for i in range(N_COMBINED):
        vals = dict(ref.default)
        for c in ref.coords:
            if not c.getDefaultLocked():
                lo, hi = c.getRangeMin(), c.getRangeMax()
                vals[c.getName()] = lo + (hi - lo) * rng.uniform(0.1, 0.9)
        poses.append(ref.pose(f"combined{i}", vals, stats, kind="combined", seed=COMBINED_SEED))
    names, rows, in_degrees = read_mot(motion_path)
    col = {n: k for k, n in enumerate(names)}
    unknown = [n for n in names if n != "time" and n not in ref.coord]
    if unknown:
        print(f"note: motion columns that are not coordinates (ignored): {unknown}")
    for r in sorted({int(round(x)) for x in np.linspace(0, len(rows) - 1, N_WALK)}):
        vals = dict(ref.default)
        for cname, c in ref.coord.items():
            if cname in col:
                v = rows[r][col[cname]]
                if in_degrees and int(c.getMotionType()) == 1:
                    v = math.radians(v)
                vals[cname] = v
        poses.append(ref.pose(f"walk_row{r}", vals, stats, kind="motion", row=r, time=rows[r][col["time"]]))

    out = {
        "credit": CREDIT,
        "model": os.path.basename(model_path),
        "motion": os.path.basename(motion_path),
        "generator": "tools/opensim_reference.py",
        "opensim_version": osim.GetVersion(),
        "units": {"length": "mm", "angle": "rad", "moment_arm": "mm per rad (r = -dL/dq)",
                  "coordinate_values": "model units: rad for rotational coordinates, m for translational",
                  "force": "N"},
        "notes": [
            "Pose values are set with Coordinate.setValue(state, v, False) and the state realized to "
            "position; no assembly (the model has no constraints). 'values' are the values read back.",
            "Body frames: Body.getTransformInGround; origin_mm in ground, rotation row-major (columns are the "
            "body axes in ground).",
            "Lengths: Muscle.getLength (the geometry path length); moment arms: "
            "Muscle.computeMomentArm(state, coordinate) x 1000.",
            f"A moment arm is null where the pose value of that coordinate is within {SWITCH_MARGIN} rad of a "
            "switch (range bound) of one of that muscle's ConditionalPathPoints on that coordinate.",
            "Motion poses: rotational coordinates converted from degrees (inDegrees=yes), translations in m.",
            "OpenSim treats a ConditionalPathPoint as active when lo - 1e-5 <= q <= hi + 1e-5 (observed, and so "
            "in ConditionalPathPoint::isActive); a muscle's length may jump by millimetres at a switch.",
        ],
        "moment_arm_coordinates": MOMENT_ARM_COORDS,
        "coordinates": coords,
        "muscle_properties": props,
        "conditional_boundaries": ref.conditional,
        "poses": poses,
    }
    return out, stats


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", nargs="?", default=DEFAULT_OUT)
    ap.add_argument("--model", default=os.path.join(DATA, "gait2392_millard2012muscle.osim"))
    ap.add_argument("--motion", default=os.path.join(DATA, "subject01_walk1_ik.mot"))
    args = ap.parse_args(argv)
    t0 = time.time()
    osim.Logger.setLevelString("warn")
    out, stats = build(args.model, args.motion)
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w", encoding="utf-8") as f:
        f.write(compact_json(out) + "\n")
    size = os.path.getsize(args.out)
    print(f"wrote {args.out}: {size / 1e6:.2f} MB, {len(out['coordinates'])} coordinates, "
          f"{len(out['muscle_properties'])} muscles, {len(out['poses'][0]['bodies'])} bodies, "
          f"{stats['poses']} poses, {len(out['conditional_boundaries'])} conditional points, "
          f"{stats['null']} null moment arms; computeMomentArm vs central difference of getLength: "
          f"max {stats['fd_max_mm']:.2e} mm; {time.time() - t0:.1f} s")
    if size > 5e6:
        print("warning: larger than 5 MB; reduce N_COMBINED / N_WALK", file=sys.stderr)


if __name__ == "__main__":
    main()
