"""Scenes for the add-on's muscle tests (used in-process and in render subprocesses)."""

import math

import bpy
import numpy as np

from blender_env import enable_rigify


def rigify_biceps(frames=60, flex_end=36, name="biceps"):
    """Rigify's metarig, the right elbow keyframed 0 -> 120 degrees, an ellipsoid biceps on it."""
    enable_rigify()
    bpy.ops.object.armature_human_metarig_add()
    arm = bpy.context.active_object
    pb = arm.pose.bones["forearm.R"]
    pb.rotation_mode = "XYZ"
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, frames
    pb.rotation_euler = (0, 0, 0)
    pb.keyframe_insert("rotation_euler", frame=1)
    pb.rotation_euler = (math.radians(120), 0, 0)
    pb.keyframe_insert("rotation_euler", frame=flex_end)
    scene.frame_set(1)
    result = bpy.ops.musclerig.add_ellipsoid_muscle(armature=arm.name, origin_bone="upper_arm.R",
                                                    insertion_bone="forearm.R", radius=0.02, name=name)
    assert result == {"FINISHED"}
    return arm, bpy.data.objects[name]


def body_biceps(frames=60, flex_end=36, name="biceps"):
    """The BODY skeleton, r_elbow_flexion keyframed 0 -> 120 degrees, an ellipsoid from shoulder to elbow."""
    from addon.armature import set_dofs
    assert bpy.ops.musclerig.add_body_skeleton() == {"FINISHED"}
    arm = bpy.context.active_object
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, frames
    item = arm.data.musclerig.dofs["r_elbow_flexion"]
    pb = arm.pose.bones[item.bone]
    set_dofs(arm, {"r_elbow_flexion": 0.0})
    pb.keyframe_insert("rotation_euler", index=item.channel, frame=1)
    set_dofs(arm, {"r_elbow_flexion": math.radians(120)})
    pb.keyframe_insert("rotation_euler", index=item.channel, frame=flex_end)
    scene.frame_set(1)
    result = bpy.ops.musclerig.add_ellipsoid_muscle(armature=arm.name, origin_bone="r_shoulder",
                                                    insertion_bone="r_elbow", radius=0.02, name=name)
    assert result == {"FINISHED"}
    return arm, bpy.data.objects[name]


def mesh_coords(obj):
    co = np.empty(3 * len(obj.data.vertices), dtype=np.float32)
    obj.data.vertices.foreach_get("co", co)
    return co.reshape(-1, 3)
