"""A simulated NI DAQ reached the way real ones are from `nidaqmx`: an NI gRPC Device Server.

`DaqGrpcServer(clock, source, devices)` serves the NiDAQmx gRPC service on loopback;
the unmodified `nidaqmx` package drives it. Samples come from a `SampleSource`
(`source.py` says exactly what each channel kind returns); the chassis layout and rate
rules are in `devices.py`.
"""

from simulators.daq.devices import DEFAULT_MODULES, MODELS, coerce_rate, default_buffer_size
from simulators.daq.server import DaqGrpcServer
from simulators.daq.source import DefaultSource, SampleSource, Sine
from simulators.daq.task import TaskState

__all__ = ["DEFAULT_MODULES", "MODELS", "DaqGrpcServer", "DefaultSource", "SampleSource",
           "Sine", "TaskState", "coerce_rate", "default_buffer_size"]
