"""Saving a .blend so that a failed write never replaces the file on disk (no bpy here).

Blender 5.2 in the bpy module can report a save as done when the disk filled up part-way: the
zstd-compressed file it renames over the shot ends where the disk did (seen under RLIMIT_FSIZE,
issue 23), and the shot on disk is then a truncated file. So MuscleRig saves a copy beside the
shot, checks that the copy is a whole .blend (`incomplete`), flushes it, keeps the previous file as
SHOT.blend1 as Blender does, and only then renames the copy over the shot (SQLite's write aside,
flush, rename).

A whole .blend is either
- uncompressed: it starts with b"BLENDER" and its last block is ENDB (the 4 bytes b"ENDB" and the
  rest of a block header, zeros, to the end of the file: 20, 24 or 32 bytes by the header), or
- zstd (Blender 3.0 and later): a run of zstd frames closed by the seekable format's seek table,
  a skippable frame (magic 0x184D2A5E, its size) holding one entry per frame (compressed size,
  decompressed size and, when the descriptor's bit 7 is set, a checksum) and the footer (frame
  count, descriptor, magic 0x8F92EAB1). The frames' compressed sizes plus the table's add up to
  the file's size exactly;
- gzip (before 3.0): a gzip stream that decompresses whole.
"""

from __future__ import annotations

import contextlib
import gzip
import os
import struct
import tempfile

from .bake_files import fsync_path

ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"
SEEKABLE_MAGIC = 0x8F92EAB1
SKIPPABLE_SEEK_TABLE = 0x184D2A5E


class BlendSaveError(RuntimeError):
    """A .blend could not be saved whole; the file on disk is as it was (the message says so)."""


def incomplete(path: str) -> str:
    """Why the file at `path` is not a whole .blend, or "" when it is (see the module's text)."""
    try:
        size = os.path.getsize(path)
        with open(path, "rb") as f:
            head = f.read(12)
            f.seek(max(0, size - 64))
            tail = f.read()
    except OSError as exc:
        return f"it cannot be read ({exc.strerror or exc})"
    if head.startswith(b"BLENDER"):
        block = _end_block_size(head)
        end = tail[-block:] if block else tail[tail.rfind(b"ENDB"):]
        if len(tail) < (block or 4) or not end.startswith(b"ENDB") or end[4:].strip(b"\x00"):
            return "it does not end with Blender's end block (ENDB): it was cut short"
        return ""
    if head.startswith(ZSTD_MAGIC):
        return _zstd_incomplete(path, size, tail)
    if head.startswith(b"\x1f\x8b"):
        try:
            with gzip.open(path, "rb") as g:
                while g.read(1 << 20):
                    pass
        except (OSError, EOFError) as exc:
            return f"its gzip stream is cut short or damaged ({exc})"
        return ""
    return "it is not a .blend file (no BLENDER header, no zstd or gzip stream)"


def compressed(path: str) -> bool:
    """Whether the .blend at `path` is compressed (zstd, or gzip before Blender 3.0): a file saved
    in its place keeps that choice, which Blender's Save As of a copy does not carry over."""
    try:
        with open(path, "rb") as f:
            head = f.read(4)
    except OSError:
        return False
    return head.startswith(ZSTD_MAGIC) or head.startswith(b"\x1f\x8b")


def _end_block_size(head: bytes) -> int:
    """The size of the ENDB block that closes an uncompressed .blend with this header, 0 when the
    header is of a kind not known here (then only the ENDB code and zeros after it are checked):
    "BLENDER-v405" (8-byte pointers: a 24-byte block header; "_" 4-byte pointers: 20), and Blender
    5's "BLENDER17-01v0502" (header of 17 bytes, format 01: 32-byte block headers)."""
    pointer, endian = head[7:8], head[8:9]
    if endian in (b"v", b"V") and pointer in (b"-", b"_"):
        return 24 if pointer == b"-" else 20
    if head[7:12] == b"17-01":
        return 32
    return 0


def _zstd_incomplete(path: str, size: int, tail: bytes) -> str:
    if len(tail) < 9:
        return "it is a zstd stream without the seek table Blender writes at its end: it was cut short"
    frames, descriptor, magic = struct.unpack("<IBI", tail[-9:])
    if magic != SEEKABLE_MAGIC:
        return "its zstd stream does not end with Blender's seek table: it was cut short"
    entry = 12 if descriptor & 0x80 else 8
    table = 8 + frames * entry + 9
    if table > size:
        return f"its seek table lists {frames} frames, more than the file can hold: it is damaged"
    with open(path, "rb") as f:
        f.seek(size - table)
        raw = f.read(table)
    skip_magic, skip_size = struct.unpack("<II", raw[:8])
    if skip_magic != SKIPPABLE_SEEK_TABLE or skip_size != table - 8:
        return "its zstd seek table is damaged"
    compressed = sum(struct.unpack_from("<I", raw, 8 + i * entry)[0] for i in range(frames))
    if compressed + table != size:
        return (f"its zstd frames take {compressed} bytes and its seek table {table}, but the file has {size}: "
                f"it was cut short")
    return ""


def _keep_versions(path: str, versions: int) -> None:
    """SHOT.blend1 .. SHOT.blendN as Blender keeps them: each one up, the current file becoming
    SHOT.blend1 by a hard link (a copy where links are refused), so that SHOT.blend itself stays in
    place until the new file is renamed over it."""
    if versions < 1 or not os.path.exists(path):
        return
    for i in range(versions - 1, 0, -1):
        older = f"{path}{i}"
        if os.path.exists(older):
            os.replace(older, f"{path}{i + 1}")
    first = f"{path}1"
    with contextlib.suppress(FileNotFoundError):
        os.remove(first)
    try:
        os.link(path, first)
    except OSError:
        import shutil
        shutil.copy2(path, first)


def save_atomic(path: str, write, versions: int = 1) -> None:
    """Saves the .blend at `path` through `write(tmp)`, a callable that writes the open file to the
    path it is given (bpy.ops.wm.save_as_mainfile(filepath=tmp, copy=True, ...)); that path is in
    the same folder as `path`, so relative paths hold. The copy is checked whole (`incomplete`) and
    flushed; then the previous file is kept as `path`1 (`versions` of them, as Blender's Save
    Versions) and the copy renamed over `path`. On any failure the file at `path` is as it was, no
    temporary file is left, and BlendSaveError says why."""
    folder = os.path.dirname(os.path.abspath(path))
    try:
        fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".saving.blend", dir=folder)
        os.close(fd)
        os.remove(tmp)  # the name is ours; an existing file there would be kept by Blender as tmp.blend1
    except OSError as exc:
        raise BlendSaveError(f"{path}: not saved (cannot write in {folder}: {exc.strerror or exc}); the .blend on "
                             f"disk is as it was") from None
    try:
        try:
            write(tmp)
        except RuntimeError as exc:
            raise BlendSaveError(f"{path}: not saved ({str(exc).strip()}); the .blend on disk is as it was") from None
        why = incomplete(tmp)
        if why:
            raise BlendSaveError(f"{path}: not saved: the new file was not written whole ({why}; is the disk "
                                 f"full?); the .blend on disk is as it was")
        fsync_path(tmp)
        try:
            _keep_versions(path, versions)
            os.replace(tmp, path)
        except OSError as exc:
            raise BlendSaveError(f"{path}: not saved ({exc.strerror or exc}); the .blend on disk is as it "
                                 f"was") from None
    finally:
        for left in (tmp, tmp + "@"):  # ours, and Blender's own temporary file if a write stopped half-way
            with contextlib.suppress(OSError):
                os.remove(left)
    fsync_path(folder)
