"""One object bundling the packing model for the simulated rig: parameters, drag, signals."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.typing import NDArray

from .accelerometer import accel_rms
from .compaction import CompactionState, DriveSegment, VibrationHistory, prepared_state
from .drag import DragModel, MeanForce
from .params import PackingParams
from .signals import Pull, SignalGenerator

__all__ = ["PackingModel"]


class PackingModel:
    """The simulated packing: what the force probe, lid sensor and accelerometer read.

    ``seed`` fixes every random fluctuation and noise sample; ``mean_force`` replaces the
    spring-block solver (default :func:`simulators.stickslip.mean_force`).
    """

    def __init__(
        self,
        params: PackingParams | None = None,
        *,
        seed: int = 0,
        mean_force: MeanForce | None = None,
    ) -> None:
        self.params = params if params is not None else PackingParams()
        self.drag = DragModel(self.params, mean_force)
        self.signals = SignalGenerator(self.params, self.drag, seed)

    @property
    def seed(self) -> int:
        """Seed of all randomness."""
        return self.signals.seed

    def accel_rms(self, frequency: float, voltage: float) -> float:
        """Accelerometer rms for a drive [m/s^2]."""
        return float(accel_rms(self.params, frequency, voltage))

    def prepared(self) -> CompactionState:
        """Compaction state after the protocol's preparation (4 h at the maximal drive)."""
        return prepared_state(self.params)

    def history(
        self, segments: Iterable[DriveSegment], initial: CompactionState | None = None
    ) -> VibrationHistory:
        """A drive history over absolute time, starting from ``initial`` compaction."""
        return VibrationHistory(self.params, segments, initial)

    def force(self, pull: Pull, t0: float, span: float, rate: float) -> NDArray[np.float64]:
        """Force-probe signal [N] (see :meth:`SignalGenerator.force`)."""
        return self.signals.force(pull, t0, span, rate)

    def lid(self, history: VibrationHistory, t0: float, span: float, rate: float
            ) -> NDArray[np.float64]:
        """Lid-height signal [m]."""
        return self.signals.lid(history, t0, span, rate)

    def accel(self, history: VibrationHistory, t0: float, span: float, rate: float
              ) -> NDArray[np.float64]:
        """Accelerometer signal [m/s^2]."""
        return self.signals.accel(history, t0, span, rate)
