"""The full-body bench scene's muscle meshes at frames 10, 20 and 30, live, baked and quasi-static,
against recorded figures (tests/data/golden_full_body.npz, written by tests/golden_scene.py; last
recorded when the mesh binding moved from grid triangles to bilinear quads, which moved vertices by
at most 0.082 mm). A change that is not meant to change shapes keeps every vertex within 1e-5 of
its muscle's size (float summation order may differ); one that is, records them again."""

import os
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT

pytest.importorskip("bpy", reason="bpy (Blender as a module) is part of the dev environment; see make setup")

GOLDEN = ROOT / "tests" / "data" / "golden_full_body.npz"


def test_the_full_body_scene_moves_as_recorded(tmp_path):
    out = tmp_path / "now.npz"
    env = dict(os.environ, MUSCLERIG_SIMD="generic")  # the same bits on every x86-64 CPU
    proc = subprocess.run([sys.executable, str(ROOT / "tests" / "golden_scene.py"), str(out)], env=env,
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    now, golden = np.load(out), np.load(GOLDEN)
    assert list(now["frames"]) == list(golden["frames"]) and list(now["muscles"]) == list(golden["muscles"])
    assert not len(now["errors"]), now["errors"]
    assert np.array_equal(now["live"], now["baked"])  # a bake is the same chain as live playback
    size = np.linalg.norm(golden["live"].max(axis=2) - golden["live"].min(axis=2), axis=-1)  # [frame, muscle]
    for key in ("live", "baked", "quasi_static"):
        err = np.abs(now[key] - golden[key]).max(axis=(2, 3))  # per frame and muscle, metres
        worst = np.unravel_index(np.argmax(err / size), err.shape)
        assert np.all(err <= 1e-5 * size), (f"{key}: muscle {golden['muscles'][worst[1]]} at frame "
                                            f"{golden['frames'][worst[0]]} is {err[worst] * 1000:.6f} mm off")
