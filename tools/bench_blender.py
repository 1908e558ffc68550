"""`make bench`, Blender part: the frame handler on a full-body scene, and Blender's Soft Body on
the same meshes, measured in one run (run in background Blender through bpy).

105 ellipsoid muscles of 194 particles (16 slices x 12 points + 2) on bone pairs of the BODY
skeleton, whose limbs and spine are animated; every frame is a simulation step.
"""

from __future__ import annotations

import os
import statistics
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "tools"))

HANDLER_TARGET_MS = 8.0     # the handler's share of a frame
OSIM_IMPORT_CEILING_S = 30.0  # gait2392 with meshes and 92 muscles: beyond this the import is broken, not slow
FRAME_SET_TARGET_MS = 14.0  # the whole frame_set, Blender's own evaluation included
ANIMATED = ("r_elbow_flexion", "l_elbow_flexion", "r_knee_flexion", "l_knee_flexion", "r_hip_flexion",
            "l_hip_flexion", "r_shoulder_flexion", "l_shoulder_flexion", "vt5_torsion", "vl2_tilt")


def build_scene(muscle_count: int = 105, frames: int = 40, mode: str = "DYNAMIC"):
    import bpy
    from addon.skeleton.armature import set_dofs
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, frames
    assert bpy.ops.musclerig.add_body_skeleton() == {"FINISHED"}
    arm = bpy.context.active_object
    dofs = arm.data.musclerig.dofs
    limits = {d.name: d for d in dofs}
    for f in (1, frames // 2, frames):
        values = {}
        for k, name in enumerate(ANIMATED):
            phase = 0.0 if f == 1 else (1.0 if f == frames // 2 else 0.3)
            values[name] = (-0.8 if "knee" in name else 0.6) * phase * (1 if k % 2 else 0.8)
        set_dofs(arm, values)
        for name in ANIMATED:
            item = limits[name]
            arm.pose.bones[item.bone].keyframe_insert("rotation_euler", index=item.channel, frame=f)
    scene.frame_set(1)
    bones = [b for b in arm.data.bones if b.parent is not None and b.name not in ("skeleton_root",)]
    pairs = [(b.parent.name, b.name) for b in bones if (b.head_local - b.parent.head_local).length > 0.05]
    muscles = []
    for k in range(muscle_count):
        origin, insertion = pairs[k % len(pairs)]
        ring = k // len(pairs)
        name = f"m{k:03d}"
        result = bpy.ops.musclerig.add_ellipsoid_muscle(
            armature=arm.name, origin_bone=origin, insertion_bone=insertion, radius=0.012,
            origin_along=0.2 + 0.05 * ring, insertion_along=0.1 + 0.02 * ring, offset=0.01 * (ring - 1), name=name)
        assert result == {"FINISHED"}, name
        obj = bpy.data.objects[name]
        s = obj.musclerig_muscle
        s.slices, s.points = 16, 12
        s.time_step = 1.0 / 240
        s.substeps = 10
        s.volume = "APPROX"
        s.mode = mode
        muscles.append(obj)
    return arm, muscles


def time_handler(frames: int, passes: int = 3):
    """Plays frames 2..frames from a fresh start `passes` times (each pass simulates the same
    frames from the same state). Per frame it keeps the pass with the lowest handler time: on a
    shared machine other tenants' work lands on random frames as 10-50 ms spikes in any phase,
    and the fastest of the passes is the one least disturbed. Returns the medians over frames
    of (read, solve, write, handler total, frame_set wall time), the muscle and particle counts."""
    import bpy
    from addon.muscle import runtime, stage
    scene = bpy.context.scene
    runs = []
    for _ in range(passes):
        runtime.clear()
        scene.frame_set(1)  # builds the runtimes and seeds
        rows = []
        for f in range(2, frames + 1):
            t = time.perf_counter()
            scene.frame_set(f)
            wall = 1000 * (time.perf_counter() - t)
            tm = stage.LAST_TIMING
            rows.append((tm.read, tm.solve, tm.write, tm.total, wall, tm.muscles))
        runs.append(rows)
    best = [min(per_frame, key=lambda r: r[3]) for per_frame in zip(*runs)]
    med = [statistics.median(r[i] for r in best) for i in range(5)]
    return med, best[-1][5], sum(rt.muscle.node_count for rt in runtime.RUNTIME.values())


def nearest_bone_groups(obj, arm) -> list:
    """Weights each vertex of `obj` fully to its nearest bone of `arm` (bones longer than 2 cm),
    in new vertex groups named after the bones: the names of the groups made."""
    import numpy as np
    mw = np.array(obj.matrix_world)
    co = np.empty(3 * len(obj.data.vertices), dtype=np.float32)
    obj.data.vertices.foreach_get("co", co)
    world = co.reshape(-1, 3) @ mw[:3, :3].T + mw[:3, 3]
    bones = [b for b in arm.data.bones if b.length > 0.02]
    heads = np.array([arm.matrix_world @ b.head_local for b in bones])
    tails = np.array([arm.matrix_world @ b.tail_local for b in bones])
    best, owner = np.full(len(world), np.inf), np.zeros(len(world), dtype=int)
    for i in range(len(bones)):
        d = tails[i] - heads[i]
        t = np.clip((world - heads[i]) @ d / (d @ d), 0, 1)
        dist = np.linalg.norm(world - (heads[i] + t[:, None] * d), axis=1)
        closer = dist < best
        best[closer], owner[closer] = dist[closer], i
    made = []
    for i, b in enumerate(bones):
        idx = np.flatnonzero(owner == i).tolist()
        if idx:
            obj.vertex_groups.new(name=b.name).add(idx, 1.0, "REPLACE")
            made.append(b.name)
    return made


def add_skin_and_character(arm, vertices: int = 50_000):
    """The default body's primitives and a skin over the 105 muscles, and a character mesh of at
    least `vertices` vertices (the skin at rest, subdivided; each vertex weighted to its nearest
    bone) deformed by an Armature modifier and bound to the muscles."""
    import bpy
    import numpy as np
    from addon.skin import bind
    context = bpy.context
    context.view_layer.objects.active = arm
    assert bpy.ops.musclerig.add_body_primitives(armature=arm.name) == {"FINISHED"}
    assert bpy.ops.musclerig.make_skin(armature=arm.name) == {"FINISHED"}
    skin = bpy.data.objects["Skin"]
    context.scene.frame_set(1)
    # The character: the skin's shape at rest at the tessellation that gives `vertices` or more.
    s = skin.musclerig_skin
    tessellation = s.tessellation
    context.view_layer.objects.active = skin
    while len(skin.data.vertices) < vertices:
        s.tessellation += 1
        assert bpy.ops.musclerig.rebuild_skin() == {"FINISHED"}
    me = skin.data.copy()
    me.name = "Character"
    s.tessellation = tessellation
    context.view_layer.objects.active = skin
    assert bpy.ops.musclerig.rebuild_skin() == {"FINISHED"}
    obj = bpy.data.objects.new("Character", me)
    context.scene.collection.objects.link(obj)
    obj.matrix_world = skin.matrix_world
    nearest_bone_groups(obj, arm)
    obj.parent = arm
    obj.matrix_parent_inverse = arm.matrix_world.inverted()
    obj.modifiers.new("Armature", "ARMATURE").object = arm
    bind.bind(context, obj)
    return skin, obj


def time_layers(frames: int, passes: int = 3):
    """As time_handler, with the skin and the bound mesh: per frame the pass with the lowest sum
    of the three stages; medians of (muscles, skin, bound mesh, frame_set wall time) in ms."""
    import bpy
    from addon.muscle import runtime, stage
    from addon.skin import bound_stage
    from addon.skin import stage as skin_stage
    scene = bpy.context.scene
    runs = []
    for _ in range(passes):
        runtime.clear()
        scene.frame_set(1)
        rows = []
        for f in range(2, frames + 1):
            t = time.perf_counter()
            scene.frame_set(f)
            wall = 1000 * (time.perf_counter() - t)
            m = stage.LAST_TIMING
            rows.append((m.total, skin_stage.LAST_TIMING.total, bound_stage.LAST_TIMING.total, wall, m.read, m.solve,
                         m.write))
        runs.append(rows)
    best = [min(per_frame, key=lambda r: r[0] + r[1] + r[2]) for per_frame in zip(*runs)]
    return [statistics.median(r[i] for r in best) for i in range(7)]


OPENSIM = os.path.join(os.path.dirname(ROOT), "shared", "data", "opensim")


def time_opensim(frames: int = 40):
    """gait2392 imported with its meshes and 92 muscles, its walking trial imported, and the frames
    of the walk played: (import s, median frame_set ms, pose stage ms, muscle stage ms), or None when
    the OpenSim test data is not beside the checkout."""
    import bpy
    from addon.muscle import stage
    from addon.skeleton import osim_rig
    model = os.path.join(OPENSIM, "gait2392_millard2012muscle.osim")
    if not os.path.exists(model):
        return None
    bpy.ops.wm.read_factory_settings(use_empty=True)
    t = time.perf_counter()
    assert bpy.ops.musclerig.import_osim(filepath=model) == {"FINISHED"}
    imported = time.perf_counter() - t
    assert bpy.ops.musclerig.import_osim_motion(filepath=os.path.join(OPENSIM, "subject01_walk1_ik.mot")) == \
        {"FINISHED"}
    scene = bpy.context.scene
    scene.frame_set(scene.frame_start)
    walls, poses, muscles = [], [], []
    for f in range(scene.frame_start + 1, min(scene.frame_end, scene.frame_start + frames) + 1):
        t = time.perf_counter()
        scene.frame_set(f)
        walls.append(1000 * (time.perf_counter() - t))
        poses.append(osim_rig.LAST_TIMING.total)
        muscles.append(stage.LAST_TIMING.total)
    return imported, statistics.median(walls), statistics.median(poses), statistics.median(muscles)


def time_osim_scale(muscles: int = 100, points: int = 10) -> tuple[float, dict]:
    """A synthetic model of muscles x points path points (tools/osim_scale_model.py) imported without
    meshes: (import s, the import's stage timings)."""
    import tempfile
    import bpy
    from addon.io import osim_import
    from osim_scale_model import model_text
    bpy.ops.wm.read_factory_settings(use_empty=True)
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "many_points.osim")
        with open(path, "w", encoding="utf-8") as f:
            f.write(model_text(muscles, points))
        timings = {}
        t = time.perf_counter()
        osim_import.import_model(bpy.context, path, meshes=False, timings=timings)
        return time.perf_counter() - t, timings


def time_muscles_one_by_one(count: int = 500, window: int = 20) -> dict:
    """`count` ellipsoid muscles added one by one to a BODY rig, three ways, each in a fresh scene:
    the library call (`binding.add_ellipsoid_muscle(..., posed=True)` after one view-layer update,
    as a script adding many muscles would), the operator through bpy.ops (which evaluates the scene
    after every call: a relations rebuild of the whole scene once objects were added), and Blender's
    own floor for that: three objects added (a muscle adds its mesh and two point empties), one of
    them by `bpy.ops.object.empty_add` (so with the same evaluations after the call). Medians of the first and last `window` adds
    (ms) and the totals (s)."""
    import bpy
    from addon.muscle import binding

    def rig():
        bpy.ops.wm.read_factory_settings(use_empty=True)
        assert bpy.ops.musclerig.add_body_skeleton() == {"FINISHED"}
        arm = bpy.context.active_object
        bones = [b for b in arm.data.bones if b.parent is not None and b.name != "skeleton_root"]
        pairs = [(b.parent.name, b.name) for b in bones if (b.head_local - b.parent.head_local).length > 0.05]
        return arm, pairs

    def place(k, pairs):
        origin, insertion = pairs[k % len(pairs)]
        ring = k // len(pairs)
        return dict(origin_bone=origin, insertion_bone=insertion, radius=0.012, origin_along=0.2 + 0.05 * (ring % 10),
                    insertion_along=0.1 + 0.02 * (ring % 10), offset=0.01 * (ring % 5 - 1), name=f"m{k:03d}")

    def library(k, arm, pairs):
        kw = place(k, pairs)
        binding.add_ellipsoid_muscle(bpy.context, arm, kw.pop("origin_bone"), kw.pop("insertion_bone"),
                                     kw.pop("radius"), posed=True, **kw)

    def operator(k, arm, pairs):
        assert bpy.ops.musclerig.add_ellipsoid_muscle(armature=arm.name, **place(k, pairs)) == {"FINISHED"}
        bpy.context.view_layer.objects.active = arm

    def floor(k, arm, pairs):
        for j in range(2):
            bpy.context.collection.objects.link(bpy.data.objects.new(f"e{k}.{j}", None))
        bpy.ops.object.empty_add()

    out = {}
    for label, add in (("library", library), ("operator", operator), ("blender_floor", floor)):
        arm, pairs = rig()
        bpy.context.view_layer.update()
        times = []
        for k in range(count):
            t = time.perf_counter()
            add(k, arm, pairs)
            times.append(1000.0 * (time.perf_counter() - t))
        out[label] = {"first_ms": statistics.median(times[:window]), "last_ms": statistics.median(times[-window:]),
                      "total_s": sum(times) / 1000.0}
    out["count"] = count
    return out


BODY_SAMPLE = os.path.join(ROOT, "samples", "body", "body.M")


def time_body_sample(passes: int = 3):
    """The body sample (samples/body/body.M: 33 muscles as 105 parts on 186 action lines, its
    primitives and skin) imported into a fresh scene and walking (tools/demo_body.py's cycle), live:
    per frame the pass with the lowest sum of the two stages; medians over the frames of (muscles,
    read, solve, write, skin, frame_set wall time) in ms, the import's seconds, and the counts
    (muscles, parts, action lines, skin vertices)."""
    import bpy
    from addon.muscle import runtime, stage
    from addon.skin import stage as skin_stage
    from tools import demo_body
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = demo_body.START, demo_body.END
    t = time.perf_counter()
    assert bpy.ops.musclerig.import_model(filepath=BODY_SAMPLE) == {"FINISHED"}
    imported = time.perf_counter() - t
    arm = next(o for o in scene.objects if o.type == "ARMATURE")
    demo_body.key_walk(arm, scene)
    skin = next(o for o in scene.objects if o.type == "MESH" and o.musclerig_skin.enabled)
    runs = []
    for _ in range(passes):
        runtime.clear()
        scene.frame_set(scene.frame_start)  # builds the runtimes and the skin
        rows = []
        for f in range(scene.frame_start + 1, scene.frame_end + 1):
            t = time.perf_counter()
            scene.frame_set(f)
            wall = 1000 * (time.perf_counter() - t)
            m = stage.LAST_TIMING
            rows.append((m.total, m.read, m.solve, m.write, skin_stage.LAST_TIMING.total, wall))
        runs.append(rows)
    best = [min(per_frame, key=lambda r: r[0] + r[4]) for per_frame in zip(*runs)]
    med = [statistics.median(r[i] for r in best) for i in range(6)]
    parts = runtime.muscle_objects(scene)
    counts = (len({o.get("musclerig_model_id") for o in parts}), len(parts),
              sum(len(o.musclerig_muscle.lines) for o in parts), len(skin.data.vertices))
    undo = floor_on(arm, parts, skin)
    floor = time_frames(scene.frame_start, scene.frame_end, passes=1)
    floor_off(undo)
    return med, imported, counts, floor


def time_soft_body(muscles, arm, frames: int):
    """The same meshes (their rest shapes) parented to the same bones, deformed by Soft Body."""
    import bpy
    scene = bpy.context.scene
    for obj in muscles:
        obj.musclerig_muscle.enabled = False
        target = obj.musclerig_muscle.lines[0].points[0].target
        bone = target.parent_bone
        copy = obj.copy()
        copy.data = obj.data.copy()
        copy.name = obj.name + ".soft"
        scene.collection.objects.link(copy)
        mw = copy.matrix_world.copy()
        copy.parent, copy.parent_type, copy.parent_bone = arm, "BONE", bone
        copy.matrix_world = mw
        mod = copy.modifiers.new("Softbody", "SOFT_BODY")
        mod.settings.use_goal = True
        mod.settings.goal_default = 0.6
        mod.point_cache.frame_start, mod.point_cache.frame_end = 1, frames
    scene.frame_set(1)
    times = []
    for f in range(2, frames + 1):
        t = time.perf_counter()
        scene.frame_set(f)
        times.append(1000 * (time.perf_counter() - t))
    return statistics.median(times)


FLOOR_RATIO_TARGET = 1.5    # frame_set with MuscleRig / the same meshes deformed by Blender alone


def _line_bones(obj):
    """The bones a muscle's first action line starts and ends on."""
    pts = obj.musclerig_muscle.lines[0].points
    return pts[0].target.parent_bone, pts[-1].target.parent_bone, pts[0].target, pts[-1].target


def floor_on(arm, muscles, skin=None, character=None) -> list:
    """Blender's floor for the same scene: every MuscleRig mesh deformed by an Armature modifier
    alone (same vertex counts): a muscle's vertices weighted between its origin and insertion bones
    by where they lie along its line, the skin's to their nearest bone, the bound character by its
    own weights with its binding off. Returns what floor_off needs to put MuscleRig back."""
    import numpy as np
    undo = []
    for obj in muscles:
        o_bone, i_bone, o_pt, i_pt = _line_bones(obj)
        a, b = np.array(o_pt.matrix_world.translation), np.array(i_pt.matrix_world.translation)
        mw = np.array(obj.matrix_world)
        co = np.empty(3 * len(obj.data.vertices), dtype=np.float32)
        obj.data.vertices.foreach_get("co", co)
        world = co.reshape(-1, 3) @ mw[:3, :3].T + mw[:3, 3]
        t = np.clip((world - a) @ (b - a) / max(float((b - a) @ (b - a)), 1e-12), 0.0, 1.0)
        groups = []
        for bone, w in ((o_bone, 1.0 - t), (i_bone, t)):
            g = obj.vertex_groups.get(bone)
            if g is None:
                g = obj.vertex_groups.new(name=bone)
                groups.append(g.name)
            for k in range(len(w)):
                g.add([k], float(w[k]), "ADD")
        mod = obj.modifiers.new("Floor Armature", "ARMATURE")
        mod.object = arm
        obj.musclerig_muscle.enabled = False
        undo.append(("muscle", obj, mod, groups))
    if skin is not None:
        skin.musclerig_skin.enabled = False
        groups = nearest_bone_groups(skin, arm)
        mod = skin.modifiers.new("Floor Armature", "ARMATURE")
        mod.object = arm
        undo.append(("skin", skin, mod, groups))
    if character is not None:
        character.musclerig_bound.enabled = False
        undo.append(("bound", character, None, []))
    return undo


def floor_off(undo) -> None:
    for kind, obj, mod, groups in undo:
        if mod is not None:
            obj.modifiers.remove(mod)
        for name in groups:
            obj.vertex_groups.remove(obj.vertex_groups[name])
        if kind == "muscle":
            obj.musclerig_muscle.enabled = True
        elif kind == "skin":
            obj.musclerig_skin.enabled = True
        else:
            obj.musclerig_bound.enabled = True


def time_frames(first: int, last: int, passes: int = 3) -> float:
    """The median over frames first+1..last of each frame's fastest frame_set of `passes` plays."""
    import bpy
    scene = bpy.context.scene
    runs = []
    for _ in range(passes):
        scene.frame_set(first)
        row = []
        for f in range(first + 1, last + 1):
            t = time.perf_counter()
            scene.frame_set(f)
            row.append(1000 * (time.perf_counter() - t))
        runs.append(row)
    return statistics.median(min(per) for per in zip(*runs))


def _floor_line(label: str, musclerig_ms: float, floor_ms: float) -> None:
    ratio = musclerig_ms / max(floor_ms, 1e-9)
    print(f"  {label}: frame_set {musclerig_ms:.2f} ms with MuscleRig, {floor_ms:.2f} ms deformed by Blender alone "
          f"(Armature modifiers, same meshes): {ratio:.2f}x; target <= {FLOOR_RATIO_TARGET:g}x: "
          f"{'met' if ratio <= FLOOR_RATIO_TARGET else 'NOT met'}")


def _targets(handler_ms: float, wall_ms: float) -> None:
    print(f"  target: handler <= {HANDLER_TARGET_MS:.0f} ms per frame: "
          f"{'met' if handler_ms <= HANDLER_TARGET_MS else 'NOT met'} ({handler_ms:.2f} ms); "
          f"frame_set <= {FRAME_SET_TARGET_MS:.0f} ms: {'met' if wall_ms <= FRAME_SET_TARGET_MS else 'NOT met'} "
          f"({wall_ms:.2f} ms)")


def main() -> int:
    import bpy
    import addon
    frames = 30
    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon.register()
    try:
        t = time.perf_counter()
        arm, muscles = build_scene(105, frames)
        setup = time.perf_counter() - t
        (read, solve, write, total, wall), count, particles = time_handler(frames)
        print(f"Blender frame handler, {count} muscles, {particles} particles, 10 substeps (set-up {setup:.1f}s):")
        print(f"  per frame (median over frames of each frame's best of 3 passes): pose read {read:.2f} ms, solve {solve:.2f} ms, "
              f"mesh write {write:.2f} ms; handler {total:.2f} ms (frame_set wall time {wall:.2f} ms)")
        _targets(total, wall)
        solve_dynamic = solve
        undo = floor_on(arm, muscles)
        floor = time_frames(1, frames)
        floor_off(undo)
        _floor_line("the floor, full body (dynamic)", wall, floor)
        for obj in muscles:
            obj.musclerig_muscle.mode = "QUASI_STATIC"
        (read, solve, write, total, wall), count, particles = time_handler(frames)
        print(f"Blender frame handler, quasi-static (each frame solved on its own), {count} muscles, {particles} particles:")
        print(f"  per frame (median over frames of each frame's best of 3 passes): pose read {read:.2f} ms, solve {solve:.2f} ms, "
              f"mesh write {write:.2f} ms; handler {total:.2f} ms (frame_set wall time {wall:.2f} ms)")
        _targets(total, wall)
        _floor_line("the floor, full body (quasi-static)", wall, floor)
        for obj in muscles:
            obj.musclerig_muscle.mode = "DYNAMIC"
        skin, character = add_skin_and_character(arm)
        m_ms, s_ms, b_ms, wall, m_read, m_solve, m_write = time_layers(frames)
        print(f"Blender frame with the skin ({len(skin.data.vertices)} vertices) and a bound character mesh "
              f"({len(character.data.vertices)} vertices) over the {count} muscles:")
        print(f"  per frame: muscles {m_ms:.2f} ms (read {m_read:.2f}, solve {m_solve:.2f}, write {m_write:.2f}), skin {s_ms:.2f} ms, bound mesh {b_ms:.2f} ms "
              f"(frame_set wall time {wall:.2f} ms, Blender's own evaluation of the three meshes included)")
        print(f"  target: skin <= 10 ms: {'met' if s_ms <= 10 else 'NOT met'} ({s_ms:.2f} ms); "
              f"bound mesh <= 5 ms: {'met' if b_ms <= 5 else 'NOT met'} ({b_ms:.2f} ms)")
        undo = floor_on(arm, muscles, skin, character)
        floor = time_frames(1, frames)
        floor_off(undo)
        _floor_line("the floor, full body with the skin and the bound character", wall, floor)
        print(f"  the muscle solve with the skin written: {m_solve:.2f} ms against {solve_dynamic:.2f} ms without "
              f"({m_solve / max(solve_dynamic, 1e-9):.2f}x; target <= 1.2x: "
              f"{'met' if m_solve <= 1.2 * solve_dynamic else 'NOT met'})")
        bpy.data.objects.remove(character)
        skin.musclerig_skin.enabled = False
        soft = time_soft_body(muscles, arm, 6)  # Soft Body is slow: a few frames suffice (no best-of)
        print(f"  Blender Soft Body on the same {count} meshes: {soft:.2f} ms per frame (frame_set wall time); "
              f"Soft Body takes {soft / wall:.0f}x as long as MuscleRig's frame")
        (m_ms, m_read, m_solve, m_write, s_ms, wall), imported, counts, floor = time_body_sample()
        print(f"Body sample (samples/body: {counts[0]} muscles, {counts[1]} quasi-static parts, {counts[2]} action "
              f"lines), walking, with its skin ({counts[3]} vertices): import {imported:.1f} s; per frame: muscles "
              f"{m_ms:.2f} ms "
              f"(read {m_read:.2f}, solve {m_solve:.2f}, write {m_write:.2f}), skin {s_ms:.2f} ms "
              f"(frame_set wall time {wall:.2f} ms)")
        _floor_line("the floor, the body sample walking with its skin", wall, floor)
        osim_figures = time_opensim()
        if osim_figures is None:
            print("OpenSim gait2392: skipped (the OpenSim test data is not beside the checkout)")
        else:
            imported, wall, pose_ms, muscle_ms = osim_figures
            print(f"OpenSim gait2392 (12 bodies, 92 quasi-static muscles, its walking trial): import with meshes "
                  f"{imported:.1f} s; per frame: pose stage {pose_ms:.2f} ms, muscles {muscle_ms:.2f} ms "
                  f"(frame_set wall time {wall:.2f} ms)")
            print(f"  target: import <= 10 s: {'met' if imported <= 10 else 'NOT met'} ({imported:.1f} s); "
                  f"pose + muscle stages <= 16 ms: {'met' if pose_ms + muscle_ms <= 16 else 'NOT met'} "
                  f"({pose_ms + muscle_ms:.2f} ms)")
            print(f"  ceiling: import <= {OSIM_IMPORT_CEILING_S:.0f} s (once asserted by "
                  f"tests/osim/test_osim_in_blender.py): {'met' if imported <= OSIM_IMPORT_CEILING_S else 'NOT met'} "
                  f"({imported:.1f} s)")
        scale_s, scale_t = time_osim_scale()
        print(f"OpenSim import that scales: a model of 100 muscles x 10 path points (1,000 points, "
              f"tools/osim_scale_model.py) without meshes: {scale_s:.1f} s (its muscles {scale_t['muscles']:.1f} s); "
              f"target <= 10 s: {'met' if scale_s <= 10 else 'NOT met'}")
        r = time_muscles_one_by_one()
        lib, op, fl = r["library"], r["operator"], r["blender_floor"]
        print(f"Muscles added one by one ({r['count']} ellipsoid muscles on a BODY rig, each a mesh and two point "
              f"empties): the library call (add_ellipsoid_muscle, posed) first {lib['first_ms']:.1f} ms, "
              f"{r['count']}th {lib['last_ms']:.1f} ms, all {lib['total_s']:.1f} s; target: the last as fast as the "
              f"first (within 2x): {'met' if lib['last_ms'] <= 2 * lib['first_ms'] else 'NOT met'}, all <= 10 s: "
              f"{'met' if lib['total_s'] <= 10 else 'NOT met'}")
        print(f"  through bpy.ops (Blender evaluates the scene after each call): first {op['first_ms']:.1f} ms, "
              f"{r['count']}th {op['last_ms']:.1f} ms, all {op['total_s']:.1f} s; Blender's floor (three "
              f"objects per call, one by object.empty_add) first {fl['first_ms']:.1f} ms, {r['count']}th {fl['last_ms']:.1f} ms: "
              f"the operator's growth is {(op['last_ms'] - op['first_ms']) / max(fl['last_ms'] - fl['first_ms'], 1e-9):.1f}x "
              f"Blender's own")
    finally:
        sys.stdout.flush()
        os._exit(0)


if __name__ == "__main__":
    main()
