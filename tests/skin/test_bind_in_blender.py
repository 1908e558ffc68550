"""Bind to Muscles in the real bpy: a character mesh deformed by its armature (weights and an
Armature modifier) pushed out over a bulging biceps by about the bulge, untouched far from any
muscle, the same live, reopened and rendered from a bake, and restored exactly when unbound."""

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="bpy (Blender as a module) is part of the dev environment; see make setup")

from muscle_scenes import (body_arm, key_travel, render_in_subprocess, stage_render, upper_arm_cells,  # noqa: E402
                           upper_arm_extent)


def sleeve(arm, name="Character"):
    """A character mesh: a tube round the right upper arm (radius 45 mm, weighted to it) and a ring
    round the left shin (weighted to it), with an Armature modifier."""
    bones = arm.pose.bones
    mw = arm.matrix_world
    verts, groups = [], []
    for bone, child, radius, rings in (("r_shoulder", "r_elbow", 0.045, 24), ("l_knee", "l_ankle", 0.06, 4)):
        a, b = (np.array(mw @ bones[n].head) for n in (bone, child))
        d = (b - a) / np.linalg.norm(b - a)
        u = np.cross(d, (0.0, 1.0, 0.0))
        u /= np.linalg.norm(u)
        v = np.cross(d, u)
        start = len(verts)
        for i in range(rings):
            t = 0.1 + 0.8 * i / (rings - 1)
            for k in range(32):
                th = 2 * math.pi * k / 32
                verts.append(a + t * (b - a) + radius * (math.cos(th) * u + math.sin(th) * v))
        groups.append((bone, range(start, len(verts)), rings))
    faces = []
    for _, idx, rings in groups:
        s = idx.start
        for i in range(rings - 1):
            for k in range(32):
                a0, a1 = s + 32 * i + k, s + 32 * i + (k + 1) % 32
                faces.append((a0, a1, a1 + 32, a0 + 32))
    me = bpy.data.meshes.new(name)
    me.from_pydata([tuple(p) for p in verts], [], faces)
    me.update()
    obj = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(obj)
    for bone, idx, _ in groups:
        vg = obj.vertex_groups.new(name=bone)
        vg.add(list(idx), 1.0, "REPLACE")
    obj.parent = arm
    obj.matrix_parent_inverse = arm.matrix_world.inverted()
    mod = obj.modifiers.new("Armature", "ARMATURE")
    mod.object = arm
    return obj


def evaluated(obj):
    dg = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(dg)
    co = np.empty(3 * len(ev.data.vertices), dtype=np.float32)
    ev.data.vertices.foreach_get("co", co)
    m = np.array(ev.matrix_world)
    return co.reshape(-1, 3).astype(np.float64) @ m[:3, :3].T + m[:3, 3]


def biceps_and_sleeve():
    arm, biceps = body_arm([(1, 0.0), (30, 0.0)], frames=30, radius=0.03, mode="QUASI_STATIC")
    scene = bpy.context.scene
    s = biceps.musclerig_muscle
    s.activation = 0.0
    s.keyframe_insert("activation", frame=1)
    s.activation = 1.0
    s.keyframe_insert("activation", frame=30)
    scene.frame_set(1)
    return arm, biceps, sleeve(arm)


def test_the_bound_mesh_moves_out_by_the_bulge_and_nowhere_else(addon):
    arm, biceps, char = biceps_and_sleeve()
    scene = bpy.context.scene
    before = evaluated(char)
    bpy.context.view_layer.objects.active = char
    assert bpy.ops.musclerig.bind_to_muscles() == {"FINISHED"}
    assert char.musclerig_bound.error == ""
    assert char.musclerig_bound.mode == 1  # Ride, the default: what follows holds for it
    assert np.abs(evaluated(char) - before).max() < 1e-7  # binding alone moves nothing
    m0 = upper_arm_extent(arm, biceps)
    scene.frame_set(30)
    m1, after = upper_arm_extent(arm, biceps), evaluated(char)
    sleeve_part = np.arange(len(before)) < 24 * 32
    c0, t0, r0 = upper_arm_cells(arm, before)
    _, _, r1 = upper_arm_cells(arm, after)
    # Over the belly, where the biceps faces the sleeve from within half the reach (20 mm):
    over = sleeve_part & (t0 > 0.35) & (t0 < 0.7) & (m0[c0] > 0.028) & (r0 - m0[c0] < 0.02)
    assert over.sum() > 20, over.sum()
    bulge = m1[c0[over]] - m0[c0[over]]
    out = r1[over] - r0[over]
    assert np.median(bulge) > 0.002, np.median(bulge)
    assert 0.7 < np.median(out) / np.median(bulge) < 1.3, (np.median(out), np.median(bulge))
    # Far from any muscle (the shin's ring): not a tenth of a micron.
    assert np.abs(after[~sleeve_part] - before[~sleeve_part]).max() < 1e-7
    # Beside and beyond the biceps the push falls off smoothly: no vertex jumps from its neighbours.
    moved = np.linalg.norm(after - before, axis=1)[sleeve_part].reshape(24, 32)
    assert np.abs(np.diff(moved, axis=1)).max() < 0.5 * moved.max()


def test_live_reopened_and_rendered_from_a_bake_the_same(addon, tmp_path):
    arm, biceps, char = biceps_and_sleeve()
    scene = bpy.context.scene
    # The whole rig walks and turns while the muscle works: the bulge rides with it.
    key_travel(arm, 1, 30, 1.5, math.pi / 3)
    scene.frame_set(1)
    bpy.context.view_layer.objects.active = char
    assert bpy.ops.musclerig.bind_to_muscles() == {"FINISHED"}
    key = char.musclerig_bound.key_name
    live = {}
    for f in (1, 15, 30):
        scene.frame_set(f)
        live[f] = np.array([d.co[:] for d in char.data.shape_keys.key_blocks[key].data])
    assert np.abs(live[30] - live[1]).max() > 0.002
    stage_render(scene, tmp_path)
    blend = tmp_path / "shot.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    bpy.context.view_layer.objects.active = biceps
    biceps.select_set(True)
    assert bpy.ops.musclerig.bake() == {"FINISHED"}
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    # Reopened here: the stored binding gives the same shape key.
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    scene = bpy.context.scene
    char = bpy.data.objects["Character"]
    for f in (30, 15, 1):
        scene.frame_set(f)
        co = np.array([d.co[:] for d in char.data.shape_keys.key_blocks[key].data])
        assert np.abs(co - live[f]).max() < 1e-6, f
    # Rendered from the bake in a fresh process, as a farm would.
    rendered, _ = render_in_subprocess(blend, 1, 30, tmp_path / "r.npz", extra=("--object", "Character",
                                                                               "--shape-key", key))
    for f in (1, 15, 30):
        assert np.abs(rendered[f] - live[f]).max() < 1e-6, f


def test_unbinding_restores_the_mesh_exactly(addon):
    arm, biceps, char = biceps_and_sleeve()
    scene = bpy.context.scene
    co = np.array([v.co[:] for v in char.data.vertices])
    scene.frame_set(20)
    posed = evaluated(char)
    bpy.context.view_layer.objects.active = char
    assert bpy.ops.musclerig.bind_to_muscles() == {"FINISHED"}
    assert char.musclerig_bound.mode == 1  # Ride (the fat layer's Unbind: test_bind_fat_in_blender.py)
    scene.frame_set(30)
    assert np.abs(evaluated(char) - posed).max() > 0.001
    assert bpy.ops.musclerig.unbind_from_muscles() == {"FINISHED"}
    assert char.data.shape_keys is None and "musclerig_binding" not in char
    assert np.array_equal(np.array([v.co[:] for v in char.data.vertices]), co)
    scene.frame_set(20)
    assert np.array_equal(evaluated(char), posed)
    # A mesh with shape keys of its own keeps them, and its Basis, untouched.
    char.shape_key_add(name="Basis")
    smile = char.shape_key_add(name="Smile")
    smile.data[0].co.x += 0.01
    assert bpy.ops.musclerig.bind_to_muscles() == {"FINISHED"}
    assert bpy.ops.musclerig.unbind_from_muscles() == {"FINISHED"}
    assert [k.name for k in char.data.shape_keys.key_blocks] == ["Basis", "Smile"]


def test_a_mesh_the_muscles_cannot_push_is_said_by_name(addon):
    arm, biceps, char = biceps_and_sleeve()
    char.modifiers.remove(char.modifiers["Armature"])
    bpy.context.view_layer.objects.active = char
    with pytest.raises(RuntimeError, match="mesh 'Character' has no Armature modifier"):
        bpy.ops.musclerig.bind_to_muscles()
    assert char.data.shape_keys is None


def test_a_mapped_rigify_character_is_pushed_by_its_biceps(addon):
    from muscle_scenes import rigify_biceps
    arm, biceps = rigify_biceps(frames=16, flex_end=12)
    scene = bpy.context.scene
    scene.frame_set(1)
    # A sleeve round the upper arm bone the biceps spans, weighted to it.
    ob = biceps.musclerig_muscle.lines[0].points[0].target.parent_bone
    bone = arm.pose.bones[ob]
    head, tail = np.array(arm.matrix_world @ bone.head), np.array(arm.matrix_world @ bone.tail)
    r = biceps.dimensions.x * 0.8 + 0.01
    d = (tail - head) / np.linalg.norm(tail - head)
    u = np.cross(d, (0.0, 1.0, 0.0))
    u /= np.linalg.norm(u)
    v = np.cross(d, u)
    verts = [head + t * (tail - head) + r * (math.cos(a) * u + math.sin(a) * v)
             for t in np.linspace(0.2, 0.9, 8) for a in np.linspace(0, 2 * math.pi, 24, endpoint=False)]
    faces = [(24 * i + k, 24 * i + (k + 1) % 24, 24 * (i + 1) + (k + 1) % 24, 24 * (i + 1) + k)
             for i in range(7) for k in range(24)]
    me = bpy.data.meshes.new("Sleeve")
    me.from_pydata([tuple(p) for p in verts], [], faces)
    obj = bpy.data.objects.new("Sleeve", me)
    scene.collection.objects.link(obj)
    obj.vertex_groups.new(name=ob).add(list(range(len(verts))), 1.0, "REPLACE")
    obj.modifiers.new("Armature", "ARMATURE").object = arm
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.musclerig.bind_to_muscles() == {"FINISHED"}, obj.musclerig_bound.error
    scene.frame_set(1)
    rest = np.array([d.co[:] for d in obj.data.shape_keys.key_blocks[obj.musclerig_bound.key_name].data])
    scene.frame_set(12)
    flexed = np.array([d.co[:] for d in obj.data.shape_keys.key_blocks[obj.musclerig_bound.key_name].data])
    assert obj.musclerig_bound.error == ""
    assert np.linalg.norm(flexed - rest, axis=1).max() > 0.001  # the flexing biceps pushes the sleeve


def test_scale_edits_and_a_deleted_muscle(addon):
    """The push is the bulge in the world whatever the mesh object's scale; edits to the mesh after
    binding show; a muscle deleted after binding stops pushing, and says so."""
    from mathutils import Matrix

    from addon import status
    pushes = {}
    for scale in (1.0, 0.5):
        from blender_env import reset_scene
        reset_scene()
        arm, biceps, char = biceps_and_sleeve()
        scene = bpy.context.scene
        if scale != 1.0:  # the same mesh in the world, its object scaled and its vertices grown to match
            co = np.array([v.co[:] for v in char.data.vertices])
            M = np.array(char.matrix_world)
            for v, c in zip(char.data.vertices, co):
                v.co = c / scale
            char.matrix_world = char.matrix_world @ Matrix.Diagonal((scale, scale, scale, 1.0))
            assert np.allclose(evaluated(char)[:5], (co @ M[:3, :3].T + M[:3, 3])[:5], atol=1e-6)
        before = evaluated(char)
        bpy.context.view_layer.objects.active = char
        assert bpy.ops.musclerig.bind_to_muscles() == {"FINISHED"}
        scene.frame_set(30)
        pushes[scale] = np.linalg.norm(evaluated(char) - before, axis=1).max()
    assert pushes[0.5] == pytest.approx(pushes[1.0], rel=1e-3), pushes
    # An edit to the mesh (its reference shape) after binding shows.
    ref = char.data.shape_keys.reference_key
    moved = ref.data[-1].co.copy()
    ref.data[-1].co.x += 0.01
    char.data.vertices[-1].co.x += 0.01
    scene.frame_set(29)
    scene.frame_set(30)
    assert evaluated(char)[-1][0] - before[-1][0] == pytest.approx(0.01 * 0.5, abs=1e-5)
    ref.data[-1].co = moved
    # The muscle deleted: the mesh stops following it, and the panel says why.
    bpy.data.objects.remove(biceps)
    scene.frame_set(29)
    scene.frame_set(30)
    assert np.abs(evaluated(char)[:-1] - before[:-1]).max() < 1e-6
    assert "biceps" in status.WARNINGS.get(char.name, ""), status.WARNINGS


def test_absolute_keys_are_refused_and_a_mirror_first_is_warned(addon):
    from addon.skin import bind
    arm, biceps, char = biceps_and_sleeve()
    bpy.context.view_layer.objects.active = char
    char.shape_key_add(name="Basis")
    char.data.shape_keys.use_relative = False
    with pytest.raises(RuntimeError, match="mesh 'Character' has absolute shape keys"):
        bpy.ops.musclerig.bind_to_muscles()
    char.data.shape_keys.use_relative = True
    mirror = char.modifiers.new("Mirror", "MIRROR")
    char.modifiers.move(len(char.modifiers) - 1, 0)
    assert any("Mirror modifier 'Mirror' comes before the Armature" in w for w in bind.setup_warnings(char))
    char.modifiers.remove(mirror)
    assert bind.setup_warnings(char) == []
