"""Shared fixtures. bpy can crash while freeing memory at interpreter exit, so a session that
imported it leaves with os._exit and the tests' own exit status.

bpy is part of the project's environment (make setup installs it into .venv), so a bpy that does not
import is an error, never a reason to skip: `pytest.importorskip("bpy")` (patched below) and
`require_bpy()` raise, and the session fails. Only MUSCLERIG_NO_BPY=1 names bpy's absence as expected
(a checkout without the Blender module); then the tests that need bpy skip, saying so."""

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ROOT / "samples"
SHARED = ROOT.parent / "shared"

sys.path.insert(0, str(ROOT))  # the add-on package `addon` and `tools`
sys.path.insert(0, str(ROOT / "tests"))  # the shared helpers (blender_env, muscle_scenes, ...) for every folder

NO_BPY = os.environ.get("MUSCLERIG_NO_BPY") == "1"  # bpy's absence is expected (named, so skipped)


class BpyMissing(RuntimeError):
    """bpy does not import where it is required."""


def require_bpy():
    """The bpy module. If it does not import: a skip when MUSCLERIG_NO_BPY=1 says that is expected,
    otherwise BpyMissing (an error: the project's .venv has bpy)."""
    try:
        import bpy
    except ImportError as exc:
        if NO_BPY:
            pytest.skip(f"bpy does not import ({exc}); MUSCLERIG_NO_BPY=1 says that is expected",
                        allow_module_level=True)
        raise BpyMissing(f"bpy (Blender as a module) does not import: {exc!r}. It is part of the project's "
                         "environment (make setup installs bpy 4.5 into .venv; run the tests with "
                         ".venv/bin/python -m pytest). Set MUSCLERIG_NO_BPY=1 to skip the bpy tests on "
                         "purpose.") from exc
    return bpy


_importorskip = pytest.importorskip


def _importorskip_bpy_required(modname, *args, **kwargs):
    """pytest.importorskip, except that bpy is required (require_bpy): the suite's test modules call
    pytest.importorskip("bpy") at their top."""
    if modname == "bpy":
        return require_bpy()
    return _importorskip(modname, *args, **kwargs)


pytest.importorskip = _importorskip_bpy_required


def _bpy_imports() -> bool:
    try:
        import bpy  # noqa: F401
    except ImportError:
        return False
    return True


@pytest.hookimpl(wrapper=True)
def pytest_make_collect_report(collector):
    """With MUSCLERIG_NO_BPY=1 and no bpy, a test module that fails to import where it imports bpy (itself
    or through a helper such as muscle_scenes) is skipped, saying why; without MUSCLERIG_NO_BPY=1 that
    import error stays an error."""
    rep = yield
    if NO_BPY and rep.failed and isinstance(collector, pytest.Module) and "bpy" in str(rep.longrepr) \
            and not _bpy_imports():
        rep.outcome = "skipped"
        rep.longrepr = (str(collector.path), 0, "Skipped: it imports bpy, absent as MUSCLERIG_NO_BPY=1 says")
    return rep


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
    require_bpy()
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
    require_bpy()  # the installation runs in a bpy process of this Python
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

