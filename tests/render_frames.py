"""Renders a frame range of a .blend the way `blender -b file.blend -s S -e E -a` does, with the
add-on registered before the file loads, and records the muscle's mesh vertices at every frame
(or another object's with --object NAME, or its shape key's with --shape-key KEY).
With --still, renders the single frame START as F12 does (render.render with write_still).

    python render_frames.py FILE.blend START END OUT.npz [--still] [--object NAME] [--shape-key KEY]
"""

import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)


def main():
    blend, start, end, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
    import bpy
    import numpy as np
    import addon
    addon.register()
    bpy.ops.wm.open_mainfile(filepath=blend)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = start, end
    recorded = {}

    def option(flag, default):
        return sys.argv[sys.argv.index(flag) + 1] if flag in sys.argv else default
    name, key = option("--object", "biceps"), option("--shape-key", "")

    def record(scene, depsgraph=None):
        obj = bpy.data.objects[name]
        co = np.empty(3 * len(obj.data.vertices), dtype=np.float32)
        (obj.data.shape_keys.key_blocks[key].data if key else obj.data.vertices).foreach_get("co", co)
        recorded[scene.frame_current] = co.reshape(-1, 3).copy()

    bpy.app.handlers.render_post.append(record)  # after the frame is evaluated and rendered
    if "--still" in sys.argv:
        scene.frame_set(start)
        bpy.ops.render.render(write_still=True)
    else:
        bpy.ops.render.render(animation=True)
    frames = sorted(recorded)
    np.savez(out, frames=np.array(frames), coords=np.stack([recorded[f] for f in frames]),
             error=np.array(bpy.data.objects["biceps"].musclerig_muscle.error if "biceps" in bpy.data.objects else ""))


if __name__ == "__main__":
    code = 1
    try:
        main()
        code = 0
    finally:
        sys.stdout.flush()
        os._exit(code)
