"""Muscles that move with their character (real bpy): the rig's own travel, turn and scale are
carried exactly, shapes stay on their line and settle, quasi-static frames have no history, and
set-ups MuscleRig cannot simulate faithfully are said, not done silently. Measured on the meshes."""

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="bpy (Blender as a module) is part of the dev environment; see make setup")

from muscle_scenes import (body_arm, in_frame_of, mesh_coords, render_in_subprocess, rigify_biceps,  # noqa: E402
                           stage_render, world_vertices)
from addon import compat  # noqa: E402  (F-Curves of Blender 4.5 and 5.x alike)

FLEX = [(1, 0.0), (48, 2.0)]          # the elbow 0 -> 2 rad over two seconds, then held
TRAVEL = (1, 48, 2.0, math.pi / 2)    # meanwhile the whole rig walks 2 m and turns 90 degrees
FPS = 24


def play_in_origin_frame(obj, frames):
    """Per frame, the muscle's vertices (mm) in the frame of its origin point, which moves rigidly
    with the origin bone: the same joint motion gives the same numbers wherever the rig stands."""
    origin = obj.musclerig_muscle.lines[0].points[0].target
    out = []
    for f in frames:
        bpy.context.scene.frame_set(f)
        out.append(in_frame_of(obj, origin))
    return out


@pytest.mark.parametrize("mode", ["DYNAMIC", "QUASI_STATIC"])
def test_a_rig_that_walks_and_turns_carries_its_muscles_exactly(addon, mode):
    from blender_env import reset_scene
    arm, obj = body_arm(FLEX, mode=mode)
    still = play_in_origin_frame(obj, range(1, 97))
    start = world_vertices(obj)
    reset_scene()
    arm, obj = body_arm(FLEX, travel=TRAVEL, mode=mode)
    bpy.context.scene.frame_set(1)
    walking = play_in_origin_frame(obj, range(1, 97))
    assert obj.musclerig_muscle.error == ""
    moved = np.linalg.norm(world_vertices(obj).mean(axis=0) - start.mean(axis=0))
    assert moved > 1.0  # metres: the muscle went with its rig (the armature travelled 2 m and turned)
    diff = max(float(np.abs(a - b).max()) for a, b in zip(still, walking))
    assert diff < 1.0, f"{mode}: the travelling rig's muscle differs by {diff:.3f} mm in its line's frame"
    assert np.abs(still[47] - still[0]).max() > 5.0  # and the flexion did deform it


def test_jiggle_lags_behind_a_moving_rig_and_settles_once_it_stops(addon):
    from blender_env import reset_scene
    arm, obj = body_arm(FLEX, mode="DYNAMIC", jiggle=1.0)
    still = play_in_origin_frame(obj, range(1, 97))
    reset_scene()
    arm, obj = body_arm(FLEX, travel=TRAVEL, mode="DYNAMIC", jiggle=1.0)
    walking = play_in_origin_frame(obj, range(1, 97))
    diff = [float(np.abs(a - b).max()) for a, b in zip(still, walking)]
    assert max(diff[:48]) > 1.0              # the rig's acceleration is felt as inertia
    assert max(diff[48 + FPS:]) < 1.0, diff  # and a second after the rig stops it is gone
    assert all(math.isfinite(d) for d in diff)


def _line_offsets(obj):
    """Each slice centroid's distance (mm) from the action line, and the rest radius (mm)."""
    from addon.muscle import runtime
    rt = runtime.RUNTIME[obj.name]
    g, x = rt.grid, rt.muscle.world_positions()
    pts = [np.array(p.target.matrix_world.translation) * 1000 for p in obj.musclerig_muscle.lines[0].points]
    rest = g.nodes.astype(np.float64)
    axis = (rest[-1] - rest[0]) / np.linalg.norm(rest[-1] - rest[0])
    ring = rest[1:-1] - rest[0]
    radius = float(np.linalg.norm(ring - np.outer(ring @ axis, axis), axis=1).max())
    offsets = []
    for k in range(g.slices):
        c = x[1 + k * g.points:1 + (k + 1) * g.points].mean(axis=0)
        d = min(_segment_distance(c, a, b) for a, b in zip(pts, pts[1:]))
        offsets.append(d)
    return np.array(offsets), radius


def _segment_distance(p, a, b):
    d = b - a
    t = np.clip(np.dot(p - a, d) / np.dot(d, d), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + t * d)))


def _flex_and_hold(obj, last=120):
    """Plays to `last`; returns per frame (largest vertex move since the frame before in mm,
    largest slice-centroid offset from the line as a fraction of the rest radius)."""
    rows, prev = [], None
    for f in range(1, last + 1):
        bpy.context.scene.frame_set(f)
        v = world_vertices(obj) * 1000
        offsets, radius = _line_offsets(obj)
        rows.append((0.0 if prev is None else float(np.abs(v - prev).max()), float(offsets.max() / radius)))
        prev = v
    return rows, prev


@pytest.mark.parametrize("control_point", [False, True], ids=["straight", "bent_by_a_control_point"])
def test_a_held_pose_settles_on_its_line_whatever_the_path(addon, control_point):
    from blender_env import reset_scene
    ends = {}
    for path, keys in (("direct", FLEX), ("overshoot", [(1, 0.0), (30, 2.4), (48, 2.0)])):
        reset_scene()
        arm, obj = body_arm(keys, mode="DYNAMIC")  # the defaults new muscles get, simulated through time
        if control_point:  # midway on the line, riding on the upper arm: the elbow bends the line there
            bpy.context.view_layer.objects.active = obj
            assert bpy.ops.musclerig.add_control_point(bone="r_shoulder") == {"FINISHED"}
        rows, ends[path] = _flex_and_hold(obj)
        assert obj.musclerig_muscle.error == ""
        motion, offset = zip(*rows)
        assert max(motion[48 + FPS:]) < 0.01, f"{path}: still moving a second after the pose holds"
        assert max(offset[40:]) < 0.1, f"{path}: a slice centroid is {max(offset[40:]):.2f} radii off the line"
    radius = _line_offsets(obj)[1]
    assert np.abs(ends["direct"] - ends["overshoot"]).max() < 0.01 * radius


def test_points_added_off_the_line_keep_the_rest_shape_and_rebind_keeps_it_too(addon):
    """A control point or a wrap placed at rest where the straight line would not pass changes the
    line, not the sculpt: the rest shape is laid along the line as it is at rest."""
    from mathutils import Vector
    arm, obj = body_arm(FLEX, frames=48, mode="QUASI_STATIC")
    bpy.context.scene.frame_set(1)
    sculpt = world_vertices(obj)
    pts = [p.target.matrix_world.translation.copy() for p in obj.musclerig_muscle.lines[0].points]
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.musclerig.add_control_point(bone="r_shoulder", use_location=True,
                                               location=(pts[0] + pts[1]) / 2 + Vector((0, -0.025, 0))) == {"FINISHED"}
    across = (pts[1] - pts[0]).cross(Vector((0, 0, 1))).normalized()
    assert bpy.ops.musclerig.add_wrap_surface(bone="r_shoulder", kind="CYLINDER", radius=0.02,
                                              location=pts[0].lerp(pts[1], 0.7) + Vector((0, 0.012, 0)),
                                              axis=across) == {"FINISHED"}
    bpy.context.scene.frame_set(1)
    assert obj.musclerig_muscle.error == ""
    assert np.abs(world_vertices(obj) - sculpt).max() < 1e-5  # metres: the sculpt as it was
    for _ in range(2):  # Rebind at rest changes nothing either, however often
        assert bpy.ops.musclerig.rebind() == {"FINISHED"}
        bpy.context.scene.frame_set(1)
        assert obj.musclerig_muscle.error == ""
        assert np.abs(world_vertices(obj) - sculpt).max() < 1e-5
    bpy.context.scene.frame_set(48)
    assert obj.musclerig_muscle.error == "" and np.abs(world_vertices(obj) - sculpt).max() > 1e-3  # and it moves


def test_a_rigify_arm_bends_without_kinks(addon):
    arm, obj = rigify_biceps(frames=140, flex_end=48)
    rows, _ = _flex_and_hold(obj, last=140)
    assert max(r[1] for r in rows) < 0.1 and max(r[0] for r in rows[48 + FPS:]) < 0.01


def test_quasi_static_frames_need_no_bake_and_no_order(addon, tmp_path):
    arm, obj = body_arm(FLEX, frames=16, travel=(1, 16, 0.5, 0.4), mode="QUASI_STATIC")
    scene = bpy.context.scene
    stage_render(scene, tmp_path)
    expected = {}
    for f in range(1, 17):  # sequential playback in this process
        scene.frame_set(f)
        expected[f] = mesh_coords(obj).copy()
        assert simulation_decision(obj) == "static"
    assert np.abs(expected[16] - expected[1]).max() > 0.002  # it deforms
    for f in (12, 3, 16, 7):  # scrubbing in any order shows the same shapes
        scene.frame_set(f)
        assert np.array_equal(mesh_coords(obj), expected[f]), f
    blend = tmp_path / "shot.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    late, log = render_in_subprocess(blend, 9, 16, tmp_path / "late.npz")  # a farm renders the later chunk first
    early, _ = render_in_subprocess(blend, 1, 8, tmp_path / "early.npz")
    still, _ = render_in_subprocess(blend, 11, 11, tmp_path / "still.npz", still=True)  # F12 on frame 11
    for f in range(1, 17):
        chunk = late if f >= 9 else early
        assert np.array_equal(chunk[f], expected[f]), f"frame {f}: the chunked render differs from playback"
    assert np.array_equal(still[11], expected[11])
    assert "warning" not in log  # nothing to warn about: quasi-static muscles need no bake


def simulation_decision(obj):
    from addon.muscle import runtime
    return runtime.RUNTIME[obj.name].last_decision


@pytest.mark.parametrize("side", ["r", "l"])
@pytest.mark.parametrize("flipped", [False, True])
def test_a_sculpt_laid_either_way_gets_its_origin_on_the_origin_bone(addon, side, flipped):
    """A sculpt along the upper arm, its vertices listed from either end: the origin end is the one
    at the shoulder, whichever way the mesh's principal axis happens to point."""
    import bmesh
    assert bpy.ops.musclerig.add_body_skeleton() == {"FINISHED"}
    arm = bpy.context.active_object
    shoulder, elbow = f"{side}_shoulder", f"{side}_elbow"
    pb = arm.pose.bones[shoulder]
    head, tail = arm.matrix_world @ pb.head, arm.matrix_world @ pb.tail
    a, b = head.lerp(tail, 0.2), head.lerp(tail, 0.9)
    if flipped:
        a, b = b, a
    mesh = bpy.data.meshes.new("sculpt")
    bm = bmesh.new()
    bmesh.ops.create_uvsphere(bm, u_segments=16, v_segments=12, radius=1.0)
    # An egg: thicker at the first end, so the mesh is not symmetric end for end.
    for v in bm.verts:
        v.co.x *= 0.02 * (1.2 if v.co.z < 0 else 0.8)
        v.co.y *= 0.02 * (1.2 if v.co.z < 0 else 0.8)
        v.co.z *= (b - a).length / 2
    bm.to_mesh(mesh)
    bm.free()
    obj = bpy.data.objects.new("sculpt", mesh)
    bpy.context.collection.objects.link(obj)
    from mathutils import Matrix, Vector
    obj.matrix_world = Matrix.Translation((a + b) / 2) @ Vector((0, 0, 1)).rotation_difference(b - a).to_matrix().to_4x4()
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.musclerig.make_muscle(armature=arm.name, origin_bone=shoulder, insertion_bone=elbow) == {"FINISHED"}
    line = obj.musclerig_muscle.lines[0]
    origin, insertion = (p.target.matrix_world.translation for p in (line.points[0], line.points[-1]))
    assert line.points[0].target.parent_bone == shoulder
    assert (origin - head).length < (insertion - head).length, "the origin end is the one nearer the shoulder"
    bpy.context.scene.frame_set(1)
    assert obj.musclerig_muscle.error == ""


# ---- said, not done silently -------------------------------------------------------------------------

def test_an_armature_modifier_on_a_muscle_is_reported(addon):
    arm, obj = rigify_biceps()
    mod = obj.modifiers.new("Armature", "ARMATURE")
    mod.object = arm
    bpy.context.scene.frame_set(2)
    msg = obj.musclerig_muscle.error
    assert "'biceps' has an Armature modifier 'Armature'" in msg and "remove the modifier" in msg, msg
    # Refused when binding too.
    bpy.context.view_layer.objects.active = obj
    with pytest.raises(RuntimeError, match="Armature modifier"):
        bpy.ops.musclerig.make_muscle(armature=arm.name, origin_bone="upper_arm.R", insertion_bone="forearm.R")


def _edit_mode_move(obj, offset):
    import bmesh
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    bm = bmesh.from_edit_mesh(obj.data)
    for v in bm.verts[:10]:
        v.co.x += offset
    bmesh.update_edit_mesh(obj.data)


def test_a_frame_change_in_edit_mode_and_vertices_moved_there(addon):
    from addon import status
    arm, obj = rigify_biceps()
    for f in range(1, 6):
        bpy.context.scene.frame_set(f)
    bpy.context.scene.frame_set(1)  # the sculpt is edited at the pose it was bound in (test_habits.py: not elsewhere)
    _edit_mode_move(obj, 0.01)
    bpy.context.scene.frame_set(6)  # in Edit Mode: not simulated, no traceback, no error
    assert obj.musclerig_muscle.error == ""
    assert "Edit Mode" in status.WARNINGS["biceps"]
    bpy.ops.object.mode_set(mode="OBJECT")
    edited = mesh_coords(obj).copy()
    bpy.context.scene.frame_set(7)
    msg = obj.musclerig_muscle.error
    assert "moved in Edit Mode" in msg and "Rebind" in msg and "'biceps'" in msg, msg
    assert np.array_equal(mesh_coords(obj), edited), "the edit must not be overwritten"
    # Rebind: the edited shape is the new rest shape, and it simulates again from there.
    assert bpy.ops.musclerig.rebind() == {"FINISHED"}
    bpy.context.scene.frame_set(7)
    assert obj.musclerig_muscle.error == ""
    assert np.abs(mesh_coords(obj) - edited).max() < 1e-4  # the rebound pose shows the edited shape
    bpy.context.scene.frame_set(40)
    assert obj.musclerig_muscle.error == "" and np.abs(mesh_coords(obj) - edited).max() > 1e-3


def test_edits_made_without_a_frame_change_are_found_too(addon):
    arm, obj = rigify_biceps()
    bpy.context.scene.frame_set(3)
    _edit_mode_move(obj, -0.008)
    bpy.context.evaluated_depsgraph_get().update()  # the depsgraph sees the object in Edit Mode
    bpy.ops.object.mode_set(mode="OBJECT")
    edited = mesh_coords(obj).copy()
    bpy.context.scene.frame_set(4)
    assert "moved in Edit Mode" in obj.musclerig_muscle.error
    assert np.array_equal(mesh_coords(obj), edited)


def test_a_scaled_armature_scales_its_muscles(addon):
    from blender_env import reset_scene
    arm, obj = body_arm(FLEX, frames=48)
    plain = play_in_origin_frame(obj, [1, 24, 48])
    plain_volume = _world_volume(obj)
    reset_scene()
    arm, obj = body_arm(FLEX, frames=48)
    arm.scale = (2.0, 2.0, 2.0)
    scaled = play_in_origin_frame(obj, [1, 24, 48])  # the origin frame has the scale: same numbers
    assert obj.musclerig_muscle.error == ""
    assert max(float(np.abs(a - b).max()) for a, b in zip(plain, scaled)) < 1e-3
    assert _world_volume(obj) == pytest.approx(8 * plain_volume, rel=1e-3)  # twice as long, as thick and as deep
    arm.scale = (1.0, 1.0, 2.0)
    bpy.context.scene.frame_set(10)
    msg = obj.musclerig_muscle.error
    assert "armature 'BODY' has a non-uniform scale (1.0, 1.0, 2.0)" in msg and "same scale on X, Y and Z" in msg, msg


def _world_volume(obj):
    from addon.muscle import runtime
    v = world_vertices(obj)
    f = runtime.mesh_triangles(obj.data)
    return float(np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])).sum() / 6)


def test_absurd_parameters_are_refused_by_name_not_clamped(addon):
    arm, obj = rigify_biceps()
    s = obj.musclerig_muscle
    bpy.context.scene.frame_set(1)
    s.total_mass = -1.0
    assert s.total_mass == -1.0  # kept as typed: refused, not silently clamped
    bpy.context.scene.frame_set(2)
    assert "TOTAL MASS = -1 is out of range" in s.error and "'biceps'" in s.error, s.error
    s.total_mass, s.error = 20.0, ""
    s.slices = 0
    bpy.context.scene.frame_set(3)
    assert "DEGREE OF SUBDIVISION IN Y = 0 is out of range" in s.error, s.error
    s.slices, s.error = 12, ""
    s.jiggle = 3.0
    bpy.context.scene.frame_set(4)
    assert "JIGGLE = 3 is out of range (0 to 1)" in s.error, s.error


def test_a_render_of_unbaked_dynamic_muscles_warns_in_the_log(addon, tmp_path):
    arm, obj = rigify_biceps(frames=4, flex_end=4)
    stage_render(bpy.context.scene, tmp_path)
    blend = tmp_path / "shot.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    _, log = render_in_subprocess(blend, 1, 2, tmp_path / "frames.npz")
    assert "MuscleRig: warning: muscle 'biceps' is dynamic and not baked" in log and "Quasi-Static" in log, log


def test_a_linked_duplicate_is_reported_and_the_original_keeps_working(addon):
    arm, obj = rigify_biceps()
    dup = obj.copy()  # Alt+D: a new object sharing the mesh
    bpy.context.collection.objects.link(dup)
    for f in range(1, 4):
        bpy.context.scene.frame_set(f)
    msg = dup.musclerig_muscle.error
    assert f"muscle '{dup.name}' shares its mesh 'biceps' with muscle 'biceps'" in msg and "Make Single User" in msg
    assert obj.musclerig_muscle.error == ""


def test_remaking_or_deleting_a_muscle_leaves_no_points_behind(addon):
    from addon.muscle.binding import orphan_points
    arm, obj = rigify_biceps()
    helpers = lambda: sorted(o.name for o in bpy.data.objects if o.get("musclerig_point"))  # noqa: E731
    assert helpers() == ["biceps.insertion", "biceps.origin"]
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.musclerig.make_muscle(armature=arm.name, origin_bone="upper_arm.R",
                                         insertion_bone="forearm.R") == {"FINISHED"}
    assert len(helpers()) == 2 and not orphan_points(bpy.context.scene)  # the old points went with the old line
    bpy.data.objects.remove(obj)  # deleted the way X does: its points are left, and said so
    scene = bpy.context.scene
    assert len(orphan_points(scene)) == 2
    assert bpy.ops.musclerig.remove_orphan_points() == {"FINISHED"}
    assert helpers() == []
    arm2, obj2 = rigify_biceps(name="other")
    bpy.context.view_layer.objects.active = obj2
    assert bpy.ops.musclerig.delete_muscle() == {"FINISHED"}
    assert "other" not in bpy.data.objects and helpers() == []


def test_a_muscle_object_moved_off_its_bones_stays_on_them_and_says_so(addon):
    from addon import status
    arm, obj = rigify_biceps()
    for f in range(1, 6):
        bpy.context.scene.frame_set(f)
    before = world_vertices(obj)
    obj.location.x += 0.3
    bpy.context.scene.frame_set(4)
    bpy.context.scene.frame_set(5)
    assert "moved after binding" in status.WARNINGS.get("biceps", ""), status.WARNINGS
    assert np.abs(world_vertices(obj) - before).max() < 1e-6  # drawn where its bones are
    obj.location.x -= 0.3
    bpy.context.scene.frame_set(6)
    assert "biceps" not in status.WARNINGS


def test_lengths_follow_the_scene_units(addon):
    from blender_env import reset_scene
    from addon.muscle.properties import MuscleRigActionLine, MuscleRigMuscle, MuscleRigWrap
    for cls, name in ((MuscleRigActionLine, "tendon_origin"), (MuscleRigActionLine, "tendon_insertion"),
                      (MuscleRigWrap, "radius"), (MuscleRigMuscle, "length_stepsize")):
        assert cls.bl_rna.properties[name].unit == "LENGTH", name
    for op, name in (("add_wrap_surface", "radius"), ("add_ellipsoid_muscle", "radius"),
                     ("add_ellipsoid_muscle", "offset")):
        assert getattr(bpy.ops.musclerig, op).get_rna_type().properties[name].unit == "LENGTH", (op, name)
    # A scene in millimetres (1 unit = 1 mm) simulates the same muscle, in mm, as one in metres.
    arm, obj = body_arm(FLEX, frames=30, mode="QUASI_STATIC")
    metres = play_in_origin_frame(obj, [30])[0]
    reset_scene()
    bpy.context.scene.unit_settings.scale_length = 0.001
    bpy.context.scene.unit_settings.length_unit = "MILLIMETERS"
    arm, obj = body_arm(FLEX, frames=30, mode="QUASI_STATIC", radius=25.0)
    origin = obj.musclerig_muscle.lines[0].points[0].target
    bpy.context.scene.frame_set(30)
    mm = in_frame_of(obj, origin) / 1000.0  # units are mm here already
    assert obj.musclerig_muscle.error == "" and np.abs(mm - metres).max() < 1e-3


def test_muscles_saved_with_lengths_in_mm_are_converted_on_load(addon, tmp_path):
    from addon.muscle.properties import MUSCLE_DATA_VERSION
    arm, obj = rigify_biceps()
    s = obj.musclerig_muscle
    bpy.context.scene.frame_set(1)
    before = world_vertices(obj)
    # As the first version saved it: lengths in mm, the rest ends in mm on the muscle, none on the points.
    s.data_version = 1
    s.lines[0].tendon_insertion = 36.0
    s.length_stepsize = 5.0
    ends = [p.target.matrix_world.translation.copy() for p in s.lines[0].points]
    s.rest_origin, s.rest_insertion = tuple(ends[0] * 1000), tuple(ends[1] * 1000)
    for p in s.lines[0].points:
        p.rest_mm = (0.0, 0.0, 0.0)
    path = tmp_path / "old.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.open_mainfile(filepath=str(path))
    obj = bpy.data.objects["biceps"]
    s = obj.musclerig_muscle
    assert s.data_version == MUSCLE_DATA_VERSION
    assert s.lines[0].tendon_insertion == pytest.approx(0.036) and s.length_stepsize == pytest.approx(0.005)
    assert [tuple(p.rest_mm) for p in s.lines[0].points] == [pytest.approx(tuple(e * 1000), abs=1e-3) for e in ends]
    s.lines[0].tendon_insertion = 0.0
    bpy.context.scene.frame_set(1)
    assert s.error == "" and np.abs(world_vertices(obj) - before).max() < 1e-5


# ---- found by trying it as a new user ---------------------------------------------------------------

def test_a_cut_in_the_animation_swings_a_jiggling_muscle_a_bounded_way(addon):
    arm, obj = body_arm([(1, 1.0)], frames=80, mode="DYNAMIC", jiggle=1.0)
    for v, f in ((0.0, 30), (5.0, 31)):  # the rig jumps 5 m and turns 90 degrees between two frames
        arm.location.x, arm.rotation_euler.z = v, math.pi + (math.pi / 2 if v else 0.0)
        arm.keyframe_insert("location", frame=f)
        arm.keyframe_insert("rotation_euler", frame=f)
    for fc in compat.fcurves(arm):
        for k in fc.keyframe_points:
            k.interpolation = "CONSTANT"
    rows, _ = _flex_and_hold(obj, last=80)
    offsets = [r[1] for r in rows]
    assert max(offsets) < 0.6, f"a slice centroid swung {max(offsets):.2f} radii off its line"
    assert max(offsets[31:]) > 0.02  # it did swing
    assert max(r[0] for r in rows[31 + FPS:]) < 0.01  # and came to rest within a second


def test_a_renamed_baked_muscle_keeps_its_bake(addon, tmp_path):
    arm, obj = rigify_biceps(frames=12)
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "shot.blend"))
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.musclerig.bake() == {"FINISHED"}
    bpy.context.scene.frame_set(8)
    baked = mesh_coords(obj).copy()
    obj.name = "biceps_brachii"
    bpy.context.scene.frame_set(1)
    bpy.context.scene.frame_set(8)
    from addon.muscle import runtime
    assert runtime.RUNTIME["biceps_brachii"].last_decision == "baked"
    assert np.array_equal(mesh_coords(obj), baked)
    assert bpy.ops.musclerig.free_bake() == {"FINISHED"} and not (tmp_path / "musclerig_cache" / "shot.biceps.npz").exists()


def test_changing_the_unit_scale_after_binding_rescales_instead_of_breaking(addon):
    arm, obj = body_arm(FLEX, frames=30, mode="QUASI_STATIC")
    bpy.context.scene.frame_set(30)
    before = mesh_coords(obj).copy()
    bpy.context.scene.unit_settings.scale_length = 0.01  # the same scene, now in centimetres
    bpy.context.scene.frame_set(29)
    bpy.context.scene.frame_set(30)
    assert obj.musclerig_muscle.error == ""
    assert np.abs(mesh_coords(obj) - before).max() < 1e-5  # the same shape, in scene units


def test_muscle_buttons_wait_for_object_mode(addon):
    arm, obj = rigify_biceps()
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    for op in ("rebind", "restore_rest", "bake", "add_control_point"):
        assert not getattr(bpy.ops.musclerig, op).poll(), op
    with pytest.raises(RuntimeError, match="Works in Object Mode"):
        bpy.ops.musclerig.rebind()
    bpy.ops.object.mode_set(mode="OBJECT")
    assert bpy.ops.musclerig.rebind.poll()


def test_switching_simulation_off_shows_the_sculpt(addon):
    arm, obj = rigify_biceps()
    for f in range(1, 41):
        bpy.context.scene.frame_set(f)
    from addon.muscle import runtime
    sculpt = runtime.rest_local(obj).copy()
    assert np.abs(mesh_coords(obj) - sculpt).max() > 1e-3
    obj.musclerig_muscle.enabled = False
    assert np.array_equal(mesh_coords(obj), sculpt)


def test_deleting_a_duplicate_keeps_the_originals_points(addon):
    arm, obj = rigify_biceps()
    dup = obj.copy()
    dup.data = obj.data.copy()  # Shift+D: its own mesh, the same points
    bpy.context.collection.objects.link(dup)
    bpy.context.view_layer.objects.active = dup
    assert bpy.ops.musclerig.delete_muscle() == {"FINISHED"}
    assert all(p.target is not None for p in obj.musclerig_muscle.lines[0].points)
    bpy.context.scene.frame_set(2)
    assert obj.musclerig_muscle.error == ""


def test_the_original_of_a_linked_duplicate_keeps_working_whatever_the_names(addon):
    arm, obj = rigify_biceps()
    dup = obj.copy()
    dup.name = "a_biceps"  # sorts before the original
    bpy.context.collection.objects.link(dup)
    for f in range(1, 4):
        bpy.context.scene.frame_set(f)
    assert obj.musclerig_muscle.error == "" and "shares its mesh" in dup.musclerig_muscle.error


def test_control_points_wraps_and_heads_can_be_removed(addon):
    arm, obj = rigify_biceps()
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.musclerig.add_control_point(bone="upper_arm.R") == {"FINISHED"}
    assert bpy.ops.musclerig.add_wrap_surface(bone="upper_arm.R", radius=0.01) == {"FINISHED"}
    s = obj.musclerig_muscle
    line, points = s.lines[0], [p.target.matrix_world.translation.copy() for p in s.lines[0].points]
    assert (line.wraps[0].target.matrix_world.translation - (points[-2] + points[-1]) / 2).length < 1e-6  # midway
    assert bpy.ops.musclerig.add_head() == {"FINISHED"}
    names = {o.name for o in bpy.data.objects}
    assert bpy.ops.musclerig.remove_from_line(item="CONTROL", line=1, index=1) == {"FINISHED"}
    assert bpy.ops.musclerig.remove_from_line(item="WRAP", line=1, index=1) == {"FINISHED"}
    assert bpy.ops.musclerig.remove_from_line(item="HEAD", line=2) == {"FINISHED"}
    assert len(s.lines) == 1 and len(s.lines[0].points) == 2 and not len(s.lines[0].wraps)
    gone = names - {o.name for o in bpy.data.objects}
    assert gone == {"biceps.control1", "biceps.wrap1", "biceps.head2.origin", "biceps.head2.insertion"}
    with pytest.raises(RuntimeError, match="no control point 1"):
        bpy.ops.musclerig.remove_from_line(item="CONTROL", line=1, index=1)
    bpy.context.scene.frame_set(2)
    assert s.error == ""


def test_a_dynamic_muscle_showing_its_rest_shape_says_why(addon):
    from addon import status
    arm, obj = rigify_biceps()
    bpy.context.scene.frame_set(30)  # a jump ahead of the chain
    assert "simulated from the start frame (1)" in status.WARNINGS["biceps"]
    for f in range(1, 4):
        bpy.context.scene.frame_set(f)
    assert "biceps" not in status.WARNINGS


def test_lengths_left_unset_take_this_scenes_units(addon):
    bpy.context.scene.unit_settings.scale_length = 0.01  # 1 unit = 1 cm
    assert bpy.ops.musclerig.add_body_skeleton() == {"FINISHED"}
    arm = bpy.context.active_object
    assert bpy.ops.musclerig.add_ellipsoid_muscle(armature=arm.name, origin_bone="r_shoulder",
                                                  insertion_bone="r_elbow", name="b") == {"FINISHED"}
    obj = bpy.data.objects["b"]
    v = world_vertices(obj)
    radius = np.linalg.norm(v - v.mean(axis=0), axis=1).min()
    assert radius == pytest.approx(2.5, rel=0.05)  # 25 mm in centimetres
    assert obj.musclerig_muscle.length_stepsize == pytest.approx(0.5)  # 5 mm


def test_a_muscle_scaled_to_nothing_stops_alone(addon):
    arm, obj = body_arm(FLEX, frames=30, mode="QUASI_STATIC")
    assert bpy.ops.musclerig.add_ellipsoid_muscle(armature=arm.name, origin_bone="r_shoulder",
                                                  insertion_bone="r_elbow", radius=0.02, name="other") == {"FINISHED"}
    other = bpy.data.objects["other"]
    other.musclerig_muscle.mode = "QUASI_STATIC"
    obj.scale = (0.0, 0.0, 0.0)
    before = mesh_coords(other).copy()
    bpy.context.scene.frame_set(10)
    msg = obj.musclerig_muscle.error
    assert "muscle 'biceps': its object's transform cannot be inverted" in msg and "non-zero scale" in msg, msg
    assert other.musclerig_muscle.error == ""
    assert np.isfinite(mesh_coords(other)).all()
    bpy.context.scene.frame_set(20)
    assert other.musclerig_muscle.error == "" and np.abs(mesh_coords(other) - before).max() > 0


def test_a_bake_made_before_the_rig_was_animated_otherwise_is_not_shown_off_the_rig(addon, tmp_path, capsys):
    """Baked, then the armature object animated to walk off and turn: a quasi-static muscle sets its
    stale bake aside and is solved live on the rig (as if never baked), saying so once; a dynamic
    one keeps showing its bake, and says it is stale."""
    from addon import status
    from muscle_scenes import body_arm, key_travel
    arm, obj = body_arm([(1, 0.0), (12, 1.4)], frames=12, mode="QUASI_STATIC")
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "shot.blend"))
    scene = bpy.context.scene
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    assert bpy.ops.musclerig.bake() == {"FINISHED"}
    key_travel(arm, 1, 12, 1.0, math.pi / 2)
    shown = {}
    for f in (12, 1, 6):
        scene.frame_set(f)
        shown[f] = world_vertices(obj).copy()
    assert "not used, the muscle is solved live" in status.WARNINGS.get(obj.name, "")
    assert capsys.readouterr().out.count("the bake of 'biceps' was made with another rig motion") == 1
    bpy.ops.musclerig.free_bake()
    for f in (12, 1, 6):  # the live solve, without any bake: the same shapes
        scene.frame_set(f)
        assert np.abs(world_vertices(obj) - shown[f]).max() < 1e-6, f
