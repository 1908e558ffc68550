"""What stopped or troubles each object, whether live evaluation is suspended, and where a stage's
last frame went: kept in one place for every stage of the frame pipeline, the panels and the
operators. No bpy."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

ERRORS: dict[str, str] = {}     # object name -> the message that stopped it
WARNINGS: dict[str, str] = {}   # object name -> a note that does not stop it (shown in the panel)
_state = {"busy": False, "suspended": 0}


@dataclass
class StageTiming:
    """Where a stage's frame went (ms): reading Blender, the native call, writing meshes or bones.
    Each stage adds what it counts (muscles, skins, armatures, meshes)."""
    read: float = 0.0
    solve: float = 0.0
    write: float = 0.0

    @property
    def total(self) -> float:
        return self.read + self.solve + self.write

    def add(self, t0: float, t1: float, t2: float, t3: float) -> None:
        """Adds one pass's marks (perf_counter seconds): read t0..t1, solve t1..t2, write t2..t3."""
        self.read += 1000 * (t1 - t0)
        self.solve += 1000 * (t2 - t1)
        self.write += 1000 * (t3 - t2)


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
