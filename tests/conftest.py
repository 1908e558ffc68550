"""Shared fixtures. bpy can crash while freeing memory at interpreter exit, so a session that
imported it leaves with os._exit and the tests' own exit status."""

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ROOT / "samples"
SHARED = ROOT.parent / "shared"

sys.path.insert(0, str(ROOT))  # the add-on package `addon` and `tools`
sys.path.insert(0, str(ROOT / "tests"))  # the shared helpers (blender_env, muscle_scenes, ...) for every folder

_exit_status = {"code": 0}


def pytest_sessionfinish(session, exitstatus):
    _exit_status["code"] = int(exitstatus)


def pytest_unconfigure(config):
    if "bpy" in sys.modules:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_exit_status["code"])


@pytest.fixture
def addon():
    """The add-on registered in an empty scene of the real bpy (imported only by tests that use it)."""
    from blender_env import registered_addon, reset_scene
    reset_scene()
    with registered_addon() as mod:
        yield mod
    reset_scene()


@pytest.fixture
def samples() -> Path:
    return SAMPLES
