"""A synthetic OpenSim model of many path points, for the import-speed bench (issue 22: imports that scale).

    python tools/osim_scale_model.py OUT.osim [--muscles 100] [--points 10]

Four bodies on a chain of pin joints from ground; each muscle a Thelen2003Muscle whose path has
`points` PathPoints spread over the four bodies. MuscleRig's own fixture (no third-party data).
"""

from __future__ import annotations

import argparse


def model_text(muscles: int = 100, points: int = 10) -> str:
    bodies = "".join(f"<Body name='b{i}'><mass>1</mass></Body>" for i in range(4))
    joints = []
    for i in range(4):
        parent = "/ground" if i == 0 else f"/bodyset/b{i - 1}"
        joints.append(
            f"<PinJoint name='j{i}'><socket_parent_frame>p{i}</socket_parent_frame>"
            f"<socket_child_frame>c{i}</socket_child_frame><coordinates><Coordinate name='q{i}'>"
            f"<default_value>0.1</default_value><range>-1 1</range></Coordinate></coordinates><frames>"
            f"<PhysicalOffsetFrame name='p{i}'><socket_parent>{parent}</socket_parent>"
            f"<translation>0 {-0.3 if i else 1.0} 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>"
            f"<PhysicalOffsetFrame name='c{i}'><socket_parent>/bodyset/b{i}</socket_parent>"
            f"<translation>0 0 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame></frames></PinJoint>")
    forces = []
    for m in range(muscles):
        pts = "".join(
            f"<PathPoint name='m{m}p{k}'><socket_parent_frame>/bodyset/b{min(3, k * 4 // points)}</socket_parent_frame>"
            f"<location>{0.02 + 0.0003 * m:.4f} {-0.03 * (k % 3):.3f} {0.01 * (m % 5):.3f}</location></PathPoint>"
            for k in range(points))
        forces.append(
            f"<Thelen2003Muscle name='m{m}'><GeometryPath name='path'><PathPointSet><objects>{pts}</objects>"
            f"</PathPointSet></GeometryPath><max_isometric_force>300</max_isometric_force>"
            f"<optimal_fiber_length>0.1</optimal_fiber_length><tendon_slack_length>0.1</tendon_slack_length>"
            f"<pennation_angle_at_optimal>0</pennation_angle_at_optimal></Thelen2003Muscle>")
    return ("<?xml version=\"1.0\" encoding=\"UTF-8\" ?>\n<OpenSimDocument Version=\"40000\"><Model name=\"many_points\">"
            f"<BodySet><objects>{bodies}</objects></BodySet><JointSet><objects>{''.join(joints)}</objects></JointSet>"
            f"<ForceSet><objects>{''.join(forces)}</objects></ForceSet></Model></OpenSimDocument>\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out")
    ap.add_argument("--muscles", type=int, default=100)
    ap.add_argument("--points", type=int, default=10)
    a = ap.parse_args(argv)
    with open(a.out, "w", encoding="utf-8") as f:
        f.write(model_text(a.muscles, a.points))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
