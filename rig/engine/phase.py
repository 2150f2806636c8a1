"""One stretch of acquisition within a step, and the engine's own recording policy.

Every command that reads the DAQ opens a `Phase` (its name, recorder and pacing) and
reads its blocks through the executor's one read path, which stores each block before
the interlocks judge it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from rig.acquisition import Recorder
from rig.acquisition.policy import Record

#: The engine's own records: a tare, a return, a homing and the settle after a person's
#: hands were in the cell are short, and their samples are the evidence when something
#: goes wrong there, so they are stored as acquired.
RAW = Record("raw")
MOVE_RECORD: Mapping[str, Record] = {"force": RAW, "lid": RAW}


@dataclass
class Phase:
    """One stretch of acquisition within a step: its name, recorder and pacing."""

    name: str
    recorder: Recorder
    rates: dict[str, float]  # actual S/s per role acquired
    pace_rate: float
    recorded: frozenset[str]  # roles stored as acquired (raw at the hardware rate)
    prefix: str
    stage_moving: bool = False
    snapshots: bool = False  # the phase takes accelerometer snapshots of its own
