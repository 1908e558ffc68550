"""Scenes for the add-on's muscle tests (used in-process and in render subprocesses)."""

import math

import bpy
import numpy as np

from blender_env import enable_rigify
from addon import compat  # F-Curves of Blender 4.5 and 5.x alike


def rigify_biceps(frames=60, flex_end=36, name="biceps", mode="DYNAMIC"):
    """Rigify's metarig, the right elbow keyframed 0 -> 120 degrees, an ellipsoid biceps on it
    (simulated through time unless `mode` says otherwise: the time rules are those of dynamic muscles)."""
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
    obj = bpy.data.objects[name]
    obj.musclerig_muscle.mode = mode
    return arm, obj


def body_biceps(frames=60, flex_end=36, name="biceps", mode="DYNAMIC"):
    """The BODY skeleton, r_elbow_flexion keyframed 0 -> 120 degrees, an ellipsoid from shoulder to elbow."""
    from addon.skeleton.armature import set_dofs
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
    obj = bpy.data.objects[name]
    obj.musclerig_muscle.mode = mode
    return arm, obj


def mesh_coords(obj):
    co = np.empty(3 * len(obj.data.vertices), dtype=np.float32)
    obj.data.vertices.foreach_get("co", co)
    return co.reshape(-1, 3)


def body_arm(keys, frames=120, travel=None, name="biceps", mode="DYNAMIC", radius=0.025, **settings):
    """The BODY skeleton with r_elbow_flexion keyed at (frame, radians) `keys`, an ellipsoid biceps
    from shoulder to elbow; with `travel` = (frame0, frame1, metres along X, turn about Z in
    radians), the armature object itself moves and turns between the two frames (linear keys)."""
    from addon.skeleton.armature import set_dofs
    assert bpy.ops.musclerig.add_body_skeleton() == {"FINISHED"}
    arm = bpy.context.active_object
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, frames
    item = arm.data.musclerig.dofs["r_elbow_flexion"]
    pb = arm.pose.bones[item.bone]
    for frame, value in keys:
        set_dofs(arm, {"r_elbow_flexion": value})
        pb.keyframe_insert("rotation_euler", index=item.channel, frame=frame)
    if travel is not None:
        key_travel(arm, *travel)
    for fc in compat.fcurves(arm):
        for k in fc.keyframe_points:
            k.interpolation = "LINEAR"
    scene.frame_set(1)
    result = bpy.ops.musclerig.add_ellipsoid_muscle(armature=arm.name, origin_bone="r_shoulder",
                                                    insertion_bone="r_elbow", radius=radius, name=name)
    assert result == {"FINISHED"}
    obj = bpy.data.objects[name]
    obj.musclerig_muscle.mode = mode
    for key, value in settings.items():
        setattr(obj.musclerig_muscle, key, value)
    return arm, obj


def key_travel(arm, f0, f1, distance, turn):
    """The armature object keyed to move `distance` along X and turn `turn` radians about Z between
    frames f0 and f1 (the rig walks off and turns while its joints work)."""
    arm.keyframe_insert("location", frame=f0)
    arm.keyframe_insert("rotation_euler", frame=f0)
    arm.location.x += distance
    arm.rotation_euler.z += turn
    arm.keyframe_insert("location", frame=f1)
    arm.keyframe_insert("rotation_euler", frame=f1)


def sleeve(arm, name="Sleeve", radius=0.045, rings=12, around=24):
    """A character mesh: a tube round the right upper arm of a BODY rig, weighted to it, parented to
    the armature, with an Armature modifier."""
    bones, mw = arm.pose.bones, arm.matrix_world
    a, b = (np.array(mw @ bones[n].head) for n in ("r_shoulder", "r_elbow"))
    d = (b - a) / np.linalg.norm(b - a)
    u = np.cross(d, (0.0, 1.0, 0.0))
    u /= np.linalg.norm(u)
    v = np.cross(d, u)
    verts = [a + (0.1 + 0.8 * i / (rings - 1)) * (b - a) + radius * (math.cos(t) * u + math.sin(t) * v)
             for i in range(rings) for t in np.linspace(0, 2 * math.pi, around, endpoint=False)]
    faces = [(around * i + k, around * i + (k + 1) % around, around * (i + 1) + (k + 1) % around, around * (i + 1) + k)
             for i in range(rings - 1) for k in range(around)]
    me = bpy.data.meshes.new(name)
    me.from_pydata([tuple(p) for p in verts], [], faces)
    obj = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(obj)
    obj.vertex_groups.new(name="r_shoulder").add(list(range(len(verts))), 1.0, "REPLACE")
    obj.parent = arm
    obj.matrix_parent_inverse = arm.matrix_world.inverted()
    obj.modifiers.new("Armature", "ARMATURE").object = arm
    return obj


def around_upper_arm(arm, points):
    """(axial fraction, angle, distance) of world points about the right shoulder-elbow axis of a
    BODY rig."""
    bones = arm.pose.bones
    a, b = (np.array(arm.matrix_world @ bones[n].head) for n in ("r_shoulder", "r_elbow"))
    d = (b - a) / np.linalg.norm(b - a)
    u = np.cross(d, (0.0, 1.0, 0.0))
    u /= np.linalg.norm(u)
    v = np.cross(d, u)
    q = points - a
    t = q @ d
    return t / np.linalg.norm(b - a), np.arctan2(q @ v, q @ u), np.linalg.norm(q - np.outer(t, d), axis=1)


UPPER_ARM_BINS, UPPER_ARM_SLABS = 24, 20  # directions round the upper arm, slabs along it


def upper_arm_cells(arm, points):
    """Each world point's cell about the upper arm (slab along it x direction round it), with its
    axial fraction and distance from the axis."""
    bins, slabs = UPPER_ARM_BINS, UPPER_ARM_SLABS
    t, th, r = around_upper_arm(arm, points)
    k = ((th + np.pi) / (2 * np.pi) * bins).astype(int) % bins
    return np.clip((t * slabs).astype(int), 0, slabs - 1) * bins + k, t, r


def upper_arm_extent(arm, muscle):
    """A muscle's radius about the upper arm's axis per cell of upper_arm_cells (0 where it is not)."""
    c, t, r = upper_arm_cells(arm, np.array([muscle.matrix_world @ v.co for v in muscle.data.vertices]))
    out = np.zeros(UPPER_ARM_SLABS * UPPER_ARM_BINS)
    inside = (t > 0) & (t < 1)
    np.maximum.at(out, c[inside], r[inside])
    return out


def world_vertices(obj):
    """The mesh's vertices in the world, metres, float64 [n, 3]."""
    m = np.array(obj.matrix_world)
    return mesh_coords(obj).astype(np.float64) @ m[:3, :3].T + m[:3, 3]


def in_frame_of(obj, frame_object):
    """The mesh's vertices in mm in the frame of `frame_object` (e.g. the origin point's empty,
    which moves rigidly with its bone)."""
    inv = np.linalg.inv(np.array(frame_object.matrix_world))
    return (world_vertices(obj) @ inv[:3, :3].T + inv[:3, 3]) * 1000.0


def stage_render(scene, tmp_path, engine="CYCLES"):
    """A tiny, fast render set-up: 16 x 16 pixels, one sample on the CPU, a camera on the rig."""
    scene.render.engine = engine
    if engine == "CYCLES":
        scene.cycles.samples = 1
        scene.cycles.device = "CPU"
    scene.render.resolution_x = scene.render.resolution_y = 16
    scene.render.filepath = str(tmp_path / "frames" / "f_")
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    cam.location = (0, -6, 1.2)
    cam.rotation_euler = (math.radians(88), 0, 0)
    scene.camera = cam


def render_in_subprocess(blend, start, end, out, still=False, extra=()):
    """Renders frames start..end of `blend` in a fresh process (tests/render_frames.py); returns
    ({frame: muscle vertices}, the process's printed output). `extra`: more of its flags
    (--object NAME, --shape-key KEY)."""
    import subprocess
    import sys
    from conftest import ROOT
    proc = subprocess.run([sys.executable, str(ROOT / "tests" / "render_frames.py"), str(blend), str(start), str(end),
                           str(out)] + (["--still"] if still else []) + list(extra), capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    data = np.load(out)
    assert str(data["error"]) == ""
    return {int(f): c for f, c in zip(data["frames"], data["coords"])}, proc.stdout
