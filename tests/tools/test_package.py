"""`make package` output: a Blender extension zip that installs and enables in the real bpy."""

import os
import subprocess
import sys
import textwrap
import tomllib
import zipfile

import pytest

from conftest import ROOT

pytest.importorskip("bpy", reason="bpy (Blender as a module) is part of the dev environment; see make setup")


@pytest.fixture
def package(extension_zip):
    return extension_zip


def test_zip_layout_and_manifest(package):
    with zipfile.ZipFile(package) as zf:
        names = zf.namelist()
        manifest = tomllib.loads(zf.read("blender_manifest.toml").decode())
        init = zf.read("__init__.py").decode()
    assert "__init__.py" in names and "data/newton.tpl" in names and "data/newton.jts" in names
    assert "presets/muscle/thesis_figure_4_19.py" in names  # the shipped muscle presets
    for key in ("schema_version", "id", "name", "tagline", "version", "type", "maintainer", "license",
                "blender_version_min"):
        assert key in manifest, key
    assert manifest["type"] == "add-on" and len(manifest["tagline"]) <= 64
    assert not manifest["tagline"].endswith(".")
    # One wheel per CPython of the supported Blenders: 3.11 (Blender 4.5 LTS) and 3.13 (Blender 5.2).
    wheels = manifest["wheels"]
    assert len(wheels) == 2, wheels
    assert [("cp311" in w, "cp313" in w) for w in wheels] == [(True, False), (False, True)], wheels
    assert all(w.startswith("./wheels/musclerig-") and w[2:] in names for w in wheels), (wheels, names)
    # The range is what the suite runs on (bpy 4.5 and 5.2); blender_version_max is exclusive.
    assert manifest["blender_version_min"] == "4.5.0" and manifest["blender_version_max"] == "5.3.0"
    assert "bl_info" in init  # the legacy install path too
    # Each wheel carries the native module for its Python, and no other shared library (the mesh readers
    # are MuscleRig's own).
    import io
    for wheel, tag in zip(wheels, ("cpython-311", "cpython-313")):
        with zipfile.ZipFile(package) as zf, zipfile.ZipFile(io.BytesIO(zf.read(wheel[2:]))) as whl:
            inner = whl.namelist()
        libs = [n for n in inner if ".so" in n]
        assert len(libs) == 1 and libs[0].startswith("musclerig_native") and libs[0].endswith(".so"), libs
        assert tag in libs[0], (tag, libs)
    assert not any("__pycache__" in n for n in names)


def test_zip_installs_and_enables_in_blender(package, tmp_path):
    script = textwrap.dedent(f"""
        import glob, importlib.util, os, sys
        import bpy
        res = bpy.ops.extensions.package_install_files(filepath={package!r}, repo="user_default",
                                                       enable_on_install=True)
        ok = res == {{"FINISHED"}} and "bl_ext.user_default.musclerig" in bpy.context.preferences.addons
        # The wheel of this Python (and only that one) was unpacked into the extension's own site-packages
        # and its module works there.
        (so,) = glob.glob(os.path.join({str(tmp_path)!r}, "**", "musclerig_native*.so"), recursive=True,
                         include_hidden=True)
        tag = f"cpython-{{sys.version_info[0]}}{{sys.version_info[1]}}"
        ok = ok and tag in os.path.basename(so)
        print("NATIVE", so)
        spec = importlib.util.spec_from_file_location("musclerig_native", so)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        data = os.path.join({str(tmp_path)!r}, "extensions", "user_default", "musclerig", "data")
        tpl = mod.read_template(os.path.join(data, "newton.tpl"))
        sk = mod.build_skeleton(tpl, mod.read_joint_limits(os.path.join(data, "newton.jts")))
        ok = ok and sk.counted_joints == 31
        # The installed add-on's operator builds the bundled skeleton.
        ok = ok and bpy.ops.musclerig.add_body_skeleton() == {{"FINISHED"}}
        ok = ok and len(bpy.context.active_object.data.bones) == 34 + 38  # body and hands
        print("RESULT", ok)
        sys.stdout.flush()
        os._exit(0 if ok else 1)
    """)
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path))
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0 and "RESULT True" in proc.stdout, proc.stdout[-3000:] + proc.stderr[-3000:]
