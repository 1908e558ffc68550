"""Bake files on disk, written so that none is ever lost and none reaches outside its shot (no bpy).

A bake is an `.npz` (numpy's zip of arrays) named `<shot>.<object>.npz` in the shot's bake folder:

    musclerig  str             "MuscleRig bake": the marker that says MuscleRig wrote it
    format     int             2 (1: the first versions' world nodes, not read)
    frames     int64 [F]       the baked frames, increasing, no repeats
    states     float64 [F, S]  the muscle's whole state after each frame (S = its state size)
    keys       float64 [F, K]  the drive each frame was made with
    signature  str             the set-up the bake was made with (parameters, grid, lines)

What this module guarantees (docs/pipeline.md, "Bakes are safe"):

- **Confined.** `bake_name` is a plain file name of this pattern (no folders, no `..`); a folder is
  written to, and a file deleted, packed or unpacked, only inside the allowed roots (the .blend's
  folder, a folder the user chose in this session, `MUSCLERIG_BAKE_ROOTS`), and only a file that
  `is_bake` recognizes (marker, or the earlier versions' exact members). Anything else is refused
  by name with what to do.
- **Atomic.** `write_atomic` writes a temporary file beside the target, flushes it to disk and
  renames it over the target: the previous bake stays whole until the new one is complete.
- **Merged, locked.** `locked` holds an advisory lock while a bake is read, merged (`merge`) and
  written, so two processes baking chunks of one shot both land.
- **Checked.** `read` refuses a file that is not a regular file, a zip bomb, arrays of the wrong
  shapes or kinds, and non-finite states, naming the file.
"""

from __future__ import annotations

import contextlib
import io
import os
import struct
import tempfile
import zipfile
import zlib
from dataclasses import dataclass

import numpy as np

from .file_refs import NotAFile, inside, regular_file
from .file_refs import real as _real
from .naming import file_stem

MARKER = "MuscleRig bake"
FORMAT = 2
MEMBERS = ("musclerig", "format", "frames", "states", "keys", "signature")
LEGACY_MEMBERS = frozenset(MEMBERS[1:])  # bakes written before the marker: recognized by their members
ROOTS_ENV = "MUSCLERIG_BAKE_ROOTS"  # more folders bakes may be written in (os.pathsep-separated)
MAX_BYTES = 8 << 30  # a bake's uncompressed size at the most (8 GiB: 100 muscles x 10,000 frames is 1 GiB)
MAX_RATIO = 64  # a compressed member larger than this many times its stored size is a zip bomb

class BakeFileError(ValueError):
    """A bake file that cannot be read, written or removed; the message names the file and says why."""


@dataclass
class Bake:
    """A bake's arrays (see the module's table)."""
    frames: np.ndarray
    states: np.ndarray
    keys: np.ndarray
    signature: str

    @property
    def span(self) -> tuple[int, int]:
        return int(self.frames[0]), int(self.frames[-1])

    def state_at(self, frame: int):
        """(state, key) at that frame, or None."""
        i = int(np.searchsorted(self.frames, frame))
        if i < len(self.frames) and self.frames[i] == frame:
            return self.states[i], self.keys[i]
        return None


# ---- names and places ---------------------------------------------------------------------------

def bake_name(shot: str, obj: str) -> str:
    """A new bake's file name: `<shot>.<object>.npz` ('' shot: `<object>.npz`)."""
    return (f"{file_stem(shot)}." if shot else "") + f"{file_stem(obj)}.npz"


def check_name(name: str, what: str) -> str:
    """`name` if it is a plain bake file name (one path part ending in .npz, not hidden), else
    BakeFileError naming `what`: a name from a file is never a path."""
    if (not name or name != os.path.basename(name) or "/" in name or "\\" in name or "\0" in name
            or name.startswith(".") or not name.endswith(".npz") or len(name) > 255):
        raise BakeFileError(f"{what}: the bake file name '{name}' is not a bake's (a plain name ending in .npz, no "
                            f"folders); MuscleRig leaves it alone. Free the bake and bake again")
    return name


def roots(blend_folder: str = "", chosen=()) -> list[str]:
    """The folders bakes may be written in: the .blend's folder, the ones chosen in this session,
    and MUSCLERIG_BAKE_ROOTS'."""
    out = [blend_folder] if blend_folder else []
    out += list(chosen)
    out += [p for p in os.environ.get(ROOTS_ENV, "").split(os.pathsep) if p]
    return [_real(p) for p in out]


def check_folder(folder: str, allowed, what: str) -> str:
    """`folder` (absolute) if it lies inside one of the `allowed` roots, else BakeFileError saying
    how to allow it."""
    if any(inside(folder, r) for r in allowed):
        return folder
    raise BakeFileError(
        f"{what}: the bake folder '{folder}' is outside the shot's folder, so MuscleRig does not write, delete, pack "
        f"or unpack bakes there (a .blend from elsewhere could point it anywhere). If you chose it, set the Bake "
        f"Folder again in the MuscleRig panel (Bake), pass --out to `musclerig bake`, or add it to {ROOTS_ENV}")


# ---- reading --------------------------------------------------------------------------------------

# What reading a stranger's zip can raise besides BadZipFile: unsupported versions, methods and
# encryption (NotImplementedError, RuntimeError), corrupt deflate streams (zlib.error), cut files.
_ZIP_ERRORS = (zipfile.BadZipFile, OSError, ValueError, EOFError, NotImplementedError, RuntimeError, zlib.error,
               KeyError, struct.error)


def _zip_members(source, what: str) -> dict:
    try:
        with zipfile.ZipFile(source) as z:
            infos = z.infolist()
    except _ZIP_ERRORS as exc:
        raise BakeFileError(f"{what}: not a bake (not an .npz archive: {exc}); bake it again") from None
    total = 0
    members = {}
    for info in infos:
        if not info.filename.endswith(".npy") or info.flag_bits & 0x1:
            raise BakeFileError(f"{what}: not a bake (member '{info.filename}' is not a plain array); bake it again")
        if info.file_size > MAX_RATIO * max(info.compress_size, 1 << 16):
            raise BakeFileError(f"{what}: member '{info.filename}' would expand {info.compress_size} bytes to "
                                f"{info.file_size} (a zip bomb); it is not read")
        total += info.file_size
        members[info.filename[:-4] if info.filename.endswith(".npy") else info.filename] = info
    if total > MAX_BYTES:
        raise BakeFileError(f"{what}: {total} bytes uncompressed, more than a bake holds ({MAX_BYTES}); not read")
    return members


def _open(source, what: str):
    """A file object on a bake given as a path or as bytes; a path must be a regular file."""
    if isinstance(source, (bytes, bytearray, memoryview)):
        return io.BytesIO(bytes(source))
    try:
        regular_file(source, (), what)
    except NotAFile as exc:
        raise BakeFileError(f"{exc}; a bake is an .npz file") from None
    return open(source, "rb")


def is_bake(source) -> bool:
    """Whether a path or bytes hold a MuscleRig bake: the marker, or (earlier versions) exactly the
    bake's members. Never raises."""
    try:
        with _open(source, "bake") as f:
            members = set(_zip_members(f, "bake"))
            if "musclerig" in members:
                f.seek(0)
                with np.load(f, allow_pickle=False) as data:
                    return str(data["musclerig"]) == MARKER
            return members == LEGACY_MEMBERS
    except (BakeFileError, *_ZIP_ERRORS):
        return False


def validate_bake_arrays(arrays, what: str, state_size: int | None = None) -> Bake:
    """The bake in `arrays` (a mapping of the module's members), checked: members present, kinds,
    shapes that agree, frames increasing, every state and key finite; else BakeFileError naming
    `what` (the muscle and file)."""
    missing = [k for k in MEMBERS[2:] if k not in arrays]
    if missing:
        if "frames" in arrays and "states" not in arrays:
            raise BakeFileError(f"{what}: made by an earlier version of MuscleRig and holds no states; bake it again")
        raise BakeFileError(f"{what}: not a bake (missing {', '.join(missing)}); bake it again")
    frames, states, keys, sig = (arrays[k] for k in ("frames", "states", "keys", "signature"))
    for name in ("frames", "states", "keys", "signature"):
        if not isinstance(arrays[name], np.ndarray):  # np.load gives a member that is no .npy array as bytes
            raise BakeFileError(f"{what}: not a bake (its {name} are not an array); bake it again")
    if frames.ndim != 1 or frames.dtype.kind not in "iu" or len(frames) == 0:
        raise BakeFileError(f"{what}: its frames are not a list of whole frame numbers; bake it again")
    if states.ndim != 2 or keys.ndim != 2 or states.dtype.kind != "f" or keys.dtype.kind != "f":
        raise BakeFileError(f"{what}: its states and keys are not tables of numbers; bake it again")
    if len(states) != len(frames) or len(keys) != len(frames):
        raise BakeFileError(f"{what}: {len(frames)} frames but {len(states)} states and {len(keys)} keys; "
                            f"bake it again")
    if np.any(np.diff(frames.astype(np.int64)) <= 0) or np.abs(frames.astype(np.int64)).max() > 1 << 30:
        raise BakeFileError(f"{what}: its frames are not increasing frame numbers; bake it again")
    if state_size is not None and states.shape[1] != state_size:
        raise BakeFileError(f"{what}: made on another grid ({states.shape[1]} values a state, the muscle has "
                            f"{state_size}); bake it again")
    for name, a in (("state", states), ("key", keys)):
        bad = ~np.isfinite(a)
        if bad.any():
            row = int(np.argmax(bad.any(axis=1)))
            raise BakeFileError(f"{what}: the {name} at frame {int(frames[row])} holds NaN or infinity; the bake is "
                                f"not used: bake it again")
    if sig.dtype.kind not in "US" or sig.ndim != 0:
        raise BakeFileError(f"{what}: its signature is not a text; bake it again")
    return Bake(frames.astype(np.int64), states.astype(np.float64), keys.astype(np.float64), str(sig))


def read(source, what: str, state_size: int | None = None) -> Bake:
    """The bake at a path (a regular file) or in bytes, checked (validate_bake_arrays)."""
    with _open(source, what) as f:
        members = _zip_members(f, what)
        f.seek(0)
        try:
            with np.load(f, allow_pickle=False) as data:
                arrays = {k: data[k] for k in members if k in MEMBERS}
        except _ZIP_ERRORS as exc:
            raise BakeFileError(f"{what}: not a bake ({exc}); bake it again") from None
    if "musclerig" in arrays and str(arrays["musclerig"]) != MARKER:
        raise BakeFileError(f"{what}: not a MuscleRig bake; bake it again")
    return validate_bake_arrays(arrays, what, state_size)


# ---- writing ----------------------------------------------------------------------------------------

def to_bytes(bake: Bake) -> bytes:
    """The bake's file bytes (uncompressed .npz with the marker)."""
    buf = io.BytesIO()
    np.savez(buf, musclerig=np.array(MARKER), format=np.array(FORMAT), frames=np.asarray(bake.frames, np.int64),
             states=np.asarray(bake.states, np.float64), keys=np.asarray(bake.keys, np.float64),
             signature=np.array(bake.signature))
    return buf.getvalue()


def fsync_path(folder: str) -> None:
    """Flushes a file or folder to disk (a folder: the names in it, after a rename); nothing where
    the system cannot (Windows folders)."""
    with contextlib.suppress(OSError, AttributeError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def write_atomic(path: str, data: bytes, what: str, kind: str = "bake",
                 advice: str = "Free some disk space or choose another bake folder, then bake again") -> None:
    """Writes `data` to `path` without ever leaving a part-written file there: a temporary file
    beside it, flushed to disk, renamed over it. On any failure (disk full, a killed process) the
    previous file is untouched and the temporary one removed; raises BakeFileError saying so
    (`kind`: what the file is, `advice`: what to do, in that message)."""
    folder = os.path.dirname(path)
    try:
        os.makedirs(folder, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".part", dir=folder)
    except OSError as exc:
        raise BakeFileError(f"{what}: cannot write in {folder}: {exc.strerror}; choose a folder you can write "
                            f"to") from None
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.remove(tmp)
        kept = f"the previous {kind} is kept" if os.path.exists(path) else "nothing was written"
        raise BakeFileError(f"{what}: writing {path} failed ({exc.strerror or exc}); {kept}. {advice}") from None
    fsync_path(folder)


def own_bake(path: str) -> bool:
    """Whether `path` is MuscleRig's to replace or remove: a MuscleRig bake (is_bake), not a link."""
    return not os.path.islink(path) and is_bake(path)


def remove(path: str, what: str, keep_as: str = "") -> bool:
    """Removes a bake file (only MuscleRig's own: own_bake), or with `keep_as` moves it there (a
    freed bake kept for Undo); False when there was none. Anything else at that path is refused by
    name and left alone."""
    if not os.path.lexists(path):
        return False
    if not own_bake(path):
        raise BakeFileError(f"{what}: {path} is not a MuscleRig bake, so it is not deleted; remove it yourself if "
                            f"you mean to")
    if keep_as:
        os.replace(path, keep_as)
    else:
        os.remove(path)
    return True


@contextlib.contextmanager
def locked(path: str):
    """An exclusive advisory lock on the bake folder of `path`, held while a bake is read, merged
    and written; other processes writing bakes there wait for it. POSIX locks the folder itself
    (nothing is left behind); Windows locks a `.musclerig.lock` file in it."""
    folder = os.path.dirname(path)
    os.makedirs(folder, exist_ok=True)
    try:
        import fcntl
    except ImportError:  # Windows
        import msvcrt
        with open(os.path.join(folder, ".musclerig.lock"), "a+b") as f:
            f.seek(0)
            msvcrt.locking(f.fileno(), msvcrt.LK_LOCK, 1)
            try:
                yield
            finally:
                f.seek(0)
                msvcrt.locking(f.fileno(), msvcrt.LK_UNLCK, 1)
        return
    fd = os.open(folder, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


# ---- merging chunks -----------------------------------------------------------------------------------

def merge(old: Bake | None, new: Bake, history_free: bool, tol: float = 1e-9) -> tuple[Bake, str]:
    """The bake after `new` lands on `old` (the file's bake, or None) and a note for the user ('' when
    there is nothing to say). A bake made with another set-up is replaced. Quasi-static frames
    (history-free) are each a function of their frame, so chunks merge in any order, the new ones
    winning. A dynamic chunk follows from the frames before it: the earlier frames are kept; the
    later ones are kept only if the new chunk ends on the state they followed from."""
    if old is None or len(old.frames) == 0:
        return new, ""
    if old.signature != new.signature or old.states.shape[1] != new.states.shape[1] \
            or old.keys.shape[1] != new.keys.shape[1]:
        return new, f"replaced a bake of frames {old.span[0]}-{old.span[1]} made with another set-up"
    a, b = new.span
    before = old.frames < a
    after = old.frames > b
    note = ""
    if not history_free and after.any():
        end = old.state_at(b)
        if end is None or not np.allclose(end[0], new.states[-1], rtol=0, atol=tol):
            dropped = old.frames[after]
            note = (f"dropped the earlier bake's frames {int(dropped[0])}-{int(dropped[-1])}: they followed from "
                    f"frames baked again")
            after[:] = False
    frames = np.concatenate([old.frames[before], new.frames, old.frames[after]])
    states = np.concatenate([old.states[before], new.states, old.states[after]])
    keys = np.concatenate([old.keys[before], new.keys, old.keys[after]])
    return Bake(frames, states, keys, new.signature), note
