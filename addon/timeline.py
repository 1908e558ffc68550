"""What a muscle shows at a frame: the time rules of live simulation and bakes. No bpy.

A frame's result is a function of the frame, never of how often handlers ran:

- A frame is *simulated* only as the next link of an unbroken chain of frames from the start frame,
  each stepped from the one before with the rig's drive (the action line's points) at that frame.
  Handlers firing again at a frame, per view layer or at motion-blur subframes, reuse it.
- A cached frame is reused only if the drive it was made with equals the drive now. When it does
  not, the rig or the parameters changed, and frames not yet revisited may be stale too: the whole
  live chain is dropped, to be simulated again from the start frame.
- A frame that is neither cached nor next in the chain (a jump ahead) invents no motion: the
  muscle shows its rest shape placed on the current action line, and nothing is cached.
- A bake (the same chain, simulated outside any handler and stored) takes precedence over live
  frames. A baked frame whose drive no longer matches is reported stale, and is still shown, as
  Blender shows protected point caches.
- A history-free (quasi-static) muscle has no chain: every frame is solved from its own drive alone,
  so any frame, in any order, is simulated as it comes. Only the last frame is kept, for handlers
  firing again at it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

DRIVE_TOLERANCE = 1e-4  # mm: drives closer than this are the same


def same_drive(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    if a is None or b is None or a.shape != b.shape:
        return False
    return bool(np.max(np.abs(a - b)) <= DRIVE_TOLERANCE)


@dataclass
class FrameState:
    state: np.ndarray       # float64 [state_size]: the native muscle's whole state after this frame
    nodes: np.ndarray       # float64 [n, 3] grid nodes in the rest frame (mm): what the frame shows
    matrix: np.ndarray      # float64 [4, 4] world mm from rest-frame mm at this frame
    drive: np.ndarray       # float64 [k, 3] what it was made with (see simulation.drive_points)


@dataclass
class LiveCache:
    """Simulated frames of one muscle, in memory."""
    start: int
    frames: dict[int, FrameState] = field(default_factory=dict)
    history_free: bool = False

    def clear(self) -> None:
        self.frames.clear()

    def store(self, frame: int, state: FrameState) -> None:
        if self.history_free:
            self.frames.clear()
        self.frames[frame] = state


# Decisions for one frame.
SHOW_CACHED = "cached"      # show frames[f]
SEED = "seed"               # the start frame: rest shape on the current line, cached as the chain's root
STEP = "step"               # step from frames[f - 1] and cache f
REST = "rest"               # show the rest shape on the current line, cache nothing
SHOW_BAKED = "baked"        # show the bake's frame
STATIC = "static"           # history-free: solve this frame from its own drive and keep it


def decide(cache: LiveCache, frame: int, drive: np.ndarray, baked_frames=None) -> str:
    """Which of the decisions above applies at integer `frame` with the current `drive`.
    Drops the live chain when a cached frame's drive no longer matches."""
    if baked_frames is not None and frame in baked_frames:
        return SHOW_BAKED
    state = cache.frames.get(frame)
    if state is not None:
        if same_drive(state.drive, drive):
            return SHOW_CACHED
        cache.clear()
    if cache.history_free:
        return STATIC
    if frame == cache.start:
        return SEED
    if frame > cache.start and (frame - 1) in cache.frames:
        return STEP
    return REST


def split_frame(frame_float: float) -> tuple[int, float]:
    """A (sub)frame as (integer frame, fraction toward the next) for motion-blur subframes."""
    base = int(np.floor(frame_float + 1e-9))
    return base, max(0.0, frame_float - base)
