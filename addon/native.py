"""Guarded import of the compiled core: the add-on registers even when it cannot load, and says why."""

from __future__ import annotations

import sys

try:
    import musclerig_native as native  # noqa: F401
    from musclerig import skeleton as skeleton_loader  # noqa: F401
    IMPORT_ERROR = None
except Exception as exc:  # any failure: missing wheel, wrong Python, missing shared library
    native = None
    skeleton_loader = None
    IMPORT_ERROR = f"{type(exc).__name__}: {exc}"

REMEDY = (
    f"MuscleRig's native module could not be loaded into Python {sys.version_info.major}."
    f"{sys.version_info.minor}. Install the MuscleRig extension zip (it carries the module for "
    "Python 3.11, Blender 4.5 LTS to 5.0, and Python 3.13, Blender 5.1 and 5.2), or from a source checkout "
    "run `make setup`."
)


def available() -> bool:
    return native is not None


def poll_native(cls) -> bool:
    """For operator polls: False, with the reason shown on the disabled button, when not loaded."""
    if native is None:
        cls.poll_message_set(problem())
        return False
    return True


def poll_object_mode(cls, context) -> bool:
    """For polls of operators that build objects: the module loaded (or why not) and Object Mode."""
    return poll_native(cls) and context.mode == "OBJECT"


def problem() -> str:
    """One line for the UI: what failed and how to fix it ("" when the module loaded)."""
    return "" if native is not None else f"{IMPORT_ERROR}. {REMEDY}"
