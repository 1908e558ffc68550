"""`make bench`: speed of the native core, measured in one run and compared with the targets.

Particle-steps per second = particles x integration steps / wall time. The full-body load is 105
muscles of about 200 particles, stepped together on all cores, 10 substeps per frame.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

import musclerig_native as native  # noqa: E402

RK4_PER_CORE_TARGET = 30e6        # particle-steps per second per core
FULL_BODY_FRAME_TARGET_MS = 8.0   # 10 RK4 substeps of the whole body
SKIN_FRAME_TARGET_MS = 10.0       # the full-body skin regenerated at the default resolution
BOUND_MESH_TARGET_MS = 5.0        # a 50k-vertex character mesh's displacement
CONTACT_RATIO_TARGET = 2.0        # the full body's muscle stage with contact / without (issue 19)


def _muscle(slices: int, points: int, integrator, time_step: float, substeps: int = 0,
            mode=native.SolveMode.DYNAMIC) -> native.Muscle:
    V, F = native.ellipsoid(20, 18, 60, 24, 32)
    grid = native.resample(V, F, slices, points, [0, 0, -60], [0, 0, 60])
    p = native.thesis_params()  # the thesis's model, with its rings held (below)
    p.slices, p.points = slices, points
    p.elasticity_h, p.curvature_h = 1.0, 1.0
    p.time_step, p.substeps, p.integrator = time_step, substeps, integrator
    p.mode = mode
    if mode == native.SolveMode.QUASI_STATIC:
        p.shape_stiffness = 50.0  # the add-on's default
    return native.Muscle(grid, p, "bench")


def single_muscle(integrator, steps: int, repeats: int = 5) -> float:
    """One 82-particle muscle (8 points x 10 slices + 2), moving: particle-steps per second, the
    best of `repeats` runs of a fresh muscle (the fastest run is the least disturbed by whatever
    else the machine is doing)."""
    best = 0.0
    for _ in range(repeats):
        m = _muscle(10, 8, integrator, 0.004)
        m.set_belly([0, 0, -55], [0, 0, 55])
        t = time.perf_counter()
        m.integrate(steps * 0.004, steps)
        best = max(best, steps * m.node_count / (time.perf_counter() - t))
    return best


def full_body(integrator, frames: int = 30, passes: int = 3, mode=native.SolveMode.DYNAMIC) -> dict:
    """105 muscles stepped together: the median frame time of the least disturbed of `passes`."""
    system = native.MuscleSystem(0)
    muscles = [_muscle(16, 12, integrator, 1 / 240, substeps=10, mode=mode) for _ in range(105)]
    for m in muscles:
        system.add(m)
    median = float("inf")
    for _ in range(passes):
        times = []
        for f in range(frames):
            d = 3.0 * np.sin(0.4 * f)
            for m in muscles:
                m.set_belly([0, 0, -60 + d], [0, 0, 60 - d])
            t = time.perf_counter()
            system.step(1 / 24)
            times.append(time.perf_counter() - t)
        median = min(median, statistics.median(times[3:]))
    return {"muscles": len(muscles), "particles": system.total_particles, "threads": system.threads,
            "frame_ms": 1000 * median, "particle_steps_per_s": system.total_particles * 10 / median}


# The limb links the skin bench's muscles lie along: (joint, child joint, skin group).
SKIN_LINKS = [(f"{s}_{a}", f"{s}_{b}", f"{side}_{g}") for s, side in (("r", "right"), ("l", "left"))
              for a, b, g in (("shoulder", "elbow", "upper_arm"), ("elbow", "wrist", "lower_arm"),
                              ("hip", "knee", "upper_leg"), ("knee", "ankle", "lower_leg"))] + \
    [("vl1", "vt4", "lower_torso"), ("vt4", "vc7", "upper_torso")]


def skin_full_body(frames: int = 24, muscles: int = 105) -> dict:
    """The BODY skeleton's skin at the default settings over the default body's primitives and
    `muscles` deforming surfaces (ellipsoids of a muscle grid's size, 16 x 12, along the limbs,
    breathing every frame) while the elbows and knees bend: the median frame time."""
    from musclerig import skeleton as loader
    from musclerig import skin as skin_mod
    sk = loader.load_skeleton(os.path.join(ROOT, "samples", "newton.tpl")).skeleton
    skin = skin_mod.skin_at_rest(sk, name="bench")
    rest = sk.state()
    sk.forward(rest)
    names = list(sk.joint_names)
    O0 = np.array(rest.joint_origin)
    V, F = native.ellipsoid(14, 12, 60, 16, 12)
    V = np.asarray(V, dtype=np.float64)
    placed = []
    for k in range(muscles):
        j, c, g = SKIN_LINKS[k % len(SKIN_LINKS)]
        a, b = O0[names.index(j)], O0[names.index(c)]
        length = np.linalg.norm(b - a)
        angle = 2 * np.pi * (k // len(SKIN_LINKS)) / 11
        offset = np.array([np.cos(angle), np.sin(angle), 0.0]) * 18
        local = V * [1, 1, 0.35 * length / 60] + [0, 0, 0] + offset
        skin.add_deforming_source(f"m{k}", [g], np.zeros_like(local), np.asarray(F))
        placed.append((names.index(j), names.index(c), local))
    skin.validate(len(names))
    times = []
    for f in range(frames + 3):
        state = sk.state()
        bend = 1.2 * (1 - np.cos(0.5 * f))
        for dof in ("r_elbow_flexion", "l_elbow_flexion"):
            sk.set_dof(state, dof, bend)
        for dof in ("r_knee_flexion", "l_knee_flexion"):
            sk.set_dof(state, dof, -bend)
        sk.forward(state)
        O, R = skin_mod.joint_frames(sk, state)
        breathe = 1 + 0.1 * np.sin(0.7 * f)
        deforming = []
        for j, c, local in placed:
            axis = O[c] - O[j]
            z = axis / np.linalg.norm(axis)
            x = np.cross(z, R[j][:, 1])
            x /= np.linalg.norm(x)
            M = np.column_stack([x, np.cross(z, x), z])
            deforming.append((local * [breathe, breathe, 1] + [0, 0, 0.5 * np.linalg.norm(axis)]) @ M.T + O[j])
        t = time.perf_counter()
        skin.evaluate(O, R, None, deforming)
        times.append(time.perf_counter() - t)
    return {"frame_ms": 1000 * statistics.median(times[3:]), "vertices": skin.vertices.shape[0],
            "muscle_triangles": muscles * len(F), "rays": int(np.asarray(skin.samples).shape[0])}


def bound_mesh(vertices: int = 50_000, muscles: int = 105, frames: int = 30, mode: int = 0, fat: float = 0.0,
               passes: int = 3) -> dict:
    """A character mesh of `vertices` bound to `muscles` muscles (16 x 12 grids side by side, each
    under a patch of the mesh 8 mm above it): the median time of a frame's displacement, the least
    disturbed of `passes`. Mode 0 the radial push, 1 Ride (every vertex skinned to 2 of 8 bones
    that move every frame, nearest points on the surfaces now, the relax over 4 edges a vertex);
    fat > 0: Ride with the fat layer, every frame stepped from the one before."""
    system = native.MuscleSystem(0)
    handles, nodes, centres = [], [], []
    for k in range(muscles):
        m = _muscle(16, 12, native.Integrator.RK4, 1 / 240, substeps=1)
        x0 = 150.0 * (k % 15)
        y0 = 150.0 * (k // 15)
        m.set_belly([x0, y0, -55], [x0, y0, 55])
        handles.append(system.add(m))
        nodes.append(np.asarray(m.positions(), dtype=np.float64))
        centres.append(np.array([x0, y0, 0.0]))
    per = vertices // muscles
    V, N = [], []
    for k in range(muscles):
        x0, y0 = 150.0 * (k % 15), 150.0 * (k // 15)
        th = np.linspace(0, 2 * np.pi, per, endpoint=False)
        z = np.linspace(-50, 50, per)
        np.random.default_rng(k).shuffle(z)
        n = np.column_stack([np.cos(th), np.sin(th), np.zeros(per)])
        V.append(np.column_stack([x0 + 28 * n[:, 0], y0 + 28 * n[:, 1], z]))
        N.append(n)
    V, N = np.vstack(V), np.vstack(N)
    p = native.BulgeParams()
    p.mode = mode
    i = np.arange(len(V) - 7)
    edges = np.column_stack([np.r_[i, i], np.r_[i + 1, i + 7]]).astype(np.int32)
    p.fat = fat
    nb = 8
    first = (np.arange(len(V)) * 7) % nb
    rig = dict(skin_start=np.arange(0, 2 * len(V) + 1, 2, dtype=np.int32),
               skin_bone=np.column_stack([first, (first + 3) % nb]).ravel().astype(np.int32),
               skin_weight=np.tile([0.7, 0.3], len(V)).astype(np.float64),
               bind_bones=np.tile(np.eye(4)[:3].ravel(), (nb, 1)))
    b = native.BulgeBinding("bench", V, N, system, handles, nodes, p, V / 1000, N, np.full(len(V), 0.001),
                            edges=edges, **rig)
    out = np.empty((len(V), 3), dtype=np.float32)
    best = None
    for _ in range(passes):
        times = []
        b.clear_fat()
        for f in range(frames + 3):
            s = 1 + 0.1 * np.sin(0.5 * f)
            # each muscle swells about its own axis (scaled about the origin, the bellies far from it
            # would fly off their skin, which Ride then searches for in vain)
            local = [(X - c) * [s, s, 1] + c for X, c in zip(nodes, centres)]
            bones = np.tile(np.eye(4)[:3].ravel(), (nb, 1))
            bones[:, 3] = 2.0 * np.sin(0.3 * f)  # the bones sway 2 mm: the mesh and its fat move
            t = time.perf_counter()
            b.evaluate_nodes(local, bones, frame=f + 1 if fat > 0 else None, start=1)
            b.write(out)
            times.append(time.perf_counter() - t)
        ms = 1000 * statistics.median(times[3:])
        best = ms if best is None else min(best, ms)
    return {"frame_ms": best, "vertices": len(V), "anchored": b.anchored_count, "fat_vertices": b.fat_vertex_count,
            "fat_decision": b.fat_decision}


def opensim_paths(repeats: int = 200):
    """gait2392 (../shared, skipped when absent): the native evaluation of its 12 body frames and 92
    path lengths, and of one coordinate's 92 moment arms (microseconds, best of repeats)."""
    path = os.path.join(os.path.dirname(ROOT), "shared", "data", "opensim", "gait2392_millard2012muscle.osim")
    if not os.path.exists(path):
        return None
    from musclerig import osim
    model = osim.read_model(path)
    nm = osim.native_model(model)
    v = osim.values_vector(model, osim.resolve(model, {"knee_angle_r": -1.0, "hip_flexion_r": 0.5}))
    knee = list(model.coordinates).index("knee_angle_r")
    out = {}
    for name, fn in (("lengths", lambda: nm.lengths(v)), ("moment_arms", lambda: native.osim_moment_arms(nm, v, knee))):
        best = float("inf")
        for _ in range(repeats):
            t = time.perf_counter()
            fn()
            best = min(best, time.perf_counter() - t)
        out[name] = 1e6 * best
    return out


def scaling(sizes=(1_000, 10_000, 100_000, 1_000_000), substeps: int = 10) -> list[tuple[int, float]]:
    """Many 194-particle muscles stepped together (10 RK4 substeps a frame, all threads), for each
    total particle count: nanoseconds per particle-step, the best of three frames. Flat is good."""
    V, F = native.ellipsoid(20, 18, 60, 24, 32)
    grid = native.resample(V, F, 16, 12, [0, 0, -60], [0, 0, 60])
    p = native.thesis_params()
    p.slices, p.points = 16, 12
    p.elasticity_h, p.curvature_h = 1.0, 1.0
    p.time_step, p.substeps = 1 / 240, substeps
    rows = []
    for n in sizes:
        count = max(1, round(n / grid.node_count))
        system = native.MuscleSystem(0)
        muscles = [native.Muscle(grid, p, f"m{k}") for k in range(count)]
        for m in muscles:
            system.add(m)
        best = float("inf")
        for f in range(4):
            d = 3.0 * np.sin(0.4 * f)
            for m in muscles:
                m.set_belly([0, 0, -60 + d], [0, 0, 60 - d])
            t = time.perf_counter()
            system.step(1 / 24)
            if f:  # the first frame warms the caches
                best = min(best, time.perf_counter() - t)
        particles = system.total_particles
        rows.append((particles, 1e9 * best / (particles * substeps)))
        del muscles, system
    return rows


def kernel_builds() -> dict:
    """The 82-particle RK4 rate of each kernel build this CPU runs (each in its own process, since
    the build is chosen once per process)."""
    rates = {}
    for isa in ("generic", "avx2", "avx512"):
        env = dict(os.environ, MUSCLERIG_SIMD=isa)
        code = ("import sys, musclerig_native as n; sys.path.insert(0, %r); import bench; "
                "print(n.simd_kernels(), bench.single_muscle(n.Integrator.RK4, 20000))" % os.path.dirname(__file__))
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
        got, rate = out.stdout.split()
        if got == isa:  # else this CPU does not run that build
            rates[isa] = float(rate)
    return rates


def _driven_muscle(system, V, F, name: str, slices: int, points: int, thickness: float):
    """A quasi-static driven muscle from a closed mesh (mm), its line along the mesh's longest axis
    on the one bone of armature 0; returns (handle, the line's two ends)."""
    V = np.asarray(V, dtype=np.float64)
    c = V.mean(axis=0)
    axis = np.linalg.svd(V - c, full_matrices=False)[2][0]
    s = (V - c) @ axis
    a, b = c + axis * (s.min() + 1e-3 * np.ptp(s)), c + axis * (s.max() - 1e-3 * np.ptp(s))
    grid = native.resample(V, F, slices, points, a, b)
    p = native.MuscleParams()
    p.slices, p.points = slices, points
    p.contact_thickness = thickness
    line = native.ActionLine()
    line.add_point(0, a)
    line.add_point(0, b)
    drive = native.MuscleDrive(name, [line], 0, 1.0, 0)
    h = system.add_driven(native.Muscle(grid, p, name), drive, native.bind_surface(grid, V), 1)
    return h, a, b


def _still_rig():
    rig = native.RigPose()
    rig.add_armature("rig", np.eye(4), np.eye(4, dtype=np.float32).reshape(16), 1.0)
    return rig


def _frames(system, handles, ends, frames: int, key) -> list[float]:
    """Frame times (ms) of quasi-static frames whose lines shorten and lengthen by a few mm."""
    rig = _still_rig()
    world = np.tile(np.eye(4), (len(handles), 1, 1))
    times = []
    for f in range(1, frames + 1):
        d = 0.03 * np.sin(0.5 * f)
        att = np.concatenate([np.concatenate([a + d * (b - a), b - d * (b - a), np.eye(3).ravel()]) for a, b in ends])
        t = time.perf_counter()
        out = system.evaluate(f, 0.0, 1 / 24, rig, handles, np.zeros(len(handles)), world, 1.0,
                              [None] * len(handles), att)
        times.append(1000 * (time.perf_counter() - t))
        errors = [o[1] for o in out if o[1]]
        if errors:
            raise RuntimeError(errors[0])
        key(f)
    return times


def contact_full_body(frames: int = 8) -> dict:
    """The full body's 105 parts (samples/body/meshes, at their rest places, 10 points x 8 slices,
    quasi-static, contact thickness 1 mm), each neighbour of the parts whose rest boxes come within
    5 mm: the median muscle-stage frame without and with muscle-against-muscle contact."""
    folder = os.path.join(ROOT, "samples", "body", "meshes")
    meshes = [(n[:-4], *native.read_mesh(os.path.join(folder, n))) for n in sorted(os.listdir(folder)) if n.endswith(".obj")]
    out = {}
    for label, contact in (("without", False), ("with", True)):
        system = native.MuscleSystem(0)
        handles, ends, boxes = [], [], []
        for name, V, F in meshes:
            h, a, b = _driven_muscle(system, V, F, name, 8, 10, 1.0)
            handles.append(h)
            ends.append((a, b))
            boxes.append((np.asarray(V).min(axis=0) - 5, np.asarray(V).max(axis=0) + 5))
        pairs = 0
        if contact:
            for i, (lo, hi) in enumerate(boxes):
                near = [handles[j] for j, (lo2, hi2) in enumerate(boxes)
                        if j != i and np.all(lo <= hi2) and np.all(lo2 <= hi)]
                pairs += len(near)
                system.set_muscle_neighbours(handles[i], near)
        stats = {"pairs": 0, "passes": 0}
        if contact:  # overlaps at rest, kept as the rest offset (measured once, before the frames)
            rest = [p for h in handles for p in system.rest_overlaps(h)]
            stats["rest_pairs"] = len(rest) // 2
            stats["rest_depth"] = max([p[1] for p in rest] or [0.0])

        def key(f):
            if f == frames:
                stats["pairs"] = sum(len(system.contact_pairs(h)) for h in handles) // 2
                stats["passes"] = max(system.contact_passes(h) for h in handles)
                stats["depth"] = max([p[1] for h in handles for p in system.contact_pairs(h)] or [0.0])

        times = _frames(system, handles, ends, frames, key)
        out[label] = {"frame_ms": statistics.median(times[2:]), "neighbour_pairs": pairs // 2, **stats}
    out["muscles"] = len(meshes)
    out["threads"] = native.MuscleSystem(0).threads
    return out


def contact_collider_sizes(sizes=(1_000, 10_000, 100_000), frames: int = 6) -> list[dict]:
    """One quasi-static 482-node muscle (20 points x 24 slices) pressed by a rigid ellipsoid of about
    `size` triangles into its side: the median frame with and without the collider."""
    rows = []
    V, F = native.ellipsoid(20, 18, 60, 24, 32)
    for size in sizes:
        segments = max(8, int(round(np.sqrt(size / 2))))
        rings = max(4, size // (2 * segments))
        CV, CF = native.ellipsoid(15, 15, 40, rings, segments)
        CV = np.asarray(CV, dtype=np.float64) + [30, 0, 0]
        res = {}
        for label, with_collider in (("without", False), ("with", True)):
            system = native.MuscleSystem(1)
            h, a, b = _driven_muscle(system, V, F, "m", 24, 20, 1.0)
            if with_collider:
                cid = system.add_collider(native.RigidCollider(CV, np.asarray(CF), "ellipsoid"))
                system.set_muscle_colliders(h, [cid])
            res[label] = statistics.median(_frames(system, [h], [(a, b)], frames, lambda f: None)[1:])
            res["nodes"] = system.muscle(h).node_count
        rows.append({"triangles": len(CF), **res})
    return rows


def bound_lines(results: dict) -> None:
    """The bound-mesh lines: Push, Ride and Ride with the fat layer in one run, as ratios."""
    r = bound_mesh()
    results["bound_mesh"] = r
    print(f"  bound character mesh ({r['vertices']} vertices, {r['anchored']} within reach of a muscle): "
          f"{r['frame_ms']:8.2f} ms per frame (displacement and the shape key's buffer)")
    ride = bound_mesh(mode=1)
    results["bound_mesh_ride"] = ride
    ratio = ride["frame_ms"] / r["frame_ms"]
    print(f"  bound character mesh, Ride (the same mesh, skinned to 2 of 8 moving bones, nearest points on the "
          f"surfaces now, 4 relax passes): {ride['frame_ms']:8.2f} ms per frame, {ratio:.1f}x the push "
          f"(target <= 2x: {'met' if ratio <= 2 else 'NOT met'})")
    fat = bound_mesh(mode=1, fat=1.0)
    results["bound_mesh_fat"] = fat
    extra = fat["frame_ms"] - ride["frame_ms"]
    qs, dyn = results["full_body_quasi_static"]["frame_ms"], results["full_body_rk4"]["frame_ms"]
    print(f"  bound character mesh, Ride with the fat layer ({fat['fat_vertices']} fat vertices, each frame "
          f"stepped from the one before; the last: {fat['fat_decision']}): {fat['frame_ms']:8.2f} ms per frame; the fat layer "
          f"{extra:.2f} ms, {extra / qs:.2f}x the 105 muscles' quasi-static solve ({qs:.2f} ms), {extra / dyn:.2f}x "
          f"their RK4 solve ({dyn:.2f} ms) (target <= 1x the solve: {'met' if extra <= min(qs, dyn) else 'NOT met'})")


def main() -> int:
    cores = os.cpu_count() or 1
    results = {}
    print("MuscleRig native benchmark (one run; compare numbers within it)")
    if "--bound" in sys.argv:  # only the muscle solves and the bound-mesh lines (tools/bench.py --bound)
        for key, integ, mode in (("full_body_rk4", native.Integrator.RK4, native.SolveMode.DYNAMIC),
                                 ("full_body_quasi_static", native.Integrator.IMPLICIT, native.SolveMode.QUASI_STATIC)):
            results[key] = full_body(integ, 30, 3, mode)
            print(f"  full body, {key[10:]}: {results[key]['frame_ms']:8.2f} ms per frame")
        bound_lines(results)
        return 0
    builds = kernel_builds()
    base = builds["generic"]
    print(f"  RK4 grid kernels in use: {native.simd_kernels()}; 82-particle muscle by build: " +
          ", ".join(f"{k} {v / 1e6:.2f} M ({v / base:.1f}x)" for k, v in builds.items()))
    for name, integ, steps in (("rk4", native.Integrator.RK4, 20000), ("implicit", native.Integrator.IMPLICIT, 2000)):
        rate = single_muscle(integ, steps)
        results[f"single_{name}"] = rate
        print(f"  82-particle muscle, {name:8s}: {rate / 1e6:7.2f} M particle-steps/s")
    for name, integ, frames, passes in (("rk4", native.Integrator.RK4, 30, 3),
                                        ("implicit", native.Integrator.IMPLICIT, 6, 1)):
        r = full_body(integ, frames, passes)
        results[f"full_body_{name}"] = r
        print(f"  full body ({r['muscles']} muscles, {r['particles']} particles, {r['threads']} threads), {name:8s}: "
              f"{r['frame_ms']:8.2f} ms per frame of 10 substeps, {r['particle_steps_per_s'] / 1e6:6.2f} M particle-steps/s")
    r = full_body(native.Integrator.IMPLICIT, 30, 3, native.SolveMode.QUASI_STATIC)
    results["full_body_quasi_static"] = r
    print(f"  full body ({r['muscles']} muscles, {r['particles']} particles, {r['threads']} threads), quasi-static: "
          f"{r['frame_ms']:8.2f} ms per frame (each muscle's equilibrium on its line, solved from its rest shape)")
    r = contact_full_body()
    results["contact_full_body"] = r
    w, c = r["without"], r["with"]
    print(f"  contact, full body ({r['muscles']} parts of samples/body, 82 particles each, quasi-static, {r['threads']} "
          f"threads, {c['neighbour_pairs']} neighbour pairs): muscle stage {w['frame_ms']:.2f} ms without, "
          f"{c['frame_ms']:.2f} ms with muscle-against-muscle contact ({c['frame_ms'] / w['frame_ms']:.1f}x; target <= 2x: "
          f"{'met' if c['frame_ms'] <= 2 * w['frame_ms'] else 'NOT met'}); {c['pairs']} pairs touching, up to "
          f"{c['passes']} passes, deepest node {c['depth']:.2f} mm beyond the rest overlap ({c['rest_pairs']} pairs overlap "
          f"at rest, up to {c['rest_depth']:.1f} mm, kept as the rest offset); no bone meshes in samples/body (not timed "
          f"against bones)")
    rows = contact_collider_sizes()
    results["contact_colliders"] = rows
    for row in rows:
        print(f"  contact, one {row['nodes']}-node quasi-static muscle against a rigid collider of {row['triangles']} "
              f"triangles: {row['with']:.2f} ms per frame ({row['without']:.2f} ms without; {row['with'] / row['without']:.1f}x)")
    r = skin_full_body()
    results["skin"] = r
    print(f"  skin (BODY, default settings, {r['vertices']} vertices, {r['rays']} contour rays, "
          f"{r['muscle_triangles']} muscle triangles): {r['frame_ms']:8.2f} ms per frame")
    bound_lines(results)
    r = opensim_paths()
    if r is None:
        print("  OpenSim gait2392: skipped (the OpenSim test data is not beside the checkout)")
    else:
        results["opensim"] = r
        print(f"  OpenSim gait2392, native: 12 body frames and 92 path lengths {r['lengths']:.1f} us; "
              f"92 moment arms about the knee {r['moment_arms']:.1f} us")
    for particles, ns in scaling():
        print(f"  scaling: {particles} particles: {ns:.2f} ns per particle-step")
    ratio = results["single_rk4"] / results["single_implicit"]
    print(f"  RK4 / implicit (82 particles): {ratio:.1f}x")
    per_core = results["single_rk4"]
    print(f"  target: RK4 >= {RK4_PER_CORE_TARGET / 1e6:.0f} M particle-steps/s per core: "
          f"{'met' if per_core >= RK4_PER_CORE_TARGET else 'NOT met'} ({per_core / 1e6:.2f} M)")
    fb = results["full_body_rk4"]["frame_ms"]
    print(f"  target: full-body RK4 frame <= {FULL_BODY_FRAME_TARGET_MS:.0f} ms on {cores} cores: "
          f"{'met' if fb <= FULL_BODY_FRAME_TARGET_MS else 'NOT met'} ({fb:.2f} ms)")
    w, c = results["contact_full_body"]["without"], results["contact_full_body"]["with"]
    print(f"  target: full-body muscle stage with muscle-against-muscle contact <= {CONTACT_RATIO_TARGET:.0f}x without "
          f"(same run): {'met' if c['frame_ms'] <= CONTACT_RATIO_TARGET * w['frame_ms'] else 'NOT met'} "
          f"({c['frame_ms'] / w['frame_ms']:.1f}x); against the 73 bone meshes: not measured (samples/body has none)")
    for label, key, target in (("skin frame", "skin", SKIN_FRAME_TARGET_MS),
                               ("50k-vertex bound mesh", "bound_mesh", BOUND_MESH_TARGET_MS)):
        ms = results[key]["frame_ms"]
        print(f"  target: {label} <= {target:.0f} ms on {cores} cores: {'met' if ms <= target else 'NOT met'} "
              f"({ms:.2f} ms)")
    thesis = 82 * 16  # 82 points at 16 frames per second, at least one step per frame (SGI Impact, 1998)
    print(f"  the thesis's simulator: >= {thesis} particle-steps/s; RK4 here: {per_core / thesis:,.0f}x that")
    if "--json" in sys.argv:
        print(json.dumps(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
