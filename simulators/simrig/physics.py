"""The simulated DAQ's `SampleSource`: the packing physics coupled to stage and generator.

Timing. A DAQ task's sample i is at start_s + i / rate; the DAQ server gives the source
both, so a task stopped and started again counts from its new start. Times are put on
the packing model's absolute grid n / rate, the start rounded to the nearest sample.

Drive. The generator is polled on every read; a change of its output (on/off, Vpp,
frequency) is recorded as a new `DriveSegment` starting at the previous poll's time,
the earliest it can have happened. In virtual time that is exact: time stands still
between reads, so a command sent between two reads happened at the first one's end.
In real time the resolution is one DAQ block (the change may be stamped up to a block
early). Samples already delivered keep the drive they had.

Force. The stage's motion history is cut into pulls: each constant-velocity segment
is a `Pull` at its |velocity|. An acceleration ramp belongs to the constant-velocity
segment after it (the ramps last ~0.1 s, a few micrometres at rig velocities); the
deceleration at the end of a move belongs to the segment before it, and the pull's
travel is the whole move, so after it the force relaxes (the model's creep). A move
with no constant-velocity part (a short triangular move) is one pull at its peak
speed. Before the first move the drag is zero. A change of drive during a pull
changes the steady level at once, keeping the pull's travel (no new start-up); once
the stage has stopped, the held force relaxes with the drive it had at the stop (a
drive change at rest does not make the force jump).

Only what is read is computed: each call synthesises one channel's block.
"""

from __future__ import annotations

import itertools
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from simulators.packing import (
    STANDARD_GRAVITY,
    CompactionState,
    DriveSegment,
    PackingModel,
    Pull,
    VibrationHistory,
)
from simulators.packing.noise import Stream
from simulators.simrig.config import SimRigConfig

Segment = tuple[float, float, float, float, float]  # t0, x0 [m], v0 [m/s], a [m/s^2], t1


@dataclass(frozen=True)
class DriveState:
    """What the piezos get, read off the generator: on/off, Vpp, frequency."""

    output_on: bool
    amplitude_vpp: float
    frequency: float


@dataclass(frozen=True)
class Move:
    """One pull of the stage: from ``start`` to ``until`` (the next pull's start)."""

    start: float
    until: float
    velocity: float
    travel: float | None


def pulls_of(segments: list[Segment]) -> list[Move]:
    """Cut a motion history into pulls (see the module docstring for the rules)."""
    moves: list[list[Segment]] = []
    current: list[Segment] = []
    for seg in segments:
        if seg[2] == 0.0 and seg[3] == 0.0:  # at rest
            if current:
                moves.append(current)
                current = []
        elif seg[4] > seg[0]:
            current.append(seg)
    if current:
        moves.append(current)
    out: list[Move] = []
    for move in moves:
        t0, x0, v0, a, t_end = move[-1]
        x_end = x0 + (v0 + 0.5 * a * (t_end - t0)) * (t_end - t0) \
            if math.isfinite(t_end) else None  # None: still moving, no end planned
        cruises = [s for s in move if s[3] == 0.0]
        if not cruises:
            peak = max(max(abs(s[2]), abs(s[2] + s[3] * (s[4] - s[0]))) for s in move)
            travel = None if x_end is None else abs(x_end - move[0][1])
            out.append(Move(move[0][0], math.inf, peak, travel or None))
            continue
        starts = [move[0][0]] + [c[4] for c in cruises[:-1]]
        x_starts = [move[0][1]] + [c[1] + c[2] * (c[4] - c[0]) for c in cruises[:-1]]
        for k, c in enumerate(cruises):
            last = k == len(cruises) - 1
            travel = None
            if last and x_end is not None:
                travel = abs(x_end - x_starts[k]) or None
            out.append(Move(starts[k], math.inf, abs(c[2]), travel))
    # Each pull lasts until the next one starts.
    for k in range(len(out) - 1):
        m = out[k]
        out[k] = Move(m.start, out[k + 1].start, m.velocity, m.travel)
    return out


class RigPhysics:
    """`SampleSource` for the three sensors of the simulated rig.

    ``drive()`` returns the generator's drive channel now; ``motion()`` the stage's
    motion history in metres (`ZaberAxisSim.segments_m`); ``now()`` the rig's clock.
    """

    def __init__(self, config: SimRigConfig, model: PackingModel,
                 drive: Callable[[], DriveState], motion: Callable[[], list[Segment]],
                 now: Callable[[], float], channels: dict[str, str]) -> None:
        self.config = config
        self.model = model
        self._drive, self._motion, self._now = drive, motion, now
        self.channels = dict(channels)  # role -> physical channel
        self._roles = {v: k for k, v in self.channels.items()}
        self._lock = threading.Lock()
        p = model.params
        self.initial = (model.prepared() if config.preparation == "prepared"
                        else CompactionState())
        self._segments: list[DriveSegment] = []
        self._last: tuple[DriveState, float] | None = None
        self._last_poll: float | None = None
        self._history = VibrationHistory(p, [], self.initial)
        self._motion_key: list[Segment] | None = None
        self._moves: list[Move] = []
        self._phi: dict[tuple[int, float], float] = {}  # (id(history), pull start) -> phi
        self.extra_force_n = 0.0  # fault injection: an overload pushes on the probe
        self.amplifier_factor = 1.0  # fault injection: the piezo amplifier sags
        self.lid_knocks: list[tuple[float, float]] = []  # fault injection: (t, jump [m])
        # The intruder and its depth, as the operator sets them between runs: (from
        # time, bead diameter or None, depth); a pull uses the setting at its start.
        self._mounts: list[tuple[float, float | None, float]] = [
            (-math.inf, config.bead_diameter_m, config.depth_m)]
        model.signals.warm_up()  # compiled kernels loaded before the first DAQ read

    def mount(self, t: float, bead_diameter_m: float | None, depth_m: float) -> None:
        """From time ``t`` on, pulls start with this intruder at this depth."""
        with self._lock:
            self._mounts = [m for m in self._mounts if m[0] < t]
            self._mounts.append((t, bead_diameter_m, depth_m))

    @property
    def intruder(self) -> tuple[float | None, float]:
        """(bead diameter or None, depth) of the pulls starting now."""
        with self._lock:
            return self._mounts[-1][1], self._mounts[-1][2]

    def _mount_at(self, t: float) -> tuple[float | None, float]:
        for start, bead, depth in reversed(self._mounts):
            if start <= t:
                return bead, depth
        return self._mounts[0][1], self._mounts[0][2]

    # ---- state seen by the sensors ---------------------------------------------------
    def poll_drive(self) -> VibrationHistory:
        """Record a change of the generator's output; the drive history so far."""
        state = (self._drive(), self.amplifier_factor)
        with self._lock:
            now = self._now()
            # The change happened after the previous poll: stamp it there, the earliest
            # it can be (exact in virtual time, where commands fall between reads).
            t, self._last_poll = (now if self._last_poll is None else self._last_poll), now
            if state != self._last:
                self._last = state
                drive, factor = state
                v = (self.config.drive.model_voltage(drive.amplitude_vpp, self.model.params)
                     * factor if drive.output_on else 0.0)
                seg = DriveSegment(t, v, drive.frequency)
                if self._segments and self._segments[-1].start >= t:
                    self._segments[-1] = DriveSegment(self._segments[-1].start, v,
                                                      drive.frequency)
                elif v > 0 or (self._segments and self._segments[-1].voltage > 0):
                    # A change while nothing drives (e.g. the frequency set with the
                    # output off) changes nothing the sensors see: no segment.
                    self._segments.append(seg)
                self._phi.clear()  # packing fractions of the old history
                self._history = VibrationHistory(self.model.params, self._segments,
                                                 self.initial)
            return self._history

    def moves(self) -> list[Move]:
        """The stage's pulls so far (and the one planned)."""
        segs = self._motion()
        with self._lock:
            if segs != self._motion_key:
                self._motion_key = segs
                self._moves = pulls_of(segs)
            return self._moves

    def pull_at(self, t: float) -> Pull | None:
        """The `Pull` whose force the probe shows at time ``t`` (None: no drag)."""
        history = self.poll_drive()
        for k, m in enumerate(self.moves()):
            if m.start <= t < m.until:
                return self._pull(k, m, history, t)
        return None

    def _pull(self, k: int, m: Move, history: VibrationHistory, t: float) -> Pull:
        if m.travel is not None:  # once stopped, the held force keeps the drive it had
            t = min(t, m.start + m.travel / m.velocity - 1e-9)
        drive = history.drive_at(t)
        key = (id(history), m.start)
        phi = self._phi.get(key)
        if phi is None:  # once per pull and drive history, not on every block
            phi = round(float(history.phi(m.start)), 6)  # rounded: a stable cache key
            if len(self._phi) > 1000:
                self._phi.clear()
            self._phi[key] = phi
        bead, depth = self._mount_at(m.start)
        return Pull(m.start, m.velocity, voltage=float(drive.voltage),
                    frequency=drive.frequency, bead_diameter=bead,
                    depth=depth, phi=phi, travel=m.travel, realization=k)

    # ---- SampleSource ----------------------------------------------------------------
    def samples(self, physical_channel: str, kind: str, first_index: int, count: int,
                rate: float, start_s: float) -> np.ndarray:
        role = self._roles.get(physical_channel)
        if role is None or count == 0:
            return np.zeros(count)  # nothing wired to this input
        first = round(start_s * rate) + first_index
        history = self.poll_drive()
        if role == "force":
            return self.config.force.output(self.force_n(first, count, rate, history))
        if role == "lid":
            h = self.model.signals.lid_samples(history, first, count, rate)
            for t_knock, dz in self.lid_knocks:  # from the sample at or after the knock
                h[max(0, math.ceil(t_knock * rate - 1e-9) - first):] += dz
            return self.config.lid.volts(h)
        g = self.model.signals.accel_samples(history, first, count, rate)
        g /= STANDARD_GRAVITY
        if kind == "voltage":
            g *= self.config.accel_sensitivity_mv_per_g * 1e-3
        return g

    def force_n(self, first: int, count: int, rate: float,
                history: VibrationHistory) -> np.ndarray:
        """Force on the probe [N] at absolute samples first .. first + count - 1."""
        out = np.empty(count)
        moves = self.moves()
        # Cut the block where the pull or the drive changes, then one call per piece.
        t_lo, t_hi = first / rate, (first + count) / rate
        cuts = {first, first + count}
        for edge in [m.start for m in moves] + [s.start for s in history.segments]:
            if t_lo < edge < t_hi:
                cuts.add(min(first + count, max(first, math.ceil(edge * rate - 1e-9))))
        bounds = sorted(cuts)
        sig = self.model.signals
        for lo, hi in itertools.pairwise(bounds):
            if hi <= lo:
                continue
            # Which pull and drive a piece belongs to, judged half a sample in: a move
            # that starts on a sample instant (a command between two reads, in virtual
            # time) must not be missed by the round-off of n / rate.
            t = (lo + 0.5) / rate
            piece = out[lo - first:hi - first]
            k = next((j for j, m in enumerate(moves) if m.start <= t < m.until), None)
            if k is None:
                piece[:] = 0.0
                if sig.params.force_noise > 0:  # realization 2**30: no pull's number
                    Stream(sig.seed, (1, 0, 1 << 30, round(rate * 1000))).add_normal_range(
                        piece, lo, sig.params.force_noise)
            else:
                sig.force_samples(self._pull(k, moves[k], history, t), lo, hi - lo, rate,
                                  out=piece)
        out += self.config.force.preload_n + self.extra_force_n
        return out
