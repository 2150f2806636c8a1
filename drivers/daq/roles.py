"""What the engine needs from a DAQ, as Protocols, and the block of samples it gets."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from drivers.daq.calibration import STANDARD_GRAVITY, accel_rms


@dataclass(frozen=True)
class Acceleration:
    """One block of accelerometer samples in m/s^2."""

    values: np.ndarray  # m/s^2

    @property
    def g(self) -> np.ndarray:
        return self.values / STANDARD_GRAVITY

    @property
    def rms(self) -> float:
        """Root mean square over the block, m/s^2."""
        return accel_rms(self.values)

    @property
    def rms_g(self) -> float:
        return self.rms / STANDARD_GRAVITY


@dataclass(frozen=True)
class Block:
    """Calibrated samples of one read, per sensor; a sensor not configured is None.

    Each sensor's arrays cover the same stretch of time at its own rate: from `start_s`
    (seconds since the acquisition started) for `duration_s`. A *watched* sensor (a
    monitor: started with ``watch=``) is in `watch` instead: only its most recent
    samples, at most `WATCH_S` of them, ending at the block's end.
    """

    start_s: float
    duration_s: float
    rates: Mapping[str, float]  # actual S/s per sensor role
    force: np.ndarray | None = None  # N, tare subtracted
    lid: np.ndarray | None = None  # m
    accel: Acceleration | None = None
    watch: Mapping[str, np.ndarray] = field(default_factory=dict)  # role -> latest samples

    def watch_start_s(self, role: str) -> float:
        """Time of the first of the watched samples of ``role``."""
        return self.start_s + self.duration_s - self.watch[role].size / self.rates[role]


#: A watched sensor is read for at most its most recent this many seconds per block:
#: every sample where blocks last half a second (the rig), one second of each block
#: where they last a minute (the simulated rig, which then computes only that second).
WATCH_S = 1.0


class SafeState(Protocol):
    def safe_state(self) -> str | None:
        """Stop acquiring; None when confirmed, else why not. Never raises (called on
        every exit path)."""
        ...


class BlockSource(Protocol):
    """A hardware-timed source of calibrated blocks, the clock of the run."""

    def start(self, rates: Mapping[str, float] | None = None, *,
              roles: Iterable[str] | None = None,
              watch: Iterable[str] = ()) -> Mapping[str, float]:
        """Start acquiring `roles` ("force", "lid", "accel"; default all configured) at
        the requested S/s per role, paced by the first; returns their actual rates.
        `watch`: roles read as monitors (their most recent samples only; not the pacer)."""
        ...

    def read_block(self, n: int, *, watched: bool = True) -> Block:
        """The next n samples of the pacing sensor and the same time span of the others
        (``watched=False``: the watched sensors are not read this time)."""
        ...

    @property
    def actual_rate(self) -> float:
        """Actual S/s of the pacing sensor (the first of the roles started)."""
        ...

    def stop(self) -> None:
        """Stop acquiring; a later start of the same roles and rates reuses the tasks."""
        ...

    def close(self) -> None:
        """Stop and release every task and the link."""
        ...


class Tareable(Protocol):
    #: The offset subtracted from every force reading [N]: set by `tare`, and restored
    #: by the engine when a run resumes (the tare outlives the process that took it).
    tare_n: float

    def tare(self, n: int) -> float:
        """Average n force samples, subtract that from now on; returns the tare in N."""
        ...


class Daq(BlockSource, Tareable, SafeState, Protocol):
    """Everything the engine asks of the rig's DAQ."""
