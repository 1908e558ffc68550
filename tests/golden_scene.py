"""The full-body bench scene (tools/bench_blender.py) played live and baked, in a fresh process:
records the muscle meshes' world vertices at a few frames, for tests/test_golden_frames.py.

    python golden_scene.py OUT.npz

Run with MUSCLERIG_SIMD=generic so that the numbers are the same on every x86-64 CPU (the wider
kernel builds round differently in the last bits).
"""

import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "tools"))

FRAMES = (10, 20, 30)         # recorded frames
MUSCLES = range(0, 105, 3)    # recorded muscles (all 105 are simulated)


def world_vertices(obj):
    import numpy as np
    co = np.empty(3 * len(obj.data.vertices), dtype=np.float32)
    obj.data.vertices.foreach_get("co", co)
    m = np.array(obj.matrix_world)
    return (co.reshape(-1, 3).astype(np.float64) @ m[:3, :3].T + m[:3, 3]).astype(np.float32)


def record(muscles, frames):
    import bpy
    import numpy as np
    out = []
    for f in frames:
        bpy.context.scene.frame_set(f)
        out.append(np.stack([world_vertices(muscles[k]) for k in MUSCLES]))
    return np.stack(out)


def main(path):
    import bpy
    import numpy as np
    import addon
    import bench_blender
    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon.register()
    arm, muscles = bench_blender.build_scene(105, 30)
    scene = bpy.context.scene
    for f in range(1, 31):  # dynamic: played from the start frame
        scene.frame_set(f)
    live = record(muscles, FRAMES)
    errors = [m.musclerig_muscle.error for m in muscles if m.musclerig_muscle.error]
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(os.path.dirname(os.path.abspath(path)), "golden.blend"))
    for obj in muscles:
        obj.select_set(True)
    bpy.context.view_layer.objects.active = muscles[0]
    assert bpy.ops.musclerig.bake(frame_start=1, frame_end=30) == {"FINISHED"}
    baked = record(muscles, reversed(FRAMES))[::-1]  # baked frames shown in any order
    for obj in muscles:
        obj.musclerig_muscle.mode = "QUASI_STATIC"
        obj.musclerig_muscle.baked = False
    quasi = record(muscles, reversed(FRAMES))[::-1]
    np.savez_compressed(path, frames=np.array(FRAMES), muscles=np.array(list(MUSCLES)), live=live, baked=baked,
                        quasi_static=quasi, errors=np.array(errors))


if __name__ == "__main__":
    code = 1
    try:
        main(sys.argv[1])
        code = 0
    finally:
        sys.stdout.flush()
        os._exit(code)
