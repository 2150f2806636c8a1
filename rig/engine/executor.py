"""Carries out step commands on the instruments, paced by the DAQ's sample clock.

The executor is the only code that touches instruments during a run. Its clock is the
DAQ's: ``t_s`` grows by n / rate for every n samples read, so on the simulated rig 4 h
of preparation pass in the time it takes to read 4 h of samples, and on the real rig
the same code waits for the hardware. It never sleeps.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from drivers.daq.roles import Block
from rig.acquisition import Recorder, needed_roles
from rig.engine import commands as c
from rig.engine.interlocks import Interlocks
from rig.engine.vibration import DriveResolver
from rig.errors import RigError, StageError

#: Longest single DAQ read: bounds how late an interlock or an interrupt is noticed.
MAX_BLOCK_S = 60.0
#: Wall time one read should take at most: on hardware, where a DAQ second takes a wall
#: second, blocks shrink to this, so the file is flushed and the interlocks checked at
#: least this often; on the simulated rig a DAQ second takes microseconds and blocks
#: grow to MAX_BLOCK_S.
WALL_PER_READ_S = 0.5
MIN_BLOCK_S = 0.1
#: Before a tare the force must be at rest: windows of this length, a drift below this,
#: and never longer than this (a probe that never settles is recorded, then tared).
STAGE_CHECK_DAQ_S = 300.0
TARE_WINDOW_S = 10.0
TARE_DRIFT_N = 5e-6  # a tenth of the whole drag of a wire at 2 um/s
TARE_SETTLE_MAX_S = 600.0
#: Lid sampling that keeps the lid-jump interlock and the engine's clock going when no
#: step records the lid (NI 9215: any rate; 1 S/s costs nothing).
PACING_LID_HZ = 1.0
#: Accelerometer check of the vibration while preparing, when the step records none.
ACCEL_CHECK_EVERY_S = 600.0
ACCEL_CHECK_LENGTH_S = 1.0
MOVE_POLL_S = 0.05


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

    generator: Any  # drivers.fgen33500.role.VibrationSource
    stage: Any  # drivers.zaber.stage.TranslationStage
    daq: Any  # drivers.daq.roles.Daq: force and lid
    snap: Any = None  # a second Daq on the same config: accelerometer snapshots
    identities: dict[str, Any] = field(default_factory=dict)

    def safe_state(self) -> list[str]:
        """Generator off, stage stopped, acquisition stopped; never raises."""
        problems: list[str] = []
        for name, inst in (("generator", self.generator), ("stage", self.stage),
                           ("daq", self.daq), ("snapshot daq", self.snap)):
            if inst is None:
                continue
            try:
                result = inst.safe_state()
            except Exception as exc:  # safe state must go on to the next instrument
                problems.append(f"{name}: {exc}")
                continue
            if result is False:
                problems.append(f"{name}: outputs off not confirmed")
            elif isinstance(result, str):
                problems.append(f"{name}: {result}")
        return problems


class Executor:
    """Runs commands for one unit at a time against `Instruments`."""

    def __init__(self, instruments: Instruments, rates: Mapping[str, float],
                 interlocks: Interlocks, drive: DriveResolver, *,
                 events: Callable[..., None],
                 should_stop: Callable[[], str | None] = lambda: None,
                 operator: Callable[[str], None] | None = None,
                 mount: Callable[[Any], None] | None = None,
                 on_block: Callable[[str, Block], None] | None = None,
                 return_velocity_m_s: float = 5e-3) -> None:
        self.return_velocity = return_velocity_m_s
        self.inst = instruments
        self.rates = dict(rates)  # configured hardware S/s per role
        self.interlocks = interlocks
        self.drive = drive
        self.events = events  # events(kind, message, **data)
        self.should_stop = should_stop
        self.operator = operator
        self.mount = mount
        self.on_block = on_block
        #: More callables(name, block) told of every block, snapshots (name
        #: "<step>_snapshot") too: displays and the daemon; they must be quick.
        self.block_listeners: list[Callable[[str, Block], None]] = []
        self.t_s = 0.0  # the run's clock: seconds of DAQ time
        self.unit: Any = None  # the storage UnitWriter of the unit running
        self.attrs: dict[str, float | str] = {}
        self._tables: dict[str, Any] = {}
        self.mounted: Any = None
        self._daq_roles: tuple[str, ...] | None = None
        self._daq_rates: dict[str, float] = {}
        self._next_accel_check = 0.0
        self.samples_read = 0
        self._wall_per_daq = 0.0  # 1 on hardware, far below on the simulated rig
        self._stage_checked = (0.0, 0.0)  # (wall, DAQ time) of the last stage check
        self._pull_means: list[tuple[float, float, int]] = []

    # ---- dispatch -------------------------------------------------------------------
    def execute(self, cmd: Any) -> Any:
        handler = getattr(self, "_do_" + type(cmd).__name__.lower(), None)
        if handler is None:
            raise TypeError(f"the engine cannot execute {type(cmd).__name__}")
        return handler(cmd)

    def begin_unit(self, writer: Any) -> None:
        self.unit = writer
        self.attrs: dict[str, float | str] = {}  # written with the unit's end
        self._tables: dict[str, Any] = {}

    def table(self, name: str, fields: Mapping[str, str]) -> Any:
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
        return self._loop("suspended", seconds, {}, force=False, checks=False)

    def accel_rms(self, length_s: float = 1.0) -> float:
        """A snapshot's rms acceleration [m/s^2] at the drive now."""
        return self._measure_rms(length_s)

    def check_daq(self) -> None:
        """Start and stop the pacing acquisition: raises if the DAQ is not reachable."""
        self._start_daq({"lid": self.rates["lid"]} if "lid" in self.rates
                        else {"force": self.rates["force"]})
        self._stop_daq()

    # ---- acquisition plumbing -------------------------------------------------------
    def _start_daq(self, rates: Mapping[str, float]) -> dict[str, float]:
        roles = tuple(r for r in ("force", "lid", "accel") if r in rates)
        wanted = {r: float(rates[r]) for r in roles}
        if self._daq_roles == roles and self._daq_rates.get("_requested") == wanted:
            return self._daq_rates
        self._stop_daq()
        actual = dict(self.inst.daq.start(wanted, roles=roles))
        self._daq_roles = roles
        self._daq_rates = {**actual, "_requested": wanted}  # type: ignore[dict-item]
        return self._daq_rates

    def _stop_daq(self) -> None:
        if self._daq_roles is not None:
            self._daq_roles = None
            self._daq_rates = {}
            self.inst.daq.stop()

    def _read(self, seconds: float, rate: float) -> Block:
        n = max(1, round(seconds * rate))
        t = time.monotonic()
        block = self.inst.daq.read_block(n)
        wall = time.monotonic() - t
        if block.duration_s > 0:  # smoothed wall seconds per DAQ second
            self._wall_per_daq = 0.7 * self._wall_per_daq + 0.3 * wall / block.duration_s
        block = dataclasses.replace(block, start_s=self.t_s)
        self.t_s += block.duration_s
        self.samples_read += sum(a.size for a in (block.force, block.lid) if a is not None)
        if block.accel is not None:
            self.samples_read += block.accel.values.size
        return block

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

    def _acquire_rates(self, record: Mapping[str, Any], *, force: bool) -> dict[str, float]:
        """Hardware rates for the continuous roles a step needs (accel snapshots aside)."""
        roles = set(needed_roles(record)) if record else set()
        rates: dict[str, float] = {}
        if force or "force" in roles:
            rates["force"] = self.rates["force"]
        lid_policy = record.get("lid") if record else None
        if "lid" in roles and lid_policy is not None:
            wanted = getattr(lid_policy, "rate_hz", None)
            # Raw at a set rate: the NI 9215 samples at that rate, no decimation needed.
            rates["lid"] = float(wanted) if (getattr(lid_policy, "mode", "") == "raw"
                                            and wanted) else self.rates["lid"]
        elif not force and "lid" in self.rates:
            rates["lid"] = PACING_LID_HZ
        accel = record.get("accel") if record else None
        if accel is not None and accel.mode in ("raw", "decimate", "stats", "auto"):
            rates["accel"] = self.rates["accel"]  # continuous, in the main acquisition
        if not rates:  # a DAQ without a lid sensor: pace by the force probe
            rates["force"] = self.rates["force"]
        return rates

    def _accel_policy(self, record: Mapping[str, Any]) -> Any:
        return (record or {}).get("accel")

    def _snapshot(self, length_s: float) -> Block:
        """``length_s`` of accelerometer alone (its own task), stamped with the run clock."""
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

    def _loop(self, name: str, duration_s: float, record: Mapping[str, Any], *,
              force: bool, velocity: float | None = None, plateau: Any = None,
              stage_moving: bool = False, checks: bool = True) -> float:
        """Read blocks for ``duration_s`` of DAQ time, recording and checking; the time
        spent (less when a plateau stops it early)."""
        rates = self._acquire_rates(record, force=force)
        actual = self._start_daq(rates)
        pacer = next(r for r in ("force", "lid", "accel") if r in rates)
        pace_rate = actual[pacer]
        accel_policy = self._accel_policy(record)
        snap_every = (accel_policy.interval_s if accel_policy is not None
                      and accel_policy.mode == "snapshot" else None)
        snap_len = getattr(accel_policy, "length_s", None) or ACCEL_CHECK_LENGTH_S
        check_accel = (checks and not force and "accel" in self.rates and "accel" not in rates
                       and snap_every is None
                       and self.interlocks.limits.accel_band is not None)
        hw = {k: v for k, v in actual.items() if not k.startswith("_")}
        main_policies = {k: v for k, v in (record or {}).items()
                         if not (k == "accel" and snap_every is not None)}
        recorder = Recorder(self.unit, main_policies, hw, velocity_m_s=velocity,
                            prefix=f"{name}_")
        snap_recorder = (Recorder(self.unit, {"accel": accel_policy},
                                  {"accel": self.rates["accel"]}, prefix=f"{name}_")
                         if snap_every is not None else None)
        self.interlocks.reset_lid()
        t_start = self.t_s
        t_end = t_start + duration_s
        next_snap = t_start if snap_every else math.inf
        if check_accel:
            next_snap = max(t_start, self._next_accel_check)
            snap_every = ACCEL_CHECK_EVERY_S
        plateau_ref: list[tuple[float, float]] = []
        try:
            while self.t_s < t_end - 0.5 / pace_rate:
                self._check_stop()
                if self.t_s >= next_snap - 0.5 / pace_rate:
                    snap = self._snapshot(snap_len)
                    assert snap.accel is not None
                    if abs(snap.start_s - next_snap) < 1.0 / pace_rate:
                        # On its schedule to within one pacing sample: stamp it there, so
                        # the recorder sees snapshots exactly `every` apart.
                        snap = dataclasses.replace(snap, start_s=next_snap)
                    rms = snap.accel.rms
                    if check_accel:
                        self.table("interlock_accel", {"t": "s", "rms": "m/s^2"}).append(
                            t=self.t_s, rms=rms)
                        self._next_accel_check = self.t_s + ACCEL_CHECK_EVERY_S
                    elif snap_recorder is not None:
                        snap_recorder.feed(snap)
                    self._tell(f"{name}_snapshot", snap)
                    self.interlocks.check_accel(rms, full_drive=self.drive.full)
                    next_snap += snap_every  # type: ignore[operator]
                max_block = self._max_block_s(actual)
                span = min(max_block, t_end - self.t_s, max(next_snap - self.t_s, 0.0)
                           if next_snap > self.t_s else max_block)
                block = self._read(span, pace_rate)
                recorder.feed(block)
                if self.on_block is not None:
                    self.on_block(name, block)
                self._tell(name, block)
                if name == "pull" and block.force is not None and block.force.size:
                    self._pull_means.append((self.t_s, float(np.mean(block.force)),
                                             block.force.size))
                self.interlocks.check_force(block.force)
                self.interlocks.check_lid(block.lid)
                if block.accel is not None and block.accel.values.size:
                    self.interlocks.check_accel(block.accel.rms, full_drive=self.drive.full)
                if stage_moving and self._stage_check_due():
                    self.inst.stage.is_busy()  # raises the typed error of a stage fault
                if plateau is not None and block.lid is not None and block.lid.size:
                    if self._plateaued(plateau, plateau_ref, float(np.mean(block.lid))):
                        self.events("plateau", f"{name}: the lid height settled after "
                                    f"{self.t_s - t_start:.0f} s", t_s=self.t_s)
                        break
        finally:
            recorder.close()
            if snap_recorder is not None:
                snap_recorder.close()
        return self.t_s - t_start

    def _stage_check_due(self) -> bool:
        """Ask the moving stage for its faults every half wall second (hardware) or every
        STAGE_CHECK_DAQ_S of DAQ time (the simulated rig, where a block takes
        microseconds): a stall is seen within half a second on the rig."""
        now = time.monotonic()
        if (now - self._stage_checked[0] >= WALL_PER_READ_S
                or self.t_s - self._stage_checked[1] >= STAGE_CHECK_DAQ_S):
            self._stage_checked = (now, self.t_s)
            return True
        return False

    def _tell(self, name: str, block: Block) -> None:
        for listener in self.block_listeners:
            listener(name, block)

    def _plateaued(self, plateau: Any, ref: list[tuple[float, float]], lid: float) -> bool:
        ref.append((self.t_s, lid))
        window = plateau.window_s
        while len(ref) > 1 and ref[1][0] <= self.t_s - window:
            ref.pop(0)
        t0, h0 = ref[0]
        return self.t_s - t0 >= window and abs(lid - h0) < plateau.tolerance_m

    # ---- commands -------------------------------------------------------------------
    def _do_setdrive(self, cmd: c.SetDrive) -> Any:
        settings = self.drive.apply(cmd.vibration, cmd.frequency_hz, self._measure_rms)
        self.events("drive", f"drive {self.drive.describe()}", t_s=self.t_s,
                    amplitude_vpp=self.drive.vpp, frequency_hz=self.drive.frequency_hz,
                    output_on=int(self.drive.vpp > 0))
        return settings

    def _measure_rms(self, length_s: float) -> float:
        block = self._snapshot(length_s)
        assert block.accel is not None
        self._tell("measure_snapshot", block)
        return block.accel.rms

    def _do_acquire(self, cmd: c.Acquire) -> float:
        return self._loop(cmd.name, cmd.duration_s, cmd.record, force=False,
                          plateau=cmd.plateau)

    def _do_tare(self, cmd: c.Tare) -> float:
        actual = self._start_daq({"force": self.rates["force"]})
        rate = actual["force"]
        settled_after = self._settle_force(rate)
        n = max(1, round(cmd.duration_s * rate))
        tare = float(self.inst.daq.tare(n))
        self.t_s += n / rate
        self.attrs.update(tare_n=tare, tare_duration=n / rate, tare_settle=settled_after)
        self.events("tare", f"tare {tare:.5g} N over {cmd.duration_s:g} s, after the force "
                    f"settled for {settled_after:.0f} s", t_s=self.t_s, tare_n=tare,
                    settle_s=settled_after)
        return tare

    def _settle_force(self, rate: float) -> float:
        """Wait (DAQ time) until the force at rest stops drifting, so that the tare does
        not take in what is left of the last pull's held force as it creeps away.

        Settled: two consecutive windows' means differ by less than three standard
        errors of that difference (1 s sub-means), or TARE_DRIFT_N if that is larger;
        at most TARE_SETTLE_MAX_S. Returns the seconds waited.
        """
        t0 = self.t_s
        previous: tuple[float, float] | None = None
        while self.t_s - t0 < TARE_SETTLE_MAX_S:
            self._check_stop()
            block = self._read(TARE_WINDOW_S, rate)
            assert block.force is not None
            per_s = max(1, round(rate))
            k = block.force.size // per_s
            subs = block.force[: k * per_s].reshape(k, per_s).mean(axis=1)
            mean = float(np.mean(block.force))
            se = float(np.std(subs, ddof=1) / math.sqrt(k)) if k > 1 else 0.0
            if previous is not None:
                drift = abs(mean - previous[0])
                if drift < max(TARE_DRIFT_N, 3.0 * math.hypot(se, previous[1])):
                    return self.t_s - t0
            previous = (mean, se)
        self.events("tare_unsettled", f"the force still drifted after {TARE_SETTLE_MAX_S:g} "
                    "s at rest: tared anyway", t_s=self.t_s)
        return self.t_s - t0

    def _do_position(self, cmd: c.Position) -> float:
        return float(self.inst.stage.position())

    def _do_home(self, cmd: c.Home) -> None:
        self.inst.stage.home()
        self._wait_stage("home", timeout_s=600.0)

    def _do_moveto(self, cmd: c.MoveTo) -> float:
        # A relative move: it needs no reference, and the engine never homes on its own
        # (homing drags the wire the length of the travel through the packing).
        stage = self.inst.stage
        distance = cmd.position_m - float(stage.position())
        if abs(distance) < 1e-6:
            return cmd.position_m
        stage.move_by(distance, self.return_velocity)
        self._wait_stage("return", timeout_s=60.0 + abs(distance) / self.return_velocity)
        return float(stage.position())

    def _wait_stage(self, name: str, timeout_s: float) -> None:
        """Let DAQ time pass while the stage moves; the stage's own faults raise."""
        rates = self._acquire_rates({}, force=False)
        actual = self._start_daq(rates)
        pacer = "lid" if "lid" in rates else "force"
        waited = 0.0
        while self.inst.stage.is_busy():
            self._check_stop()
            if waited > timeout_s:
                raise StageError(f"the stage was still moving after {timeout_s:g} s of {name}")
            block = self._read(MOVE_POLL_S if pacer == "force" else 1.0, actual[pacer])
            waited += block.duration_s

    def _do_drag(self, cmd: c.Drag) -> c.DragResult:
        stage = self.inst.stage
        start = float(stage.position())
        self._start_daq(self._acquire_rates(cmd.record, force=True))
        if cmd.distance_m is not None:
            v = float(stage.move_by(cmd.distance_m, cmd.velocity_m_s))
            planned = abs(cmd.distance_m / v)
        else:
            v = float(stage.move_velocity(cmd.velocity_m_s))
            planned = float(cmd.duration_s)  # type: ignore[arg-type]
        intruder = cmd.intruder
        self._pull_means: list[tuple[float, float, int]] = []
        self._stage_checked = (time.monotonic(), self.t_s)
        self.attrs.update(
            commanded_velocity=v, start_position=start,
            intruder=getattr(intruder, "name", "wire"),
            bead_diameter=getattr(intruder, "bead_diameter_m", None) or 0.0,
            drive_vpp=self.drive.vpp, drive_fraction=self.drive.vpp / self.drive.max_vpp,
            drive_frequency=self.drive.frequency_hz if self.drive.vpp > 0 else 0.0)
        t0 = self.t_s
        try:
            self._loop(cmd.name, planned, cmd.record, force=True, velocity=v,
                       stage_moving=True)
            if cmd.distance_m is None:
                stage.stop()
            # The stage ends its move itself; follow it to rest (acceleration ramps).
            self._loop(cmd.name + "_end", 0.0, {}, force=True)
            waited = 0.0
            while stage.is_busy():
                self._check_stop()
                if waited > 30.0 + planned:
                    raise StageError(f"the stage was still moving {waited:.0f} s after the "
                                     "pull should have ended")
                waited += self._read(MOVE_POLL_S, self._daq_rates["force"]).duration_s
        except BaseException:
            self._stop_stage()
            raise
        end = float(stage.position())
        result = c.DragResult(v, start, end, self.t_s - t0)
        self.attrs.update(end_position=end, travel=end - start,
                          pull_duration=result.duration_s)
        late = [(m, n) for t, m, n in self._pull_means if t > t0 + 0.5 * planned]
        if late:  # a quick look for displays; the analysis finds the steady window itself
            self.attrs["late_mean_force"] = (sum(m * n for m, n in late)
                                             / sum(n for _, n in late))
        return result

    def _stop_stage(self) -> None:
        try:
            self.inst.stage.stop()
        except Exception as exc:  # the fault in flight is the one to report
            self.events("stage_stop_failed", f"stopping the stage failed: {exc}", t_s=self.t_s)

    def _do_measureaccel(self, cmd: c.MeasureAccel) -> float:
        rms = self._measure_rms(cmd.length_s)
        self.attrs.update(drive_vpp=self.drive.vpp,
                          drive_fraction=self.drive.vpp / self.drive.max_vpp)
        fields = {k: "Hz" if k == "frequency" else "" for k in cmd.row} | {"rms": "m/s^2"}
        self.table(cmd.table, fields).append(**cmd.row, rms=rms)
        return rms

    def _do_askoperator(self, cmd: c.AskOperator) -> None:
        self._stop_daq()
        if self.operator is None:
            raise RigError(f"the protocol asks the operator: {cmd.message!r}, but nobody can "
                           "answer (an unattended run)")
        self.events("operator", f"asked the operator: {cmd.message}", t_s=self.t_s)
        self.operator(cmd.message)
        self.events("operator_confirmed", "the operator confirmed", t_s=self.t_s)

    def _do_mount(self, cmd: c.Mount) -> None:
        if cmd.intruder == self.mounted:
            return
        if self.mount is not None:
            self.mount(cmd.intruder)
        self.mounted = cmd.intruder
        name = getattr(cmd.intruder, "name", str(cmd.intruder))
        d = getattr(cmd.intruder, "bead_diameter_m", None)
        what = f"a {d * 1e3:g} mm bead on the wire" if d else "the wire alone"
        self.events("mount", f"intruder: {what}", t_s=self.t_s, intruder=name,
                    bead_diameter=d or 0.0)
