"""Bakes from anyone are safe, and a good bake is never lost (the real bpy).

A .blend is written by a stranger: its muscles' Bake Folder and Bake File are whatever the sender
put there. Free Bake, Delete Muscle, Pack and Unpack touch only MuscleRig's own bake files in a
folder the user chose; a bad bake stops its own muscle only; a failing bake or export keeps the
earlier one; `musclerig bake` always ends, merging chunks (also run at once) into one bake."""

import os
import resource
import subprocess
import sys
import time

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="bpy (Blender as a module) is part of the dev environment; see make setup")

from test_shot_bake import FRAMES, MUSCLES, assert_same, build_shot, musclerig_command, played, run_bake  # noqa: E402


def _stranger(shot):
    """Reopens the shot as a file from someone else: nothing set in this session is trusted."""
    from addon.muscle import bake
    bpy.ops.wm.open_mainfile(filepath=str(shot))
    bake.CHOSEN.clear()
    return bake


def _baked_shot(tmp_path):
    shot = tmp_path / "shot" / "shot.blend"
    shot.parent.mkdir()
    live = build_shot(shot)
    assert bpy.ops.musclerig.bake_shot(frames=f"1-{FRAMES}") == {"FINISHED"}
    bpy.ops.wm.save_mainfile()
    return shot, live


def _crafted(shot, directory, file):
    """The sender's edit: every muscle's bake pointed at (directory, file), saved, reopened."""
    for name in MUSCLES:
        s = bpy.data.objects[name].musclerig_muscle
        s["bake_directory"] = directory  # as stored in the file: no update callback runs on load
        s["bake_file"] = file
    bpy.ops.wm.save_mainfile()
    return _stranger(shot)


@pytest.mark.parametrize("where", ["traversal", "absolute"])
def test_free_bake_and_delete_muscle_never_delete_outside_the_shot(addon, tmp_path, where, capsys):
    shot, _ = _baked_shot(tmp_path)
    from musclerig import bake_files
    victim = tmp_path / "private" / "thesis.npz"  # a real MuscleRig bake, so only the place protects it
    victim.parent.mkdir()
    work = bake_files.to_bytes(bake_files.Bake(np.arange(1, 4), np.ones((3, 5)), np.ones((3, 2)), "years of work"))
    victim.write_bytes(work)
    directory, file = (("//musclerig_cache", "../../private/thesis.npz") if where == "traversal"
                       else (str(victim.parent), victim.name))
    _crafted(shot, directory, file)
    biceps = bpy.data.objects["biceps"]
    bpy.context.view_layer.objects.active = biceps
    assert bpy.ops.musclerig.free_bake() == {"FINISHED"}
    said = capsys.readouterr().out
    assert ("not a bake's" if where == "traversal" else "outside the shot's folder") in said, said
    assert victim.read_bytes() == work
    from addon.muscle import binding
    binding.delete_muscle(bpy.data.objects["l_biceps"])
    assert victim.read_bytes() == work
    assert os.listdir(victim.parent) == ["thesis.npz"]


def test_a_crafted_bake_file_name_is_said_when_played(addon, tmp_path):
    shot, _ = _baked_shot(tmp_path)
    _crafted(shot, "//musclerig_cache", "../../x.npz")
    bpy.context.scene.frame_set(3)
    from addon import status
    assert "not a bake's" in status.WARNINGS.get("biceps", "") and "solved live" in status.WARNINGS["biceps"]


def test_pack_never_takes_a_file_outside_the_shot(addon, tmp_path):
    shot, _ = _baked_shot(tmp_path)
    secret = tmp_path / "home" / "keys.npz"
    secret.parent.mkdir()
    np.savez(secret, format=np.array(2), frames=np.arange(3), states=np.ones((3, 4)), keys=np.ones((3, 1)),
             signature=np.array("looks like a bake"))
    _crafted(shot, str(secret.parent), secret.name)
    from addon.muscle import bake
    with pytest.raises(RuntimeError, match="outside the shot's folder"):  # the operator's error report
        bpy.ops.musclerig.pack_bakes()
    assert not any(bake.is_packed(bpy.data.objects[n]) for n in MUSCLES)
    with pytest.raises(bake.runtime.MuscleError, match="outside the shot's folder"):
        bake.pack(bpy.data.objects["biceps"])
    # inside the shot, a file that is not a bake is not packed either
    notes = shot.parent / "musclerig_cache" / "notes.npz"
    notes.write_bytes(b"private notes")
    _crafted(shot, "//musclerig_cache", "notes.npz")
    with pytest.raises(bake.runtime.MuscleError, match="not a bake"):
        bake.pack(bpy.data.objects["biceps"])
    assert not bake.is_packed(bpy.data.objects["biceps"])


@pytest.mark.parametrize("where", ["startup scripts", "traversal", "python file"])
def test_unpack_never_writes_outside_the_shot(addon, tmp_path, where):
    shot, _ = _baked_shot(tmp_path)
    assert bpy.ops.musclerig.pack_bakes() == {"FINISHED"}
    bpy.ops.wm.save_mainfile()
    startup = tmp_path / "config" / "blender" / "scripts" / "startup"
    directory, file = {"startup scripts": (str(startup), "x.npz"),
                       "traversal": ("//musclerig_cache", "../../config/evil.npz"),
                       "python file": ("//musclerig_cache", "evil.py")}[where]
    bake = _crafted(shot, directory, file)
    with pytest.raises(RuntimeError, match="outside the shot's folder|not a bake's"):  # the operator's error report
        bpy.ops.musclerig.unpack_bakes()
    assert not (tmp_path / "config").exists()  # no folder made, nothing written
    assert not (shot.parent / "musclerig_cache" / "evil.py").exists()
    assert bake.is_packed(bpy.data.objects["biceps"])  # and the packed bake is kept


def test_unpack_does_not_overwrite_a_different_bake_unless_asked(addon, tmp_path):
    shot, _ = _baked_shot(tmp_path)
    assert bpy.ops.musclerig.pack_bakes() == {"FINISHED"}
    from addon.muscle import bake
    path = bake.bake_path(bpy.data.objects["biceps"])
    assert bpy.ops.musclerig.bake_shot(frames="1-4") == {"FINISHED"}  # the file now differs from the packed bytes
    assert bake.is_packed(bpy.data.objects["biceps"])
    packed = bytes(bpy.data.objects["biceps"][bake.PACKED])
    from musclerig import bake_files
    # the re-bake of frames 1-4 replaced the packed copy whole, the same chain's later frames kept
    assert list(bake_files.read(packed, "packed").frames) == list(range(1, FRAMES + 1))
    with open(path, "wb") as f:  # someone else's newer bake of the same muscle
        f.write(open(bake.bake_path(bpy.data.objects["l_biceps"]), "rb").read())
    before = open(path, "rb").read()
    assert before != packed
    with pytest.raises(bake.runtime.MuscleError, match="a different bake is already at"):
        bake.unpack(bpy.data.objects["biceps"])
    assert open(path, "rb").read() == before
    assert bake.unpack(bpy.data.objects["biceps"], overwrite=True) == path
    assert open(path, "rb").read() == packed


def test_a_bad_bake_stops_only_its_own_muscle(addon, tmp_path):
    shot, live = _baked_shot(tmp_path)
    from addon.muscle import bake
    bad = bake.bake_path(bpy.data.objects["biceps"])
    with open(bad, "r+b") as f:  # truncated, as a broken copy would be
        f.truncate(200)
    baked, _ = played(shot)
    from addon import status
    assert "biceps" in status.ERRORS and "l_biceps" not in status.ERRORS
    assert "the bake of 'biceps'" in status.ERRORS["biceps"] and bad in status.ERRORS["biceps"]
    for f in range(1, FRAMES + 1):
        assert np.abs(baked["l_biceps"][f] - live["l_biceps"][f]).max() < 1e-6


def test_a_packed_bake_with_nan_states_is_refused(addon, tmp_path):
    shot, _ = _baked_shot(tmp_path)
    from musclerig import bake_files
    assert bpy.ops.musclerig.pack_bakes() == {"FINISHED"}
    from addon.muscle import bake
    obj = bpy.data.objects["biceps"]
    data = bake_files.read(bytes(obj[bake.PACKED]), "x")
    data.states[5, 7] = np.nan
    del obj[bake.PACKED]  # (bytes assigned over an existing property are cut at the first zero byte)
    obj[bake.PACKED] = bake_files.to_bytes(data)
    bpy.ops.wm.save_mainfile()
    played(shot)
    from addon import status
    assert "state at frame 6 holds NaN" in status.ERRORS.get("biceps", ""), status.ERRORS
    assert "packed in the .blend" in status.ERRORS["biceps"]
    assert "l_biceps" not in status.ERRORS


def test_names_that_clean_name_merged_keep_their_own_bakes(addon, tmp_path):
    shot = tmp_path / "shot.blend"
    build_shot(shot)
    bpy.data.objects["biceps"].name = "biceps.R"
    bpy.data.objects["l_biceps"].name = "biceps_R"
    bpy.ops.wm.save_mainfile()
    assert bpy.ops.musclerig.bake_shot(frames="1-3") == {"FINISHED"}
    files = {bpy.data.objects[n].musclerig_muscle.bake_file for n in ("biceps.R", "biceps_R")}
    assert len(files) == 2 and files <= set(os.listdir(tmp_path / "musclerig_cache"))
    # names that differ only in case are one file where the file system ignores case (macOS, Windows)
    bpy.data.objects["biceps_R"].name = "Biceps.R"
    from addon.muscle import bake
    paths = [bake.bake_path(bpy.data.objects[n], new=True) for n in ("biceps.R", "Biceps.R")]
    assert len({p.casefold() for p in paths}) == 2, paths


def test_an_unsaved_shot_with_an_absolute_folder_keeps_names_apart(addon, tmp_path):
    from blender_env import reset_scene
    from muscle_scenes import body_arm
    reset_scene()
    arm, _ = body_arm([(1, 0.0), (8, 1.0)], frames=12)
    assert bpy.ops.musclerig.add_ellipsoid_muscle(armature=arm.name, origin_bone="l_shoulder", insertion_bone="l_elbow",
                                                  radius=0.02, name="biceps_R") == {"FINISHED"}
    bpy.data.objects["biceps"].name = "biceps.R"
    assert not bpy.data.filepath  # never saved
    from addon.muscle import bake
    for name in ("biceps.R", "biceps_R"):
        bpy.data.objects[name].musclerig_muscle.bake_directory = str(tmp_path / "bakes")
    paths = {bake.bake_path(bpy.data.objects[n], new=True) for n in ("biceps.R", "biceps_R")}
    assert len(paths) == 2, paths
    written, failed = bake.bake([bpy.data.objects[n] for n in ("biceps.R", "biceps_R")], bpy.context.scene, 1, 3)
    assert not failed and sorted(os.listdir(tmp_path / "bakes")) == sorted(os.path.basename(p) for p in paths)


def test_a_failed_bake_keeps_the_earlier_one(addon, tmp_path, monkeypatch):
    shot, _ = _baked_shot(tmp_path)
    from addon.muscle import bake
    from musclerig import bake_files
    obj = bpy.data.objects["biceps"]
    path = bake.bake_path(obj)
    before = open(path, "rb").read()

    def disk_full(path, data, what):
        raise bake_files.BakeFileError(f"{what}: writing {path} failed (No space left on device); the previous "
                                       f"bake is kept")
    monkeypatch.setattr(bake_files, "write_atomic", disk_full)
    written, failed = bake.bake([obj], bpy.context.scene, 1, 4)
    assert not written and "No space left" in failed["biceps"]
    assert obj.musclerig_muscle.baked and (obj.musclerig_muscle.bake_start, obj.musclerig_muscle.bake_end) == (1, FRAMES)
    assert open(path, "rb").read() == before


def test_a_muscle_failing_part_way_keeps_its_earlier_bake(addon, tmp_path):
    shot, live = _baked_shot(tmp_path)
    from addon.muscle import bake
    obj = bpy.data.objects["biceps"]
    path = bake.bake_path(obj)
    before = open(path, "rb").read()
    insertion = obj.musclerig_muscle.lines[0].points[-1].target

    def break_at_5(scene_, depsgraph=None):
        if scene_.frame_current == 5 and insertion.name in bpy.data.objects:
            bpy.data.objects.remove(insertion)
    bpy.app.handlers.frame_change_pre.append(break_at_5)
    try:
        written, failed = bake.bake([obj, bpy.data.objects["l_biceps"]], bpy.context.scene, 1, FRAMES)
    finally:
        bpy.app.handlers.frame_change_pre.remove(break_at_5)
    assert "biceps" in failed and len(written) == 1
    assert open(path, "rb").read() == before
    s = obj.musclerig_muscle
    assert s.baked and (s.bake_start, s.bake_end) == (1, FRAMES)


def test_a_failed_re_export_keeps_the_previous_cache(addon, tmp_path):
    shot, _ = _baked_shot(tmp_path)
    from addon.io import cache_export
    scene = bpy.context.scene
    objects = [bpy.data.objects[n] for n in MUSCLES]
    path = str(tmp_path / "shot" / "shot.abc")
    cache_export.export_cache(scene, objects, path, "ABC", 1, FRAMES)
    before = open(path, "rb").read()

    def stop_at_5(scene_, depsgraph=None):
        if scene_.frame_current == 5:
            bpy.data.objects["biceps"].musclerig_muscle.error = "stopped on purpose"
    bpy.app.handlers.frame_change_post.append(stop_at_5)
    try:
        with pytest.raises(cache_export.MuscleError, match="not written"):
            cache_export.export_cache(scene, objects, path, "ABC", 1, FRAMES)
    finally:
        bpy.app.handlers.frame_change_post.remove(stop_at_5)
    assert open(path, "rb").read() == before
    assert [f for f in os.listdir(tmp_path / "shot") if "abc" in f] == ["shot.abc"]  # no part-written file left


# ---- `musclerig bake` on a farm -----------------------------------------------------------------------

def test_command_line_bake_on_an_unwritable_out_ends_with_2(addon, tmp_path):
    shot = tmp_path / "shot.blend"
    build_shot(shot)
    (tmp_path / "a_file").write_text("not a folder")
    t0 = time.monotonic()
    proc = subprocess.run([musclerig_command(), "bake", str(shot), "--out", str(tmp_path / "a_file" / "bakes")],
                          capture_output=True, text=True, timeout=60)
    assert time.monotonic() - t0 < 60
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "--out" in proc.stderr and "give a folder you can write to" in proc.stderr


def test_command_line_bake_on_a_full_disk_ends_with_1_and_keeps_the_bakes(addon, tmp_path):
    shot = tmp_path / "shot.blend"
    build_shot(shot)
    assert run_bake(shot, "--frames", f"1-{FRAMES}")[0] == 0
    cache = tmp_path / "musclerig_cache"
    before = {f: (cache / f).read_bytes() for f in os.listdir(cache)}
    blend_before = shot.read_bytes()
    # A disk with less room left than one bake or the .blend takes (bpy 5.2 compresses the .blend below
    # half a bake, so a limit from the bakes alone let the .blend be saved there).
    limit = min([len(b) for b in before.values()] + [len(blend_before)]) // 2

    def full_disk():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    proc = subprocess.run([musclerig_command(), "bake", str(shot), "--frames", f"1-{FRAMES}"], capture_output=True,
                          text=True, timeout=300, preexec_fn=full_disk)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "the previous bake is kept" in proc.stderr and "muscle 'biceps'" in proc.stderr
    assert {f: (cache / f).read_bytes() for f in os.listdir(cache)} == before
    assert shot.read_bytes() == blend_before  # the .blend could not be saved: it is as it was
    # Blender 5.2 reported its save of a cut-short file as done: the copy checked whole before it is renamed
    assert "not saved" in proc.stderr and "as it was" in proc.stderr
    assert sorted(os.listdir(tmp_path)) == ["musclerig_cache", "shot.blend", "shot.blend1"]


def test_command_line_bake_ends_on_an_unexpected_error(addon, tmp_path):
    """An error nobody expected, raised with bpy and the add-on loaded (where a bpy process used to
    hang at exit): the traceback on stderr, exit 1, within a minute."""
    shot = tmp_path / "shot.blend"
    build_shot(shot)
    script = ("import sys\nfrom musclerig import cli\nimport musclerig.addon.io.shot as shot\n"
              "def broken(*a, **k):\n    raise KeyError('something nobody expected')\n"
              "shot.bake_shot = broken\n"
              f"cli.main(['bake', {str(shot)!r}])\n")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "unexpected failure" in proc.stderr and "something nobody expected" in proc.stderr
    assert "frames 1-" in proc.stdout  # it got as far as the bake: bpy and the add-on were loaded


def _chunks(tmp_path, mode):
    shot = tmp_path / "shot.blend"
    live = build_shot(shot)
    for name in MUSCLES:
        bpy.data.objects[name].musclerig_muscle.mode = mode
    bpy.ops.wm.save_mainfile()
    if mode == "QUASI_STATIC":  # the live frames of the quasi-static set-up
        live = played(shot)[0]
    return shot, live


def test_concurrent_chunks_of_a_quasi_static_shot_merge(addon, tmp_path):
    shot, live = _chunks(tmp_path, "QUASI_STATIC")
    half = FRAMES // 2
    cmd = [musclerig_command(), "bake", str(shot), "--frames"]
    procs = [subprocess.Popen(cmd + [r], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for r in (f"1-{half}", f"{half + 1}-{FRAMES}")]
    outs = [p.communicate(timeout=600)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    from musclerig import bake_files
    for name in MUSCLES:
        data = bake_files.read(str(tmp_path / "musclerig_cache" / f"shot.{name}.npz"), name)
        assert list(data.frames) == list(range(1, FRAMES + 1))
    baked, _ = played(shot)
    from addon.muscle import runtime
    assert runtime.RUNTIME["biceps"].last_decision == "baked"
    assert_same(baked, live)
    for name in MUSCLES:  # the .blend saved last records every chunk, whichever process saved last
        s = bpy.data.objects[name].musclerig_muscle
        assert (s.bake_start, s.bake_end) == (1, FRAMES)


def test_concurrent_saving_bakes_of_different_muscles_record_both(addon, tmp_path):
    """Two `musclerig bake --objects` of one shot at once, each baking one dynamic muscle and saving
    the .blend: whichever saves last records both muscles' bakes (the other's file, of the set-up as
    it is, found under the bake folders' lock), so the reopened shot plays both from their bakes."""
    shot = tmp_path / "shot.blend"
    live = build_shot(shot)
    cmd = [musclerig_command(), "bake", str(shot), "--frames", f"1-{FRAMES}", "--objects"]
    procs = [subprocess.Popen(cmd + [name], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for name in MUSCLES]
    outs = [p.communicate(timeout=600)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    bpy.ops.wm.open_mainfile(filepath=str(shot))
    for name in MUSCLES:
        s = bpy.data.objects[name].musclerig_muscle
        assert s.baked and (s.bake_start, s.bake_end) == (1, FRAMES), name
    baked, _ = played(shot)
    from addon.muscle import runtime
    assert {runtime.RUNTIME[n].last_decision for n in MUSCLES} == {"baked"}
    assert_same(baked, live)


def test_concurrent_packed_chunks_pack_every_frame(addon, tmp_path):
    shot, live = _chunks(tmp_path, "QUASI_STATIC")
    half = FRAMES // 2
    cmd = [musclerig_command(), "bake", str(shot), "--pack", "--frames"]
    procs = [subprocess.Popen(cmd + [r], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for r in (f"1-{half}", f"{half + 1}-{FRAMES}")]
    outs = [p.communicate(timeout=600)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    import shutil
    alone = tmp_path / "farm"
    alone.mkdir()
    shutil.copy(shot, alone / "shot.blend")  # the .blend alone: only its packed bakes
    baked, _ = played(alone / "shot.blend")
    from musclerig import bake_files
    from addon.muscle import bake
    for name in MUSCLES:
        packed = bake_files.read(bytes(bpy.data.objects[name][bake.PACKED]), name)
        assert list(packed.frames) == list(range(1, FRAMES + 1))
    assert_same(baked, live)


def test_dynamic_chunks_continue_or_are_refused(addon, tmp_path):
    shot, live = _chunks(tmp_path, "DYNAMIC")
    half = FRAMES // 2
    code, out = run_bake(shot, "--frames", f"{half + 1}-{FRAMES}")  # the later chunk first: nothing to follow
    assert code == 1 and f"frame {half + 1} follows from frame {half}, which is not in its bake" in out, out
    assert not (tmp_path / "musclerig_cache").exists() or not os.listdir(tmp_path / "musclerig_cache")
    assert run_bake(shot, "--frames", f"1-{half}")[0] == 0
    code, out = run_bake(shot, "--frames", f"{half + 1}-{FRAMES}")
    assert code == 0, out
    baked, _ = played(shot)
    from addon.muscle import runtime
    assert runtime.RUNTIME["biceps"].last_decision == "baked"
    assert_same(baked, live)  # the chunks together are the chain played from frame 1
