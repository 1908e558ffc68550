"""Atheris (libFuzzer for Python) targets over MuscleRig's Python readers and the bindings' checks
(docs/fuzzing.md). One target per run:

    .venv/bin/python tools/fuzz_python.py TARGET [libFuzzer flags] [corpus dirs or files]

TARGET is one of TARGETS below. Each input must end in a value or in one of the target's
documented error types (`EXPECTED`); anything else (another exception, a hang, a native crash in
musclerig_native) is a crash, written by libFuzzer as crash-<sha1> under -artifact_prefix. Run it
again with the crash file as the only argument to reproduce it (the traceback is printed).

The native module is the one installed in .venv (built without sanitizers): Python code is
coverage-guided, native code is exercised but not instrumented (its own targets are in native/fuzz).
"""

from __future__ import annotations

import io
import os
import sys
import tempfile
import warnings

import atheris

import numpy as np  # not instrumented: instrumenting numpy costs 12 s a start, and it is not ours
import musclerig_native as native

# Coverage-guided: MuscleRig's readers and the standard library they parse with (XML, zip, base64).
with atheris.instrument_imports(include=["musclerig", "zipfile", "xml", "base64", "zlib"]):
    import zipfile  # noqa: F811 (np.load's .npz reader)
    from musclerig import bake_files, osim, vtp

warnings.simplefilter("ignore")  # numpy's casting and overflow warnings are not findings
TMP = "/dev/shm" if os.access("/dev/shm", os.W_OK) else tempfile.gettempdir()


def _file(data: bytes, suffix: str) -> str:
    fd, path = tempfile.mkstemp(suffix=suffix, prefix="musclerig-fuzz-", dir=TMP)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    return path


def _with_file(data: bytes, suffix: str, fn):
    path = _file(data, suffix)
    try:
        return fn(path)
    finally:
        os.unlink(path)


# ---- .osim: the Python reader, then the native model built from its description --------------

def osim_xml(data: bytes) -> None:
    def run(path):
        model = osim.read_model(path)
        nm = osim.native_model(model)  # musclerig_native.build_osim_model(osim.native_description(model))
        q = osim.resolve(model)
        frames = osim.body_frames(model, q)
        for mu in model.muscles[:4]:
            osim.length(model, mu, q)
            osim.shown_points(model, mu, q)
            osim.path_polyline(model, mu, frames, q, arc=4)
        v = osim.values_vector(model, q)
        nm.lengths(v)
        for c in range(min(len(v), 3)):
            native.osim_moment_arms(nm, v, c)
    _with_file(data, ".osim", run)


# ---- .vtp ---------------------------------------------------------------------------------------

def vtp_mesh(data: bytes) -> None:
    V, F = _with_file(data, ".vtp", vtp.read_vtp)
    # Documented: float64 [n, 3] points and int [m, 3] triangles naming existing points.
    V, F = np.asarray(V), np.asarray(F)
    if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3:
        raise AssertionError(f"read_vtp returned shapes {V.shape} {F.shape}")
    if F.size and (F.min() < 0 or F.max() >= len(V)):
        raise AssertionError("read_vtp returned a face naming a point that does not exist")


# ---- .mot / .sto ----------------------------------------------------------------------------------

_MOTION_MODEL = None


def motion(data: bytes) -> None:
    global _MOTION_MODEL
    if _MOTION_MODEL is None:  # the degrees rule needs a model's coordinate kinds
        here = os.path.dirname(os.path.abspath(__file__))
        _MOTION_MODEL = osim.read_model(os.path.join(here, "..", "tests", "data", "opensim", "small", "joints.osim"))
    with_model = bool(data) and data[0] & 1
    m = _with_file(data, ".mot", lambda p: osim.read_motion(p, _MOTION_MODEL if with_model else None))
    if m.values.shape != (len(m.time), len(m.columns)):
        raise AssertionError(f"read_motion returned values {m.values.shape} for {len(m.time)} rows, {len(m.columns)} columns")


# ---- .npz bakes: musclerig.bake_files.read (np.load + validate_bake_arrays), as addon/muscle/bake.py's
# load_into reads a bake, then the state-size check and MuscleSystem.set_bake it makes -----------

_BAKE = None


def bake_muscle():
    """A small muscle in a MuscleSystem (the seeds in native/fuzz/seeds/bake_npz fit its state size)."""
    global _BAKE
    if _BAKE is None:
        V, F = native.ellipsoid(10.0, 10.0, 40.0, 6, 8)
        p = native.thesis_params()
        p.slices, p.points = 3, 4
        grid = native.resample(V, F, 3, 4, np.array([0, 0, -40.0]), np.array([0, 0, 40.0]))
        system = native.MuscleSystem(1)
        handle = system.add(native.Muscle(grid, p, "fuzz"))
        _BAKE = system, handle
    return _BAKE


def bake_npz(data: bytes) -> None:
    system, handle = bake_muscle()
    bake = bake_files.read(data, "fuzz bake")  # the bytes as a packed bake is read
    if bake.states.shape[1] != system.muscle(handle).state_size:
        return  # load_into: "made on another grid"
    system.set_bake(handle, bake.frames.astype(np.int32), bake.states, bake.keys)
    system.clear_bake(handle)
    bake_files.is_bake(data)  # documented never to raise


# ---- the bindings' array checks: every argument an array of any shape and dtype ----------------

_DTYPES = [np.float64, np.float32, np.int32, np.int64, np.uint8, np.bool_, np.int8, np.float16, np.complex128]


class _Arrays:
    def __init__(self, data: bytes):
        self.f = atheris.FuzzedDataProvider(data)

    @atheris.instrument_func
    def array(self, cols: int | None = 3, dims: int | None = None):
        f = self.f
        r = f.ConsumeIntInRange(0, 15)
        if r == 0:
            return None
        if r == 1:
            return f.ConsumeFloat()
        nd = dims if dims is not None and f.ConsumeIntInRange(0, 3) else f.ConsumeIntInRange(0, 3)
        shape = [f.ConsumeIntInRange(0, 6) for _ in range(nd)]
        if cols is not None and nd >= 2 and f.ConsumeIntInRange(0, 3):
            shape[-1] = cols
        dtype = _DTYPES[f.ConsumeIntInRange(0, len(_DTYPES) - 1)] if f.ConsumeIntInRange(0, 3) == 0 else np.float64
        n = int(np.prod(shape)) if shape else 1
        kind = f.ConsumeIntInRange(0, 7)
        if kind == 0:
            vals = np.array(f.ConsumeFloatListInRange(n, -1e6, 1e6) if n else [], float)
        elif kind == 1:
            vals = np.array([f.ConsumeFloat() for _ in range(n)], float)  # NaN, inf, huge
        else:
            vals = np.array([f.ConsumeIntInRange(-3, 12) for _ in range(n)], float)
        a = vals.reshape(shape) if shape else (vals[0] if n else 0.0)
        with np.errstate(all="ignore"):
            a = np.asarray(a).astype(dtype)
        if f.ConsumeIntInRange(0, 7) == 0 and a.ndim >= 2:
            a = a.T  # not C order
        return a

    def int(self, lo=-3, hi=12):
        return self.f.ConsumeIntInRange(lo, hi)


def _osim_fixture():
    here = os.path.dirname(os.path.abspath(__file__))
    model = osim.read_model(os.path.join(here, "..", "tests", "data", "opensim", "small", "wrap_cylinder.osim"))
    return model, osim.native_model(model), osim.native_description(model)


_OSIM = None


@atheris.instrument_func  # the native module is not instrumented: the harness's own branches guide
def bindings(data: bytes) -> None:
    global _OSIM
    if _OSIM is None:
        _OSIM = _osim_fixture()
    model, nm, desc = _OSIM
    a = _Arrays(data)
    which = a.int(0, 14)
    if which == 0:
        native.validate_closed_mesh(a.array(3), a.array(3), "fuzz")
    elif which == 1:
        native.mesh_volume(a.array(3), a.array(3))
    elif which == 2:
        native.principal_axis(a.array(3), a.array(3))
    elif which == 3:
        native.resample(a.array(3), a.array(3), a.int(), a.int(), a.array(None, 1), a.array(None, 1))
    elif which == 4:
        native.check_mesh(a.array(3), a.array(3))
    elif which == 5:
        V, F = native.ellipsoid(10.0, 10.0, 40.0, 4, 6)
        grid = native.resample(V, F, 3, 4, np.array([0, 0, -40.0]), np.array([0, 0, 40.0]))
        native.bind_surface(grid, a.array(3))
    elif which == 6:
        pose = native.RigPose()
        pose.add_armature("fuzz", a.array(4), a.array(None, 1), a.f.ConsumeFloat())
    elif which == 7:
        native.RigPose().add_frame(a.array(4), a.f.ConsumeFloat())
    elif which == 8:
        system, handle = bake_muscle()
        system.set_bake(handle, a.array(None, 1), a.array(None, 2), a.array(None, 2))
        system.clear_bake(handle)
    elif which == 9:
        nm.resolve(a.array(None, 1))
    elif which == 10:
        nm.body_frames(a.array(None, 1))
    elif which == 11:
        nm.shown_points(a.int(-2, 3), a.array(None, 1))
    elif which == 12:
        nm.polyline(a.int(-2, 3), a.array(None, 1), a.int(-2, 40))
    elif which == 13:
        native.osim_moment_arms(nm, a.array(None, 1), a.int(-3, 8), a.f.ConsumeFloat())
    else:  # the description's arrays and indices changed one at a time
        import copy
        d = copy.deepcopy(desc)
        section = ["joints", "functions", "wraps", "muscles"][a.int(0, 3)]
        if d[section]:
            item = d[section][a.int(0, len(d[section]) - 1)]
            if isinstance(item, dict) and item:
                key = sorted(item)[a.int(0, len(item) - 1)]
                item[key] = a.array(4) if a.int(0, 1) else a.int(-3, 12)
        if a.int(0, 3) == 0:
            d["body_count"] = a.int(-2, 12)
        native.build_osim_model(d)


# ---- the table ---------------------------------------------------------------------------------

TARGETS = {
    "osim_xml": (osim_xml, (osim.OsimError,)),
    "vtp": (vtp_mesh, (vtp.VtpError,)),
    "motion": (motion, (osim.OsimError,)),
    "bake_npz": (bake_npz, (bake_files.BakeFileError,)),
    "bindings": (bindings, (native.MuscleRigError, TypeError, ValueError, KeyError, RuntimeError)),
}

# pybind11 turns a value its cast cannot take (a description holding the wrong type) into RuntimeError
# "Unable to cast ...": expected; any other RuntimeError from the bindings is not.
EXPECTED_MESSAGES = {"bindings": {RuntimeError: ("Unable to cast",)}}


def main(argv):
    if len(argv) < 2 or argv[1] not in TARGETS:
        sys.exit(f"usage: {argv[0]} TARGET [libFuzzer flags] [corpus]  (TARGET: {', '.join(TARGETS)})")
    fn, expected = TARGETS[argv[1]]

    messages = EXPECTED_MESSAGES.get(argv[1], {})
    ignored = set(filter(None, os.environ.get("MUSCLERIG_FUZZ_IGNORE", "").split(",")))

    def check(exc: BaseException) -> None:
        """Re-raises an unexpected exception (a crash), unless its signature is set aside."""
        tb = exc.__traceback__
        while tb is not None and tb.tb_next is not None:
            tb = tb.tb_next
        where = f"{os.path.basename(tb.tb_frame.f_code.co_filename)}:{tb.tb_lineno}" if tb else "?"
        signature = f"{type(exc).__name__}@{where}"
        if signature in ignored:
            return
        print(f"fuzz: signature {signature}", file=sys.stderr, flush=True)
        raise exc

    def one(data: bytes) -> None:
        try:
            fn(data)
        except expected as exc:
            for kind, starts in messages.items():
                if type(exc) is kind and not str(exc).startswith(starts):
                    check(exc)
        except Exception as exc:  # noqa: BLE001 (the finding)
            check(exc)

    atheris.Setup([argv[0]] + argv[2:], one)
    atheris.Fuzz()


if __name__ == "__main__":
    main(sys.argv)
