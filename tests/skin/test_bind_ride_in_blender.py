"""Bind to Muscles, Ride mode, in the real bpy: the skin kept at its rest thickness over the muscle's
surface as it is now. Over the belly's crest at full flexion and activation it rises by what the
surface under it rises (at least 70 %, and never less than the radial push); a belly that slides
along its bone carries the skin's bump with it; nothing moves beyond the reach; Unbind is exact."""

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="bpy (Blender as a module) is part of the dev environment; see make setup")

from muscle_scenes import body_arm, sleeve, upper_arm_cells, upper_arm_extent  # noqa: E402
from addon import compat  # noqa: E402  (F-Curves of Blender 4.5 and 5.x alike)


def evaluated(obj):
    dg = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(dg)
    co = np.empty(3 * len(ev.data.vertices), dtype=np.float32)
    ev.data.vertices.foreach_get("co", co)
    m = np.array(ev.matrix_world)
    return co.reshape(-1, 3).astype(np.float64) @ m[:3, :3].T + m[:3, 3]


def flexing_biceps_and_sleeve(flex=math.radians(130), frames=30):
    arm, biceps = body_arm([(1, 0.0), (frames, flex)], frames=frames, radius=0.03, mode="QUASI_STATIC")
    s = biceps.musclerig_muscle
    s.activation = 0.0
    s.keyframe_insert("activation", frame=1)
    s.activation = 1.0
    s.keyframe_insert("activation", frame=frames)
    bpy.context.scene.frame_set(1)
    char = sleeve(arm, "Character", rings=24, around=32)
    far = ring_round_the_shin(arm)
    return arm, biceps, char, far


def ring_round_the_shin(arm):
    """A second mesh far from any muscle (the left shin), bound on its own."""
    bones, mw = arm.pose.bones, arm.matrix_world
    a, b = (np.array(mw @ bones[n].head) for n in ("l_knee", "l_ankle"))
    verts = [a + 0.5 * (b - a) + 0.06 * np.array((math.cos(t), math.sin(t), 0.0)) for t in np.linspace(0, 6.2, 32)]
    me = bpy.data.meshes.new("Shin")
    me.from_pydata([tuple(p) for p in verts], [(i, (i + 1) % 32) for i in range(32)], [])
    obj = bpy.data.objects.new("Shin", me)
    bpy.context.scene.collection.objects.link(obj)
    obj.vertex_groups.new(name="l_knee").add(list(range(32)), 1.0, "REPLACE")
    obj.modifiers.new("Armature", "ARMATURE").object = arm
    return obj


def frozen(obj):
    """(world vertices, polygons) of a mesh as it is now."""
    return (np.array([obj.matrix_world @ v.co for v in obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data.vertices]),
            [tuple(p.vertices) for p in obj.data.polygons])


def hits(mesh, points, normals):
    """Distance from each point inward along its normal to the mesh's outermost surface there (a BVH
    ray cast from 0.1 m out), metres: negative where the mesh stands out past the point."""
    from mathutils import Vector
    from mathutils.bvhtree import BVHTree
    V, F = mesh if isinstance(mesh, tuple) else frozen(mesh)
    tree = BVHTree.FromPolygons([tuple(v) for v in V], F)
    out = np.full(len(points), np.nan)
    for i, (p, n) in enumerate(zip(points, normals)):
        loc, _, _, d = tree.ray_cast(Vector(p + 0.1 * n), Vector(-n))
        if loc is not None:
            out[i] = d - 0.1
    return out


def rest_normals(arm, points):
    """Outward from the right upper arm's axis (the sleeve's rest normals)."""
    bones, mw = arm.pose.bones, arm.matrix_world
    a, b = (np.array(mw @ bones[n].head) for n in ("r_shoulder", "r_elbow"))
    d = (b - a) / np.linalg.norm(b - a)
    r = (points - a) - np.outer((points - a) @ d, d)
    return r / np.linalg.norm(r, axis=1, keepdims=True)


def bind(obj):
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.musclerig.bind_to_muscles() == {"FINISHED"}
    assert obj.musclerig_bound.error == ""
    assert obj.musclerig_bound.mode == 1  # Ride is the default


def push_of(obj):
    """The old radial push (Mode 0) for this frame's muscles: mm along each rest normal."""
    from addon.muscle import runtime as muscle_runtime
    from addon.skin import bound_stage
    s = obj.musclerig_bound
    s.mode = 0
    bound_stage.changed(obj.name)
    rt = bound_stage.runtime_for(obj, bpy.context.scene)
    rt.binding.evaluate_scene(muscle_runtime.system())
    out = rt.binding.displacement.copy()
    s.mode = 1
    bound_stage.changed(obj.name)
    return out


def test_the_skin_over_the_crest_rises_with_the_surface_beneath(addon):
    arm, biceps, char, far = flexing_biceps_and_sleeve()
    scene = bpy.context.scene
    before, far_before = evaluated(char), evaluated(far)
    bind(char)
    bpy.context.view_layer.objects.active = far
    assert bpy.ops.musclerig.bind_to_muscles() == {"FINISHED"}
    assert np.abs(evaluated(char) - before).max() < 1e-7  # binding alone moves nothing
    c0, t0, r0 = upper_arm_cells(arm, before)
    m0 = upper_arm_extent(arm, biceps)
    muscle_at_rest = frozen(biceps)
    scene.frame_set(30)
    m1, after = upper_arm_extent(arm, biceps), evaluated(char)
    c1, t1, r1 = upper_arm_cells(arm, after)
    # Over the belly, facing the biceps from within half the reach (20 mm) at rest...
    facing = (t0 > 0.2) & (t0 < 0.8) & (m0[c0] > 0.028) & (r0 - m0[c0] < 0.02) & (m1[c0] > 0)
    # ...the crest is where the flexed, activated belly now stands highest about the bone (its top
    # quarter). Elsewhere the flexed belly moves along the bone, away from some skin (which sinks
    # with it) and toward other skin.
    over = facing & (m1[c0] >= np.percentile(m1[c0][facing], 75))
    assert over.sum() > 10, over.sum()
    # Along each vertex's rest normal (out from the bone's axis): where the ray inward meets the
    # biceps at rest and now (the upper arm does not move: only the elbow flexes).
    normal = rest_normals(arm, before)
    surface = (hits(muscle_at_rest, before, normal) - hits(biceps, before, normal))[over] * 1000
    skin = np.einsum("ij,ij->i", after - before, normal)[over] * 1000
    push = push_of(char)[over]
    print("surface", np.round(np.percentile(surface, [0, 50, 100]), 2), "skin",
          np.round(np.percentile(skin, [0, 50, 100]), 2), "push", np.round(np.percentile(push, [0, 50, 100]), 2))
    print("ratio", np.round(np.percentile(skin / surface, [0, 50, 100]), 3))
    assert np.median(surface) > 2.0, surface
    assert (skin >= 0.7 * surface).all(), (skin / surface).min()
    assert (skin >= push).all(), (skin - push).min()
    # Nothing within reach of the shin's ring: not a tenth of a micron.
    assert np.abs(evaluated(far) - far_before).max() < 1e-7


def test_a_belly_that_slides_along_its_bone_carries_the_skin_bump(addon):
    """The biceps' two attachments keyed 20 mm along the upper arm (the elbow straight), its
    activation keyed off and on: the bump activation raises on the skin (activated minus not, at the
    same place) moves with the belly. Frames 1/10: not slid, activation 0/1; 20/30: slid, 0/1."""
    from mathutils import Vector
    arm, biceps = body_arm([(1, 0.0), (30, 0.0)], frames=30, radius=0.03, mode="QUASI_STATIC")
    scene = bpy.context.scene
    s = biceps.musclerig_muscle
    bones, mw = arm.pose.bones, arm.matrix_world
    a, b = (np.array(mw @ bones[n].head) for n in ("r_shoulder", "r_elbow"))
    axis = (b - a) / np.linalg.norm(b - a)
    for frame, act, slid in ((1, 0.0, 0), (10, 1.0, 0), (20, 0.0, 1), (30, 1.0, 1)):
        s.activation = act
        s.keyframe_insert("activation", frame=frame)
        for p in s.lines[0].points:
            e = p.target
            if frame == 1:
                e["home"] = list(e.matrix_world.translation)
            e.matrix_world.translation = Vector(np.array(e["home"]) + slid * 0.02 * axis)
            e.keyframe_insert("location", frame=frame)
    for ob in [biceps] + [p.target for p in s.lines[0].points]:
        for fc in compat.fcurves(ob):
            for k in fc.keyframe_points:
                k.interpolation = "CONSTANT"
    scene.frame_set(1)
    char = sleeve(arm, "Character", rings=48, around=32)
    before = evaluated(char)
    bind(char)
    _, t0, _ = upper_arm_cells(arm, before)
    normal = rest_normals(arm, before)
    c = frozen(biceps)[0].mean(axis=0) - a
    toward = c - (c @ axis) * axis
    front = normal @ (toward / np.linalg.norm(toward)) > 0.7  # the skin facing the biceps
    length = np.linalg.norm(b - a) * 1000
    out = {}
    for f in (1, 10, 20, 30):
        scene.frame_set(f)
        out[f] = np.einsum("ij,ij->i", evaluated(char) - before, normal) * 1000
    rings = np.round(t0 * 1000).astype(int)

    def peak(bump):
        """Where along the arm (mm) the bump stands highest: each ring's most raised front vertex."""
        keys = np.unique(rings)
        prof = np.array([bump[(rings == k) & front].max() for k in keys])
        i = int(np.argmax(prof))
        # The parabola through the highest ring and its neighbours, for a peak between rings.
        if 0 < i < len(prof) - 1:
            y0, y1, y2 = prof[i - 1:i + 2]
            shift = 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)
        else:
            shift = 0.0
        step = (keys[1] - keys[0]) / 1000 * length
        return (keys[i] / 1000) * length + shift * step, prof.max()

    here, h_here = peak(out[10] - out[1])
    there, h_there = peak(out[30] - out[20])
    print("bump peak", round(here, 1), "->", round(there, 1), "mm; heights", round(h_here, 2), round(h_there, 2))
    assert h_here > 2.0 and h_there > 2.0
    assert there - here >= 15.0, (here, there)
    assert np.abs(out[1]).max() < 1e-4  # at the bind frame nothing moves
    # No crease where the belly slid: along the arm, the skin's displacement bends no more sharply
    # than the relaxed field allows (its second difference between rings, front vertices, well
    # under the bump's height), and the relax makes it smoother than the unrelaxed field.
    def bend(field):
        keys = np.unique(rings)
        prof = np.array([field[(rings == k) & front].mean() for k in keys])
        return np.abs(np.diff(prof, 2)).max()
    relaxed = bend(out[30])
    char.musclerig_bound.relax = 0.0
    scene.frame_set(29)
    scene.frame_set(30)
    raw = bend(np.einsum("ij,ij->i", evaluated(char) - before, normal) * 1000)
    print("bend relaxed", round(relaxed, 3), "raw", round(raw, 3), "mm")
    assert relaxed < 0.25 * h_there and relaxed < raw
