"""Packing model of the simulated rig: compaction, accelerometer, drag and sensor signals.

Pure numerics (no I/O, threads or wall clock). All numbers live in :class:`PackingParams`
(SI units, defaults from the seed paper); :class:`PackingModel` bundles the pieces.
The drag uses the spring-block model of :mod:`simulators.stickslip`.
"""

from .accelerometer import accel_rms, agitation_energy, bandpass, harmonics, vibration_level
from .approx import approximate_mean_force
from .compaction import (
    CompactionState,
    DriveSegment,
    VibrationHistory,
    compaction_rate,
    effective_time_for,
    lid_height,
    packing_fraction,
    prepared_state,
)
from .drag import DragModel, SpringBlockPoint, SteadyDrag, bead_point, local_friction, wire_point
from .model import PackingModel
from .params import STANDARD_GRAVITY, PackingModelError, PackingParams
from .signals import Pull, SignalGenerator, sample_grid

__all__ = [
    "STANDARD_GRAVITY",
    "CompactionState",
    "DragModel",
    "DriveSegment",
    "PackingModel",
    "PackingModelError",
    "PackingParams",
    "Pull",
    "SignalGenerator",
    "SpringBlockPoint",
    "SteadyDrag",
    "VibrationHistory",
    "accel_rms",
    "agitation_energy",
    "approximate_mean_force",
    "bandpass",
    "bead_point",
    "compaction_rate",
    "effective_time_for",
    "harmonics",
    "lid_height",
    "local_friction",
    "packing_fraction",
    "prepared_state",
    "sample_grid",
    "vibration_level",
    "wire_point",
]
