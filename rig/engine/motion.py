"""Stage motion as the executor runs it (a mixin of `rig.engine.executor.Executor`):
pulls, returns and homing, each watched like a pull from before the stage moves until it
is at rest: force and lid stored and judged, the stage's faults raised."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING

from drivers.roles import Block
from rig.engine.events import Events
from rig.engine.phase import MOVE_RECORD, Phase
from rig.engine.vibration import DriveResolver
from rig.errors import StageError
from rig.storage.schema import Summary as S
from rig.vocabulary import commands as c
from rig.vocabulary.values import Record

if TYPE_CHECKING:
    from rig.engine.executor import Instruments

#: DAQ seconds per read while following a stage move to rest.
MOVE_BLOCK_S = 0.1
#: A move may take this long beyond its plan before it is a stage fault.
MOVE_SLACK_S = 30.0


class MotionCommands:
    """Position, pull (drag), return (move to) and home."""

    # provided by the Executor
    _phase: Callable[..., Phase]  # (name, record, *, velocity, stage_moving)
    _take: Callable[[Phase, float], Block]
    _loop: Callable[..., float]  # (name, duration_s, record, *, velocity, plateau, phase)
    _start_daq: Callable[..., dict[str, float]]  # (rates, watch)
    _acquire_rates: Callable[[Mapping[str, Record]], dict[str, float]]
    _max_block_s: Callable[[Mapping[str, float]], float]
    inst: Instruments
    drive: DriveResolver
    attrs: dict[str, float | str]
    events: Events
    t_s: float
    last_position_m: float | None
    tare_stderr_n: float
    return_velocity: float
    _prefixes: dict[str, int]
    _pull_means: list[tuple[float, float, int]]
    _checked: tuple[float, float]

    def _do_position(self, cmd: c.Position) -> float:
        self.last_position_m = float(self.inst.stage.position())
        return self.last_position_m

    def _do_home(self, cmd: c.Home) -> None:
        self._move("home", self.inst.stage.home, planned_s=600.0)

    def _do_moveto(self, cmd: c.MoveTo) -> float:
        # A relative move: it needs no reference, and the engine never homes on its own
        # (homing drags the wire the length of the travel through the packing).
        stage = self.inst.stage
        distance = cmd.position_m - float(stage.position())
        if abs(distance) < 1e-6:
            return cmd.position_m
        self._move("return", lambda: stage.move_by(distance, self.return_velocity),
                   planned_s=abs(distance) / self.return_velocity)
        self.last_position_m = float(stage.position())
        return self.last_position_m

    def _move(self, name: str, start: Callable[[], object], planned_s: float) -> None:
        """A positioning move, watched like a pull: force and lid acquired (from before
        the move starts), stored and judged, the stage's faults raised, until at rest."""
        phase = self._phase(name, MOVE_RECORD, stage_moving=True)
        try:
            start()
            self._follow_to_rest(phase, planned_s)
        except BaseException:
            self._stop_stage()
            raise
        finally:
            phase.recorder.close()

    def _follow_to_rest(self, phase: Phase, planned_s: float) -> None:
        """Blocks of ``phase`` until the stage is at rest (its plan takes ``planned_s``)."""
        stage = self.inst.stage
        waited = 0.0
        first = min(max(planned_s, MOVE_BLOCK_S), self._max_block_s(phase.rates))
        if stage.is_busy():
            waited += self._take(phase, first).duration_s
        while stage.is_busy():
            if waited > planned_s + MOVE_SLACK_S:
                raise StageError(f"the stage was still moving {waited:.0f} s into "
                                 f"{phase.name}, planned {planned_s:.0f} s")
            waited += self._take(phase, MOVE_BLOCK_S).duration_s

    def _do_drag(self, cmd: c.Drag) -> c.DragResult:
        stage = self.inst.stage
        start = float(stage.position())
        # Acquiring before the stage moves: the start-up overshoot is recorded whole.
        self._start_daq(self._acquire_rates(cmd.record))
        try:
            if cmd.distance_m is not None:
                v = float(stage.move_by(cmd.distance_m, cmd.velocity_m_s))
                planned = abs(cmd.distance_m / v)
            else:
                v = float(stage.move_velocity(cmd.velocity_m_s))
                planned = float(cmd.duration_s)  # type: ignore[arg-type]
        except BaseException:
            self._stop_stage()
            raise
        phase = self._phase(cmd.name, cmd.record, velocity=v, stage_moving=True)
        intruder = cmd.intruder
        self._pull_means = []
        self._checked = (time.monotonic(), self.t_s)
        self.attrs.update({
            S.COMMANDED_VELOCITY: v, S.START_POSITION: start,
            S.INTRUDER: getattr(intruder, "name", "wire"),
            S.BEAD_DIAMETER: getattr(intruder, "bead_diameter_m", None) or 0.0,
            S.DRIVE_VPP: self.drive.vpp, S.DRIVE_FRACTION: self.drive.vpp / self.drive.max_vpp,
            S.DRIVE_FREQUENCY: self.drive.frequency_hz if self.drive.vpp > 0 else 0.0,
            S.TARE_STDERR: self.tare_stderr_n})
        t0 = self.t_s
        try:
            self._loop(cmd.name, planned, cmd.record, velocity=v, phase=phase)
            if cmd.distance_m is None:
                stage.stop()
            # The stage ends its move itself; follow it to rest (acceleration ramps),
            # still recording and judging the same channels.
            self._follow_to_rest(phase, 0.0)
        except BaseException:
            self._stop_stage()
            raise
        finally:
            phase.recorder.close()
        end = float(stage.position())
        self.last_position_m = end
        result = c.DragResult(v, start, end, self.t_s - t0)
        self.attrs.update({S.END_POSITION: end, S.TRAVEL: end - start,
                           S.PULL_DURATION: result.duration_s})
        late = [(m, n) for t, m, n in self._pull_means if t > t0 + 0.5 * planned]
        if late:  # a quick look for displays; the analysis finds the steady window itself
            self.attrs[S.LATE_MEAN_FORCE] = (sum(m * n for m, n in late)
                                             / sum(n for _, n in late))
        return result

    def _stop_stage(self) -> None:
        try:
            self.inst.stage.stop()
        except Exception as exc:  # the fault in flight is the one to report
            self.events("stage_stop_failed", f"stopping the stage failed: {exc}", t_s=self.t_s)
