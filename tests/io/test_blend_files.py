"""blend_files: a .blend saved aside, checked whole, renamed over the shot; a failed or cut-short
write never replaces the file on disk. The format checks are run on files the running Blender
writes (compressed and not) and on those files cut short at every kind of place."""

import os
import struct

import pytest

from musclerig import blend_files

ZSTD_FRAME = blend_files.ZSTD_MAGIC + b"frame-bytes" * 7


def seekable(frames):
    """A stand-in zstd seekable stream: the frames, then the seek table over them."""
    table = b"".join(struct.pack("<II", len(f), 4 * len(f)) for f in frames)
    footer = struct.pack("<IBI", len(frames), 0, blend_files.SEEKABLE_MAGIC)
    return b"".join(frames) + struct.pack("<II", blend_files.SKIPPABLE_SEEK_TABLE, len(table) + 9) + table + footer


def write(path, data):
    path.write_bytes(data)
    return str(path)


def test_whole_files_pass_and_every_cut_fails(tmp_path):
    plain = b"BLENDER-v405" + b"REND" + bytes(300) + b"DATA" * 40 + b"ENDB" + bytes(20)
    packed = seekable([ZSTD_FRAME, ZSTD_FRAME + b"x" * 50, ZSTD_FRAME])
    for data in (plain, packed):
        assert blend_files.incomplete(write(tmp_path / "whole.blend", data)) == ""
        for cut in (1, 5, 9, 17, len(data) // 2, len(data) - 30):
            why = blend_files.incomplete(write(tmp_path / "cut.blend", data[:-cut]))
            assert why, (data[:12], cut)
    assert "cut short" in blend_files.incomplete(write(tmp_path / "c.blend", plain[:200]))
    assert "seek table" in blend_files.incomplete(write(tmp_path / "c.blend", packed[:-3]))
    assert "not a .blend" in blend_files.incomplete(write(tmp_path / "c.blend", b"hello"))
    assert "cannot be read" in blend_files.incomplete(str(tmp_path / "missing.blend"))


def test_a_seek_table_that_lists_more_than_the_file_holds_is_refused(tmp_path):
    data = seekable([ZSTD_FRAME])
    lying = data[:-9] + struct.pack("<IBI", 10 ** 8, 0, blend_files.SEEKABLE_MAGIC)
    assert "more than the file can hold" in blend_files.incomplete(write(tmp_path / "l.blend", lying))


def test_save_atomic_keeps_the_shot_when_the_write_is_cut_short(tmp_path):
    shot = tmp_path / "shot.blend"
    old = seekable([ZSTD_FRAME])
    shot.write_bytes(old)

    def cut_short(tmp):  # what Blender 5.2 did on a full disk: a truncated file, reported as saved
        with open(tmp, "wb") as f:
            f.write(seekable([ZSTD_FRAME, ZSTD_FRAME])[:40])
    with pytest.raises(blend_files.BlendSaveError, match=r"shot\.blend: not saved.*as it was"):
        blend_files.save_atomic(str(shot), cut_short)
    assert shot.read_bytes() == old
    assert sorted(os.listdir(tmp_path)) == ["shot.blend"]  # no temporary file, no version made

    def refused(tmp):
        raise RuntimeError("Error: cannot open file for writing")
    with pytest.raises(blend_files.BlendSaveError, match="cannot open file for writing"):
        blend_files.save_atomic(str(shot), refused)
    assert shot.read_bytes() == old and sorted(os.listdir(tmp_path)) == ["shot.blend"]


def test_save_atomic_replaces_the_shot_and_keeps_versions(tmp_path):
    shot = tmp_path / "shot.blend"
    versions = [seekable([ZSTD_FRAME + bytes([i]) * (i + 1)]) for i in range(4)]
    shot.write_bytes(versions[0])
    for new in versions[1:]:
        blend_files.save_atomic(str(shot), lambda tmp, new=new: open(tmp, "wb").write(new), versions=2)
    assert shot.read_bytes() == versions[3]
    assert (tmp_path / "shot.blend1").read_bytes() == versions[2]
    assert (tmp_path / "shot.blend2").read_bytes() == versions[1]
    assert sorted(os.listdir(tmp_path)) == ["shot.blend", "shot.blend1", "shot.blend2"]
    blend_files.save_atomic(str(shot), lambda tmp: open(tmp, "wb").write(versions[0]), versions=0)
    assert shot.read_bytes() == versions[0] and (tmp_path / "shot.blend1").read_bytes() == versions[2]


@pytest.mark.parametrize("compress", [False, True])
def test_files_this_blender_writes_are_whole_and_their_cuts_are_not(addon, tmp_path, compress):
    bpy = pytest.importorskip("bpy")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.mesh.primitive_uv_sphere_add()
    path = str(tmp_path / "real.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path, compress=compress)
    data = open(path, "rb").read()
    assert data.startswith(blend_files.ZSTD_MAGIC if compress else b"BLENDER")
    assert blend_files.incomplete(path) == ""
    for cut in (1, 4, 9, 33, 100, len(data) // 3):
        assert blend_files.incomplete(write(tmp_path / "cut.blend", data[:-cut])), cut


def test_the_command_line_save_keeps_the_files_compression(addon, tmp_path):
    """save_blend writes a copy: it must be the shot's own kind of file (compressed or not), opened
    as the same scene, with the version before kept as .blend1."""
    bpy = pytest.importorskip("bpy")
    from musclerig import blender
    for compress in (False, True):
        bpy.ops.wm.read_factory_settings(use_empty=True)
        bpy.ops.mesh.primitive_cube_add()
        path = str(tmp_path / f"shot{int(compress)}.blend")
        bpy.ops.wm.save_as_mainfile(filepath=path, compress=compress)
        bpy.data.objects["Cube"].location.x = 2.5
        blender.save_blend(path)
        assert open(path, "rb").read(4).startswith(blend_files.ZSTD_MAGIC if compress else b"BLEN")
        assert os.path.exists(path + "1")
        bpy.ops.wm.open_mainfile(filepath=path)
        assert bpy.data.objects["Cube"].location.x == 2.5
