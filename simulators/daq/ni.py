"""NI-DAQmx numbers the simulated server speaks: error codes, attribute ids, enum values.

Only the subset the rig's continuous AI tasks use; values are those of NI-DAQmx
(nidaqmx.constants / nidaqmx.error_codes), copied as numbers so the simulator does not
depend on the client package for its meaning.
"""

from __future__ import annotations

from scipy.constants import g as scipy_g

# Error codes (negative = error), as DAQmx reports them in `ni-error`.
SAMPLES_NO_LONGER_AVAILABLE = -200279  # buffer overflow: the reader fell behind
SAMPLES_NOT_YET_AVAILABLE = -200284  # read time-out
READ_BUFFER_TOO_SMALL = -200229
PHYSICAL_CHAN_DOES_NOT_EXIST = -200170
INVALID_TASK = -200088
INVALID_ATTRIBUTE_VALUE = -200077
ATTRIBUTE_NOT_SUPPORTED = -200197
PHYS_CHAN_MEAS_TYPE = -200431  # the physical channel cannot measure this
MODULE_MISMATCH_IN_SAME_TIMED_TASK = -201399
CANNOT_PERFORM_OP_WHEN_TASK_NOT_RUNNING = -200475
CAN_NOT_PERFORM_OP_WHILE_TASK_RUNNING = -200479
CHAN_ALREADY_IN_TASK = -200489
DUPLICATE_TASK = -200089
READ_BEFORE_FIRST_SAMPLE = -200277  # relative_to + offset points before sample 0

# Attribute ids.
SYS_MAJOR_VERSION = 0x1272
SYS_MINOR_VERSION = 0x1923
SYS_UPDATE_VERSION = 0x2F22
TASK_NAME = 0x1276
TASK_CHANNELS = 0x1273
READ_NUM_CHANS = 0x217B
READ_AVAIL_SAMP_PER_CHAN = 0x1223
READ_DEFAULT_NUM_SAMPS = 0x31E8
READ_CHANNELS_TO_READ = 0x1823
READ_RELATIVE_TO = 0x190A
READ_OFFSET = 0x190B
READ_OVERWRITE = 0x1211
CHAN_TYPE = 0x187F
AI_MEAS_TYPE = 0x0695
BUFFER_INPUT_SIZE = 0x186C
TIMING_SAMP_CLK_RATE = 0x1344
TIMING_SAMP_QUANT_SAMP_MODE = 0x1300
TIMING_SAMP_QUANT_SAMP_PER_CHAN = 0x1310

# Enum values.
CHAN_TYPE_AI = 10100
MEAS_VOLTAGE = 10322
MEAS_ACCEL = 10356
MEAS_FORCE_BRIDGE = 15899
MEAS_BRIDGE = 15908
UNITS_VOLTS = 10348
UNITS_G = 10186
UNITS_M_PER_S2 = 12470
UNITS_NEWTONS = 15875
UNITS_V_PER_V = 15896
UNITS_MV_PER_V = 15897
EXCIT_INTERNAL = 10200
EXCIT_NONE = 10230
SAMPLE_MODE_CONTINUOUS = 10123
SAMPLE_MODE_FINITE = 10178
FILL_GROUP_BY_CHANNEL = 0
RELATIVE_TO_CURRENT_READ_POSITION = 10425
RELATIVE_TO_MOST_RECENT_SAMPLE = 10428
OVERWRITE_UNREAD_SAMPLES = 10252
DO_NOT_OVERWRITE_UNREAD_SAMPLES = 10159

STANDARD_GRAVITY = scipy_g  # m/s^2 per g, the value DAQmx uses (scipy.constants)


class NiFault(Exception):
    """A DAQmx error the servicer turns into a gRPC status with `ni-error` metadata."""

    def __init__(self, code: int, message: str, samps_per_chan_read: int | None = None) -> None:
        super().__init__(message)
        self.code = code
        self.message = message
        self.samps_per_chan_read = samps_per_chan_read
