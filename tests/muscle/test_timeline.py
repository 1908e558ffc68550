"""Time rules of live simulation: the native frame cache (muscle/frame_cache.h), from Python."""

import numpy as np

import musclerig_native as native  # the native core is part of every install: missing, the suite must fail

from addon.muscle.stage import split_frame  # noqa: E402

STATE = np.zeros(47)  # a flat muscle state (the rules do not look inside it)


def test_chain_from_the_start_frame():
    c = native.FrameCache(start=1)
    d = np.zeros(6)
    assert c.decide(1, d) == "seed"
    c.store(1, STATE, d)
    assert c.decide(2, d) == "step"
    c.store(2, STATE, d)
    assert c.decide(2, d) == "cached"  # handlers firing again at the same frame
    assert c.decide(1, d) == "cached"  # scrubbing back
    assert c.decide(5, d) == "rest"    # a jump ahead invents no motion
    assert 5 not in c.frames


def test_changed_drive_drops_the_whole_chain():
    c = native.FrameCache(start=1)
    for f in (1, 2, 3, 4):
        c.store(f, STATE, np.zeros(6))
    moved = np.zeros(6)
    moved[3] = 1.0  # the rig changed: frame 3 is stale, and unvisited frames may be too
    assert c.decide(3, moved) == "rest"
    assert c.frames == []
    assert c.decide(1, moved) == "seed"


def test_bake_wins_and_subframes_split():
    c = native.FrameCache(start=1)
    assert c.decide(7, np.zeros(6), baked=True) == "baked"
    assert split_frame(12.0) == (12, 0.0)
    f, t = split_frame(12.25)
    assert f == 12 and abs(t - 0.25) < 1e-12


def test_history_free_muscles_solve_every_frame_and_keep_only_the_last():
    c = native.FrameCache(start=1, history_free=True)
    d = np.zeros(6)
    assert c.decide(5, d) == "static"  # any frame, in any order: no chain to wait for
    c.store(5, STATE, d)
    assert c.decide(5, d) == "cached"  # handlers firing again at it
    assert c.decide(2, d) == "static"
    c.store(2, STATE, d)
    assert c.frames == [2]
    moved = d.copy()
    moved[1] = 1.0
    assert c.decide(2, moved) == "static" and c.frames == []


def test_keys_closer_than_the_tolerance_are_the_same_frame():
    c = native.FrameCache(start=1)
    c.store(1, STATE, np.zeros(6))
    assert c.decide(1, np.full(6, 0.5e-4)) == "cached"
    assert c.decide(1, np.full(6, 2e-4)) == "seed"
