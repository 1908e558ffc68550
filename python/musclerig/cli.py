"""The `musclerig` command-line tool over the native core."""

from __future__ import annotations

import argparse
import json
import sys

import musclerig_native as native

from . import __version__
from .muscles import (INTEGRATORS, VOLUME_MODES, describe_line, line_ends, load_mesh, load_mms_muscle,
                      parse_attachment, parse_point, simulate)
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
    pose = _poses(args.pose)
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
    """Reads a .tpl, .jts or .mms and writes it back in canonical form (a format check and round trip)."""
    path = args.input
    if path.endswith(".jts"):
        text = native.read_joint_limits(path).to_text()
    elif path.endswith(".mms"):
        text = native.read_mms(path).to_text()
    else:
        text = native.read_template(path).to_text()
    if args.output and args.output != "-":
        with open(args.output, "w", encoding="utf-8") as f:
            f.write(text)
    else:
        sys.stdout.write(text)
    return 0


def _point_arg(text: str):
    try:
        return parse_point(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _cmd_resample(args) -> int:
    vertices, faces = load_mesh(args.mesh)
    origin, insertion = line_ends(vertices, faces, args.origin, args.insertion)
    grid = native.resample(vertices, faces, args.slices, args.points, origin, insertion, args.rotation, args.mesh)
    native.write_obj(args.output, grid.nodes, grid.faces)
    if args.json:
        json.dump({"nodes": grid.node_count, "slices": grid.slices, "points": grid.points,
                   "origin": grid.origin.reshape(3).tolist(), "insertion": grid.insertion.reshape(3).tolist(),
                   "output": args.output}, sys.stdout)
        sys.stdout.write("\n")
    else:
        print(f"{args.output}: {grid.node_count} nodes ({grid.slices} slices x {grid.points} points + 2)")
    return 0


def _cmd_simulate(args) -> int:
    loaded = load_mms_muscle(args.mms, args.origin, args.insertion,
                             integrator=INTEGRATORS.get(args.integrator), volume=VOLUME_MODES.get(args.volume),
                             activation=args.activation)
    result = simulate(loaded, strain=args.strain, frames=args.frames, fps=args.fps, out_dir=args.out)
    if args.json:
        json.dump(result, sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        last = result["frames"][-1]
        print(f"{args.mms}: {result['particles']} particles, {len(result['frames'])} frames, "
              f"{'stable' if result['stable'] else 'UNSTABLE (' + str(result['instabilities']) + ' resets)'}")
        print(f"  last frame: length {last['length_ratio']:.3f}, volume {last['volume_ratio']:.3f}, "
              f"mid area {last['mid_area_ratio']:.3f}, max radius {last['max_radius_ratio']:.3f}")
    return 0


def _cmd_line(args) -> int:
    loaded = load_skeleton(args.template, args.jts)
    sk = loaded.skeleton
    state, clamped = pose_state(sk, _poses(args.pose), clamp=not args.no_clamp)
    line = native.ActionLine()
    line.name = args.name
    try:
        for text in args.point:
            frame, local = parse_attachment(text, sk)
            line.add_point(frame, local)
        wraps = []
        for text in args.wrap or []:
            kind, joint, centre, radius, *axis = text.split(":")
            frame = sk.joint_index(joint)
            if frame < 0:
                raise ValueError(f"wrap surface: '{joint}' is not a joint of this skeleton")
            wraps.append(native.WrapSurface(kind, frame, parse_point(centre), float(radius),
                                            parse_point(axis[0]) if axis else [0, 0, 1]))
        line.wraps = wraps
    except ValueError as e:
        raise native.ValidationError(str(e)) from None
    line.tendon_origin, line.tendon_insertion = args.tendons
    data = describe_line(line, sk, state, args.dof or [])
    data["clamped"] = clamped
    if args.json:
        json.dump(data, sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        segs = ", ".join(f"{s:.2f}" for s in data["segment_lengths"])
        print(f"{line.name}: length {data['length']:.3f} mm (segments {segs})")
        for name, arm in data["moment_arms"].items():
            print(f"  moment arm about {name}: {arm:.3f} mm/rad")
    return 0


def _tendons(text: str):
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not ORIGIN,INSERTION (mm)") from None
    return a, b


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="musclerig", description="MuscleRig native core tools")
    p.add_argument("--version", action="version", version=f"musclerig {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    sk = sub.add_parser("skeleton", help="build a BODY skeleton from a .tpl template, pose it, print it")
    sk.add_argument("template", help="the .tpl template")
    sk.add_argument("--jts", help="joint limits (default: the template's jointfile beside it)")
    sk.add_argument("--pose", nargs="+", action="extend", type=_pose_item, metavar="DOF=RADIANS",
                    help="DOF values (repeat the flag or list several after it: they accumulate)")
    sk.add_argument("--no-clamp", action="store_true", help="do not clamp the pose into the limits")
    sk.add_argument("--height", type=float, help="total height in mm (normalization)")
    sk.add_argument("--frontal-ratio", type=float)
    sk.add_argument("--high-lateral-scale", type=float)
    sk.add_argument("--low-lateral-scale", type=float)
    sk.add_argument("--spine-ratio", type=float)
    sk.add_argument("--json", action="store_true", help="print JSON")
    sk.set_defaults(func=_cmd_skeleton)

    ln = sub.add_parser("line", help="an action line on a BODY skeleton: length, segments, moment arms")
    ln.add_argument("template", help="the .tpl template")
    ln.add_argument("--jts", help="joint limits (default: the template's jointfile beside it)")
    ln.add_argument("--point", action="append", required=True, metavar="JOINT:x,y,z",
                    help="origin, control points, insertion in order (mm in the joint's frame)")
    ln.add_argument("--wrap", action="append", metavar="KIND:JOINT:cx,cy,cz:RADIUS[:ax,ay,az]",
                    help="a cylinder or sphere the line wraps around")
    ln.add_argument("--tendons", type=_tendons, default=(0.0, 0.0), metavar="ORIGIN,INSERTION")
    ln.add_argument("--pose", nargs="+", action="extend", type=_pose_item, metavar="DOF=RADIANS",
                    help="DOF values (repeat the flag or list several after it: they accumulate)")
    ln.add_argument("--no-clamp", action="store_true")
    ln.add_argument("--dof", action="append", help="report the moment arm about this DOF")
    ln.add_argument("--name", default="line")
    ln.add_argument("--json", action="store_true")
    ln.set_defaults(func=_cmd_line)

    rs = sub.add_parser("resample", help="resample a closed muscle mesh into slices around its action line")
    rs.add_argument("mesh", help=".obj .ply .off .stl or .iv")
    rs.add_argument("--slices", type=int, required=True, help="slices along the line (Y)")
    rs.add_argument("--points", type=int, required=True, help="points per slice (X)")
    rs.add_argument("--origin", type=_point_arg, help="x,y,z (default: the mesh's principal axis)")
    rs.add_argument("--insertion", type=_point_arg, help="x,y,z")
    rs.add_argument("--rotation", type=float, default=0.0, help="radians about the line")
    rs.add_argument("-o", "--output", required=True, help="the grid as OBJ")
    rs.add_argument("--json", action="store_true")
    rs.set_defaults(func=_cmd_resample)

    sm = sub.add_parser("simulate", help="the muscle model simulator: compress or extend a .mms muscle")
    sm.add_argument("mms", help="the .mms parameter file")
    sm.add_argument("--strain", type=float, default=-0.3, help="target length change, -0.3 to 0.3")
    sm.add_argument("--frames", type=int, default=48)
    sm.add_argument("--fps", type=float, default=24.0)
    sm.add_argument("--integrator", choices=sorted(INTEGRATORS), help="override the .mms")
    sm.add_argument("--volume", choices=sorted(VOLUME_MODES), help="override the .mms")
    sm.add_argument("--activation", type=float, help="0..1, override the .mms")
    sm.add_argument("--origin", type=_point_arg, help="x,y,z (default: the mesh's principal axis)")
    sm.add_argument("--insertion", type=_point_arg, help="x,y,z")
    sm.add_argument("--out", help="write the deformed mesh of every frame as OBJ into this folder")
    sm.add_argument("--json", action="store_true")
    sm.set_defaults(func=_cmd_simulate)

    cv = sub.add_parser("convert", help="read a .tpl, .jts or .mms and write it in canonical form")
    cv.add_argument("input")
    cv.add_argument("-o", "--output", help="output file (default: standard output)")
    cv.set_defaults(func=_cmd_convert)
    return p


def _poses(pairs) -> dict:
    """DOF=value pairs as a dict; a DOF given twice with different values is refused."""
    out = {}
    for name, value in pairs or []:
        if name in out and out[name] != value:
            raise native.ValidationError(f"--pose {name} is given twice ({out[name]:g} and {value:g}); give it once")
        out[name] = value
    return out


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except BrokenPipeError:
        # The reader went away (`musclerig ... | head`): stop quietly, as command-line tools do.
        import os
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except (native.MuscleRigError, OSError) as e:
        print(f"musclerig: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
