"""The skin in the real bpy: made over a BODY skeleton's default primitives (or a mapped Rigify rig),
regenerated as the character walks, turns and bends, closed and clean, groups keeping a bent arm
apart, pushed out by a bulging muscle; and the messages for set-ups it cannot use."""

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="bpy (Blender as a module) is part of the dev environment; see make setup")

import musclerig_native as N  # noqa: E402

from muscle_scenes import mesh_coords, upper_arm_cells, upper_arm_extent, world_vertices  # noqa: E402
from addon import compat  # noqa: E402  (F-Curves of Blender 4.5 and 5.x alike)


def body_with_skin(frames=48):
    """BODY, its default primitives and a skin; the armature keyed at frame 1."""
    assert bpy.ops.musclerig.add_body_skeleton() == {"FINISHED"}
    arm = bpy.context.active_object
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, frames
    assert bpy.ops.musclerig.add_body_primitives(armature=arm.name) == {"FINISHED"}
    bpy.context.view_layer.objects.active = arm
    assert bpy.ops.musclerig.make_skin(armature=arm.name) == {"FINISHED"}
    return arm, bpy.data.objects["Skin"]


def key_dofs(arm, frame, values):
    from addon.skeleton.armature import set_dofs
    set_dofs(arm, values)
    for name in values:
        item = arm.data.musclerig.dofs[name]
        fc = arm.pose.bones[item.bone]
        fc.keyframe_insert("rotation_euler", index=item.channel, frame=frame)


def faces(skin):
    F = np.empty(3 * len(skin.data.polygons), dtype=np.int32)
    skin.data.polygons.foreach_get("vertices", F)
    return F.reshape(-1, 3)


def volume(V, F):
    return float(np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6)


def winding(V, F, p):
    a, b, c = V[F[:, 0]] - p, V[F[:, 1]] - p, V[F[:, 2]] - p
    la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
    num = np.einsum("ij,ij->i", a, np.cross(b, c))
    den = la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", b, c) * la + \
        np.einsum("ij,ij->i", c, a) * lb
    return float(2 * np.arctan2(num, den).sum() / (4 * math.pi))


def test_the_skin_is_closed_and_clean_as_the_body_walks_turns_and_bends(addon):
    from addon import status
    arm, skin = body_with_skin()
    scene = bpy.context.scene
    key_dofs(arm, 1, {"r_elbow_flexion": 0.0, "l_elbow_flexion": 0.0, "r_knee_flexion": 0.0, "l_knee_flexion": 0.0})
    key_dofs(arm, 20, {"r_elbow_flexion": 2.5, "l_elbow_flexion": 2.5, "r_knee_flexion": 0.0, "l_knee_flexion": 0.0})
    key_dofs(arm, 40, {"r_elbow_flexion": 0.0, "l_elbow_flexion": 0.0, "r_knee_flexion": -2.6, "l_knee_flexion": -2.6})
    arm.keyframe_insert("location", frame=1)
    arm.keyframe_insert("rotation_euler", frame=1)
    arm.location.x += 2.0
    arm.rotation_euler.z += math.pi / 2
    arm.keyframe_insert("location", frame=40)
    arm.keyframe_insert("rotation_euler", frame=40)
    F = faces(skin)
    report = N.mesh_edge_report(F)
    assert report["closed"], report
    for frame in (1, 20, 40):
        scene.frame_set(frame)
        assert skin.musclerig_skin.error == "", skin.musclerig_skin.error
        assert "Skin" not in status.WARNINGS, status.WARNINGS.get("Skin")
        V = world_vertices(skin)
        assert volume(V, F) > 0.03, frame  # tens of litres, outward (m^3)
        cuts = N.mesh_self_intersections(V * 1000, F)
        assert len(cuts) == 0, f"{len(cuts)} pairs of faces cut each other at frame {frame}"
    # The skin rides with the rig: in the armature's frame the elbows' pose looks as it would standing still.
    scene.frame_set(40)
    moving = world_vertices(skin) @ np.array(arm.matrix_world)[:3, :3] - \
        np.array(arm.matrix_world)[:3, 3] @ np.array(arm.matrix_world)[:3, :3]
    for fc in compat.fcurves(arm):
        if fc.data_path in ("location", "rotation_euler"):
            for k in fc.keyframe_points:
                k.co.y = fc.keyframe_points[0].co.y
    scene.frame_set(39)
    scene.frame_set(40)
    still = world_vertices(skin) @ np.array(arm.matrix_world)[:3, :3] - \
        np.array(arm.matrix_world)[:3, 3] @ np.array(arm.matrix_world)[:3, :3]
    assert np.abs(moving - still).max() < 1e-6  # metres: a micron


def test_a_frame_is_the_same_however_it_is_reached(addon):
    arm, skin = body_with_skin()
    scene = bpy.context.scene
    key_dofs(arm, 1, {"r_elbow_flexion": 0.0})
    key_dofs(arm, 30, {"r_elbow_flexion": 2.0})
    scene.frame_set(12)
    first = mesh_coords(skin).copy()
    for f in (30, 3, 25, 1):
        scene.frame_set(f)
    scene.frame_set(12)
    assert np.array_equal(mesh_coords(skin), first)
    scene.frame_set(30)
    assert np.abs(mesh_coords(skin) - first).max() > 0.01  # it moved with the elbow


def test_groups_keep_a_bent_arm_and_leg_from_being_bridged(addon):
    from addon.skeleton.armature import set_dofs
    arm, skin = body_with_skin()
    # Bent far enough that the flesh of the two halves no longer meets (at the limits, 2.5 and -2.6,
    # it touches: there the walking test checks that the skin does not cut itself).
    set_dofs(arm, {"r_elbow_flexion": 2.0, "l_knee_flexion": -2.0})
    bpy.context.scene.frame_set(1)
    bones = arm.pose.bones
    mw = arm.matrix_world
    V, F = world_vertices(skin), faces(skin)
    for a, b, c in (("r_shoulder", "r_elbow", "r_wrist"), ("l_hip", "l_knee", "l_ankle")):
        S, E, W = (np.array(mw @ bones[n].head) for n in (a, b, c))
        gap = 0.5 * (0.5 * (S + E) + 0.5 * (E + W))  # in the bend, between the two halves' middles
        assert abs(winding(V, F, gap)) < 0.05, b
        assert winding(V, F, 0.5 * (S + E)) > 0.9, a  # while the upper half itself is inside
        assert winding(V, F, 0.5 * (E + W)) > 0.9, c


def test_the_skin_over_a_bulging_biceps_moves_out_by_about_the_bulge(addon):
    arm, skin = body_with_skin(frames=30)
    scene = bpy.context.scene
    # A slim upper arm, so that the biceps is what the front of the arm's contours meet.
    upper = bpy.data.objects[f"{arm.name}_r_upper_arm"]
    from addon.skin import sources
    c, q, axes = sources.element_shape(upper)
    sources.set_element_shape(upper, c, q, (0.028, 0.028, axes[2]))
    scene.frame_set(1)
    assert bpy.ops.musclerig.add_ellipsoid_muscle(armature=arm.name, origin_bone="r_shoulder",
                                                  insertion_bone="r_elbow", radius=0.03, offset=0.0,
                                                  name="biceps") == {"FINISHED"}
    biceps = bpy.data.objects["biceps"]
    s = biceps.musclerig_muscle
    s.mode = "QUASI_STATIC"
    biceps.musclerig_part.groups = {"RIGHT_UPPER_ARM"}
    s.activation = 0.0
    s.keyframe_insert("activation", frame=1)
    s.activation = 1.0
    s.keyframe_insert("activation", frame=30)
    scene.frame_set(1)
    assert skin.musclerig_skin.error == "", skin.musclerig_skin.error

    m0, skin0 = upper_arm_extent(arm, biceps), world_vertices(skin)
    scene.frame_set(30)
    m1, skin1 = upper_arm_extent(arm, biceps), world_vertices(skin)
    c0, t0, r0 = upper_arm_cells(arm, skin0)
    _, _, r1 = upper_arm_cells(arm, skin1)
    # Skin vertices along the biceps' belly that rest on it (within 2 mm of its surface) before it bulges.
    over = (t0 > 0.35) & (t0 < 0.75) & (np.abs(r0 - m0[c0]) < 0.002)
    assert over.sum() > 20, over.sum()
    bulge = m1[c0[over]] - m0[c0[over]]
    assert np.median(bulge) > 0.002, np.median(bulge)  # the activated biceps thickens by millimetres
    out = r1[over] - r0[over]
    assert 0.7 < np.median(out) / np.median(bulge) < 1.4, (np.median(out), np.median(bulge))
    assert (out[bulge > 0.002] > 0.001).mean() > 0.9  # where it bulges the skin goes out with it
    # Far from the arm nothing moved at all (the legs' contours never sample it).
    left_foot = skin0[:, 2] < 0.3
    assert np.array_equal(skin0[left_foot], skin1[left_foot])


def test_set_ups_the_skin_cannot_use_are_said_by_name(addon):
    from addon import status
    arm, skin = body_with_skin()
    scene = bpy.context.scene
    # A ray that hits nothing: the right forearm's volume dragged away leaves a gap, said by name.
    from addon.skin import sources
    forearm = bpy.data.objects[f"{arm.name}_r_forearm"]
    c, q, axes = sources.element_shape(forearm)
    sources.set_element_shape(forearm, (c[0] + 1.0, c[1], c[2]), q, axes)
    scene.frame_set(1)
    assert skin.musclerig_skin.error == ""
    warning = status.WARNINGS.get("Skin", "")
    assert "hit nothing" in warning and "contour" in warning and "right_lower_arm" in warning, warning
    assert "Ray Length" in warning, warning
    sources.set_element_shape(forearm, c, q, axes)
    scene.frame_set(2)
    assert "Skin" not in status.WARNINGS
    # A group with nothing in it: the left forearm's and hand's primitives deleted.
    for name in ("l_forearm", "l_hand"):
        bpy.data.objects.remove(bpy.data.objects[f"{arm.name}_{name}"])
    scene.frame_set(3)
    msg = skin.musclerig_skin.error
    assert "skin 'Skin'" in msg and "left_lower_arm" in msg and "nothing in them" in msg, msg
    # A primitive whose bone was deleted.
    skin.musclerig_skin.error = ""
    prim = bpy.data.objects[f"{arm.name}_r_thigh"]
    prim.parent_bone = "no such bone"
    scene.frame_set(4)
    msg = skin.musclerig_skin.error
    assert "primitive 'BODY_r_thigh'" in msg and "no such bone" in msg, msg


def test_a_mapped_rigify_rig_gets_a_skin(addon):
    from blender_env import enable_rigify
    enable_rigify()
    bpy.ops.object.armature_human_metarig_add()
    arm = bpy.context.active_object
    assert bpy.ops.musclerig.map_armature() == {"FINISHED"}
    assert bpy.ops.musclerig.add_body_primitives(armature=arm.name) == {"FINISHED"}
    assert bpy.ops.musclerig.make_skin(armature=arm.name) == {"FINISHED"}
    skin = bpy.data.objects["Skin"]
    bpy.context.scene.frame_set(1)
    assert skin.musclerig_skin.error == "", skin.musclerig_skin.error
    V, F = world_vertices(skin), faces(skin)
    assert N.mesh_edge_report(F)["closed"]
    assert volume(V, F) > 0.02
    lo, hi = V.min(0), V.max(0)
    assert hi[2] - lo[2] > 1.5  # covers the rig from head to toes


def mixamo_rig():
    """An armature with Mixamo's bone names and a human's proportions (Z up, facing -Y, metres)."""
    data = bpy.data.armatures.new("Mixamo")
    arm = bpy.data.objects.new("Mixamo", data)
    bpy.context.scene.collection.objects.link(arm)
    bpy.context.view_layer.objects.active = arm
    bpy.ops.object.mode_set(mode="EDIT")

    def bone(name, head, tail, parent=None):
        b = data.edit_bones.new("mixamorig:" + name)
        b.head, b.tail = head, tail
        if parent:
            b.parent = data.edit_bones["mixamorig:" + parent]
    bone("Hips", (0, 0, 0.98), (0, 0, 1.08))
    for name, z0, z1, parent in (("Spine", 1.08, 1.2, "Hips"), ("Spine1", 1.2, 1.32, "Spine"),
                                 ("Spine2", 1.32, 1.46, "Spine1"), ("Neck", 1.5, 1.58, "Spine2"),
                                 ("Head", 1.58, 1.75, "Neck"), ("HeadTop_End", 1.75, 1.8, "Head")):
        bone(name, (0, 0, z0), (0, 0, z1), parent)
    for side, x in (("Left", 1), ("Right", -1)):
        for name, head, tail, parent in (
                ("Shoulder", (0.04, 0, 1.44), (0.16, 0, 1.44), "Spine2"),
                ("Arm", (0.17, 0, 1.43), (0.43, 0, 1.25), "Shoulder"),
                ("ForeArm", (0.43, 0, 1.25), (0.62, -0.02, 1.06), "Arm"),
                ("Hand", (0.62, -0.02, 1.06), (0.69, -0.03, 0.99), "ForeArm"),
                ("HandIndex1", (0.69, -0.03, 0.99), (0.72, -0.03, 0.96), "Hand"),
                ("UpLeg", (0.09, 0, 0.95), (0.09, 0.01, 0.52), "Hips"),
                ("Leg", (0.09, 0.01, 0.52), (0.09, 0.03, 0.09), "UpLeg"),
                ("Foot", (0.09, 0.03, 0.09), (0.09, -0.09, 0.02), "Leg"),
                ("ToeBase", (0.09, -0.09, 0.02), (0.09, -0.16, 0.02), "Foot"),
                ("Toe_End", (0.09, -0.16, 0.02), (0.09, -0.2, 0.02), "ToeBase")):
            bone(side + name, (head[0] * x, head[1], head[2]), (tail[0] * x, tail[1], tail[2]),
                 parent if parent in ("Spine2", "Hips") else side + parent)
    bpy.ops.object.mode_set(mode="OBJECT")
    return arm


def test_a_mapped_mixamo_rig_gets_a_skin_that_bends_clean(addon):
    from addon import status
    arm = mixamo_rig()
    assert bpy.ops.musclerig.map_armature() == {"FINISHED"}
    assert bpy.ops.musclerig.add_body_primitives(armature=arm.name) == {"FINISHED"}
    assert bpy.ops.musclerig.make_skin(armature=arm.name) == {"FINISHED"}
    skin = bpy.data.objects["Skin"]
    scene = bpy.context.scene
    scene.frame_set(1)
    F = faces(skin)
    assert N.mesh_edge_report(F)["closed"]
    for bent in (False, True):
        if bent:  # an elbow and a knee bent
            for name, angle in (("mixamorig:LeftForeArm", 1.5), ("mixamorig:RightLeg", -1.5)):
                pb = arm.pose.bones[name]
                pb.rotation_mode = "XYZ"
                pb.rotation_euler.x = angle
            scene.frame_set(2)
        assert skin.musclerig_skin.error == "", skin.musclerig_skin.error
        assert "Skin" not in status.WARNINGS, status.WARNINGS.get("Skin")  # no ray hit nothing
        V = world_vertices(skin)
        assert len(N.mesh_self_intersections(V * 1000, F)) == 0, bent
        assert volume(V, F) > 0.03
    assert V[:, 2].max() - V[:, 2].min() > 1.7  # head to toes


def test_a_saved_file_regenerates_the_same_skin_after_reopening(addon, tmp_path):
    arm, skin = body_with_skin()
    scene = bpy.context.scene
    key_dofs(arm, 1, {"r_elbow_flexion": 0.0, "l_knee_flexion": 0.0})
    key_dofs(arm, 20, {"r_elbow_flexion": 1.8, "l_knee_flexion": -1.5})
    scene.frame_set(12)
    before = mesh_coords(skin).copy()
    path = tmp_path / "skin.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.open_mainfile(filepath=str(path))
    scene = bpy.context.scene
    skin = bpy.data.objects["Skin"]
    scene.frame_set(1)
    scene.frame_set(12)
    assert skin.musclerig_skin.error == ""
    assert np.abs(mesh_coords(skin) - before).max() < 1e-6


def test_an_animation_render_shows_every_frame_s_skin(addon, tmp_path):
    """`blender -b shot.blend -a` on a walking, turning body: the skin rendered at each frame is the
    one the frame shows live (a render's depsgraph plays the frames without moving the original
    objects, so the primitives, hidden in renders, are placed through their bones)."""
    from muscle_scenes import key_travel, render_in_subprocess, stage_render
    arm, skin = body_with_skin(frames=6)
    scene = bpy.context.scene
    key_dofs(arm, 1, {"r_elbow_flexion": 0.0, "l_knee_flexion": 0.0})
    key_dofs(arm, 6, {"r_elbow_flexion": 1.6, "l_knee_flexion": -1.2})
    key_travel(arm, 1, 6, 0.8, math.pi / 2)
    live = {}
    for f in range(1, 7):
        scene.frame_set(f)
        live[f] = mesh_coords(skin).copy()
    assert np.abs(live[6] - live[1]).max() > 0.05
    stage_render(scene, tmp_path)
    scene.frame_set(6)  # saved at the last frame: the others must not show it
    blend = tmp_path / "skin_walk.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    rendered, _ = render_in_subprocess(blend, 1, 6, tmp_path / "r.npz", extra=("--object", "Skin"))
    assert sorted(rendered) == list(range(1, 7))
    for f in range(1, 7):
        assert np.abs(rendered[f] - live[f]).max() < 1e-5, f
