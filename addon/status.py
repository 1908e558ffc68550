"""What stopped or troubles each object, and whether live evaluation is suspended: kept in one
place for every stage of the frame pipeline, the panels and the operators. No bpy."""

from __future__ import annotations

import contextlib

ERRORS: dict[str, str] = {}     # object name -> the message that stopped it
WARNINGS: dict[str, str] = {}   # object name -> a note that does not stop it (shown in the panel)
_state = {"busy": False, "suspended": 0}


def clear() -> None:
    ERRORS.clear()
    WARNINGS.clear()


def stopped(name: str) -> bool:
    return name in ERRORS


def warn(name: str, message: str) -> None:
    WARNINGS[name] = message


def unwarn(name: str) -> None:
    WARNINGS.pop(name, None)


def resume(name: str) -> None:
    """The object may run again (its problem was fixed, or its settings changed)."""
    ERRORS.pop(name, None)


@contextlib.contextmanager
def suspended():
    """Live evaluation off (e.g. while a bake drives the frames itself)."""
    _state["suspended"] += 1
    try:
        yield
    finally:
        _state["suspended"] -= 1


def is_suspended() -> bool:
    return bool(_state["suspended"])


@contextlib.contextmanager
def running():
    """Marks a pipeline evaluation under way; yields False when one already is (re-entrancy)."""
    if _state["busy"]:
        yield False
        return
    _state["busy"] = True
    try:
        yield True
    finally:
        _state["busy"] = False


def is_running() -> bool:
    return _state["busy"]
