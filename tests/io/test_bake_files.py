"""Bake files on disk (musclerig.bake_files, no bpy): names that are never paths and never shared,
folders confined to the shot, atomic writes that survive a killed process and a full disk, chunks
merged under a lock, and every file checked (zip bombs, other archives, NaN states)."""

import io
import multiprocessing
import os
import resource
import signal
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from musclerig import bake_files, naming
from musclerig.bake_files import Bake, BakeFileError


def a_bake(frames, size=6, sig="setup-1", offset=0.0):
    frames = np.asarray(list(frames), np.int64)
    states = np.array([[f + offset + k for k in range(size)] for f in frames], np.float64)
    keys = np.array([[f * 0.5, 1.0] for f in frames], np.float64)
    return Bake(frames, states, keys, sig)


# ---- names ----------------------------------------------------------------------------------------

def test_names_are_one_to_one_where_clean_name_collided():
    names = ["biceps.R", "biceps_R", "biceps R", "biceps~R", "biceps~5f;R", "Biceps.R", "bíceps.R", "biceps/R"]
    stems = [naming.file_stem(n) for n in names]
    assert len(set(stems)) == len(names), stems
    for stem in stems:
        assert os.path.basename(stem) == stem and "/" not in stem and not stem.startswith(".")
    assert bake_files.bake_name("shot", "biceps.R") != bake_files.bake_name("shot", "biceps_R")
    assert bake_files.bake_name("shot", "biceps") == "shot.biceps.npz"


@pytest.mark.parametrize("name", ["../../evil.npz", "/etc/passwd", "a/b.npz", "..\\x.npz", "startup.py",
                                  ".hidden.npz", "", "x.npz\0.py"])
def test_a_recorded_name_that_is_a_path_is_refused(name):
    with pytest.raises(BakeFileError, match="not a bake's"):
        bake_files.check_name(name, "muscle 'biceps'")


def test_folders_outside_the_roots_are_refused(tmp_path, monkeypatch):
    shot = tmp_path / "shot"
    (shot / "cache").mkdir(parents=True)
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    (shot / "link").symlink_to(outside)
    monkeypatch.delenv(bake_files.ROOTS_ENV, raising=False)
    allowed = bake_files.roots(str(shot))
    assert bake_files.check_folder(str(shot / "cache"), allowed, "m")
    for bad in (outside, shot / "cache" / ".." / ".." / "elsewhere", shot / "link", "/"):
        with pytest.raises(BakeFileError, match="outside the shot's folder"):
            bake_files.check_folder(str(bad), allowed, "muscle 'biceps'")
    assert bake_files.check_folder(str(outside), bake_files.roots(str(shot), [str(outside)]), "m")
    monkeypatch.setenv(bake_files.ROOTS_ENV, str(outside))
    assert bake_files.check_folder(str(outside), bake_files.roots(str(shot)), "m")


# ---- reading ----------------------------------------------------------------------------------------

def test_round_trip_and_marker(tmp_path):
    path = tmp_path / "s.m.npz"
    bake_files.write_atomic(str(path), bake_files.to_bytes(a_bake(range(1, 5))), "m")
    got = bake_files.read(str(path), "m", state_size=6)
    assert got.span == (1, 4) and got.states[2, 3] == 3 + 3 and got.signature == "setup-1"
    assert bake_files.is_bake(str(path))
    legacy = io.BytesIO()
    np.savez(legacy, format=np.array(2), frames=got.frames, states=got.states, keys=got.keys,
             signature=np.array("x"))
    assert bake_files.is_bake(legacy.getvalue())
    other = io.BytesIO()
    np.savez(other, frames=got.frames, data=got.states)
    assert not bake_files.is_bake(other.getvalue())
    assert not bake_files.is_bake(b"#!/bin/sh\nrm -rf ~\n")


def test_nan_states_are_refused_naming_the_frame():
    bake = a_bake(range(1, 6))
    bake.states[3, 2] = np.nan
    with pytest.raises(BakeFileError, match="state at frame 4 holds NaN"):
        bake_files.read(bake_files.to_bytes(bake), "the bake of 'biceps' (packed)")
    bake = a_bake(range(1, 6))
    bake.keys[0, 0] = np.inf
    with pytest.raises(BakeFileError, match="key at frame 1 holds NaN or infinity"):
        bake_files.read(bake_files.to_bytes(bake), "m")


@pytest.mark.parametrize("mangle, match", [
    (lambda d: d.update(frames=np.array([1, 3, 2])), "not increasing"),
    (lambda d: d.update(states=np.zeros((2, 6))), "3 frames but 2 states"),
    (lambda d: d.update(states=np.array(["a", "b", "c"])), "tables of numbers"),
    (lambda d: d.pop("keys"), "missing keys"),
    (lambda d: d.update(frames=np.array([1.5, 2.5, 3.5])), "whole frame numbers"),
])
def test_malformed_arrays_are_refused(mangle, match):
    b = a_bake(range(1, 4))
    d = {"musclerig": np.array(bake_files.MARKER), "format": np.array(2), "frames": b.frames, "states": b.states,
         "keys": b.keys, "signature": np.array(b.signature)}
    mangle(d)
    buf = io.BytesIO()
    np.savez(buf, **d)
    with pytest.raises(BakeFileError, match=match):
        bake_files.read(buf.getvalue(), "m")


def test_other_files_and_zip_bombs_are_refused_quickly(tmp_path):
    with pytest.raises(BakeFileError, match="not an .npz archive"):
        bake_files.read(b"PK\x03\x04garbage", "m")
    with pytest.raises(BakeFileError, match="not a regular file"):
        bake_files.read(str(tmp_path), "m")
    fifo = tmp_path / "fifo.npz"
    os.mkfifo(fifo)
    with pytest.raises(BakeFileError, match="not a regular file"):  # would block forever if opened
        bake_files.read(str(fifo), "m")
    bomb = io.BytesIO()
    with zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("states.npy", b"\0" * (200 << 20))  # 200 MB of zeros in about 200 kB
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(BakeFileError, match="zip bomb"):
        bake_files.read(bomb.getvalue(), "m")
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 100_000  # kB: nothing was inflated


# ---- writing --------------------------------------------------------------------------------------

def _write_forever(path, ready):
    big = a_bake(range(1, 4001), size=2000)  # 64 MB: takes a while to write
    data = bake_files.to_bytes(big)
    ready.set()
    while True:
        bake_files.write_atomic(path, data, "m")


def test_a_bake_killed_while_written_keeps_the_previous_one(tmp_path):
    path = str(tmp_path / "shot.biceps.npz")
    bake_files.write_atomic(path, bake_files.to_bytes(a_bake(range(1, 11))), "m")
    # spawn, not fork: the test process may hold bpy's and the native pool's threads, and a child
    # forked from it can deadlock on a lock one of them held (seen under load: never ready)
    ctx = multiprocessing.get_context("spawn")
    ready = ctx.Event()
    proc = ctx.Process(target=_write_forever, args=(path, ready))
    proc.start()
    assert ready.wait(60)
    parts = []
    for _ in range(200):  # kill it while a temporary file is being written
        parts = [f for f in os.listdir(tmp_path) if f.endswith(".part")]
        if parts:
            break
        os.sched_yield()
    os.kill(proc.pid, signal.SIGKILL)
    proc.join()
    got = bake_files.read(path, "m")  # the previous bake, or a whole new one: never part of one
    assert got.span in ((1, 10), (1, 4000))
    assert parts, "the kill did not land while writing; the test proved nothing"


def test_disk_full_keeps_the_previous_bake_and_says_so(tmp_path):
    path = str(tmp_path / "shot.biceps.npz")
    old = bake_files.to_bytes(a_bake(range(1, 11)))
    bake_files.write_atomic(path, old, "m")
    script = (
        "import resource, signal, sys\n"
        "signal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n"
        "resource.setrlimit(resource.RLIMIT_FSIZE, (200000, 200000))\n"  # like a disk with 200 kB left
        "from musclerig import bake_files\n"
        "import numpy as np\n"
        "b = bake_files.Bake(np.arange(1, 2001), np.ones((2000, 100)), np.ones((2000, 2)), 's')\n"
        "try:\n"
        f"    bake_files.write_atomic({path!r}, bake_files.to_bytes(b), \"muscle 'biceps'\")\n"
        "except bake_files.BakeFileError as exc:\n"
        "    print(exc); sys.exit(7)\n")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 7, proc.stdout + proc.stderr
    assert "the previous bake is kept" in proc.stdout and "muscle 'biceps'" in proc.stdout
    assert open(path, "rb").read() == old
    assert [f for f in os.listdir(tmp_path)] == ["shot.biceps.npz"]  # no temporary file left


def test_remove_refuses_what_is_not_a_bake(tmp_path):
    private = tmp_path / "notes.npz"
    private.write_bytes(b"my private notes")
    with pytest.raises(BakeFileError, match="not a MuscleRig bake"):
        bake_files.remove(str(private), "muscle 'biceps'")
    assert private.read_bytes() == b"my private notes"
    real = tmp_path / "s.b.npz"
    bake_files.write_atomic(str(real), bake_files.to_bytes(a_bake([1])), "m")
    assert bake_files.remove(str(real), "m") and not real.exists()


# ---- merging ----------------------------------------------------------------------------------------

def test_quasi_static_chunks_merge_in_any_order():
    a, b = a_bake(range(1, 6)), a_bake(range(6, 11))
    for first, second in ((a, b), (b, a)):
        merged, note = bake_files.merge(first, second, history_free=True)
        assert list(merged.frames) == list(range(1, 11)) and note == ""
        np.testing.assert_array_equal(merged.states, a_bake(range(1, 11)).states)
    redo, _ = bake_files.merge(a_bake(range(1, 11)), a_bake(range(4, 7), offset=100), history_free=True)
    assert list(redo.frames) == list(range(1, 11)) and redo.state_at(5)[0][0] == 105 and redo.state_at(7)[0][0] == 7


def test_dynamic_chunks_keep_later_frames_only_when_they_follow():
    whole = a_bake(range(1, 21))
    same, note = bake_files.merge(whole, a_bake(range(5, 11)), history_free=False)  # the same chain again
    assert list(same.frames) == list(range(1, 21)) and note == ""
    changed, note = bake_files.merge(whole, a_bake(range(5, 11), offset=1), history_free=False)
    assert list(changed.frames) == list(range(1, 11)) and "dropped the earlier bake's frames 11-20" in note
    other, note = bake_files.merge(whole, a_bake(range(5, 11), sig="setup-2"), history_free=False)
    assert list(other.frames) == list(range(5, 11)) and "another set-up" in note


def _bake_chunk(path, frames):
    with bake_files.locked(path):
        old = bake_files.read(path, "m") if os.path.exists(path) else None
        merged, _ = bake_files.merge(old, a_bake(frames, size=20000), history_free=True)
        bake_files.write_atomic(path, bake_files.to_bytes(merged), "m")


def test_concurrent_chunks_both_land(tmp_path):
    path = str(tmp_path / "shot.biceps.npz")
    ctx = multiprocessing.get_context("spawn")  # as above: no fork of a threaded process
    chunks = [range(1 + 25 * k, 26 + 25 * k) for k in range(4)]
    procs = [ctx.Process(target=_bake_chunk, args=(path, c)) for c in chunks]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
        assert p.exitcode == 0
    assert list(bake_files.read(path, "m").frames) == list(range(1, 101))


def _zip_with(member: str, data: bytes, method=zipfile.ZIP_STORED, flag_bits=0) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", method) as z:
        info = zipfile.ZipInfo(member)
        info.compress_type = method
        z.writestr(info, data)
    raw = bytearray(buf.getvalue())
    if flag_bits:  # set them in both headers, as a crafted file would
        for sig in (b"PK\x03\x04", b"PK\x01\x02"):
            at = raw.find(sig)
            offset = 6 if sig == b"PK\x03\x04" else 8
            raw[at + offset] |= flag_bits
    return bytes(raw)


def _bake_with(member: str, data: bytes) -> bytes:
    """A whole bake whose one member's bytes are replaced."""
    src = zipfile.ZipFile(io.BytesIO(bake_files.to_bytes(a_bake(range(1, 4)))))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for info in src.infolist():
            z.writestr(info.filename, data if info.filename == member else src.read(info))
    return buf.getvalue()


@pytest.mark.parametrize("data", [
    _bake_with("frames.npy", b"not an array at all"),      # np.load hands such a member back as bytes
    _zip_with("frames", b"\x93NUMPY"),                     # a member that is no .npy
    _zip_with("states.npy", b"x" * 100, flag_bits=0x1),   # encrypted
    _zip_with("states.npy", b"x" * 100, flag_bits=0x20),  # compressed patched data
], ids=["bytes member", "no .npy", "encrypted", "patched"])
def test_zips_python_cannot_read_are_refused_as_bakes(data):
    """What the bake_npz fuzz target found: each escaped as another exception type."""
    with pytest.raises(BakeFileError, match="not a bake"):
        bake_files.read(data, "the bake of 'biceps'")



def test_the_fuzzers_bake_findings_are_refused():
    """The bake_npz fuzz target's findings (kept in its corpus, native/fuzz/seeds/bake_npz/found-*):
    each escaped bake_files.read as another exception type, past load_into's handling."""
    from pathlib import Path
    found = sorted((Path(__file__).resolve().parents[2] / "native" / "fuzz" / "seeds" / "bake_npz").glob("found-*"))
    assert len(found) == 7
    for path in found:
        with pytest.raises(BakeFileError):
            bake_files.read(path.read_bytes(), str(path))
