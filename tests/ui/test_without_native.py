"""When the native module cannot load, the add-on still registers, says why, and Blender goes on."""

import subprocess
import sys
import textwrap

from conftest import ROOT


def test_addon_registers_and_explains_without_the_native_module():
    # A separate process: the failed import must not leak into the other tests' modules.
    script = textwrap.dedent(f"""
        import os, sys
        sys.path.insert(0, {str(ROOT)!r})
        sys.modules["musclerig_native"] = None   # `import musclerig_native` now raises ImportError
        import bpy
        import addon
        addon.register()
        ok = not addon.native.available()
        msg = addon.native.problem()
        ok = ok and "musclerig_native" in msg and "make setup" in msg and f"Python {{sys.version_info[0]}}.{{sys.version_info[1]}}" in msg
        try:
            bpy.ops.musclerig.add_body_skeleton()
            ok = False
        except RuntimeError as e:            # poll() refuses, with the reason
            ok = ok and "could not be loaded" in str(e)
        # Every button that needs the native module says why it is disabled.
        bpy.ops.mesh.primitive_cube_add()
        for name in ("make_muscle", "add_ellipsoid_muscle", "add_control_point", "bake", "rebind", "load_mms",
                     "export_model", "import_model"):
            try:
                getattr(bpy.ops.musclerig, name)()
                ok = False
            except RuntimeError as e:
                ok = ok and "could not be loaded" in str(e)
                if "could not be loaded" not in str(e):
                    print("NO REASON", name, e)
        bpy.ops.mesh.primitive_cube_add()    # the rest of Blender is unaffected
        ok = ok and bpy.context.active_object.type == "MESH"
        addon.unregister()
        print("RESULT", ok, msg)
        sys.stdout.flush()
        os._exit(0 if ok else 1)
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "RESULT True" in proc.stdout
