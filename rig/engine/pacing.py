"""The pieces of a phase's read loop (`rig.engine.executor.Executor._loop`) besides the
read itself, each with one job: when the phase has run its time, the accelerometer
snapshots on their schedule, the stop at a lid plateau, and the length of the next read.

The loop reads blocks through the executor's one read path until the phase has run its
DAQ time: before each read it honours an abort, takes a snapshot that is due, and sizes
the read so that it ends on the next snapshot; after each read it stops early when the
lid height has settled (a preparation's plateau).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from drivers.roles import Block


def phase_over(t_s: float, t_end: float, pace_rate: float) -> bool:
    """The phase has run its time, to within half a pacing sample."""
    return t_s >= t_end - 0.5 / pace_rate


def next_read_s(t_s: float, t_end: float, next_snapshot_s: float, max_block_s: float) -> float:
    """Seconds of the next read: at most a block, never past the phase's end, and ending
    on the next snapshot when one is ahead."""
    to_snapshot = next_snapshot_s - t_s
    return min(max_block_s, t_end - t_s, to_snapshot if to_snapshot > 0 else max_block_s)


@dataclass
class SnapshotSchedule:
    """Accelerometer snapshots of a phase: one of ``length_s`` every ``every_s`` of DAQ
    time from the phase's start, stored by ``recorder`` (the phase's snapshot policy);
    `none` when the phase takes none."""

    every_s: float
    length_s: float
    recorder: Any  # rig.acquisition.Recorder; None when off
    next_s: float = math.inf

    @classmethod
    def none(cls) -> SnapshotSchedule:
        return cls(every_s=math.inf, length_s=0.0, recorder=None)

    @property
    def active(self) -> bool:
        return self.recorder is not None

    def due(self, t_s: float, pace_rate: float) -> bool:
        return t_s >= self.next_s - 0.5 / pace_rate

    def on_schedule(self, snap: Block, pace_rate: float) -> Block:
        """``snap`` stamped at its scheduled time when it started within one pacing
        sample of it, so the recorder sees snapshots exactly ``every_s`` apart."""
        if abs(snap.start_s - self.next_s) < 1.0 / pace_rate:
            return dataclasses.replace(snap, start_s=self.next_s)
        return snap

    def taken(self) -> None:
        self.next_s += self.every_s

    def close(self) -> None:
        if self.recorder is not None:
            self.recorder.close()


class PlateauWatch:
    """The lid height has settled: it moved less than ``plateau.tolerance_m`` over the
    last ``plateau.window_s`` of DAQ time (fed each block's mean lid height)."""

    def __init__(self, plateau: Any) -> None:
        self.window_s = float(plateau.window_s)
        self.tolerance_m = float(plateau.tolerance_m)
        self._ref: list[tuple[float, float]] = []

    def settled(self, t_s: float, block: Block) -> bool:
        if block.lid is None or not block.lid.size:
            return False
        lid = float(block.lid.mean())
        ref = self._ref
        ref.append((t_s, lid))
        while len(ref) > 1 and ref[1][0] <= t_s - self.window_s:
            ref.pop(0)
        t0, h0 = ref[0]
        return t_s - t0 >= self.window_s and abs(lid - h0) < self.tolerance_m
