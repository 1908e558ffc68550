"""Measures how far gait2392's bones reach into its bellies (issue 19): imports the model with its
bone meshes (and the bellies' bone contact at the given thickness, mm), keys the walk, and at every
STEP-th frame lists the belly/bone pairs with a bone vertex more than 1 mm inside the belly (winding
number over 0.5 and signed distance below -1 mm), the deepest, and the frame time.

    .venv/bin/python tools/osim_bellies_bones.py [--contact 1.0] [--step 5] [--diagnose] [--vertices-only] [--model M.osim] [--motion M.mot]

The test is tests/osim/test_osim_in_blender.py::test_bellies_are_built_and_solved_against_the_bones;
docs/opensim.md ("Shapes from physiology, clear of the bones") has the figures.
"""

import argparse
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path[:0] = [ROOT, os.path.join(ROOT, "tests")]

import bpy  # noqa: E402
import numpy as np  # noqa: E402

DATA = os.path.join(os.path.dirname(ROOT), "shared", "data", "opensim")


def world_mm(o) -> np.ndarray:
    M = np.array(o.matrix_world, dtype=np.float64)
    co = np.empty(3 * len(o.data.vertices), dtype=np.float32)
    o.data.vertices.foreach_get("co", co)
    return co.reshape(-1, 3).astype(np.float64) @ M[:3, :3].T * 1000.0 + M[:3, 3] * 1000.0


def inside(muscles, bones, tolerance_mm=1.0, diagnose=False) -> dict:
    """{(belly, bone): (deepest mm, how many[, deepest in the grid])} of the bone vertices more than tolerance inside.
    With `diagnose`, each value also has the deepest of those vertices inside the belly's grid (its
    shown nodes' surface: "between nodes" when that is about 0, the belly's solved shape itself
    otherwise)."""
    import musclerig_native as N
    from addon.muscle import runtime
    B = {b.name: world_mm(b) for b in bones}
    out = {}
    for m in muscles:
        V = world_mm(m)
        c = N.RigidCollider(V, runtime.mesh_triangles(m.data), m.name)
        lo, hi = V.min(0), V.max(0)
        grid = None
        for name, P in B.items():
            near = np.ascontiguousarray(P[np.all((P > lo) & (P < hi), axis=1)])
            if not len(near):
                continue
            _, _, d = c.closest_points(near)
            ins = (c.winding_numbers(near) > 0.5) & (d < -tolerance_mm)
            if ins.any():
                out[(m.name, name)] = (float(-d[ins].min()), int(ins.sum()))
                if diagnose:
                    if grid is None:
                        rt = runtime.RUNTIME[m.name]
                        grid = N.RigidCollider(np.ascontiguousarray(rt.shown_nodes), rt.grid.faces, m.name + " grid")
                    _, _, dg = grid.closest_points(np.ascontiguousarray(near[ins]))
                    out[(m.name, name)] += (float(max(0.0, -dg.min())),)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--contact", type=float, default=1.0, help="the bellies' contact thickness with the bones, mm")
    ap.add_argument("--step", type=int, default=5, help="measure every STEP-th frame of the walk")
    ap.add_argument("--model", default=os.path.join(DATA, "gait2392_millard2012muscle.osim"))
    ap.add_argument("--motion", default=os.path.join(DATA, "subject01_walk1_ik.mot"))
    ap.add_argument("--vertices-only", action="store_true",
                    help="contact as before the reverse case: the bones' own vertices not kept out of the bellies")
    ap.add_argument("--diagnose", action="store_true",
                    help="list each frame's pairs: deepest in the mesh, deepest in the grid's surface, how many")
    args = ap.parse_args()
    import addon
    addon.register()
    if args.vertices_only:  # the meshes bound without their faces: no collider_points pass
        import musclerig_native as N
        bind = N.bind_surface
        N.bind_surface = lambda grid, vertices, faces=None, name="muscle": bind(grid, vertices)
    from addon.io import osim_import
    notes = []
    t0 = time.perf_counter()
    arm, warnings = osim_import.import_model(bpy.context, args.model, contact_thickness=args.contact,
                                             belly_notes=notes)
    print(f"import {time.perf_counter() - t0:.1f} s; {len(warnings)} warnings; belly notes:")
    for n in notes:
        print("  ", n)
    scene = bpy.context.scene
    muscles = [o for o in scene.objects if o.type == "MESH" and o.musclerig_muscle.enabled]
    bones = [o for o in scene.objects if o.type == "MESH" and o.musclerig_collider.enabled]
    rest = inside(muscles, bones, 0.0)
    print(f"default pose: {len(rest)} pairs with a bone vertex inside a belly", sorted(rest.items())[:10])
    osim_import.import_motion(bpy.context, arm, args.motion)
    times, seen, worst = [], set(), (0.0, None, None)
    for f in range(scene.frame_start, scene.frame_end + 1, args.step):
        t = time.perf_counter()
        scene.frame_set(f)
        dt = time.perf_counter() - t
        if f > scene.frame_start:
            times.append(dt)
        bad = inside(muscles, bones, diagnose=args.diagnose)
        seen |= set(bad)
        for k, (depth, *_) in bad.items():
            if depth > worst[0]:
                worst = (depth, k, f)
        print(f"frame {f}: {1000 * dt:.0f} ms; {len(bad)} pairs", flush=True)
        if args.diagnose:
            for (belly, bone), v in sorted(bad.items(), key=lambda kv: -kv[1][0]):
                print(f"    {belly:14s} {bone:14s} {v[0]:5.1f} mm in the mesh, {v[2]:5.1f} mm in the grid, "
                      f"{v[1]} vertices")
    print(f"over the walk: {len(seen)} pairs; the deepest {worst[0]:.1f} mm {worst[1]} at frame {worst[2]}; "
          f"frame_set median {1000 * np.median(times):.0f} ms")


if __name__ == "__main__":
    main()
