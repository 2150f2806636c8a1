"""Carries out step commands on the instruments, paced by the DAQ's sample clock.

The executor is the only code that touches instruments during a run. Its clock is the
DAQ's: ``t_s`` grows by n / rate for every n samples read, so on the simulated rig 4 h
of preparation pass in the time it takes to read 4 h of samples, and on the real rig
the same code waits for the hardware. It never sleeps.

Commands live in mixins by subject: `rig.engine.motion` (pulls, returns, homing),
`rig.engine.tare`, `rig.engine.person` (operator steps, the intruder). Every read goes
through one path (`_take`): the block is stored by the phase's
recording policies first, then the interlocks judge it, so a fault ends an attempt
after its last block is in the run file, never before. Force and lid are acquired in
every phase (the force at least for the tension interlock, the lid at least at 1 S/s
for the lid-jump interlock), and the lid reference carries over from one phase to the
next, so a knock during a tare, a settle or a return is seen. Before a person is asked
to act (an operator step, a change of intruder), the stage is stopped and the drive
switched off, each confirmed by the instrument; the drive comes back, and settles,
only after the confirmation.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from drivers.roles import Block
from rig.acquisition import Recorder, needed_roles
from rig.engine.blocks import BlockListeners
from rig.engine.events import Events
from rig.engine.interlocks import Interlocks, InterlockTrip
from rig.engine.motion import MotionCommands
from rig.engine.pacing import PlateauWatch, SnapshotSchedule, next_read_s, phase_over
from rig.engine.person import PersonCommands
from rig.engine.phase import MOVE_RECORD, Phase
from rig.engine.rigstate import Mounted, RigState
from rig.engine.tare import TareCommand
from rig.engine.vibration import DriveResolver
from rig.errors import ForceOverload, InstrumentRefused, RigError
from rig.storage.schema import (
    INTERLOCK_ACCEL,
    ROLE_UNITS,
    FrequencyResponse,
    InterlockAccel,
    Kind,
    Summary,
    fault_channel,
    phase_prefix,
)
from rig.vocabulary import commands as c
from rig.vocabulary.values import Intruder, Plateau, Record

if TYPE_CHECKING:  # the instruments' roles and the run file, for their types only
    from drivers.roles import Daq, DriveSettings, TranslationStage, VibrationSource
    from rig.storage.runfile import TableWriter, UnitWriter

#: Longest single DAQ read: bounds how late an interlock or an interrupt is noticed.
MAX_BLOCK_S = 60.0
#: Wall time one read should take at most: on hardware, where a DAQ second takes a wall
#: second, blocks shrink to this, so the file is flushed and the interlocks checked at
#: least this often; on the simulated rig a DAQ second takes microseconds and blocks
#: grow to MAX_BLOCK_S.
WALL_PER_READ_S = 0.5
MIN_BLOCK_S = 0.1
#: The instruments are asked for their state at the first block of every phase, then
#: every WALL_PER_READ_S of wall time (the rig) or this much DAQ time (the simulated
#: rig, where a phase of hours takes a fraction of a second).
INSTRUMENT_CHECK_DAQ_S = 1800.0
#: Where a phase does not store the force, it is watched (`drivers.roles.WATCH_S`:
#: the most recent second of each block) for the tension interlock rather than read whole.
WATCH_FORCE = True
#: ... at every block on the rig, and every this much DAQ time on the simulated rig.
WATCH_EVERY_DAQ_S = 300.0
#: Lid sampling that keeps the lid-jump interlock going when no step records the lid
#: (NI 9215: any rate; 1 S/s costs nothing).
PACING_LID_HZ = 1.0
#: Accelerometer check of the vibration while at rest, when the step records none.
ACCEL_CHECK_EVERY_S = 600.0
ACCEL_CHECK_LENGTH_S = 1.0


class Interrupted(RigError):
    """An abort or a signal arrived mid-unit: the unit must be re-run from its start."""


def daqmx_buffer(rate: float) -> int:
    """DAQmx's automatic input buffer per channel for continuous acquisition (NI docs)."""
    if rate <= 100:
        return 1_000
    if rate <= 10_000:
        return 10_000
    if rate <= 1_000_000:
        return 100_000
    return 1_000_000


@dataclass
class Instruments:
    """The rig's instruments as the engine sees them (real or simulated alike)."""

    generator: VibrationSource
    stage: TranslationStage
    daq: Daq  # force and lid
    snap: Daq | None = None  # a second Daq on the same config: accelerometer snapshots
    identities: dict[str, dict[str, object]] = field(default_factory=dict)  # as they answered

    def named(self) -> list[tuple[str, VibrationSource | TranslationStage | Daq]]:
        return [(n, i) for n, i in (("generator", self.generator), ("stage", self.stage),
                                    ("daq", self.daq), ("snapshot daq", self.snap))
                if i is not None]


class Executor(MotionCommands, PersonCommands, TareCommand):
    """Runs commands for one unit at a time against `Instruments`."""

    def __init__(self, instruments: Instruments, rates: Mapping[str, float],
                 interlocks: Interlocks, drive: DriveResolver, *,
                 events: Events,
                 should_stop: Callable[[], str | None] = lambda: None,
                 operator: Callable[[str], None] | None = None,
                 mount: Callable[[Intruder], None] | None = None,
                 return_velocity_m_s: float = 5e-3,
                 on_safety: Callable[[str | None], None] | None = None) -> None:
        self.return_velocity = return_velocity_m_s
        self.inst = instruments
        self.rates = dict(rates)  # configured hardware S/s per role
        self.interlocks = interlocks
        self.drive = drive
        self.events = events  # events(kind, message, **data)
        self.should_stop = should_stop
        self.operator = operator
        self.mount = mount
        self.on_safety = on_safety  # told what was confirmed while a person acts
        #: Told of every block, snapshots too (`rig.engine.blocks`): the engine's
        #: progress, displays, the daemon; they must be quick.
        self.blocks = BlockListeners()
        self.t_s = 0.0  # the run's clock: seconds of DAQ time
        self.tare_stderr_n = 0.0  # the standard error of the tare in use (0: none taken)
        self._unit: UnitWriter | None = None  # the run file's record of the unit running
        self.attrs: dict[str, float | str] = {}  # written with the unit's end
        self._tables: dict[str, TableWriter] = {}
        self._prefixes: dict[str, int] = {}
        self.mounted: Mounted | None = None
        self.last_position_m: float | None = None  # as the stage last reported it
        self._daq_roles: tuple[str, ...] | None = None
        self._daq_rates: dict[str, float] = {}
        self._daq_watch: frozenset[str] = frozenset()
        self._watched_at = (-math.inf, -math.inf)  # (wall, DAQ time) of the last watch read
        self._next_accel_check = 0.0
        self.samples_read = 0
        self._wall_per_daq = 0.0  # 1 on hardware, far below on the simulated rig
        self._checked = (0.0, 0.0)  # (wall, DAQ time) of the last stage check
        self._pull_means: list[tuple[float, float, int]] = []

    # ---- dispatch -------------------------------------------------------------------
    def execute(self, cmd: c.Command) -> object:
        """Carry out one command of a step; its result (see `rig.vocabulary.commands`)."""
        if isinstance(cmd, c.SetDrive):
            return self._do_setdrive(cmd)
        if isinstance(cmd, c.Acquire):
            return self._do_acquire(cmd)
        if isinstance(cmd, c.Tare):
            return self._do_tare(cmd)
        if isinstance(cmd, c.Home):
            self._do_home(cmd)
            return None
        if isinstance(cmd, c.Position):
            return self._do_position(cmd)
        if isinstance(cmd, c.Drag):
            return self._do_drag(cmd)
        if isinstance(cmd, c.MoveTo):
            return self._do_moveto(cmd)
        if isinstance(cmd, c.MeasureAccel):
            return self._do_measureaccel(cmd)
        if isinstance(cmd, c.AskOperator):
            self._do_askoperator(cmd)
            return None
        if isinstance(cmd, c.Mount):
            self._do_mount(cmd)
            return None
        raise TypeError(f"the engine cannot execute {type(cmd).__name__}")

    @property
    def unit(self) -> UnitWriter:
        """The run file's record of the unit running (after `begin_unit`)."""
        if self._unit is None:
            raise RigError("no unit is running: nothing can be recorded")
        return self._unit

    @unit.setter
    def unit(self, writer: UnitWriter) -> None:
        self._unit = writer

    def begin_unit(self, writer: UnitWriter) -> None:
        self.unit = writer
        self.attrs = {}
        self._tables = {}
        self._prefixes = {}

    def table(self, name: str, fields: Mapping[str, str]) -> TableWriter:
        """The unit's table ``name``, created at its first row."""
        if name not in self._tables:
            self._tables[name] = self.unit.table(name, fields)
        return self._tables[name]

    def end_unit(self) -> None:
        """Stop acquiring between units; the generator keeps its drive."""
        self._stop_daq()

    def forget_daq(self) -> None:
        """The DAQ's tasks were closed behind our back (a safe state): start afresh."""
        self._daq_roles = None
        self._daq_rates = {}

    def idle(self, seconds: float) -> float:
        """Let ``seconds`` of DAQ time pass, recording nothing, checking nothing (a
        suspension's wait); the seconds passed."""
        rates = self._acquire_rates({})
        watch = self._watched({}, rates)
        actual = self._start_daq(rates, watch)
        pacer = self._pacer(rates, watch)
        t0 = self.t_s
        while self.t_s < t0 + seconds - 0.5 / actual[pacer]:
            self._check_stop()
            span = min(self._max_block_s(actual), t0 + seconds - self.t_s)
            self._read(span, actual[pacer])
        return self.t_s - t0

    def rig_state(self) -> RigState:
        """What the next unit inherits (see `rig.engine.rigstate`)."""
        cal = self.drive.calibration
        rb = self.drive.readback
        on = rb is not None and any(ch.output_on for ch in rb.channels)
        return RigState(
            tare_n=float(getattr(self.inst.daq, "tare_n", 0.0)), intruder=self.mounted,
            drive_vpp=float(rb.amplitude_vpp) if on and rb is not None else 0.0,
            drive_frequency_hz=float(rb.frequency) if rb is not None else None,
            calibration=None if cal is None else (tuple(map(float, cal[0])),
                                                  tuple(map(float, cal[1]))),
            stage_m=self.last_position_m, tare_stderr_n=self.tare_stderr_n)

    def restore(self, state: RigState) -> None:
        """Carry ``state`` over from an earlier session of the run: tare, intruder and
        calibration as recorded; the stage back where it was; the drive back on and
        settled (a unit that set none runs at the level it would have had)."""
        if state.tare_n is not None:
            self.inst.daq.tare_n = float(state.tare_n)
        if state.tare_stderr_n is not None:
            self.tare_stderr_n = float(state.tare_stderr_n)
        self.mounted = state.intruder
        if state.calibration is not None:
            self.drive.calibration = (np.asarray(state.calibration[0]),
                                      np.asarray(state.calibration[1]))
        self.events("restored", f"rig state of the interrupted session restored: "
                    f"{state.describe()}", t_s=self.t_s, **state.to_json())
        if state.stage_m is not None:
            here = float(self.inst.stage.position())
            if abs(here - state.stage_m) >= 1e-6:
                self.events("reposition", f"the stage is at {here * 1e3:.3f} mm; back to "
                            f"{state.stage_m * 1e3:.3f} mm, where the interrupted unit "
                            "started", t_s=self.t_s)
                self._do_moveto(c.MoveTo(state.stage_m))
            self.last_position_m = float(self.inst.stage.position())
        if state.drive_vpp > 0 and state.drive_frequency_hz:
            self.drive.restore(state.drive_vpp, state.drive_frequency_hz)
            self._drive_event()
            settle = self.interlocks.limits.settle_s
            if settle > 0:
                self._loop("after_resume", settle, MOVE_RECORD)

    def accel_rms(self, length_s: float = 1.0) -> float:
        """A snapshot's rms acceleration [m/s^2] at the drive now."""
        return self._measure_rms(length_s)

    def check_daq(self) -> None:
        """Start and stop the pacing acquisition: raises if the DAQ is not reachable."""
        rates = self._acquire_rates({})
        self._start_daq(rates, self._watched({}, rates))
        self._stop_daq()

    # ---- acquisition plumbing -------------------------------------------------------
    def _start_daq(self, rates: Mapping[str, float],
                   watch: frozenset[str] = frozenset()) -> dict[str, float]:
        # the pacer first: a watched role (a monitor) cannot pace the reads
        roles = tuple(sorted((r for r in ("force", "lid", "accel") if r in rates),
                             key=lambda r: r in watch))
        wanted = {r: float(rates[r]) for r in roles}
        if (self._daq_roles == roles and self._daq_rates.get("_requested") == wanted
                and self._daq_watch == watch):
            return self._daq_rates
        self._stop_daq()
        started = (self.inst.daq.start(wanted, roles=roles, watch=watch) if watch
                   else self.inst.daq.start(wanted, roles=roles))
        actual = dict(started)
        self._daq_roles = roles
        self._daq_watch = watch
        self._daq_rates = {**actual, "_requested": wanted}  # type: ignore[dict-item]
        return self._daq_rates

    def _watched(self, record: Mapping[str, Record],
                 rates: Mapping[str, float]) -> frozenset[str]:
        """The force is watched (its most recent second each block, for the tension
        interlock) where the phase does not store it and the lid paces the reads."""
        if ("force" in rates and "lid" in rates and WATCH_FORCE
                and "force" not in (needed_roles(record) if record else set())):
            return frozenset({"force"})
        return frozenset()

    def _stop_daq(self) -> None:
        if self._daq_roles is not None:
            self._daq_roles = None
            self._daq_rates = {}
            self.inst.daq.stop()

    @staticmethod
    def _pacer(rates: Mapping[str, float], watch: frozenset[str] = frozenset()) -> str:
        return next(r for r in ("force", "lid", "accel") if r in rates and r not in watch)

    def _stamp(self, block: Block, wall: float) -> Block:
        """The block on the run's clock; the clock and the counts move on past it."""
        if block.duration_s > 0:  # smoothed wall seconds per DAQ second
            self._wall_per_daq = 0.7 * self._wall_per_daq + 0.3 * wall / block.duration_s
        block = dataclasses.replace(block, start_s=self.t_s)
        self.t_s += block.duration_s
        self.samples_read += sum(a.size for a in (block.force, block.lid) if a is not None)
        if block.accel is not None:
            self.samples_read += block.accel.values.size
        return block

    def _read(self, seconds: float, rate: float) -> Block:
        n = max(1, round(seconds * rate))
        t = time.monotonic()
        try:
            if self._daq_watch:
                block = self.inst.daq.read_block(n, watched=self._watch_due(t))
            else:
                block = self.inst.daq.read_block(n)
        except ForceOverload as exc:
            # The driver read the block, then saw the probe at its range: the samples
            # and their time are the run's like any other block's.
            if isinstance(exc.block, Block):
                exc.block = self._stamp(exc.block, time.monotonic() - t)
            raise
        return self._stamp(block, time.monotonic() - t)

    def _check_stop(self) -> None:
        reason = self.should_stop()
        if reason:
            raise Interrupted(reason)

    def _max_block_s(self, rates: Mapping[str, float]) -> float:
        """Half of the smallest task buffer: room for the loop to fall behind once."""
        buffer_s = getattr(getattr(self.inst.daq, "config", None), "buffer_s", None)
        halves = [0.5 * (buffer_s if buffer_s else daqmx_buffer(r) / r)
                  for k, r in rates.items() if not k.startswith("_")]
        paced = max(MIN_BLOCK_S, WALL_PER_READ_S / max(self._wall_per_daq, 1e-9))
        return min([MAX_BLOCK_S, paced, *halves])

    def _acquire_rates(self, record: Mapping[str, Record]) -> dict[str, float]:
        """Hardware rates for a phase: the force always (the tension interlock), the lid
        always (at least PACING_LID_HZ, for the lid-jump interlock), the accelerometer
        when the phase records it continuously (snapshots have their own task)."""
        roles = set(needed_roles(record)) if record else set()
        rates: dict[str, float] = {}
        if "force" in self.rates:
            rates["force"] = self.rates["force"]
        if "lid" in self.rates:
            lid_policy = record.get("lid") if record else None
            if "lid" in roles and lid_policy is not None:
                wanted = getattr(lid_policy, "rate_hz", None)
                # Raw at a set rate: the NI 9215 samples at that rate, no decimation.
                rates["lid"] = (float(wanted) if getattr(lid_policy, "mode", "") == "raw"
                                and wanted else self.rates["lid"])
            else:
                rates["lid"] = PACING_LID_HZ
        accel = record.get("accel") if record else None
        if (accel is not None and "accel" in self.rates
                and accel.mode in ("raw", "decimate", "stats", "auto")):
            rates["accel"] = self.rates["accel"]  # continuous, in the main acquisition
        return rates

    def _prefix(self, name: str) -> str:
        """``name_`` for the first phase of that name in the unit, then ``name2_`` ..."""
        n = self._prefixes.get(name, 0) + 1
        self._prefixes[name] = n
        return phase_prefix(name, n)

    def _phase(self, name: str, record: Mapping[str, Record], *,
               velocity: float | None = None, stage_moving: bool = False) -> Phase:
        rates = self._acquire_rates(record)
        watch = frozenset() if stage_moving else self._watched(record, rates)
        actual = self._start_daq(rates, watch)
        hw = {k: v for k, v in actual.items() if not k.startswith("_")}
        policies = {k: v for k, v in (record or {}).items()
                    if not (k == "accel" and getattr(v, "mode", "") == "snapshot")}
        prefix = self._prefix(name)
        recorder = Recorder(self.unit, policies, hw, velocity_m_s=velocity, prefix=prefix)
        self._checked = (-math.inf, -math.inf)  # the instruments are asked at its first block
        self._watched_at = (-math.inf, -math.inf)  # and a watched force read
        return Phase(name, recorder, hw, hw[self._pacer(hw, watch)], recorder.raw_channels,
                     prefix, stage_moving)

    def _take(self, phase: Phase, seconds: float) -> Block:
        """Read, store, then judge one block of ``phase``."""
        self._check_stop()
        self.unit.refuse_if_full("reading the next block")  # what is read is then stored
        if not phase.snapshots:
            self._maybe_check_accel()
        try:
            block = self._read(seconds, phase.pace_rate)
        except ForceOverload as exc:
            if isinstance(exc.block, Block):
                self._store(phase, exc.block)
                self._evidence(phase, exc.block)
            raise
        self._store(phase, block)
        try:
            self._judge(phase, block)
        except InterlockTrip:
            self._evidence(phase, block)
            raise
        return block

    def _store(self, phase: Phase, block: Block) -> None:
        phase.recorder.feed(block)
        self._tell(phase.name, block)
        if phase.name == "pull" and block.force is not None and block.force.size:
            self._pull_means.append((self.t_s, float(np.mean(block.force)),
                                     block.force.size))

    def _judge(self, phase: Phase, block: Block) -> None:
        self.interlocks.check_force(block.force)
        self.interlocks.check_force(block.watch.get("force"))
        self.interlocks.check_lid(block.lid)
        if block.accel is not None and block.accel.values.size:
            self.interlocks.check_accel(block.accel.rms, full_drive=self.drive.full)
        if self._instrument_check_due():
            self._check_instruments()

    def _check_instruments(self) -> None:
        """Every instrument answers, in every phase: a lost link, a stage fault or a
        generator that no longer drives as set is seen within the check period, not at
        the next command."""
        self.inst.stage.is_busy()  # raises the typed error of a stage fault or LinkDown
        outputs = self.inst.generator.outputs()
        on = any(o for o, _ in outputs)
        vpp = max(v for _, v in outputs)
        if on != (self.drive.vpp > 0) or (on and abs(vpp - self.drive.vpp)
                                           > 1e-6 * max(1.0, self.drive.vpp)):
            raise InstrumentRefused(
                f"the generator reads outputs {'ON' if on else 'off'} at {vpp:.4g} Vpp, "
                f"but the run drives {self.drive.describe()}: was it switched or reset "
                "by hand?")
        if self.drive.readback is not None:
            self.drive.readback_wall = time.time()  # it still says what it said

    def _maybe_check_accel(self) -> None:
        """The vibration band, checked by a snapshot every ACCEL_CHECK_EVERY_S of DAQ
        time at full drive, in phases that take no snapshots of their own."""
        if (self.interlocks.limits.accel_band is None or "accel" not in self.rates
                or not self.drive.full or self.t_s < self._next_accel_check):
            return
        snap = self._snapshot(ACCEL_CHECK_LENGTH_S)
        assert snap.accel is not None
        rms = snap.accel.rms
        self._next_accel_check = self.t_s + ACCEL_CHECK_EVERY_S
        ia = InterlockAccel
        self.table(INTERLOCK_ACCEL, {ia.T: ia.T.units, ia.RMS: ia.RMS.units}).append(
            **{ia.T: self.t_s, ia.RMS: rms})
        self._tell("check_snapshot", snap)
        self.interlocks.check_accel(rms, full_drive=True)

    def _evidence(self, phase: Phase, block: Block) -> None:
        """The block that tripped an interlock, for the channels this phase does not
        store as acquired: the reading that stopped the unit is in the file."""
        for role in ("force", "lid"):
            x, t0 = getattr(block, role), block.start_s
            if x is None and role in block.watch:  # the monitor's last second
                x, t0 = block.watch[role], block.watch_start_s(role)
            if x is None or not x.size or role in phase.recorded:
                continue
            try:
                ch = self.unit.channel(fault_channel(phase.prefix, role), ROLE_UNITS[role],
                                       rate_hz=block.rates[role], t0_s=t0,
                                       kind=Kind.FAULT_EVIDENCE)
                ch.append(x)
                ch.close()
            except RigError as exc:  # the fault in flight is the one to report
                self.events("evidence_lost", f"the block that tripped could not be "
                            f"stored: {exc}", t_s=self.t_s)

    def _snapshot(self, length_s: float) -> Block:
        """``length_s`` of accelerometer alone (its own task), stamped with the run clock."""
        self.unit.refuse_if_full("taking an accelerometer snapshot")
        daq = self.inst.snap if self.inst.snap is not None else self.inst.daq
        own = daq is self.inst.daq
        if own:
            self._stop_daq()
        rate = self.rates["accel"]
        actual = daq.start({"accel": rate}, roles=("accel",))["accel"]
        try:
            block = daq.read_block(max(1, round(length_s * actual)))
        finally:
            daq.stop()
        block = dataclasses.replace(block, start_s=self.t_s)
        # The main task kept sampling meanwhile: its next block starts later, and the
        # run clock follows the main task, so it is not advanced here.
        return block

    def _loop(self, name: str, duration_s: float, record: Mapping[str, Record], *,
              velocity: float | None = None, plateau: Plateau | None = None,
              phase: Phase | None = None) -> float:
        """Read blocks for ``duration_s`` of DAQ time, recording and checking; the time
        spent (less when a plateau stops it early). ``phase``: go on with an open one
        (its recorder is left open for the caller). The pieces: `rig.engine.pacing`."""
        own = phase is None
        if phase is None:
            phase = self._phase(name, record, velocity=velocity)
        snaps = self._snapshot_schedule(phase, record)
        plateau_watch = PlateauWatch(plateau) if plateau is not None else None
        t_start = self.t_s
        t_end = t_start + duration_s
        try:
            while not phase_over(self.t_s, t_end, phase.pace_rate):
                self._check_stop()
                if snaps.due(self.t_s, phase.pace_rate):
                    self._take_snapshot(name, phase, snaps)
                block = self._take(phase, next_read_s(self.t_s, t_end, snaps.next_s,
                                                      self._max_block_s(phase.rates)))
                if plateau_watch is not None and plateau_watch.settled(self.t_s, block):
                    self.events("plateau", f"{name}: the lid height settled after "
                                f"{self.t_s - t_start:.0f} s", t_s=self.t_s)
                    break
        finally:
            if own:
                phase.recorder.close()
            snaps.close()
        return self.t_s - t_start

    def _snapshot_schedule(self, phase: Phase, record: Mapping[str, Record]) -> SnapshotSchedule:
        """The phase's own accelerometer snapshots, when its record asks for them (then
        the periodic vibration check of `_take` is left to them)."""
        policy = (record or {}).get("accel")
        if (policy is None or policy.mode != "snapshot" or policy.interval_s is None
                or "accel" not in self.rates):  # (the parser gives every snapshot a period)
            phase.snapshots = False
            return SnapshotSchedule.none()
        phase.snapshots = True
        recorder = Recorder(self.unit, {"accel": policy}, {"accel": self.rates["accel"]},
                            prefix=phase.prefix)
        return SnapshotSchedule(every_s=policy.interval_s,
                                length_s=getattr(policy, "length_s", None)
                                or ACCEL_CHECK_LENGTH_S,
                                recorder=recorder, next_s=self.t_s)

    def _take_snapshot(self, name: str, phase: Phase, snaps: SnapshotSchedule) -> None:
        """The snapshot due: stored, told, then judged against the vibration band."""
        snap = snaps.on_schedule(self._snapshot(snaps.length_s), phase.pace_rate)
        assert snap.accel is not None
        snaps.recorder.feed(snap)
        self._tell(f"{name}_snapshot", snap)
        self.interlocks.check_accel(snap.accel.rms, full_drive=self.drive.full)
        snaps.taken()

    def _watch_due(self, now: float) -> bool:
        """Read the watched force at every block on the rig (at most every half wall
        second), every WATCH_EVERY_DAQ_S of DAQ time on the simulated rig, and at the
        first block of every phase: a monitor read costs one DAQ call."""
        if (now - self._watched_at[0] >= WALL_PER_READ_S
                or self.t_s - self._watched_at[1] >= WATCH_EVERY_DAQ_S):
            self._watched_at = (now, self.t_s)
            return True
        return False

    def _instrument_check_due(self) -> bool:
        """Ask the instruments for their faults every half wall second (hardware) or
        every INSTRUMENT_CHECK_DAQ_S of DAQ time (the simulated rig, where a block takes
        microseconds): a stall or a lost link is seen within half a second on the rig."""
        now = time.monotonic()
        if (now - self._checked[0] >= WALL_PER_READ_S
                or self.t_s - self._checked[1] >= INSTRUMENT_CHECK_DAQ_S):
            self._checked = (now, self.t_s)
            return True
        return False

    def _tell(self, name: str, block: Block) -> None:
        self.blocks.tell(name, block)

    # ---- commands -------------------------------------------------------------------
    def _do_setdrive(self, cmd: c.SetDrive) -> DriveSettings | None:
        settings = self.drive.apply(cmd.vibration, cmd.frequency_hz, self._measure_rms)
        self._drive_event()
        return settings

    def _drive_event(self) -> None:
        """The drive as the generator read it back (never what was only asked for)."""
        rb = self.drive.readback
        if rb is None:
            return
        on = any(ch.output_on for ch in rb.channels)
        self.events("drive", f"drive {self.drive.describe()} (read back: outputs "
                    f"{'ON' if on else 'off'}, {rb.amplitude_vpp:.4g} Vpp at "
                    f"{rb.frequency:g} Hz)", t_s=self.t_s,
                    amplitude_vpp=float(rb.amplitude_vpp) if on else 0.0,
                    frequency_hz=float(rb.frequency), output_on=int(on))

    def _measure_rms(self, length_s: float) -> float:
        block = self._snapshot(length_s)
        assert block.accel is not None
        self._tell("measure_snapshot", block)
        return block.accel.rms

    def _do_acquire(self, cmd: c.Acquire) -> float:
        return self._loop(cmd.name, cmd.duration_s, cmd.record, plateau=cmd.plateau)

    def _do_measureaccel(self, cmd: c.MeasureAccel) -> float:
        rms = self._measure_rms(cmd.length_s)
        self.attrs.update({Summary.DRIVE_VPP: self.drive.vpp,
                           Summary.DRIVE_FRACTION: self.drive.vpp / self.drive.max_vpp})
        fr = FrequencyResponse
        fields = ({k: fr.FREQUENCY.units if k == fr.FREQUENCY else "" for k in cmd.row}
                  | {fr.RMS: fr.RMS.units})
        self.table(cmd.table, fields).append(**cmd.row, **{fr.RMS: rms})
        return rms

