"""The NI gRPC Device Server's NiDAQmx service, the subset the rig's AI tasks use.

Every DAQmx failure goes back as the real server sends it: status UNKNOWN, the
description as details, trailing metadata `ni-error=<code>` (and, for reads,
`ni-samps-per-chan-read=<n>`), which the `nidaqmx` client turns into DaqError /
DaqReadError with `.error_code`. RPCs not implemented here answer UNIMPLEMENTED, which
the client reports as "upgrade the device server".

Sessions follow the device server's session repository: CreateTask with
`initialization_behavior` AUTO attaches to a task of that name if the server holds one
(`new_session_initialized=False`), INITIALIZE_NEW refuses it (ALREADY_EXISTS) and
ATTACH_TO_EXISTING needs it (FAILED_PRECONDITION). Tasks outlive their clients: a client
that lost its link leaves them on the server, running or not, until someone clears them.
"""

from __future__ import annotations

import functools
import threading
from collections import deque
from collections.abc import Callable
from typing import Any

import grpc
import numpy as np
import session_pb2  # the top-level module nidaqmx_pb2 itself imports
from nidaqmx._stubs import nidaqmx_pb2 as pb
from nidaqmx._stubs import nidaqmx_pb2_grpc as pb_grpc

from simulators.clock import VirtualClock
from simulators.daq import ni, scaling
from simulators.daq.devices import Chassis
from simulators.daq.link import LinkGate
from simulators.daq.ni import NiFault
from simulators.daq.source import SampleSource
from simulators.daq.task import Channel, Faults, SimTask, TaskState
from simulators.daq.wire import ReadReply

DRIVER_VERSION = (24, 8, 0)
#: The read attributes of a task this server keeps (SimTask fields), and their defaults.
_READ_INT32 = {ni.READ_RELATIVE_TO: "relative_to", ni.READ_OFFSET: "offset",
               ni.READ_OVERWRITE: "overwrite"}
_READ_DEFAULTS = {"relative_to": ni.RELATIVE_TO_CURRENT_READ_POSITION, "offset": 0,
                  "overwrite": ni.DO_NOT_OVERWRITE_UNREAD_SAMPLES}
# CreateTaskRequest.initialization_behavior (session.proto); 0 is AUTO.
INITIALIZE_NEW = session_pb2.SESSION_INITIALIZATION_BEHAVIOR_INITIALIZE_NEW
ATTACH_TO_EXISTING = session_pb2.SESSION_INITIALIZATION_BEHAVIOR_ATTACH_TO_EXISTING


def _abort(context: grpc.ServicerContext, fault: NiFault) -> None:
    meta = [("ni-error", str(fault.code))]
    if fault.samps_per_chan_read is not None:
        meta.append(("ni-samps-per-chan-read", str(fault.samps_per_chan_read)))
    context.set_trailing_metadata(tuple(meta))
    context.abort(grpc.StatusCode.UNKNOWN, fault.message)


def rpc(method: Callable[..., Any], name: str | None = None) -> Callable[..., Any]:
    """Record the call (as RPC `name`) and turn NiFault into the server's error status."""
    rpc_name = name or method.__name__

    @functools.wraps(method)
    def wrapper(self: DaqServicer, request: Any, context: grpc.ServicerContext) -> Any:
        self.gate.wait(context)  # a silent link holds every call (link.py)
        self.calls.append(rpc_name)
        try:
            return method(self, request, context)
        except NiFault as fault:
            _abort(context, fault)

    return wrapper


class DaqServicer(pb_grpc.NiDAQmxServicer):
    def __init__(self, clock: VirtualClock, source: SampleSource, chassis: Chassis) -> None:
        self.clock = clock
        self.source = source
        self.chassis = chassis
        self.faults = Faults()
        self.gate = LinkGate()
        self.tasks: dict[str, SimTask] = {}
        # RPC names in arrival order, for tests; bounded so long runs do not grow it.
        self.calls: deque[str] = deque(maxlen=100_000)
        self._lock = threading.Lock()
        self._serial = 0

    def reset(self) -> None:
        """The server process restarted: every task gone (DAQmx clears a dead process's
        tasks, which stops them), no fault armed. The call log goes on, for tests."""
        with self._lock:
            tasks, self.tasks = list(self.tasks.values()), {}
            self._serial = 0
        for task in tasks:
            task.stop()
        self.faults.take()

    def task_states(self) -> list[TaskState]:
        """Every task the server holds now, in creation order."""
        with self._lock:
            tasks = list(self.tasks.values())
        return [t.state() for t in tasks]

    def _task(self, session: session_pb2.Session) -> SimTask:
        task = self.tasks.get(session.name)
        if task is None:
            raise NiFault(ni.INVALID_TASK, f"Task specified is invalid or does not exist: "
                          f"{session.name!r}")
        return task

    # -- system and task lifetime -----------------------------------------------------
    @rpc
    def GetSystemInfoAttributeUInt32(self, request, context):
        versions = dict(zip((ni.SYS_MAJOR_VERSION, ni.SYS_MINOR_VERSION,
                             ni.SYS_UPDATE_VERSION), DRIVER_VERSION, strict=True))
        if request.attribute_raw not in versions:
            raise NiFault(ni.ATTRIBUTE_NOT_SUPPORTED, f"Attribute {request.attribute_raw:#x} "
                          "is not supported by the simulated system.")
        return pb.GetSystemInfoAttributeUInt32Response(value=versions[request.attribute_raw])

    @rpc
    def CreateTask(self, request, context):
        behavior = request.initialization_behavior
        with self._lock:
            name = request.session_name
            if not name:
                self._serial += 1
                name = f"_unnamedTask<{self._serial}>"
            held = name in self.tasks
            if held and behavior == INITIALIZE_NEW:
                context.abort(grpc.StatusCode.ALREADY_EXISTS, f"Cannot initialize '{name}' "
                              "when a session already exists.")
            if not held and behavior == ATTACH_TO_EXISTING:
                context.abort(grpc.StatusCode.FAILED_PRECONDITION, f"Cannot attach to "
                              f"'{name}' because a session has not been initialized.")
            if not held:
                self.tasks[name] = SimTask(name, self.clock, self.source, self.faults)
        return pb.CreateTaskResponse(task=session_pb2.Session(name=name),
                                     new_session_initialized=not held)

    @rpc
    def StartTask(self, request, context):
        self._task(request.task).start()
        return pb.StartTaskResponse()

    @rpc
    def StopTask(self, request, context):
        self._task(request.task).stop()
        return pb.StopTaskResponse()

    @rpc
    def ClearTask(self, request, context):
        with self._lock:
            task = self.tasks.pop(request.task.name, None)
        if task is not None:
            task.stop()
        return pb.ClearTaskResponse()

    # -- channels ---------------------------------------------------------------------
    def _add(self, request, kind: str, meas_type: int, make_scale) -> None:
        task = self._task(request.task)
        physicals = self.chassis.physical_channels(request.physical_channel)
        names = [n.strip() for n in request.name_to_assign_to_channel.split(",") if n.strip()]
        if names and len(names) != len(physicals):
            names = [f"{names[0]}{i}" for i in range(len(physicals))]
        for i, phys in enumerate(physicals):
            if kind not in phys.model.kinds:
                raise NiFault(ni.PHYS_CHAN_MEAS_TYPE,
                              f"Measurement type not supported by the physical channel: "
                              f"{phys.name} is on an {phys.model.product}, which cannot "
                              f"measure {kind}.")
            name = names[i] if names else phys.name
            task.add_channel(Channel(name, phys, kind, meas_type, make_scale(phys.model)))

    @rpc
    def CreateAIVoltageChan(self, request, context):
        self._add(request, "voltage", ni.MEAS_VOLTAGE,
                  lambda m: scaling.voltage(request.units_raw, m.range_v))
        return pb.CreateAIVoltageChanResponse()

    @rpc
    def CreateAIAccelChan(self, request, context):
        self._add(request, "accel", ni.MEAS_ACCEL, lambda m: scaling.accel(
            request.units_raw, request.sensitivity, request.sensitivity_units_raw,
            request.current_excit_source_raw, request.current_excit_val, m.range_v))
        return pb.CreateAIAccelChanResponse()

    @rpc
    def CreateAIForceBridgeTwoPointLinChan(self, request, context):
        self._add(request, "bridge", ni.MEAS_FORCE_BRIDGE, lambda m: scaling.force_two_point(
            request.units_raw, request.electrical_units_raw, request.first_electrical_val,
            request.second_electrical_val, request.first_physical_val,
            request.second_physical_val, m.range_v))
        return pb.CreateAIForceBridgeTwoPointLinChanResponse()

    @rpc
    def CreateAIBridgeChan(self, request, context):
        self._add(request, "bridge", ni.MEAS_BRIDGE,
                  lambda m: scaling.bridge(request.units_raw, m.range_v))
        return pb.CreateAIBridgeChanResponse()

    # -- timing and buffer ------------------------------------------------------------
    @rpc
    def CfgSampClkTiming(self, request, context):
        mode = request.sample_mode_raw or ni.SAMPLE_MODE_CONTINUOUS
        if mode not in (ni.SAMPLE_MODE_CONTINUOUS, ni.SAMPLE_MODE_FINITE):
            raise NiFault(ni.INVALID_ATTRIBUTE_VALUE, f"Unsupported sample mode {mode}.")
        self._task(request.task).configure_timing(
            request.rate, mode == ni.SAMPLE_MODE_CONTINUOUS, request.samps_per_chan)
        return pb.CfgSampClkTimingResponse()

    @rpc
    def GetTimingAttributeDouble(self, request, context):
        task = self._task(request.task)
        if request.attribute_raw != ni.TIMING_SAMP_CLK_RATE:
            raise self._unsupported(request.attribute_raw)
        return pb.GetTimingAttributeDoubleResponse(value=task.rate)

    @rpc
    def SetTimingAttributeDouble(self, request, context):
        task = self._task(request.task)
        if request.attribute_raw != ni.TIMING_SAMP_CLK_RATE:
            raise self._unsupported(request.attribute_raw)
        task.configure_timing(request.value, task.continuous, task.samps_per_chan)
        return pb.SetTimingAttributeDoubleResponse()

    @rpc
    def GetTimingAttributeInt32(self, request, context):
        task = self._task(request.task)
        if request.attribute_raw != ni.TIMING_SAMP_QUANT_SAMP_MODE:
            raise self._unsupported(request.attribute_raw)
        mode = ni.SAMPLE_MODE_CONTINUOUS if task.continuous else ni.SAMPLE_MODE_FINITE
        return pb.GetTimingAttributeInt32Response(value_raw=mode)

    @rpc
    def GetBufferAttributeUInt32(self, request, context):
        task = self._task(request.task)
        if request.attribute_raw != ni.BUFFER_INPUT_SIZE:
            raise self._unsupported(request.attribute_raw)
        return pb.GetBufferAttributeUInt32Response(value=task.input_buffer_size)

    @rpc
    def SetBufferAttributeUInt32(self, request, context):
        task = self._task(request.task)
        if request.attribute_raw != ni.BUFFER_INPUT_SIZE:
            raise self._unsupported(request.attribute_raw)
        task.buffer_size = int(request.value)
        return pb.SetBufferAttributeUInt32Response()

    @rpc
    def ResetBufferAttribute(self, request, context):
        task = self._task(request.task)
        if request.attribute_raw != ni.BUFFER_INPUT_SIZE:
            raise self._unsupported(request.attribute_raw)
        task.buffer_size = None
        return pb.ResetBufferAttributeResponse()

    # -- attributes the client reads around a read ------------------------------------
    @rpc
    def GetTaskAttributeString(self, request, context):
        task = self._task(request.task)
        if request.attribute_raw == ni.TASK_NAME:
            return pb.GetTaskAttributeStringResponse(value=task.name)
        if request.attribute_raw == ni.TASK_CHANNELS:
            return pb.GetTaskAttributeStringResponse(
                value=", ".join(c.name for c in task.channels))
        raise self._unsupported(request.attribute_raw)

    @rpc
    def GetReadAttributeString(self, request, context):
        task = self._task(request.task)
        if request.attribute_raw != ni.READ_CHANNELS_TO_READ:
            raise self._unsupported(request.attribute_raw)
        return pb.GetReadAttributeStringResponse(value=", ".join(c.name for c in task.channels))

    @rpc
    def SetReadAttributeInt32(self, request, context):
        task = self._task(request.task)
        name = _READ_INT32.get(request.attribute_raw)
        if name is None:
            raise self._unsupported(request.attribute_raw)
        value = int(request.value_raw)  # the client sends every Int32 attribute raw
        if name == "relative_to" and value not in (ni.RELATIVE_TO_CURRENT_READ_POSITION,
                                                    ni.RELATIVE_TO_MOST_RECENT_SAMPLE):
            raise NiFault(ni.INVALID_ATTRIBUTE_VALUE, f"Unsupported read position {value}.")
        if name == "overwrite" and value not in (ni.OVERWRITE_UNREAD_SAMPLES,
                                                  ni.DO_NOT_OVERWRITE_UNREAD_SAMPLES):
            raise NiFault(ni.INVALID_ATTRIBUTE_VALUE, f"Unsupported overwrite mode {value}.")
        with task.lock:
            setattr(task, name, value)
        return pb.SetReadAttributeInt32Response()

    @rpc
    def GetReadAttributeInt32(self, request, context):
        task = self._task(request.task)
        name = _READ_INT32.get(request.attribute_raw)
        if name is None:
            raise self._unsupported(request.attribute_raw)
        return pb.GetReadAttributeInt32Response(value_raw=getattr(task, name))

    @rpc
    def ResetReadAttribute(self, request, context):
        task = self._task(request.task)
        name = _READ_INT32.get(request.attribute_raw)
        if name is None:
            raise self._unsupported(request.attribute_raw)
        with task.lock:
            setattr(task, name, _READ_DEFAULTS[name])
        return pb.ResetReadAttributeResponse()

    @rpc
    def GetReadAttributeUInt32(self, request, context):
        task = self._task(request.task)
        attr = request.attribute_raw
        if attr == ni.READ_NUM_CHANS:
            value = len(task.channels)
        elif attr in (ni.READ_AVAIL_SAMP_PER_CHAN, ni.READ_DEFAULT_NUM_SAMPS):
            value = task.available()
        else:
            raise self._unsupported(attr)
        return pb.GetReadAttributeUInt32Response(value=value)

    @rpc
    def GetChanAttributeInt32(self, request, context):
        task = self._task(request.task)
        wanted = [n.strip() for n in request.channel.split(",") if n.strip()]
        chans = [c for c in task.channels if not wanted or c.name in wanted]
        if not chans:
            raise NiFault(ni.PHYSICAL_CHAN_DOES_NOT_EXIST,
                          f"Channel {request.channel!r} is not in task {task.name!r}.")
        if request.attribute_raw == ni.CHAN_TYPE:
            return pb.GetChanAttributeInt32Response(value_raw=ni.CHAN_TYPE_AI)
        if request.attribute_raw == ni.AI_MEAS_TYPE:
            return pb.GetChanAttributeInt32Response(value_raw=chans[0].meas_type)
        raise self._unsupported(request.attribute_raw)

    @staticmethod
    def _unsupported(attr: int) -> NiFault:
        return NiFault(ni.ATTRIBUTE_NOT_SUPPORTED,
                       f"Attribute {attr:#x} is not supported by the simulated device server.")

    # -- the data path ----------------------------------------------------------------
    def _read(self, request, alloc=np.empty) -> tuple[np.ndarray, int]:
        task = self._task(request.task)
        if request.fill_mode_raw != ni.FILL_GROUP_BY_CHANNEL:
            raise NiFault(ni.INVALID_ATTRIBUTE_VALUE,
                          "Only fill mode GROUP_BY_CHANNEL is simulated.", 0)
        data = task.read(request.num_samps_per_chan, request.timeout,
                         request.array_size_in_samps, alloc)
        return data, data.size // max(1, len(task.channels))

    @rpc
    def ReadAnalogF64(self, request, context):
        data, n = self._read(request)
        return pb.ReadAnalogF64Response(read_array=data, samps_per_chan_read=n)

    @functools.partial(rpc, name="ReadAnalogF64")
    def read_analog_f64_encoded(self, request, context) -> bytes:
        """ReadAnalogF64 with the reply encoded by hand (see wire.py); same semantics."""
        replies: list[ReadReply] = []
        nchan = max(1, len(self._task(request.task).channels))

        def alloc(size: int) -> np.ndarray:
            replies.append(ReadReply(size, size // nchan))
            return replies[-1].values

        self._read(request, alloc)
        return replies[-1].encode()


def fast_read_handler(servicer: DaqServicer) -> grpc.GenericRpcHandler:
    """Serves ReadAnalogF64 from pre-encoded bytes; add it before the standard handlers."""
    handler = grpc.unary_unary_rpc_method_handler(
        servicer.read_analog_f64_encoded,
        request_deserializer=pb.ReadAnalogF64Request.FromString,
        response_serializer=lambda b: b)
    return grpc.method_handlers_generic_handler("nidaqmx_grpc.NiDAQmx",
                                                {"ReadAnalogF64": handler})
