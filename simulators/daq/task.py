"""One simulated DAQmx task: its channels, sample clock, buffer and read position.

The task's sample clock is the rig's clock: sample i of a started task is taken at
start + i / rate. Virtual mode: a read of n samples moves the clock to the time of the
last one (the DAQ paces the simulation). Real-time mode: a read waits on the clock for
samples still in the future. Either way, if more samples were taken than the buffer
holds and not read, the read fails with -200279, as on a real DAQ.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from simulators.clock import VirtualClock
from simulators.daq import ni
from simulators.daq.devices import PhysicalChannel, coerce_rate, default_buffer_size
from simulators.daq.ni import NiFault
from simulators.daq.source import SampleSource


@dataclass
class Channel:
    """A virtual channel: what to ask the source for and how DAQmx scales it."""

    name: str
    physical: PhysicalChannel
    kind: str  # "voltage", "bridge", "accel"
    meas_type: int
    scale: Callable[[np.ndarray, np.ndarray], None]  # (raw, out): see scaling.py


@dataclass
class Faults:
    """One-shot faults the tests arm; each applies to the next read of any task."""

    overflow: bool = False
    timeout_partial: int | None = None
    lock: threading.Lock = field(default_factory=threading.Lock)

    def take(self) -> tuple[bool, int | None]:
        with self.lock:
            armed = (self.overflow, self.timeout_partial)
            self.overflow, self.timeout_partial = False, None
            return armed


@dataclass(frozen=True)
class TaskState:
    """What the server holds for one task, as a test reads it (never a client)."""

    name: str
    running: bool
    physical_channels: tuple[str, ...]
    rate: float  # S/s, as coerced


class SimTask:
    def __init__(self, name: str, clock: VirtualClock, source: SampleSource,
                 faults: Faults) -> None:
        self.name = name
        self.clock = clock
        self.source = source
        self.faults = faults
        self.channels: list[Channel] = []
        self.rate = 1000.0
        self.continuous = True
        self.samps_per_chan = 1000
        self.buffer_size: int | None = None  # None: DAQmx's automatic size
        self.running = False
        self.t0 = 0.0
        self.read_pos = 0
        # DAQmx's read position: from the current read position (the default), or the
        # most recent sample plus `offset` (a monitor that skips what it does not need);
        # with OVERWRITE_UNREAD_SAMPLES the buffer never overflows.
        self.relative_to = ni.RELATIVE_TO_CURRENT_READ_POSITION
        self.offset = 0
        self.overwrite = ni.DO_NOT_OVERWRITE_UNREAD_SAMPLES
        self.lock = threading.Lock()

    # -- configuration ----------------------------------------------------------------
    def add_channel(self, chan: Channel) -> None:
        self._refuse_if_running()
        if any(c.name == chan.name for c in self.channels):
            raise NiFault(ni.CHAN_ALREADY_IN_TASK, f"Channel already in the task: {chan.name}")
        if self.channels and self.channels[0].physical.model.timebase != \
                chan.physical.model.timebase:
            first = self.channels[0].physical
            raise NiFault(ni.MODULE_MISMATCH_IN_SAME_TIMED_TASK,
                          "Modules of different timebases cannot share a timed task: "
                          f"{chan.physical.name} ({chan.physical.model.product}) with "
                          f"{first.name} ({first.model.product}). Use one task per module "
                          "type.")
        self.channels.append(chan)

    def configure_timing(self, rate: float, continuous: bool, samps_per_chan: int) -> None:
        self._refuse_if_running()
        if not self.channels:
            raise NiFault(ni.INVALID_ATTRIBUTE_VALUE, "Add channels before timing.")
        self.rate = coerce_rate(self.channels[0].physical.model, rate)
        self.continuous = continuous
        self.samps_per_chan = int(samps_per_chan)

    @property
    def input_buffer_size(self) -> int:
        if self.buffer_size is not None:
            return self.buffer_size
        return default_buffer_size(self.rate, self.samps_per_chan if self.continuous else 0)

    def start(self) -> None:
        if not self.channels:
            raise NiFault(ni.INVALID_ATTRIBUTE_VALUE, "The task has no channels.")
        with self.lock:
            # DAQmx refuses to start a running task; a stopped one starts afresh: an
            # empty buffer, sample 0 at this start.
            self._refuse_if_running()
            self.running, self.t0, self.read_pos = True, self.clock.now(), 0

    def stop(self) -> None:
        with self.lock:  # stopping a stopped task is no error in DAQmx
            self.running = False

    def state(self) -> TaskState:
        with self.lock:
            return TaskState(self.name, self.running,
                             tuple(c.physical.name for c in self.channels), self.rate)

    def _refuse_if_running(self) -> None:
        if self.running:
            raise NiFault(ni.CAN_NOT_PERFORM_OP_WHILE_TASK_RUNNING,
                          "The task is running: stop it before changing it.")

    # -- acquisition ------------------------------------------------------------------
    def taken(self) -> int:
        """Samples per channel the sample clock has produced so far."""
        return max(0, math.floor((self.clock.now() - self.t0) * self.rate + 1e-9))

    def available(self) -> int:
        if not self.running:
            return 0
        avail = self.taken() - self.read_pos
        if not self.continuous:
            avail = min(avail, self.samps_per_chan - self.read_pos)
        return max(0, avail)

    def read(self, n: int, timeout: float, array_size: int,
             alloc: Callable[[int], np.ndarray] = np.empty) -> np.ndarray:
        """Flat float64 array grouped by channel, in memory from `alloc(size)`; raises
        NiFault on DAQmx errors."""
        with self.lock:
            if not self.running:
                raise NiFault(ni.CANNOT_PERFORM_OP_WHEN_TASK_NOT_RUNNING,
                              "The task is not running: start it before reading.")
            if n < 0:  # -1: everything available
                n = self.available()
            nchan = len(self.channels)
            if array_size < n * nchan:
                raise NiFault(ni.READ_BUFFER_TOO_SMALL,
                              f"The array is too small for the samples requested: "
                              f"{array_size} < {n} x {nchan} channels.", 0)
            overflow, partial = self.faults.take()
            if self.relative_to == ni.RELATIVE_TO_MOST_RECENT_SAMPLE:
                first = self.taken() + self.offset
                if first < 0:
                    raise NiFault(ni.READ_BEFORE_FIRST_SAMPLE,
                                  f"Attempted to read samples before the first sample: the "
                                  f"most recent sample {self.taken()} plus the offset "
                                  f"{self.offset} is before sample 0.", 0)
                self.read_pos = first
            backlog = self.taken() - self.read_pos
            if overflow or (backlog > self.input_buffer_size
                            and self.overwrite != ni.OVERWRITE_UNREAD_SAMPLES):
                raise NiFault(ni.SAMPLES_NO_LONGER_AVAILABLE,
                              "Attempted to read samples that are no longer available: the "
                              "application did not read fast enough and the buffer was "
                              f"overwritten (buffer {self.input_buffer_size} samples per "
                              f"channel, backlog {backlog}).", 0)
            if partial is not None:
                got = min(int(partial), n)
                self.read_pos += got  # consumed; gRPC sends no data with an error
                raise NiFault(ni.SAMPLES_NOT_YET_AVAILABLE,
                              f"Wait Until Done did not indicate that the task was done "
                              f"within the specified timeout ({timeout} s); read {got} of "
                              f"{n} samples per channel.", got)
            end = self.read_pos + n
            if not self.continuous and end > self.samps_per_chan:
                # A finite acquisition stops at its last sample: the rest never comes.
                got = max(0, self.samps_per_chan - self.read_pos)
                self.read_pos += got
                raise NiFault(ni.SAMPLES_NOT_YET_AVAILABLE,
                              f"The finite acquisition has only {got} of the {n} samples "
                              "per channel requested left.", got)
            if not self.clock.realtime:
                # Virtual mode: the DAQ is the pacer, so time moves to the last sample.
                self.clock.advance_to(self.t0 + end / self.rate)
            elif self.taken() < end:
                wait = None if timeout < 0 else timeout
                if not self.clock.wait_until(self.t0 + end / self.rate, wait):
                    got = min(self.taken() - self.read_pos, n)
                    self.read_pos += got
                    raise NiFault(ni.SAMPLES_NOT_YET_AVAILABLE,
                                  f"The read timed out after {timeout} s: read {got} of {n} "
                                  "samples per channel.", got)
            return self._deliver_to(n, alloc)

    def _deliver_to(self, n: int, alloc: Callable[[int], np.ndarray]) -> np.ndarray:
        first = self.read_pos
        out = alloc(n * len(self.channels))
        for k, chan in enumerate(self.channels):
            raw = self.source.samples(chan.physical.name, chan.kind, first, n, self.rate,
                                      self.t0)
            chan.scale(np.asarray(raw, dtype=np.float64), out[k * n:(k + 1) * n])
        self.read_pos = first + n
        return out
