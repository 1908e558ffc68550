"""`make demo`: the main job on the bundled samples, in background Blender (bpy).

Builds the newton BODY skeleton through the add-on, poses it, renders a small Cycles (CPU) picture
and writes the pose's joint positions (native FK and Blender's evaluated armature) as JSON.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import traceback

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

DEMO_POSE = {
    "r_hip_flexion": 0.45, "r_knee_flexion": -0.6, "r_ankle_flexion": 0.15,
    "l_hip_flexion": -0.25, "l_knee_flexion": -0.2,
    "r_shoulder_flexion": -0.35, "r_elbow_flexion": 0.5,
    "l_shoulder_flexion": 0.6, "l_elbow_flexion": 1.2, "l_shoulder_abduct": 0.2,
    "vt5_torsion": -0.15, "vc8_tilt": 0.15, "pelvic_torsion": 0.1,
}


def stage(scene, resolution=(320, 480), samples=16):
    import bpy
    bpy.ops.mesh.primitive_plane_add(size=4.0, location=(0, 0, 0))
    cam_data = bpy.data.cameras.new("Camera")
    cam = bpy.data.objects.new("Camera", cam_data)
    scene.collection.objects.link(cam)
    cam.location = (1.9, -3.3, 1.05)
    cam.rotation_euler = (math.radians(88), 0, math.radians(30))
    cam_data.lens = 55
    scene.camera = cam
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.data.energy = 3.0
    sun.rotation_euler = (math.radians(40), math.radians(10), math.radians(30))
    scene.collection.objects.link(sun)
    world = bpy.data.worlds.new("World")
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.35, 0.38, 0.42, 1)
    scene.world = world
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.use_denoising = False
    scene.render.resolution_x, scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "PNG"


def run(out_dir: str, template: str, render: bool = True) -> dict:
    import bpy
    import addon
    from addon.skeleton.armature import joint_positions_mm, set_dofs
    from musclerig.skeleton import describe, load_skeleton, pose_state

    os.makedirs(out_dir, exist_ok=True)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon.register()
    try:
        t0 = time.perf_counter()
        assert bpy.ops.musclerig.add_body_skeleton(template_path=template) == {"FINISHED"}
        obj = bpy.context.active_object
        set_dofs(obj, DEMO_POSE)
        bpy.context.view_layer.update()
        loaded = load_skeleton(template)
        state, clamped = pose_state(loaded.skeleton, DEMO_POSE)
        data = describe(loaded.skeleton, state)
        data["pose"] = DEMO_POSE
        data["clamped"] = clamped
        blender = joint_positions_mm(obj)
        diffs = [math.dist(blender[j["name"]], j["position"]) for j in data["joints"] if j["name"] in blender]
        data["blender_max_difference_mm"] = max(diffs)
        build_s = time.perf_counter() - t0
        picture = os.path.join(out_dir, "newton.png")
        if render:
            stick_mesh(obj)
            scene = bpy.context.scene
            stage(scene)
            scene.render.filepath = picture
            t1 = time.perf_counter()
            bpy.ops.render.render(write_still=True)
            data["render_seconds"] = round(time.perf_counter() - t1, 2)
        with open(os.path.join(out_dir, "newton_pose.json"), "w", encoding="utf-8") as f:
            json.dump(data, f, indent=1)
        print(f"MuscleRig demo: {data['counts']['joints']} joints / {data['counts']['dofs']} DOFs, "
              f"built in {build_s:.2f}s; Blender vs native FK max difference "
              f"{data['blender_max_difference_mm']:.5f} mm")
        print(f"  wrote {os.path.join(out_dir, 'newton_pose.json')}" + (f" and {picture}" if render else ""))
        return data
    finally:
        addon.unregister()


def run_muscle(out_dir: str) -> dict:
    """The BODY skeleton's right elbow flexes 0 -> 120 degrees; a biceps is baked and rendered."""
    import bpy
    import addon
    from addon.muscle import runtime
    from addon.skeleton.armature import set_dofs

    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon.register()
    try:
        scene = bpy.context.scene
        scene.frame_start, scene.frame_end = 1, 48
        assert bpy.ops.musclerig.add_body_skeleton() == {"FINISHED"}
        arm = bpy.context.active_object
        item = arm.data.musclerig.dofs["r_elbow_flexion"]
        pb = arm.pose.bones[item.bone]
        for frame, angle in ((1, 0.0), (30, 120.0)):
            set_dofs(arm, {"r_elbow_flexion": math.radians(angle)})
            pb.keyframe_insert("rotation_euler", index=item.channel, frame=frame)
        scene.frame_set(1)
        assert bpy.ops.musclerig.add_ellipsoid_muscle(armature=arm.name, origin_bone="r_shoulder",
                                                      insertion_bone="r_elbow", radius=0.022, name="biceps",
                                                      origin_along=0.2, insertion_along=0.25) == {"FINISHED"}
        muscle = bpy.data.objects["biceps"]
        mat = bpy.data.materials.new("muscle")
        mat.use_nodes = True
        mat.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = (0.75, 0.12, 0.1, 1.0)
        muscle.data.materials.append(mat)
        stick_mesh(arm)
        stage(scene, resolution=(320, 320))
        cam = scene.camera
        cam.location = (-0.75, -1.5, 1.15)
        cam.rotation_euler = (math.radians(90), 0, math.radians(-25))
        cam.data.lens = 60
        blend = os.path.join(os.path.abspath(out_dir), "biceps.blend")
        bpy.ops.wm.save_as_mainfile(filepath=blend)
        bpy.context.view_layer.objects.active = muscle
        muscle.select_set(True)
        t0 = time.perf_counter()
        assert bpy.ops.musclerig.bake() == {"FINISHED"}
        bake_s = time.perf_counter() - t0
        frames = []
        scene.frame_set(scene.frame_start)
        rt = runtime.RUNTIME["biceps"]
        m = rt.muscle
        rest = measure_grid(rt.grid, rt.grid.nodes.astype(np.float64))
        for f in range(scene.frame_start, scene.frame_end + 1):
            scene.frame_set(f)  # shows the baked frame
            now = measure_grid(rt.grid, runtime.system().shown_nodes(rt.handle))  # rest-frame nodes
            frames.append({"frame": f, **{f"{k}_ratio": now[k] / rest[k] for k in ("belly_length", "mid_area",
                                                                                      "volume")}})
        pictures = []
        for f in (1, 40):
            scene.frame_set(f)
            scene.render.filepath = os.path.join(out_dir, f"biceps_{f:02d}.png")
            bpy.ops.render.render(write_still=True)
            pictures.append(scene.render.filepath)
        bpy.ops.wm.save_as_mainfile(filepath=blend)
        data = {"muscle": "biceps", "particles": m.node_count, "bake_seconds": round(bake_s, 3),
                "frames": frames, "pictures": pictures, "blend": blend}
        with open(os.path.join(out_dir, "biceps.json"), "w", encoding="utf-8") as fh:
            json.dump(data, fh, indent=1)
        last = frames[-1]
        print(f"MuscleRig demo: biceps ({m.node_count} particles) baked over {len(frames)} frames in {bake_s:.2f}s; "
              f"at 120 degrees: length x{last['belly_length_ratio']:.2f}, mid cross-section "
              f"x{last['mid_area_ratio']:.2f}, volume x{last['volume_ratio']:.3f}")
        print(f"  wrote {os.path.join(out_dir, 'biceps.json')}, {', '.join(pictures)} and {blend}")
        return data
    finally:
        addon.unregister()


def measure_grid(grid, nodes):
    """Belly length (extremity to extremity), middle slice area and enclosed volume of grid nodes [n, 3]."""
    F = grid.faces
    a, b, c = nodes[F[:, 0]], nodes[F[:, 1]], nodes[F[:, 2]]
    volume = float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)
    ring = nodes[1 + (grid.slices // 2) * grid.points:1 + (grid.slices // 2 + 1) * grid.points]
    centre = ring.mean(axis=0)
    area = 0.5 * float(np.linalg.norm(np.cross(ring - centre, np.roll(ring, -1, axis=0) - centre).sum(axis=0)))
    return {"belly_length": float(np.linalg.norm(nodes[-1] - nodes[0])), "mid_area": area, "volume": volume}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--out", default=os.path.join(ROOT, "out", "demo"))
    p.add_argument("--template", default=os.path.join(ROOT, "samples", "newton.tpl"))
    p.add_argument("--no-render", action="store_true")
    args = p.parse_args()
    code = 1
    try:
        run(args.out, args.template, render=not args.no_render)
        if not args.no_render:
            run_muscle(args.out)
        code = 0
    except BaseException:  # os._exit below would swallow the traceback
        traceback.print_exc()
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)  # bpy may crash while freeing memory at exit


if __name__ == "__main__":
    main()
