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


@pytest.fixture(scope="session")
def extension_zip(tmp_path_factory) -> str:
    """The Blender extension zip `make package` builds (built once per test session)."""
    from tools.package import build_package
    return build_package(str(tmp_path_factory.mktemp("dist")))


@pytest.fixture(scope="session")
def installed_extension(extension_zip, tmp_path_factory) -> dict:
    """A Blender user folder (BLENDER_USER_RESOURCES) with the extension zip installed and enabled,
    as an artist installs it; returns the environment that makes bpy processes use it."""
    import subprocess
    folder = tmp_path_factory.mktemp("blender_user")
    script = ("import bpy, os, sys\n"
              f"r = bpy.ops.extensions.package_install_files(filepath={extension_zip!r}, repo='user_default', "
              "enable_on_install=True)\n"
              "bpy.ops.wm.save_userpref()\n"
              "ok = r == {'FINISHED'} and 'bl_ext.user_default.musclerig' in bpy.context.preferences.addons\n"
              "sys.stdout.flush()\nos._exit(0 if ok else 1)\n")
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(folder))
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    return env

