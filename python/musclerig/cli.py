"""The `musclerig` command-line tool over the native core."""

from __future__ import annotations

import argparse
import json
import sys

import musclerig_native as native

from . import __version__
from .skeleton import describe, load_skeleton, pose_state


def _pose_item(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected DOF=RADIANS, got '{text}'")
    try:
        return name, float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{value}' in '{text}' is not a number") from None


def _cmd_skeleton(args) -> int:
    loaded = load_skeleton(args.template, args.jts, total_height=args.height, frontal_ratio=args.frontal_ratio,
                           high_lateral_scale=args.high_lateral_scale, low_lateral_scale=args.low_lateral_scale,
                           spine_ratio=args.spine_ratio)
    pose = dict(args.pose or [])
    state, clamped = pose_state(loaded.skeleton, pose, clamp=not args.no_clamp)
    data = describe(loaded.skeleton, state)
    data["clamped"] = clamped
    if args.json:
        json.dump(data, sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        print(f"{data['template']}: {data['counts']['joints']} joints, {data['counts']['dofs']} DOFs "
              f"({data['counts']['all_joints']} joints, {data['counts']['all_dofs']} DOFs in all)")
        for j in data["joints"]:
            x, y, z = j["position"]
            print(f"  {j['name']:16s} {x:10.3f} {y:10.3f} {z:10.3f}  {' '.join(j['dofs'])}")
        for s in data["sites"]:
            x, y, z = s["position"]
            print(f"  site {s['name']:11s} {x:10.3f} {y:10.3f} {z:10.3f}")
        if clamped:
            print("clamped to limits: " + ", ".join(clamped))
    return 0


def _cmd_convert(args) -> int:
    """Reads a .tpl or .jts and writes it back in canonical form (a format check and round trip)."""
    path = args.input
    if path.endswith(".jts"):
        text = native.read_joint_limits(path).to_text()
    else:
        text = native.read_template(path).to_text()
    if args.output and args.output != "-":
        with open(args.output, "w", encoding="utf-8") as f:
            f.write(text)
    else:
        sys.stdout.write(text)
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="musclerig", description="MuscleRig native core tools")
    p.add_argument("--version", action="version", version=f"musclerig {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    sk = sub.add_parser("skeleton", help="build a BODY skeleton from a .tpl template, pose it, print it")
    sk.add_argument("template", help="the .tpl template")
    sk.add_argument("--jts", help="joint limits (default: the template's jointfile beside it)")
    sk.add_argument("--pose", nargs="+", type=_pose_item, metavar="DOF=RADIANS", help="DOF values")
    sk.add_argument("--no-clamp", action="store_true", help="do not clamp the pose into the limits")
    sk.add_argument("--height", type=float, help="total height in mm (normalization)")
    sk.add_argument("--frontal-ratio", type=float)
    sk.add_argument("--high-lateral-scale", type=float)
    sk.add_argument("--low-lateral-scale", type=float)
    sk.add_argument("--spine-ratio", type=float)
    sk.add_argument("--json", action="store_true", help="print JSON")
    sk.set_defaults(func=_cmd_skeleton)

    cv = sub.add_parser("convert", help="read a .tpl or .jts and write it in canonical form")
    cv.add_argument("input")
    cv.add_argument("-o", "--output", help="output file (default: standard output)")
    cv.set_defaults(func=_cmd_convert)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (native.MuscleRigError, OSError) as e:
        print(f"musclerig: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
