"""The `musclerig` command-line tool over the native core."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys

import musclerig_native as native

from . import __version__
from .model import ModelFileError
from .osim import OsimError
from .muscles import (INTEGRATORS, VOLUME_MODES, describe_line, line_ends, load_mesh, load_mms_muscle,
                      parse_attachment, parse_point, simulate)
from .skeleton import describe, load_skeleton, pose_state


def _pose_item(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got '{text}'")
    try:
        v = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{value}' in '{text}' is not a number") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"'{value}' in '{text}' is not a finite number")
    return name, v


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
                             activation=args.activation, settings=dict(args.set or []))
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


def _cmd_skin(args) -> int:
    """A model file's skin at a pose, without Blender: its skeleton, primitives (or the default
    body), bone meshes and skin settings; muscles are not simulated here."""
    import os
    import numpy as np
    from . import body, model, skin
    if not (np.isfinite(args.scale) and args.scale > 0):
        raise native.ValidationError(f"--scale {args.scale:g}: must be a positive number")
    m = model.load_model(args.model)
    sk = m.loaded.skeleton
    spec = m.spec
    warnings = list(m.warnings)
    pose = _poses(args.pose)
    for name in pose:
        if sk.dof_index(name) < 0:
            raise native.ValidationError(f"--pose {name}: unknown DOF '{name}' (the DOFs of "
                                         f"{os.path.basename(m.loaded.template_path)}, e.g. r_elbow_flexion; "
                                         f"`musclerig skeleton TEMPLATE --json` lists them)")
    state, clamped = pose_state(sk, pose, clamp=not args.no_clamp)
    params = model.skin_params(spec.skin)
    params.validate(f"{args.model}: skin")
    if spec.primitives:
        prims = skin.model_primitives(sk, state, spec.primitives)
        angles = skin.primitive_angles(sk, state, spec.primitives)
    else:
        prims, angles = None, None
    rigid = []
    if spec.bones and not args.no_bones:
        rigid, bone_warnings = skin.model_bones(sk, state, spec.bones, m.base)
        warnings += bone_warnings
    s = skin.skin_at_rest(sk, prims, params, name=os.path.splitext(os.path.basename(args.model))[0], rigid=rigid)
    vertices = skin.evaluate(s, sk, state, angles)
    faces = np.asarray(s.layout.faces)
    skin.write_obj(args.out, vertices, faces, scale=args.scale)
    tubes = s.layout.tube_names
    misses = [{"piece": tubes[t], "contour": row, "rays": rays} for t, row, rays in s.misses]
    missed = sum(x["rays"] for x in misses)
    n_prims = len(spec.primitives) if spec.primitives else len(body.DEFAULT_PRIMITIVES)
    data = {"model": args.model, "output": args.out, "scale": args.scale, "vertices": int(s.vertex_count),
            "faces": int(len(faces)), "missed_rays": missed, "misses": misses, "miss_report": s.miss_report(),
            "primitives": n_prims, "default_body": not spec.primitives, "bones": len(rigid),
            "muscles": len(spec.muscles), "muscles_simulated": False, "pose": pose, "clamped": clamped,
            "settings": model.skin_settings(params), "warnings": warnings}
    if args.json:
        json.dump(data, sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        source = "the default body's" if not spec.primitives else "the model's"
        print(f"{args.out}: {data['vertices']} vertices, {data['faces']} faces, {missed} rays missed "
              f"({n_prims} primitives ({source}), {len(rigid)} bones; {len(spec.muscles)} muscles not simulated)")
        if data["miss_report"]:
            print(f"  missed: {data['miss_report']}")
        if clamped:
            print("  clamped to limits: " + ", ".join(clamped))
        for w in warnings:
            print(f"  warning: {w}")
    return 0


def _tendons(text: str):
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not ORIGIN,INSERTION (mm)") from None
    return a, b


def _cmd_osim(args) -> int:
    from . import osim
    model = osim.read_model(args.model)
    pose = _poses(args.pose)
    for flag, names in (("--pose", list(pose)), ("--moment-arms", args.moment_arms)):
        for c in names:
            coord = model.coordinates.get(c)
            if coord is not None and coord.coupled:
                driver = next(k for k in model.couplers if k.dependent == c)
                raise OsimError(f"{flag} {c}: a coupler ('{driver.name}') drives it from "
                                f"'{driver.independent[0]}'; give that coordinate instead")
            if coord is not None and coord.locked:
                raise OsimError(f"{flag} {c}: the model locks it (at {coord.default:g}); unlock it in the model to "
                                "move it")
            if flag == "--moment-arms" and coord is None:
                raise OsimError(f"--moment-arms {c}: {args.model} has no coordinate '{c}'")
    values = osim.resolve(model, pose)
    paths = osim.Paths(model)
    lengths = 1000.0 * paths.lengths(values)
    arms = {c: 1000.0 * paths.moment_arms(c, values) for c in args.moment_arms}
    muscles = [{"name": name, "length": float(lengths[i]), "moment_arms": {c: float(arms[c][i]) for c in arms}}
               for i, name in enumerate(paths.names)]
    out = {"model": model.name,
           "coordinates": [{"name": c.name, "value": values[c.name], "range": list(c.range), "motion": c.motion_type}
                           for c in model.coordinates.values()],
           "muscles": muscles, "unsupported": model.unsupported,
           "markers": [{"name": mk.name, "body": mk.body, "location_mm": [1000.0 * float(x) for x in mk.location]}
                       for mk in model.markers]}
    for folder in args.geometry:
        if not os.path.isdir(folder):
            raise OsimError(f"--geometry {folder}: no such folder; give a folder that holds the model's mesh files")
    geometry = osim.geometry_files(model, args.geometry)
    out["geometry"] = geometry
    if args.json:
        json.dump(out, sys.stdout, indent=1)
        print()
    else:
        print(f"{model.name}: {len(model.bodies) - 1} bodies, {len(model.coordinates)} coordinates, "
              f"{len(muscles)} muscles, {len(model.markers)} markers (lengths in mm"
              f"{', moment arms in mm' if args.moment_arms else ''})")
        for e in muscles:
            arms = "".join(f"  {c} {v:+8.2f}" for c, v in e["moment_arms"].items())
            print(f"  {e['name']:20s} {e['length']:8.2f}{arms}")
        for u in model.unsupported:
            print(f"  not supported: {u}")
        missing = [g for g in geometry if not g["found"]]
        if geometry:
            print(f"  bone meshes: {len(geometry) - len(missing)} of {len(geometry)} found")
        for g in missing:
            print(f"  mesh of body '{g['body']}': {g['file']}: {g['problem']}")
    return 0


def _cmd_bake(args) -> int:
    """Always ends, with 0, 1 or 2 (blender.bake_file), whatever happens: an unexpected error is
    printed on stderr and exits 1; a farm job never hangs."""
    code = 1
    try:
        from . import blender
        code = blender.bake_file(args.blend, args.frames, args.objects, args.export or "", args.out, args.pack,
                                 log=lambda line: print(line, flush=True),
                                 error=lambda line: print(line, file=sys.stderr, flush=True), save=not args.no_save)
    except BaseException:  # noqa: BLE001 - the job must end: say what went wrong, exit 1
        import traceback
        print("musclerig bake: error: unexpected failure (please report it):", file=sys.stderr)
        traceback.print_exc()
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except Exception:  # noqa: BLE001 - a closed or full stream must not stop the exit
                pass
        os._exit(code)  # the bpy module can hang at interpreter exit; everything is written and flushed


def _cmd_render(args) -> int:
    """Renders a .blend's frames with the bpy module and MuscleRig; always ends, with 0, 1 or 2
    (blender.render_file): an unexpected error is printed on stderr and exits 1. It leaves as any
    bpy script does (the add-on unregisters itself at exit), with no os._exit."""
    try:
        from . import blender
        return blender.render_file(args.blend, args.frames, args.out, log=lambda line: print(line, flush=True),
                                   error=lambda line: print(line, file=sys.stderr, flush=True), bakes=args.bakes)
    except Exception:  # noqa: BLE001 - say what went wrong, exit 1
        import traceback
        print("musclerig render: error: unexpected failure (please report it):", file=sys.stderr)
        traceback.print_exc()
        return 1


def _cmd_farm(args) -> int:
    """Writes a shot's farm job; 0, 1 or 2 (farm_blend.farm_file), an unexpected error printed on
    stderr with exit 1."""
    try:
        from . import farm_blend
        return farm_blend.farm_file(args.blend, args.engine, args.chunk, args.out, args.root, args.frames, args.bakes,
                                    args.renders, log=lambda line: print(line, flush=True),
                                    error=lambda line: print(line, file=sys.stderr, flush=True))
    except Exception:  # noqa: BLE001 - say what went wrong, exit 1
        import traceback
        print("musclerig farm: error: unexpected failure (please report it):", file=sys.stderr)
        traceback.print_exc()
        return 1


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
    sm.add_argument("--set", action="append", type=_setting, metavar="NAME=VALUE",
                    help="override a parameter of the .mms by its name (e.g. curvature_h=5; see docs/muscles.md)")
    sm.add_argument("--out", help="write the deformed mesh of every frame as OBJ into this folder")
    sm.add_argument("--json", action="store_true")
    sm.set_defaults(func=_cmd_simulate)

    sn = sub.add_parser(
        "skin", help="a .M model's skin at a pose, as OBJ (muscles are not simulated)",
        description="Builds the skin of a .M model file at a pose without Blender: the model's skeleton "
                    "(its template beside the file, else the bundled newton.tpl), its volume primitives (the "
                    "default body's when it has none), its bone meshes and its skin settings. Muscles are not "
                    "simulated: the skin goes over the primitives and bones only.")
    sn.add_argument("model", help="the .M model file")
    sn.add_argument("--pose", nargs="+", action="extend", type=_pose_item, metavar="DOF=RADIANS",
                    help="DOF values, radians (mm for slides); repeat the flag or list several: they accumulate")
    sn.add_argument("--no-clamp", action="store_true", help="do not clamp the pose into the limits")
    sn.add_argument("--out", "-o", default="skin.obj", help="the skin as OBJ (default: skin.obj)")
    sn.add_argument("--scale", type=float, default=1.0,
                    help="multiply the OBJ's coordinates (mm) by this, e.g. 0.001 for metres")
    sn.add_argument("--no-bones", action="store_true", help="leave the model's bone meshes out of the skin")
    sn.add_argument("--json", action="store_true", help="print JSON: counts, misses, settings, warnings")
    sn.set_defaults(func=_cmd_skin)

    os_ = sub.add_parser(
        "osim", help="an OpenSim model: coordinates, muscle lengths and moment arms at a pose",
        description="Reads an OpenSim .osim model with MuscleRig's own reader (no opensim package) and prints "
                    "its coordinates and each muscle's path length (mm) at a pose, with moment arms "
                    "r = -dL/dq (mm per radian, or mm per metre for translations) about the coordinates asked.")
    os_.add_argument("model", help="the .osim file")
    os_.add_argument("--pose", action="append", default=[], type=_pose_item, metavar="COORD=VALUE",
                     help="a coordinate's value in the model's units (radians, metres); repeat for more")
    os_.add_argument("--moment-arms", nargs="*", default=[], metavar="COORD", help="coordinates to take moment "
                     "arms about")
    os_.add_argument("--geometry", action="append", default=[], metavar="DIR",
                     help="a folder to look in for the bodies' mesh files after the model's folder and its Geometry "
                          "folder (OpenSim's geometry search path); repeat for more. Reports each mesh found or missing")
    os_.add_argument("--json", action="store_true", help="print JSON")
    os_.set_defaults(func=_cmd_osim)

    bk = sub.add_parser(
        "bake", help="bake a .blend shot's muscles in the bpy module (for CI and farms)",
        description="Opens SHOT.blend with the bpy module, bakes its muscles (all, or --objects) over the scene's "
                    "frame range (or --frames), saves the .blend (the previous version is kept as SHOT.blend1) and "
                    "optionally exports the baked objects as an Alembic or USD cache. Bake files go to each "
                    "muscle's bake folder (next to the .blend by default) unless --out. Exits 1 naming each muscle "
                    "that failed (nothing is written for it; the others are baked), 2 on bad input.")
    bk.add_argument("blend", metavar="SHOT.blend")
    bk.add_argument("--frames", default="", metavar="A-B", help="the frame range (default: the scene's)")
    bk.add_argument("--objects", nargs="+", action="extend", default=[], metavar="NAME",
                    help="the muscles to bake (default: all); repeat the flag or list several: they accumulate "
                         "(--objects=NAME for a name that starts with '-')")
    bk.add_argument("--export", choices=("abc", "usd"), help="also write SHOT.abc or SHOT.usd")
    bk.add_argument("--out", default="", metavar="DIR", help="write the bake files and the cache here "
                    "(the .blend records the folder, relative to itself)")
    bk.add_argument("--pack", action="store_true", help="pack the bakes into the .blend (a one-file shot)")
    bk.add_argument("--no-save", action="store_true", help="leave the .blend as it is (farm bake tasks: each writes "
                    "only its muscles' bake files; `musclerig render --bakes DIR` finds them)")
    bk.set_defaults(func=_cmd_bake)

    rn = sub.add_parser(
        "render", help="render a .blend shot's frames in the bpy module, with MuscleRig (for CI and farms)",
        description="Opens SHOT.blend with the bpy module and MuscleRig loaded and renders its frames (the scene's "
                    "range, or --frames) with the scene's engine and settings, as `blender -b SHOT.blend -a` does: "
                    "baked muscles read their bake, quasi-static ones are solved on each frame. Frames go to the "
                    "scene's output path, or to DIR/SHOT_NNNN.png (the scene's file format) with --out. The .blend "
                    "is not saved. Exits 1 when a frame is not written or a muscle stopped on an error (named), "
                    "2 on bad input; errors go to stderr.")
    rn.add_argument("blend", metavar="SHOT.blend")
    rn.add_argument("--frames", default="", metavar="A-B", help="the frames, A-B or one frame N (default: the "
                    "scene's range)")
    rn.add_argument("--out", default="", metavar="DIR", help="write the frames here as SHOT_NNNN.<ext> (default: "
                    "the scene's output path)")
    rn.add_argument("--bakes", default="", metavar="DIR", help="the muscles' bakes are the files in DIR (what "
                    "`musclerig bake --out DIR --no-save` wrote; farm render tasks)")
    rn.set_defaults(func=_cmd_render)

    fm = sub.add_parser(
        "farm", help="write a farm job for a .blend shot: Open Job Description (Deadline Cloud) or Flamenco",
        description="Opens SHOT.blend with the bpy module and writes a job for it into --out: one bake task per "
                    "dynamic muscle (muscles in contact together), in parallel, none for quasi-static ones; render "
                    "tasks of --chunk frames, each depending on the bakes. Paths in the job are relative to the "
                    "shot root (--root, default the .blend's folder), which the farm maps. openjd: a job template "
                    "in a Deadline Cloud job bundle (template.json, parameter_values.json, asset_references.json); "
                    "flamenco: the job type musclerig_shot.js for the Manager's scripts/ folder and job.json to "
                    "submit. Exits 2 on bad input.")
    fm.add_argument("blend", metavar="SHOT.blend")
    fm.add_argument("--engine", required=True, choices=("openjd", "flamenco"), help="the job's format")
    fm.add_argument("--chunk", type=int, default=10, metavar="N", help="frames per render task (default 10)")
    fm.add_argument("--out", default="", metavar="DIR", help="write the job's files here, and nowhere else "
                    "(default: SHOT_ENGINE beside the .blend)")
    fm.add_argument("--root", default="", metavar="DIR", help="the shot root the job's paths are relative to "
                    "(default: the .blend's folder)")
    fm.add_argument("--frames", default="", metavar="A-B", help="the frames to render (default: the scene's)")
    fm.add_argument("--bakes", default="", metavar="REL", help="the bake folder, relative to the root (default: "
                    "musclerig_cache beside the .blend)")
    fm.add_argument("--renders", default="", metavar="REL", help="the folder the frames go to, relative to the "
                    "root (default: frames beside the .blend)")
    fm.set_defaults(func=_cmd_farm)

    cv = sub.add_parser("convert", help="read a .tpl, .jts or .mms and write it in canonical form")
    cv.add_argument("input")
    cv.add_argument("-o", "--output", help="output file (default: standard output)")
    cv.set_defaults(func=_cmd_convert)
    return p


def _setting(text: str) -> tuple[str, str]:
    name, sep, value = text.partition("=")
    if not sep or not name.strip() or not value.strip():
        raise argparse.ArgumentTypeError(f"'{text}': give NAME=VALUE, e.g. curvature_h=5")
    return name.strip(), value.strip()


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
    except (native.MuscleRigError, OSError, ModelFileError, OsimError) as e:
        print(f"musclerig: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
