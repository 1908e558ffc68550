"""Wraps that do not pop (issue 19, item 6): a triceps on Rigify's metarig, kept behind the
humerus by a cylinder wrap round the elbow, swept quasi-statically through the elbow's range in
0.1 degree steps. Near 74 degrees its straight line passes over the cylinder's axis, where the
shorter way round switches to the front of the bone: with the wrap's side (the rest side) the mesh
moves continuously."""

import math
import time

import numpy as np
import pytest

from conftest import require_bpy  # noqa: E402

bpy = require_bpy()

from blender_env import enable_rigify  # noqa: E402
from muscle_scenes import mesh_coords  # noqa: E402
from addon import compat  # noqa: E402  (F-Curves of Blender 4.5 and 5.x alike)

STEP_DEG = 0.1
RANGE_DEG = 140.0
RADIUS = 0.014        # m, the cylinder round the distal humerus
BEHIND = 0.022        # m, the triceps' attachments behind the bones


def triceps_on_metarig(side: str = "REST"):
    """Rigify's metarig with the right elbow keyed 0 -> RANGE_DEG (linear, one frame per STEP_DEG),
    an ellipsoid triceps from the back of the upper arm to the olecranon, quasi-static, and a cylinder
    wrap on upper_arm.R at the elbow along the flexion axis."""
    from mathutils import Matrix, Vector
    from addon import native
    from addon.muscle import binding
    enable_rigify()
    bpy.ops.object.armature_human_metarig_add()
    arm = bpy.context.active_object
    scene = bpy.context.scene
    frames = int(round(RANGE_DEG / STEP_DEG)) + 1
    scene.frame_start, scene.frame_end = 1, frames
    pb = arm.pose.bones["forearm.R"]
    pb.rotation_mode = "XYZ"
    pb.rotation_euler = (0, 0, 0)
    pb.keyframe_insert("rotation_euler", frame=1)
    pb.rotation_euler = (math.radians(RANGE_DEG), 0, 0)
    pb.keyframe_insert("rotation_euler", frame=frames)
    for fc in compat.fcurves(arm):
        for k in fc.keyframe_points:
            k.interpolation = "LINEAR"
    scene.frame_set(1)
    bpy.context.view_layer.update()
    mw = arm.matrix_world
    up, fore = arm.pose.bones["upper_arm.R"], arm.pose.bones["forearm.R"]
    # The bones' local Z points to the front (-Y): behind is -Z; the flexion axis is the forearm's X.
    back_up = -(mw.to_3x3() @ (up.matrix.to_3x3() @ Vector((0, 0, 1)))).normalized()
    back_fore = -(mw.to_3x3() @ (fore.matrix.to_3x3() @ Vector((0, 0, 1)))).normalized()
    elbow = mw @ fore.head
    origin = mw @ up.head.lerp(up.tail, 0.15) + back_up * BEHIND
    insertion = elbow + back_fore * BEHIND
    mm = 1000.0 * scene.unit_settings.scale_length
    length = (insertion - origin).length
    V, F = native.native.ellipsoid(0.012 * mm, 0.012 * mm, 0.5 * length * mm, 12, 16)
    mesh = bpy.data.meshes.new("triceps")
    mesh.from_pydata((V / mm).tolist(), [], F.tolist())
    obj = bpy.data.objects.new("triceps", mesh)
    bpy.context.collection.objects.link(obj)
    rot = Vector((0, 0, 1)).rotation_difference((insertion - origin).normalized()).to_matrix().to_4x4()
    obj.matrix_world = Matrix.Translation((origin + insertion) / 2) @ rot
    bpy.context.view_layer.update()
    binding.make_muscle(bpy.context, obj, arm, "upper_arm.R", "forearm.R", origin, insertion)
    s = obj.musclerig_muscle
    s.mode = "QUASI_STATIC"
    flexion_axis = (mw.to_3x3() @ (fore.matrix.to_3x3() @ Vector((1, 0, 0)))).normalized()
    wrap = binding.add_wrap_surface(bpy.context, obj, "upper_arm.R", "CYLINDER", RADIUS, elbow, flexion_axis)
    s.lines[0].wraps[0].side = side
    return arm, obj, wrap, back_up


def sweep(obj):
    """frame_set through the range: the largest frame-to-frame move of any mesh vertex (mm), the
    frame where it happened, and the frames' count."""
    scene = bpy.context.scene
    largest, where, prev = 0.0, None, None
    for f in range(scene.frame_start, scene.frame_end + 1):
        scene.frame_set(f)
        assert obj.musclerig_muscle.error == "", obj.musclerig_muscle.error
        co = mesh_coords(obj).astype(np.float64)
        if prev is not None:
            jump = float(np.linalg.norm(co - prev, axis=1).max()) * 1000.0 * scene.unit_settings.scale_length
            if jump > largest:
                largest, where = jump, f
        prev = co
    return largest, where


def test_rest_side_is_recorded_behind_the_bone(addon):
    from addon.muscle import binding
    arm, obj, wrap, back = triceps_on_metarig()
    w = obj.musclerig_muscle.lines[0].wraps[0]
    side = wrap.matrix_world.to_3x3().normalized() @ binding.wrap_side(w)
    assert side.length == pytest.approx(1.0)
    assert side.dot(back) > 0.9   # the line passes behind the humerus at rest
    assert abs(side.dot(wrap.matrix_world.to_3x3().col[2].normalized())) < 1e-6  # across the axis
    w.side = "SHORTEST"
    assert binding.wrap_side(w).length == 0
    w.side = "NEG_X"
    assert tuple(binding.wrap_side(w)) == (-1.0, 0.0, 0.0)


def test_triceps_over_the_elbow_does_not_pop(addon):
    from addon.muscle import drive
    arm, obj, wrap, back = triceps_on_metarig()
    _, lines, _ = drive.inspect(obj, bpy.context.evaluated_depsgraph_get())
    assert np.any(lines[0].wraps[0].side)  # the drive carries the rest side
    t0 = time.perf_counter()
    largest, where = sweep(obj)
    seconds = time.perf_counter() - t0
    print(f"largest frame-to-frame move {largest:.3f} mm at frame {where}; {seconds:.1f} s")
    assert largest < 1.0, f"{largest:.2f} mm at frame {where} ({(where - 1) * STEP_DEG:.1f} degrees)"


def test_shorter_way_pops_through_the_bone(addon):
    """The behaviour the side fixes (and what makes the sweep able to fail): the shorter way round
    switches sides where the line passes over the axis, tens of mm in one 0.1 degree frame."""
    arm, obj, wrap, back = triceps_on_metarig("SHORTEST")
    largest, where = sweep(obj)
    assert largest > 10.0, f"{largest:.2f} mm at frame {where}"
