"""A states file (.sto) for gait2392 written by OpenSim itself, for MuscleRig's muscle-states import tests.

Runs with a Python that has the `opensim` package (4.6 from PyPI); `opensim` is NOT a dependency of
MuscleRig, of the add-on or of `make test` -- only of this script (see docs/opensim.md):

    /tmp/osimvenv/bin/python tools/opensim_states.py [OUT.sto]
        (default tests/data/opensim/gait2392_walk_states.sto)

What it holds: ROWS states at RATE Hz from the walk's first row (subject01_walk1_ik.mot): every
coordinate's value and speed from the walk (interpolated linearly in time, degrees turned to radians,
speeds by central differences), every muscle's activation, and each muscle's fibre length as OpenSim
computes it from that state (Model.equilibrateMuscles). The activations are a smooth pattern set in
the state by this script (each muscle 0.05 + 0.6 (0.5 + 0.5 sin(2 pi t / 0.6 + phase)), its phase from
its index), not the result of a simulation: the file tests that what OpenSim writes as states is read
and shown exactly, column by column. OpenSim's StatesTrajectory.exportToTable and STOFileAdapter write
the file, with OpenSim's own column names (/jointset/J/Q/value, /forceset/M/activation, ...).

Credit for the model and the motion: see tools/opensim_reference.py (CC BY 3.0).
"""

from __future__ import annotations

import argparse
import math
import os
import sys

import numpy as np

try:
    import opensim as osim
except ImportError:  # pragma: no cover - the tool is run by hand in a private venv
    sys.exit("tools/opensim_states.py needs the `opensim` package (pip install opensim); see docs/opensim.md. "
             "It is not a MuscleRig dependency.")

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from opensim_reference import DATA, read_mot  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_OUT = os.path.join(ROOT, "tests", "data", "opensim", "gait2392_walk_states.sto")
RATE = 30.0     # Hz: not the scene's 24 fps, so the import must interpolate between rows
ROWS = 19       # 0.6 s


def activation(k: int, t: float) -> float:
    return 0.05 + 0.6 * (0.5 + 0.5 * math.sin(2 * math.pi * t / 0.6 + 0.37 * k))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", nargs="?", default=DEFAULT_OUT)
    args = ap.parse_args(argv)
    osim.Logger.setLevelString("warn")
    model = osim.Model(os.path.join(DATA, "gait2392_millard2012muscle.osim"))
    state = model.initSystem()
    names, rows, in_degrees = read_mot(os.path.join(DATA, "subject01_walk1_ik.mot"))
    table = np.array(rows, dtype=np.float64)
    cs = model.getCoordinateSet()
    muscles = [model.getMuscles().get(i) for i in range(model.getMuscles().getSize())]
    t0 = table[0, 0]
    times = t0 + np.arange(ROWS) / RATE
    h = 1e-3

    def q_at(name, t):
        c = cs.get(name)
        v = float(np.interp(t, table[:, 0], table[:, names.index(name)]))
        return math.radians(v) if in_degrees and int(c.getMotionType()) != 2 else v

    trajectory = osim.StatesTrajectory()
    for t in times:
        state.setTime(float(t))
        for i in range(cs.getSize()):
            c = cs.get(i)
            if c.getName() in names:
                c.setValue(state, q_at(c.getName(), t), False)
                c.setSpeedValue(state, (q_at(c.getName(), t + h) - q_at(c.getName(), t - h)) / (2 * h))
        model.assemble(state)
        for k, m in enumerate(muscles):
            m.setActivation(state, activation(k, float(t - t0)))
        model.equilibrateMuscles(state)
        model.realizeVelocity(state)
        trajectory.append(state)
    out = trajectory.exportToTable(model)
    out.addTableMetaDataString("inDegrees", "no")
    osim.STOFileAdapter.write(out, args.out)
    print(f"{args.out}: {ROWS} rows at {RATE:g} Hz, {out.getNumColumns()} columns, "
          f"{os.path.getsize(args.out) / 1e3:.1f} KB")


if __name__ == "__main__":
    main()
