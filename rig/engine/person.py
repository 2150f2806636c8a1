"""A person at the cell (a mixin of `rig.engine.executor.Executor`): before an operator
is asked to act, the stage is stopped and the drive switched off, each confirmed by the
instrument; the drive comes back, and settles, only after the confirmation."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from rig.engine.events import Events
from rig.engine.interlocks import Interlocks
from rig.engine.motion import MOVE_BLOCK_S
from rig.engine.phase import MOVE_RECORD, Phase
from rig.engine.rigstate import Mounted
from rig.engine.vibration import DriveResolver
from rig.errors import InstrumentRefused, RigError, StageError
from rig.vocabulary import commands as c
from rig.vocabulary.values import Intruder

if TYPE_CHECKING:
    from rig.engine.executor import Instruments


class PersonCommands:
    """Operator steps and the intruder on the wire."""

    # provided by the Executor
    _phase: Callable[..., Phase]  # (name, record, *, velocity, stage_moving)
    _follow_to_rest: Callable[[Phase, float], None]
    _loop: Callable[..., float]  # (name, duration_s, record, *, velocity, plateau, phase)
    _stop_daq: Callable[[], None]
    _drive_event: Callable[[], None]
    inst: Instruments
    drive: DriveResolver
    interlocks: Interlocks
    events: Events
    operator: Callable[[str], None] | None
    mount: Callable[[Intruder], None] | None
    on_safety: Callable[[str | None], None] | None
    mounted: Mounted | None
    last_position_m: float | None
    t_s: float

    def _do_askoperator(self, cmd: c.AskOperator) -> None:
        if self.operator is None:
            raise RigError(f"the protocol asks the operator: {cmd.message!r}, but nobody can "
                           "answer (an unattended run)")
        operator = self.operator
        self._with_hands_in(f"asked the operator: {cmd.message}",
                            lambda: operator(cmd.message))

    def _do_mount(self, cmd: c.Mount) -> None:
        """The step's intruder. It was put on by a person, before the run or at the
        operator step before this pull (the validator refuses a change without one), so
        nobody is asked here; the ``mount`` hook places it on a simulated rig."""
        wanted = Mounted.of(cmd.intruder)
        if wanted == self.mounted:
            return
        if self.mount is not None:
            self.mount(cmd.intruder)
        self.mounted = wanted
        d = getattr(cmd.intruder, "bead_diameter_m", None)
        what = f"a {d * 1e3:g} mm bead on the wire" if d else "the wire alone"
        self.events("mount", f"intruder: {what}", t_s=self.t_s,
                    intruder=getattr(cmd.intruder, "name", "wire"), bead_diameter=d or 0.0)

    def _with_hands_in(self, what: str, act: Callable[[], None]) -> None:
        """``act()`` (a person at the cell) with the stage stopped and the drive off, both
        confirmed; then the drive as it was, settled, before the run goes on."""
        vpp, freq = self.drive.vpp, self.drive.frequency_hz
        confirmed = self.make_safe_for_person()
        self._stop_daq()  # nothing to read while a person works; no buffer to overflow
        if self.on_safety is not None:
            self.on_safety(confirmed)
        self.events("operator", f"{what} ({confirmed})", t_s=self.t_s, safe=confirmed)
        try:
            act()
        finally:
            if self.on_safety is not None:
                self.on_safety(None)
        self.events("operator_confirmed", "the operator confirmed", t_s=self.t_s)
        self.interlocks.reset_lid()  # the lid may have been touched on purpose
        self.mounted = None  # as the person left it: the next pull says what it needs
        if vpp > 0:
            self.drive.restore(vpp, freq)
            self._drive_event()
            settle = self.interlocks.limits.settle_s
            if settle > 0:
                self._loop("after_operator", settle, MOVE_RECORD)
            self.events("drive_settled", f"the drive is back at {self.drive.describe()} "
                        f"and settled for {settle:g} s", t_s=self.t_s)

    def make_safe_for_person(self) -> str:
        """Stop the stage and switch the drive off; return what the instruments confirmed.
        Raises (a fault of the instrument) when either cannot be confirmed: nobody is
        asked to reach into the cell on the engine's belief alone."""
        stage = self.inst.stage
        if stage.is_busy():
            stage.stop()
            phase = self._phase("stop", MOVE_RECORD, stage_moving=True)
            try:
                self._follow_to_rest(phase, MOVE_BLOCK_S)
            finally:
                phase.recorder.close()
        if stage.is_busy():
            raise StageError("the stage does not report rest after a stop: nobody may "
                             "reach into the cell")
        self.last_position_m = float(stage.position())
        settings = self.drive.off()
        on = [ch.channel for ch in settings.channels if ch.output_on]
        if on:
            raise InstrumentRefused(f"the generator still reads output(s) {on} ON after "
                                    "OUTP OFF: nobody may reach into the cell")
        return (f"drive off (read back: outputs "
                f"{', '.join(str(ch.channel) for ch in settings.channels)} OFF), stage at "
                f"rest at {self.last_position_m * 1e3:.3f} mm")
