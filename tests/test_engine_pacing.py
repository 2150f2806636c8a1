"""The pieces of a phase's read loop (`rig.engine.pacing`) and the one list of block
listeners (`rig.engine.blocks`), alone; the loop itself is run by every engine test."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from drivers.roles import Block
from rig.engine.blocks import BlockListeners
from rig.engine.pacing import PlateauWatch, SnapshotSchedule, next_read_s, phase_over


def block(start_s: float, lid: float | None = None) -> Block:
    return Block(start_s, 1.0, {"lid": 1.0},
                 lid=None if lid is None else np.full(10, lid))


def test_a_phase_is_over_within_half_a_pacing_sample():
    assert not phase_over(9.0, 10.0, 1.0)
    assert phase_over(9.5, 10.0, 1.0) and phase_over(10.0, 10.0, 1.0)


@pytest.mark.parametrize("t, end, snap, max_block, span", [
    (0.0, 100.0, math.inf, 60.0, 60.0),  # no snapshot: a whole block
    (50.0, 100.0, math.inf, 60.0, 50.0),  # never past the phase's end
    (0.0, 100.0, 10.0, 60.0, 10.0),  # ends on the next snapshot
    (10.0, 100.0, 10.0, 60.0, 60.0),  # a snapshot due now is taken before: a block
])
def test_the_next_read(t, end, snap, max_block, span):
    assert next_read_s(t, end, snap, max_block) == span


def test_snapshots_keep_their_schedule():
    closed: list[bool] = []
    s = SnapshotSchedule(every_s=10.0, length_s=1.0,
                         recorder=SimpleNamespace(close=lambda: closed.append(True)),
                         next_s=0.0)
    assert s.active and s.due(0.0, 1.0)
    late = Block(0.4, 1.0, {"accel": 1.0})
    assert s.on_schedule(late, 1.0).start_s == 0.0  # within one pacing sample: on time
    s.taken()
    assert not s.due(9.0, 1.0) and s.due(9.6, 1.0)
    far = Block(12.0, 1.0, {"accel": 1.0})
    assert s.on_schedule(far, 1.0).start_s == 12.0  # late by more: stamped as read
    s.close()
    assert closed == [True]
    off = SnapshotSchedule.none()
    assert not off.active and not off.due(1e9, 1.0)
    off.close()


def test_a_plateau_is_the_lid_still_over_the_window():
    w = PlateauWatch(SimpleNamespace(window_s=3.0, tolerance_m=1e-6))
    assert not w.settled(1.0, block(0.0))  # no lid in the block: nothing to judge
    heights = [5e-3, 4e-3, 3e-3, 3e-3, 3e-3, 3e-3, 3e-3]
    said = [w.settled(float(t), block(t - 1.0, h)) for t, h in enumerate(heights, 1)]
    # settled once the lid has not moved for the whole window (3 s after it stopped)
    assert said == [False, False, False, False, False, True, True]


def test_block_listeners_are_one_list_told_in_order():
    heard: list[tuple[str, str]] = []
    listeners = BlockListeners()
    listeners.add(lambda name, b: heard.append(("progress", name)))
    listeners.add(lambda name, b: heard.append(("display", name)))
    listeners.tell("pull", block(0.0))
    listeners.tell("pull_snapshot", block(0.0))
    assert heard == [("progress", "pull"), ("display", "pull"),
                     ("progress", "pull_snapshot"), ("display", "pull_snapshot")]
    assert len(listeners) == 2
