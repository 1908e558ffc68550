"""The demo's full-body shot: the body sample (samples/body/body.M: 33 muscles, 105 parts) walking.

    python tools/demo_body.py [--out out/demo]

`body_shot(out_dir)` runs in background Blender (bpy): it imports the sample through the add-on
(the BODY armature, the muscles, the primitives and the skin the file describes), keys a walk
cycle on the BODY rig (hips, knees, ankles, shoulders and elbows swinging, the pelvis and chest
turning, the armature object carried forward at the walk's speed, its lower foot on the floor),
bakes the muscles over the shot, and renders a few frames with Cycles on the CPU (OpenImageDenoise)
under a camera that follows the walker, with three-point lighting and a floor: the body under its
skin, and the muscles alone over the skeleton. The .blend is saved with its bakes beside it
(`musclerig_cache/`), and `body_walk.json` holds the shot's figures.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
from tools.render_kit import use_nodes  # noqa: E402  (the checkout on sys.path first)

SAMPLE = os.path.join(ROOT, "samples", "body", "body.M")
CYCLE = 32              # frames per walk cycle (two steps) at 24 fps
START, END = 1, 33      # the baked shot: one cycle
FEET = {"r": ("r_heel_extr", "r_toe_base", "r_toe_extr"), "l": ("l_heel_extr", "l_toe_base", "l_toe_extr")}


def _bump(x: float, power: float) -> float:
    """A smooth bump of height 1 at x = 0, falling to 0 at x = +-pi."""
    return ((1.0 + math.cos(x)) / 2.0) ** power


def walk_pose(phase: float) -> dict:
    """The BODY DOFs (radians) of a walk at `phase` (radians; the right hip is flexed most at
    pi / 2, where the right heel strikes). The left side is half a cycle behind."""
    pose = {}
    for side, shift in (("r", 0.0), ("l", math.pi)):
        p = phase + shift
        pose[f"{side}_hip_flexion"] = 0.08 + 0.36 * math.sin(p)
        # The knee bends most early in the swing (the hip flexing fast), a little as the heel lands.
        pose[f"{side}_knee_flexion"] = -0.06 - 0.95 * _bump(p + 0.35, 3.0) - 0.14 * _bump(p - 2.2, 6.0)
        # The foot pushes off (plantarflexed) as the swing starts and is lifted through the swing.
        pose[f"{side}_ankle_flexion"] = 0.08 * _bump(p - 0.2, 2.0) - 0.3 * _bump(p + 0.95, 8.0) + 0.12 * \
            _bump(p + 2.2, 4.0)
        # Each arm swings against its own leg.
        pose[f"{side}_shoulder_flexion"] = 0.04 - 0.26 * math.sin(p)
        pose[f"{side}_elbow_flexion"] = 0.3 + 0.22 * _bump(p + math.pi / 2, 2.0)
    pose["pelvic_torsion"] = 0.07 * math.sin(phase)
    pose["vt5_torsion"] = -0.05 * math.sin(phase)
    pose["pelvic_roll"] = 0.03 * math.cos(2 * phase)
    return pose


def phase_at(frame: int) -> float:
    return 2 * math.pi * (frame - START) / CYCLE


def root_motion(frames, loaded) -> dict:
    """frame -> (forward, up) mm of the body: forward at the walk's speed (two steps a cycle, a step
    the distance between the heels as the right one strikes), up so that the lower foot touches the
    floor (native forward kinematics of each frame's pose)."""
    from musclerig.skeleton import pose_state
    sk = loaded.skeleton
    sites = list(sk.site_names)

    def feet(phase):
        state, _ = pose_state(sk, walk_pose(phase))
        pos = np.asarray(state.site_pos)
        return {s: pos[[sites.index(n) for n in names]] for s, names in FEET.items()}

    strike = feet(math.pi / 2)  # the right heel strikes, the left foot is behind
    step = float(strike["r"][0, 1] - strike["l"][0, 1])
    speed = 2 * step / CYCLE  # mm per frame
    out = {}
    for f in frames:
        low = min(float(p[:, 2].min()) for p in feet(phase_at(f)).values())
        out[f] = (speed * (f - START), -low)
    return out


def key_walk(arm, scene) -> dict:
    """Keys the walk on every frame of the shot: the DOFs, and the armature object's place (the
    BODY frame faces the object's -Y, so forward is -Y in the world)."""
    import bpy
    from addon import compat
    from addon.skeleton.armature import key_dofs
    from musclerig.skeleton import load_skeleton
    s = arm.data.musclerig
    loaded = load_skeleton(s.template_path, s.joint_limits_path or None)
    motion = root_motion(range(START, END + 1), loaded)
    start = arm.location.copy()
    mm = 1000.0 * scene.unit_settings.scale_length
    for f in range(START, END + 1):
        key_dofs(arm, walk_pose(phase_at(f)), f)
        forward, up = motion[f]
        arm.location = (start.x, start.y - forward / mm, start.z + up / mm)
        arm.keyframe_insert("location", frame=f)
    for fc in compat.fcurves(arm):
        for k in fc.keyframe_points:
            k.interpolation = "LINEAR"
    bpy.context.view_layer.update()
    return motion


def _material(name, color, roughness=0.5, **inputs):
    import bpy
    mat = bpy.data.materials.new(name)
    use_nodes(mat)
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (*color, 1.0)
    bsdf.inputs["Roughness"].default_value = roughness
    for key, value in inputs.items():
        bsdf.inputs[key].default_value = value
    mat.diffuse_color = (*color, 1.0)
    return mat


def bone_sticks(arm):
    """A renderable skeleton: a tapered stick per bone, skinned rigidly to the armature (left out of
    the skin: it is parented to the armature object, not to a bone)."""
    import bpy
    from mathutils import Vector
    verts, faces, groups = [], [], []
    for bone in arm.data.bones:
        head, tail = bone.head_local, bone.tail_local
        axis = tail - head
        length = axis.length
        if length < 1e-6 or any(k in bone.name for k in ("pinky", "ring", "middle", "index", "thumb")):
            continue
        y = axis.normalized()
        x = bone.matrix_local.to_3x3() @ Vector((1, 0, 0))
        z = y.cross(x)
        r = min(0.011, 0.2 * length)
        base = len(verts)
        mid = head + y * (0.25 * length)
        verts += [head, mid + x * r, mid + z * r, mid - x * r, mid - z * r, tail]
        faces += [(base, base + 1 + i, base + 1 + (i + 1) % 4) for i in range(4)]
        faces += [(base + 5, base + 1 + (i + 1) % 4, base + 1 + i) for i in range(4)]
        groups.append((bone.name, range(base, base + 6)))
    mesh = bpy.data.meshes.new("Skeleton")
    mesh.from_pydata([tuple(v) for v in verts], [], faces)
    mesh.update()
    obj = bpy.data.objects.new("Skeleton", mesh)
    bpy.context.scene.collection.objects.link(obj)
    obj.parent = arm
    for name, idx in groups:
        obj.vertex_groups.new(name=name).add(list(idx), 1.0, "REPLACE")
    obj.modifiers.new("Armature", "ARMATURE").object = arm
    obj.musclerig_part.in_skin = False
    mesh.materials.append(_material("bone", (0.86, 0.82, 0.72), 0.6))
    return obj


def dress(muscles, skin):
    """Materials: the muscles red (each muscle a shade of its own), the skin a skin tone."""
    import bpy
    shades = {}
    for obj in sorted(muscles, key=lambda o: o.name):
        key = obj.get("musclerig_model_id", obj.name)
        if key not in shades:
            k = len(shades)
            shades[key] = _material(f"muscle {k}", (0.36 + 0.05 * (k % 4), 0.035 + 0.01 * (k % 3), 0.03), 0.4)
        obj.data.materials.clear()
        obj.data.materials.append(shades[key])
        obj.data.polygons.foreach_set("use_smooth", [True] * len(obj.data.polygons))
    if skin is not None:
        skin.data.materials.clear()
        skin.data.materials.append(_material("skin", (0.72, 0.52, 0.42), 0.5))
    return bpy.data.materials


def stage(scene, arm, motion, resolution, samples):
    """A floor, a camera following the walker, three-point lighting (key, fill, rim) riding with
    it, and Cycles on the CPU with OpenImageDenoise."""
    import bpy
    bpy.ops.mesh.primitive_plane_add(size=40.0, location=(0, -2.0, 0))
    floor = bpy.context.active_object
    floor.name = "Floor"
    floor.data.materials.append(_material("floor", (0.2, 0.21, 0.23), 0.85))
    # The camera and the lights ride with the walker: keyed on every frame at the same offsets from
    # its place on the floor, looking at its middle (keys rather than parents or constraints, so
    # that a render evaluates them as the frame does).
    from addon import compat
    from mathutils import Vector
    start = arm.location.copy()
    mm = 1000.0 * scene.unit_settings.scale_length
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    cam.data.lens = 35
    scene.camera = cam
    rig = [(cam, (2.55, -2.45, 1.2))]
    lights = []
    for name, where, energy, size, color in (
            ("Key", (2.4, -1.2, 2.4), 170.0, 1.2, (1.0, 0.95, 0.88)),
            ("Fill", (-2.4, -2.0, 1.3), 55.0, 2.5, (0.85, 0.9, 1.0)),
            ("Rim", (-0.8, 2.4, 2.2), 200.0, 1.0, (1.0, 1.0, 1.0))):
        light = bpy.data.objects.new(name, bpy.data.lights.new(name, "AREA"))
        light.data.energy, light.data.size, light.data.color = energy, size, color
        scene.collection.objects.link(light)
        rig.append((light, where))
        lights.append(light)
    for f, (forward, _) in motion.items():
        walker = Vector((start.x, start.y - forward / mm, 0.0))
        aim = walker + Vector((0.0, 0.0, 0.88))
        for obj, offset in rig:
            obj.location = walker + Vector(offset)
            obj.rotation_euler = (aim - obj.location).to_track_quat("-Z", "Y").to_euler()
            obj.keyframe_insert("location", frame=f)
            obj.keyframe_insert("rotation_euler", frame=f)
    for obj, _ in rig:
        for fc in compat.fcurves(obj):
            for k in fc.keyframe_points:
                k.interpolation = "LINEAR"
    world = bpy.data.worlds.new("World")
    use_nodes(world)
    bg = world.node_tree.nodes["Background"]
    bg.inputs["Color"].default_value = (0.16, 0.17, 0.19, 1)
    bg.inputs["Strength"].default_value = 0.35
    scene.world = world
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.use_adaptive_sampling = True
    scene.cycles.use_denoising = True
    scene.cycles.denoiser = "OPENIMAGEDENOISE"
    scene.cycles.max_bounces = 4
    scene.cycles.diffuse_bounces = scene.cycles.glossy_bounces = 2
    scene.cycles.transmission_bounces = scene.cycles.transparent_max_bounces = 2
    scene.render.resolution_x, scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "PNG"
    scene.view_settings.view_transform = "AgX"
    scene.view_settings.look = "AgX - Base Contrast"
    return cam, lights, floor


def body_shot(out_dir: str, sample: str = SAMPLE, resolution=(960, 540), samples: int = 20,
              skin_frames=(1, 9, 17, 25), muscle_frames=(9, 25)) -> dict:
    """Imports, animates, bakes and renders the full-body walk into `out_dir`; returns the files
    written and the shot's figures (counts, errors, timings)."""
    import bpy
    import addon
    from addon import status
    from addon.io import shot
    from addon.muscle import runtime
    os.makedirs(out_dir, exist_ok=True)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon.register()
    timings = {}
    try:
        t0 = time.perf_counter()
        scene = bpy.context.scene
        scene.render.fps = 24
        scene.frame_start, scene.frame_end = START, END
        assert bpy.ops.musclerig.import_model(filepath=sample) == {"FINISHED"}
        timings["import_s"] = time.perf_counter() - t0
        arm = next(o for o in scene.objects if o.type == "ARMATURE")
        muscles = runtime.muscle_objects(scene)
        skins = [o for o in scene.objects if o.type == "MESH" and o.musclerig_skin.enabled]
        skin = skins[0] if skins else None
        motion = key_walk(arm, scene)
        sticks = bone_sticks(arm)
        dress(muscles, skin)
        stage(scene, arm, motion, resolution, samples)
        blend = os.path.join(os.path.abspath(out_dir), "body_walk.blend")
        bpy.ops.wm.save_as_mainfile(filepath=blend)
        t1 = time.perf_counter()
        report = shot.bake_shot(scene, muscles, (START, END))
        timings["bake_s"] = time.perf_counter() - t1
        errors = dict(report.failed)
        pictures, render_s = [], []
        for label, frames, show_skin in (("skin", skin_frames, True), ("muscles", muscle_frames, False)):
            if skin is None and show_skin:
                continue
            if skin is not None:
                skin.hide_render = not show_skin
            for o in muscles:
                o.hide_render = show_skin  # under the skin they are hidden by it
            sticks.hide_render = show_skin
            for f in frames:
                scene.frame_set(f)
                scene.render.filepath = os.path.join(os.path.abspath(out_dir), f"body_walk_{label}_{f:02d}.png")
                t = time.perf_counter()
                bpy.ops.render.render(write_still=True)
                render_s.append(time.perf_counter() - t)
                pictures.append(scene.render.filepath)
                errors.update({o.name: o.musclerig_muscle.error for o in muscles if o.musclerig_muscle.error})
                if skin is not None and skin.musclerig_skin.error:
                    errors[skin.name] = skin.musclerig_skin.error
        if skin is not None:
            skin.hide_render = False
        for o in muscles:
            o.hide_render = False
        scene.frame_set(START)
        bpy.ops.wm.save_as_mainfile(filepath=blend)
        warnings = dict(status.WARNINGS)
        timings["render_s"] = sum(render_s)
        timings["total_s"] = time.perf_counter() - t0
        stride = motion[END][0] - motion[START][0]
        data = {"sample": sample, "blend": blend, "pictures": pictures, "bake_files": len(report.bake_files),
                "muscles": len({o.get("musclerig_model_id") for o in muscles}), "parts": len(muscles),
                "action_lines": sum(len(o.musclerig_muscle.lines) for o in muscles),
                "skin_vertices": len(skin.data.vertices) if skin is not None else 0,
                "frames": [START, END], "cycle_frames": CYCLE, "distance_mm": round(stride, 1),
                "errors": errors, "warnings": warnings,
                "timings": {k: round(v, 2) for k, v in timings.items()},
                "render_seconds": [round(s, 2) for s in render_s]}
        with open(os.path.join(out_dir, "body_walk.json"), "w", encoding="utf-8") as fh:
            json.dump(data, fh, indent=1)
        print(f"MuscleRig demo: body sample, {data['parts']} muscle parts of {data['muscles']} muscles on "
              f"{data['action_lines']} action lines, walking {stride / 1000:.2f} m over frames {START}-{END}: "
              f"import {timings['import_s']:.1f}s, bake {timings['bake_s']:.1f}s, {len(pictures)} pictures in "
              f"{timings['render_s']:.1f}s ({len(errors)} errors)")
        print(f"  wrote {blend} and {len(pictures)} pictures in {out_dir}")
        return data
    finally:
        addon.unregister()


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default=os.path.join(ROOT, "out", "demo"))
    p.add_argument("--samples", type=int, default=20, help="Cycles samples per pixel (denoised)")
    args = p.parse_args()
    data = body_shot(args.out, samples=args.samples)
    return 0 if not data["errors"] else 1


if __name__ == "__main__":
    from tools.render_kit import exit_with
    exit_with(main)
