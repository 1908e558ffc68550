"""Files a model names are read only from its folder or one the user allowed (musclerig.file_refs):
a .M's template, bone and muscle-shape files, an .osim's bone meshes. A model from anyone that names
`../secret.obj` or an absolute path gets a warning naming it, and nothing of that file is read."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import SAMPLES
from musclerig import file_refs, model

EXE = shutil.which("musclerig", path=str(Path(sys.executable).parent))


def test_references_are_confined(tmp_path, monkeypatch):
    monkeypatch.delenv(file_refs.ROOTS_ENV, raising=False)
    base = tmp_path / "model"
    (base / "meshes").mkdir(parents=True)
    (tmp_path / "other").mkdir()
    (base / "link").symlink_to(tmp_path / "other")
    assert file_refs.referenced(str(base), "meshes/a.obj", "bone file") == str(base / "meshes" / "a.obj")
    assert file_refs.referenced(str(base), str(base / "a.obj"), "bone file")  # absolute, but inside
    for bad in ("../other/a.obj", str(tmp_path / "other" / "a.obj"), "link/a.obj", "meshes/../../other/a.obj"):
        with pytest.raises(file_refs.OutsideModelFolder, match="outside the model's folder"):
            file_refs.referenced(str(base), bad, "bone file", "x.M")
    monkeypatch.setenv(file_refs.ROOTS_ENV, str(tmp_path / "other"))
    assert file_refs.referenced(str(base), "../other/a.obj", "bone file")


def _crafted_arm(tmp_path, bone_ref):
    """The sample arm copied to tmp/model/, its humerus mesh moved to tmp/secret/ and named by `bone_ref`."""
    folder = tmp_path / "model"
    shutil.copytree(SAMPLES / "arm", folder)
    secret = tmp_path / "secret"
    secret.mkdir()
    shutil.move(folder / "r_humerus.obj", secret / "r_humerus.obj")
    text = (folder / "arm.M").read_text()
    assert 'file "r_humerus.obj"' in text
    text = text.replace('file "r_humerus.obj"', f'file "{bone_ref}"')
    assert 'template "newton.tpl"' in text
    shutil.move(folder / "newton.tpl", tmp_path / "newton.tpl")  # and the template named outside too
    (folder / "arm.M").write_text(text.replace('template "newton.tpl"', 'template "../newton.tpl"'))
    return folder / "arm.M", secret / "r_humerus.obj"


@pytest.mark.parametrize("absolute", [False, True])
def test_a_model_naming_a_file_outside_its_folder_is_not_read(tmp_path, absolute):
    ref = str(tmp_path / "secret" / "r_humerus.obj") if absolute else "../secret/r_humerus.obj"
    path, secret = _crafted_arm(tmp_path, ref)
    m = model.load_model(str(path))
    assert any("template '../newton.tpl' lies outside" in w for w in m.warnings)  # the copy's template
    with pytest.raises(model.ModelFileError, match=r"bone 'r_humerus' file .* lies outside the model's folder"):
        model.resolve(m.base, ref, "bone 'r_humerus' file", str(path))
    assert EXE, "the musclerig entry point is not installed"
    proc = subprocess.run([EXE, "skin", str(path), "--out", str(tmp_path / "skin.obj")], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    said = proc.stdout + proc.stderr
    assert "lies outside the model's folder" in said and "r_humerus" in said


def test_the_samples_own_template_is_read(tmp_path):
    m = model.load_model(str(SAMPLES / "arm" / "arm.M"))
    assert not any("outside" in w for w in m.warnings), m.warnings


def test_import_in_blender_refuses_a_file_outside_the_model(addon, tmp_path):
    import bpy
    from addon.io import model_io
    path, _ = _crafted_arm(tmp_path, "../secret/r_humerus.obj")
    warnings = model_io.import_model(bpy.context, str(path))
    assert any("r_humerus" in w and "lies outside the model's folder" in w for w in warnings), warnings
    assert "r_humerus" not in bpy.data.objects  # nothing of the file reached the scene
    assert "r_radius" in bpy.data.objects  # the files beside the model are imported


def test_osim_mesh_outside_the_model_is_refused(addon, tmp_path):
    from musclerig import osim
    folder = tmp_path / "model"
    (folder / "Geometry").mkdir(parents=True)
    (folder / "Geometry" / "femur.vtp").write_text("<VTKFile/>")
    (tmp_path / "femur.vtp").write_text("<VTKFile/>")
    assert osim.find_geometry(str(folder), "femur.vtp") == str(folder / "Geometry" / "femur.vtp")
    # named outside, but a copy in the model's Geometry folder: that copy (as OpenSim looks there too)
    assert osim.find_geometry(str(folder), "../femur.vtp") == str(folder / "Geometry" / "femur.vtp")
    (tmp_path / "private.vtp").write_text("<VTKFile/>")
    for ref in ("../private.vtp", str(tmp_path / "private.vtp")):
        with pytest.raises(file_refs.OutsideModelFolder, match="outside the model's folder"):
            osim.find_geometry(str(folder), ref)


def test_export_gives_each_object_its_own_file(addon, tmp_path):
    """`bpy.path.clean_name` made 'biceps.R' and 'biceps_R' one `biceps_R.obj`, so one muscle's shape
    overwrote the other's and both imported as the same muscle."""
    import bpy
    import numpy as np
    assert bpy.ops.musclerig.add_body_skeleton() == {"FINISHED"}
    arm = bpy.context.active_object
    for name, bones, r in (("biceps.R", ("r_shoulder", "r_elbow"), 0.02), ("biceps_R", ("l_shoulder", "l_elbow"), 0.03)):
        assert bpy.ops.musclerig.add_ellipsoid_muscle(armature=arm.name, origin_bone=bones[0], insertion_bone=bones[1],
                                                      radius=r, name=name) == {"FINISHED"}
    path = tmp_path / "two.M"
    assert bpy.ops.musclerig.export_model(filepath=str(path)) == {"FINISHED"}
    objs = sorted(p.name for p in tmp_path.glob("*.obj"))
    assert objs == ["biceps.R.obj", "biceps_R.obj"], objs
    widths = {}
    from addon.io import model_io
    bpy.ops.wm.read_homefile(use_empty=True)
    model_io.import_model(bpy.context, str(path))
    for name in ("biceps.R", "biceps_R"):
        co = np.array([v.co for v in bpy.data.objects[name].data.vertices])
        widths[name] = np.ptp(co, axis=0).min()
    assert widths["biceps_R"] > 1.3 * widths["biceps.R"]  # radius 30 mm against 20 mm: each kept its own shape


def test_an_mms_naming_a_mesh_outside_its_folder_is_refused(tmp_path):
    folder = tmp_path / "muscles"
    folder.mkdir()
    shutil.copy(SAMPLES / "muscles" / "biceps.mms", folder / "biceps.mms")
    (tmp_path / "private.obj").write_text(open(SAMPLES / "arm" / "r_brachialis.obj").read())
    text = (folder / "biceps.mms").read_text()
    import re
    for ref in ("../private.obj", str(tmp_path / "private.obj")):
        (folder / "biceps.mms").write_text(re.sub(r"\.IV FILE NAME = .*", f".IV FILE NAME = {ref}", text))
        proc = subprocess.run([EXE, "simulate", str(folder / "biceps.mms"), "--frames", "2"], capture_output=True,
                              text=True, timeout=120)
        assert proc.returncode != 0 and "outside the model's folder" in proc.stdout + proc.stderr, proc.stderr


def test_paths_a_blend_stores_must_be_regular_files_of_their_kind(tmp_path):
    fifo = tmp_path / "template.tpl"
    os.mkfifo(fifo)  # opened, it would block the reader for ever
    with pytest.raises(file_refs.NotAFile, match="not a regular file"):
        file_refs.regular_file(str(fifo), (".tpl",), "armature 'BODY': Template")
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(file_refs.NotAFile, match="is not a .osim file"):
        file_refs.regular_file(str(tmp_path / "notes.txt"), (".osim",), "OpenSim armature 'gait': Model File")
