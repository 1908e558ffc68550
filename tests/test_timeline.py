"""Time rules of live simulation (pure Python)."""

import numpy as np

from addon.timeline import (REST, SEED, SHOW_BAKED, SHOW_CACHED, STATIC, STEP, FrameState, LiveCache, decide,
                            split_frame)


def state(drive):
    return FrameState(np.zeros(47), np.zeros((3, 3)), np.eye(4), np.asarray(drive, float))


def test_chain_from_the_start_frame():
    c = LiveCache(start=1)
    d = np.zeros((2, 3))
    assert decide(c, 1, d) == SEED
    c.frames[1] = state(d)
    assert decide(c, 2, d) == STEP
    c.frames[2] = state(d)
    assert decide(c, 2, d) == SHOW_CACHED  # handlers firing again at the same frame
    assert decide(c, 1, d) == SHOW_CACHED  # scrubbing back
    assert decide(c, 5, d) == REST          # a jump ahead invents no motion
    assert 5 not in c.frames


def test_changed_drive_drops_the_whole_chain():
    c = LiveCache(start=1)
    for f in (1, 2, 3, 4):
        c.frames[f] = state(np.zeros((2, 3)))
    moved = np.zeros((2, 3))
    moved[1, 0] = 1.0  # the rig changed: frame 3 is stale, and unvisited frames may be too
    assert decide(c, 3, moved) == REST
    assert c.frames == {}
    assert decide(c, 1, moved) == SEED


def test_bake_wins_and_subframes_split():
    c = LiveCache(start=1)
    assert decide(c, 7, np.zeros((2, 3)), baked_frames={7}) == SHOW_BAKED
    assert split_frame(12.0) == (12, 0.0)
    f, t = split_frame(12.25)
    assert f == 12 and abs(t - 0.25) < 1e-12


def test_history_free_muscles_solve_every_frame_and_keep_only_the_last():
    c = LiveCache(start=1, history_free=True)
    d = np.zeros((2, 3))
    assert decide(c, 5, d) == STATIC  # any frame, in any order: no chain to wait for
    c.store(5, state(d))
    assert decide(c, 5, d) == SHOW_CACHED  # handlers firing again at it
    assert decide(c, 2, d) == STATIC
    c.store(2, state(d))
    assert list(c.frames) == [2]
    moved = d.copy()
    moved[0, 1] = 1.0
    assert decide(c, 2, moved) == STATIC and c.frames == {}
