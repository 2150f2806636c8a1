"""DAQ blocks -> recording policies per channel -> datasets of a run file's unit."""

from rig.acquisition.policy import Record, auto_rate, auto_record, needed_roles
from rig.acquisition.recorder import CHANNEL_UNITS, AcquisitionError, Intervals, Recorder

__all__ = ["CHANNEL_UNITS", "AcquisitionError", "Intervals", "Record", "Recorder",
           "auto_rate", "auto_record", "needed_roles"]
