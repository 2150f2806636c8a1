"""The tare: wait for the force at rest to stop drifting, then zero it (part of the
`rig.engine.executor.Executor`), refusing a force beyond the tension limit."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from drivers.roles import Block
from rig.engine.events import Events
from rig.engine.interlocks import Interlocks, InterlockTrip
from rig.engine.phase import MOVE_RECORD, Phase
from rig.storage.schema import Summary as S
from rig.vocabulary import commands as c

if TYPE_CHECKING:
    from rig.engine.executor import Instruments

#: Before a tare the force must be at rest: windows of this length (long against the
#: creep of a held force, 30 s in the simulator, so that what still creeps after two
#: windows agree is a fraction of their difference), and never longer than this (a
#: probe that never settles is recorded, then tared).
TARE_WINDOW_S = 30.0
TARE_SETTLE_MAX_S = 600.0


class TareCommand:
    """The executor's tare (a mixin: it uses the executor's read path and state)."""

    # provided by the Executor
    _phase: Callable[..., Phase]  # (name, record, *, velocity, stage_moving)
    _take: Callable[[Phase, float], Block]
    inst: Instruments
    interlocks: Interlocks
    attrs: dict[str, float | str]
    events: Events
    t_s: float
    tare_stderr_n: float

    def _do_tare(self, cmd: c.Tare) -> float:
        phase = self._phase("tare", MOVE_RECORD)
        try:
            settled_after = self._settle_force(phase, cmd.duration_s)
            block = self._take(phase, cmd.duration_s)
        finally:
            phase.recorder.close()
        assert block.force is not None and block.force.size
        daq = self.inst.daq
        held = float(np.mean(block.force))  # what is left above the zero in use
        lim = self.interlocks.limits.force_limit_n
        if lim is not None and abs(held) > lim:
            raise InterlockTrip("overload", f"the tare would zero {held:.4g} N, above the "
                                f"tension limit (M2 - M1) g = {lim:.4g} N: the wire is "
                                "loaded or M2 lifted off the probe; not tared", held)
        tare = float(daq.tare_n) + held
        daq.tare_n = tare
        n = block.force.size
        self.tare_stderr_n = _stderr(block.force, 1.0 / phase.rates["force"])
        self.attrs.update({S.TARE_N: tare, S.TARE_DURATION: n / phase.rates["force"],
                           S.TARE_SETTLE: settled_after, S.TARE_STDERR: self.tare_stderr_n})
        self.events("tare", f"tare {tare:.5g} N over {cmd.duration_s:g} s, after the force "
                    f"settled for {settled_after:.0f} s", t_s=self.t_s, tare_n=tare,
                    settle_s=settled_after)
        return tare

    def _settle_force(self, phase: Phase, tare_s: float) -> float:
        """Wait (DAQ time) until the force at rest stops drifting, so that the tare does
        not take in what is left of the last pull's held force as it creeps away.

        Settled: two consecutive windows' means differ by less than the tare's own
        error (a mean over ``tare_s``, from the windows' 1 s sub-means), or than twice
        the standard error of that difference if it is larger; at most
        TARE_SETTLE_MAX_S. A drift floor in newtons (5 uN before) let a tare take in
        up to 18 uN of creep, 17 times its stated error in the simulator.
        Returns the seconds waited.
        """
        t0 = self.t_s
        rate = phase.rates["force"]
        previous: tuple[float, float] | None = None
        while self.t_s - t0 < TARE_SETTLE_MAX_S:
            block = self._take(phase, TARE_WINDOW_S)
            assert block.force is not None
            per_s = max(1, round(rate))
            k = block.force.size // per_s
            subs = block.force[: k * per_s].reshape(k, per_s).mean(axis=1)
            mean = float(np.mean(block.force))
            sd_1s = float(np.std(subs, ddof=1)) if k > 1 else 0.0
            se = sd_1s / math.sqrt(k) if k > 1 else 0.0
            if previous is not None:
                drift = abs(mean - previous[0])
                tare_error = sd_1s / math.sqrt(max(tare_s, 1.0))
                if drift <= max(tare_error, 2.0 * math.hypot(se, previous[1])):
                    return self.t_s - t0
            previous = (mean, se)
        self.events("tare_unsettled", f"the force still drifted after {TARE_SETTLE_MAX_S:g} "
                    "s at rest: tared anyway", t_s=self.t_s)
        return self.t_s - t0


def _stderr(force: np.ndarray, dt: float) -> float:
    """The error of the tare's mean: blocking over its correlated samples (a tare is a
    mean like a pull's), the samples' own scatter over sqrt(n) when too few to block."""
    from rig.analysis import AnalysisError
    from rig.analysis.steady import steady_mean

    try:
        return float(steady_mean(force, dt=dt).stderr)
    except AnalysisError:
        n = force.size
        return float(np.std(force, ddof=1) / math.sqrt(n)) if n > 1 else 0.0
