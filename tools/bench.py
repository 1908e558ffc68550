"""`make bench`: speed measurements, compared as ratios within one run."""

from __future__ import annotations

import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def bench_forward_kinematics(repeats: int = 20000) -> float:
    import musclerig_native as native
    t = native.read_template(os.path.join(ROOT, "samples", "newton.tpl"))
    sk = native.build_skeleton(t, native.read_joint_limits(os.path.join(ROOT, "samples", "newton.jts")))
    st = sk.state()
    st.q[:] = 0.1
    t0 = time.perf_counter()
    for _ in range(repeats):
        sk.forward(st)
    return (time.perf_counter() - t0) / repeats


def main() -> int:
    fk = bench_forward_kinematics()
    print(f"skeleton forward kinematics (35 joints, 75 DOFs): {fk * 1e6:.2f} us per pose (incl. Python call)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
