"""The rig's DAQ through the real `nidaqmx` package: local NI-DAQmx or an NI gRPC server.

One DAQmx task per module (device): modules of different timebases cannot share a
task. A start acquires some or all of the configured sensors; the first of them paces
the reads, the others read the same span of time at their own rates, counted from the
start so they never drift. Stopped tasks stay configured: starting the same sensors at
the same rates again is a DAQmx Start, not a new task (about 15 ms less per start).

Through an NI gRPC Device Server the tasks live in the server, not here: they outlive a
lost link and a crashed process. So every RPC has a deadline, a channel that found the
server unreachable fails at once until the next `start` rebuilds it, and a start clears
whatever the server still holds under this driver's own task names before creating.
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import grpc
import nidaqmx
import nidaqmx.errors
import numpy as np
from nidaqmx.constants import (
    AccelSensitivityUnits,
    AccelUnits,
    AcquisitionType,
    BridgeConfiguration,
    BridgeElectricalUnits,
    BridgePhysicalUnits,
    ExcitationSource,
    ForceUnits,
    OverwriteMode,
    ReadRelativeTo,
    TerminalConfiguration,
    VoltageUnits,
)
from nidaqmx.grpc_session_options import GrpcSessionOptions, SessionInitializationBehavior
from nidaqmx.stream_readers import AnalogMultiChannelReader

from drivers.daq.config import AccelConfig, DaqConfig, ForceConfig, LidConfig
from drivers.roles import STANDARD_GRAVITY, WATCH_S, Acceleration, Block, SafeReport
from rig.errors import (
    ConfigError,
    DaqBufferOverflow,
    DaqChannelError,
    DaqError,
    DaqTimeout,
    ForceOverload,
    InstrumentError,
    LinkDown,
    RigError,
)

log = logging.getLogger(__name__)

BUFFER_OVERFLOW = -200279
TIMEOUT = -200284
UNKNOWN_PHYSICAL_CHANNEL = -200170
INVALID_TASK = -200088  # the server holds no task of that name (it was restarted)
DUPLICATE_TASK = -200089  # DAQmx's own "a task of that name exists"

# Without a deadline, a call to a server behind a dead network (a pulled cable, a hung
# host) waits as long as TCP retries: many minutes, the safe state included.
CALL_DEADLINE_S = 5.0  # create, configure, start, stop, clear: milliseconds when healthy
PROBE_DEADLINE_S = 1.0  # the driver-version queries, the first contact of a new task
READ_MARGIN_S = 5.0  # on top of DAQmx's own read time-out: the block's transfer
SAFE_DEADLINE_S = 0.5  # each call of a safe state

_CHANNEL_OPTIONS = [
    ("grpc.max_send_message_length", -1), ("grpc.max_receive_message_length", -1),
    # Subchannels of our own: by default gRPC shares them between channels to one
    # address, so a rebuilt channel would inherit the dead one's reconnect back-off.
    ("grpc.use_local_subchannel_pool", 1),
]
_UNREACHABLE = (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.DEADLINE_EXCEEDED)
_NEW = SessionInitializationBehavior.INITIALIZE_SERVER_SESSION
_ATTACH = SessionInitializationBehavior.ATTACH_TO_SERVER_SESSION


class _NotTried(grpc.RpcError):
    """A call not sent: this channel already found the server unreachable."""

    def __init__(self, why: str) -> None:
        super().__init__(why)
        self._why = why

    def code(self) -> grpc.StatusCode:
        return grpc.StatusCode.UNAVAILABLE

    def details(self) -> str:
        return self._why

    def trailing_metadata(self) -> tuple:
        return ()


class _Link(grpc.Channel):
    """The channel nidaqmx is given: every unary call gets a deadline, and once one finds
    the server unreachable (`lost`) every later call fails at once instead of waiting
    out its own deadline, so stopping three tasks of a dead server costs one deadline.
    A thin wrapper rather than a gRPC interceptor: that costs ~0.15 ms a read."""

    def __init__(self, raw: grpc.Channel, caps: threading.local) -> None:
        self.raw = raw
        self.lost: str | None = None
        self.caps = caps  # the driver's per-thread caps (see NiDaq._capped)

    def deadline(self, kind: str, request: Any) -> float | None:
        if kind == "read":  # the server may wait DAQmx's read time-out itself
            wait = float(getattr(request, "timeout", -1.0))
            deadline: float | None = wait + READ_MARGIN_S if wait >= 0 else None
        else:
            deadline = PROBE_DEADLINE_S if kind == "probe" else CALL_DEADLINE_S
        cap = getattr(self.caps, "cap", None)
        return deadline if cap is None else min(cap, deadline or cap)

    def unary_unary(self, method: str, *args: Any, **kwargs: Any) -> _Call:
        return _Call(self, method, self.raw.unary_unary(method, *args, **kwargs))

    # nidaqmx's stubs build the streaming calls too (events, unused here): as they are.
    def unary_stream(self, *args: Any, **kwargs: Any) -> Any:
        return self.raw.unary_stream(*args, **kwargs)

    def stream_unary(self, *args: Any, **kwargs: Any) -> Any:
        return self.raw.stream_unary(*args, **kwargs)

    def stream_stream(self, *args: Any, **kwargs: Any) -> Any:
        return self.raw.stream_stream(*args, **kwargs)

    def subscribe(self, callback: Any, try_to_connect: bool = False) -> None:
        self.raw.subscribe(callback, try_to_connect)

    def unsubscribe(self, callback: Any) -> None:
        self.raw.unsubscribe(callback)

    def close(self) -> None:
        self.raw.close()

    def __enter__(self) -> _Link:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _Call:
    """One RPC of a `_Link`, called as nidaqmx calls a stub's method."""

    __slots__ = ("_inner", "_kind", "_link")

    def __init__(self, link: _Link, method: str, inner: Any) -> None:
        name = method.rsplit("/", 1)[-1]
        self._kind = ("read" if name == "ReadAnalogF64" else
                      "probe" if name.startswith("GetSystemInfo") else "call")
        self._link, self._inner = link, inner

    def __call__(self, request: Any, timeout: float | None = None, **kwargs: Any) -> Any:
        link = self._link
        if link.lost is not None:
            raise _NotTried(link.lost)
        if timeout is None:
            timeout = link.deadline(self._kind, request)
        try:
            return self._inner(request, timeout=timeout, **kwargs)
        except grpc.RpcError as exc:
            code = exc.code() if callable(getattr(exc, "code", None)) else None
            if code in _UNREACHABLE:
                link.lost = ("no answer in time" if code == grpc.StatusCode.DEADLINE_EXCEEDED
                             else exc.details() or "unavailable")
            raise


@dataclass
class _Group:
    """One DAQmx task: the sensors of one module, read together."""

    device: str
    name: str  # the DAQmx task's name, also its session name on a device server
    roles: tuple[str, ...]
    requested: float  # S/s asked for; with `roles` it decides whether the task is reused
    watch: bool = False  # a monitor: reads its most recent samples, never overflows
    task: Any = None
    reader: Any = None
    rate: float = 0.0
    read_total: int = 0  # samples per channel read since start
    offset: int = 0  # a monitor's read offset from the most recent sample, as last set
    buffer: np.ndarray = field(default_factory=lambda: np.empty(0))


class NiDaq:
    """Implements `drivers.roles.Daq` with `nidaqmx` tasks.

    `start(roles=...)` acquires a subset of the configured sensors; `stop()` keeps the
    tasks configured, so the next start of the same roles at the same rates restarts them
    (DAQmx Stop/Start) instead of building new ones; `close()` releases everything.
    """

    def __init__(self, config: DaqConfig) -> None:
        self.config = config
        self.sensors = config.roles()
        self.tare_n = 0.0  # N
        self._link: _Link | None = None  # the channel to a device server, wrapped
        # Our task names the server may still hold (a close that did not get through).
        self._stale: set[str] = set()
        self._caps = threading.local()  # a safe state in another thread has its own
        self._groups: dict[str, _Group] = {}  # configured tasks by device, running or not
        self._active: list[_Group] = []  # the tasks of the current acquisition
        self._pacer = next(iter(self.sensors))
        self._ref_total = 0

    # -- lifetime ---------------------------------------------------------------------
    def start(self, rates: Mapping[str, float] | None = None, *,
              roles: Iterable[str] | None = None,
              watch: Iterable[str] = ()) -> dict[str, float]:
        """Acquire `roles` (default: every configured sensor), paced by the first listed;
        returns the actual rates of the roles acquired. `watch`: roles read as monitors,
        their most recent samples only (DAQmx's MOST_RECENT_SAMPLE reads with unread
        samples overwritten), at most `WATCH_S` a block, in `Block.watch`."""
        if self._active and not self._lost:  # a lost link ended the acquisition
            raise DaqError("the DAQ is already acquiring: stop it before starting again")
        unknown = set(rates or {}) - set(self.sensors)
        if unknown:
            raise ConfigError(f"rates given for sensors not configured: {sorted(unknown)}")
        chosen = list(dict.fromkeys(self.sensors if roles is None else roles))
        missing = [r for r in chosen if r not in self.sensors]
        if missing or not chosen:
            raise ConfigError(f"cannot acquire {missing or 'no sensor'}: the configured "
                              f"sensors are {sorted(self.sensors)}")
        requested = {role: float((rates or {}).get(role, self.sensors[role].rate_hz))
                     for role in chosen}
        watched = set(watch) & set(chosen)
        if chosen[0] in watched:
            raise ConfigError(f"the pacing sensor {chosen[0]} cannot be watched: it must "
                              "deliver every sample")
        by_device: dict[str, list[str]] = {}
        for role in self.sensors:  # config order inside a task: a stable reuse key
            if role in requested:
                by_device.setdefault(self._device(role), []).append(role)
        for dev, members in by_device.items():
            wanted = {requested[r] for r in members}
            if len(wanted) > 1:
                raise ConfigError(f"sensors {members} share module {dev}, so they share "
                                  f"one sample clock; give them one rate, not {sorted(wanted)}")
            if len({r in watched for r in members}) > 1:
                raise ConfigError(f"sensors {members} share module {dev}, so they share "
                                  "one task: watch all of them or none")
        active: list[tuple[_Group, bool]] = []  # (group, reused)
        try:
            self._connect()
            for dev, members in by_device.items():
                g = self._groups.get(dev)
                reused = g is not None and g.roles == tuple(members) and \
                    g.requested == requested[members[0]]
                if reused and g is not None and g.watch != (members[0] in watched):
                    # a stopped task changes its read mode: two attributes, no rebuild
                    self._set_watch(g, members[0] in watched)
                if not reused:
                    if g is not None:  # what differs is rebuilt
                        del self._groups[dev]
                        self._release(g)
                    g = _Group(dev, self._task_name(dev), tuple(members),
                               requested[members[0]], watch=members[0] in watched)
                    self._groups[dev] = g
                    self._open(g)
                assert g is not None
                active.append((g, reused))
            for g, reused in active:
                self._start_task(g, reused)
        except BaseException:
            self._safe(reconnect=False)  # a server that just failed us is not asked again
            raise
        self._active = [g for g, _ in active]
        self._pacer = chosen[0]
        self._ref_total = 0
        return self.actual_rates

    def _device(self, role: str) -> str:
        return self.sensors[role].physical_channel.split("/")[0]

    def _task_name(self, device: str) -> str:
        return f"{self.config.task_prefix}-{device}"

    def _start_task(self, g: _Group, reused: bool) -> None:
        lost = False
        with self._errors(g):
            try:
                g.task.start()
            except nidaqmx.errors.DaqError as exc:
                if not (reused and exc.error_code == INVALID_TASK):
                    raise
                lost = True  # the server was restarted since: it holds no such task
        if lost:
            log.warning("%s: the device server no longer holds task %s; building it "
                        "again", self.config.grpc_address, g.name)
            self._open(g)
            with self._errors(g):
                g.task.start()
        g.read_total = 0

    # -- the device server's link and sessions ----------------------------------------
    @property
    def _lost(self) -> bool:
        """This channel found the device server unreachable (until `_connect` rebuilds)."""
        return self._link is not None and self._link.lost is not None

    def _connect(self) -> None:
        """A live channel to the device server, with no stale task of ours left on it."""
        if self.config.grpc_address is None:
            return
        if self._lost:
            # Its tasks are in an unknown state now, and a new call on this channel
            # could wait out gRPC's reconnect back-off: start afresh.
            self._forget_tasks()
            self._close_channel()
        if self._link is None:
            try:
                self._link = _Link(grpc.insecure_channel(self.config.grpc_address,
                                                         options=_CHANNEL_OPTIONS), self._caps)
            except Exception as exc:
                self._close_channel()
                raise LinkDown(f"cannot open a gRPC channel to the NI device server at "
                               f"{self.config.grpc_address} ({type(exc).__name__}: {exc}): "
                               "check the address in the rig config") from exc
        for name in sorted(self._stale):
            self._clear_session(name)
            self._stale.discard(name)

    def _forget_tasks(self) -> None:
        """Drop our handles of every task; the server may still hold them (stale)."""
        self._stale.update(g.name for g in self._groups.values() if g.task is not None)
        self._groups, self._active = {}, []

    def _close_channel(self) -> None:
        link, self._link = self._link, None
        if link is not None:
            with contextlib.suppress(Exception):  # closing a dead channel cannot fail us
                link.close()

    def _create(self, name: str, g: _Group) -> Any:
        """A new task named ``name`` on the device server.

        We ask for a new session (not AUTO, which would attach us to a task of that name
        the server still holds, configured we know not how). If the server holds one, it
        is ours: the same prefix and module, left by a lost link or a crashed run. We
        clear it rather than attach to it and reuse it: its channels, rates and buffer
        may be another config's, it may be running with an overflowed buffer, and a
        rebuilt task costs milliseconds once per recovery.
        """
        for attempt in (1, 2):
            with self._errors(g):
                try:
                    return nidaqmx.Task(name, grpc_options=GrpcSessionOptions(
                        self._link, name, initialization_behavior=_NEW))
                except (nidaqmx.errors.RpcError, nidaqmx.errors.DaqError) as exc:
                    if not _name_held(exc) or attempt == 2:
                        raise
            self._clear_session(name)
        raise AssertionError("unreachable")

    def _clear_session(self, name: str) -> bool:
        """Clear the task the server holds as ``name`` (stopping it); False if none."""
        with self._errors(None, name=name):
            try:
                task = nidaqmx.Task(name, grpc_options=GrpcSessionOptions(
                    self._link, name, initialization_behavior=_ATTACH))
            except nidaqmx.errors.RpcError as exc:
                if exc.rpc_code == grpc.StatusCode.FAILED_PRECONDITION:
                    return False  # the server holds no such task
                raise
            task.close()  # DAQmx ClearTask: stops and releases it
        log.warning("%s: cleared task %s, which the device server still held from before a "
                    "lost link or a crashed run", self.config.grpc_address, name)
        return True

    def _open(self, g: _Group) -> None:
        with self._errors(g):
            if self.config.grpc_address is None:
                g.task = nidaqmx.Task(g.name)
        if self.config.grpc_address is not None:
            # The device server requires the session name to equal the task name.
            g.task = self._create(g.name, g)
        for role in g.roles:
            with self._errors(g, role):
                self._add_channel(g.task, role, self.sensors[role])
        with self._errors(g):
            g.task.timing.cfg_samp_clk_timing(g.requested,
                                              sample_mode=AcquisitionType.CONTINUOUS)
            g.rate = float(g.task.timing.samp_clk_rate)
            if self.config.buffer_s is not None:  # room for long blocks of slow pulls
                g.task.in_stream.input_buf_size = math.ceil(self.config.buffer_s * g.rate)
            if g.watch:
                self._set_watch(g, True)
            g.reader = AnalogMultiChannelReader(g.task.in_stream)
            g.reader.verify_array_shape = False  # we size the arrays; skip an RPC per read
        g.read_total = 0
        g.offset = 0

    @staticmethod
    def _add_channel(task: Any, role: str, s: ForceConfig | LidConfig | AccelConfig) -> None:
        ai = task.ai_channels
        if isinstance(s, ForceConfig) and s.mode == "bridge":
            (e1, e2), (p1, p2) = s.electrical_mv_per_v, s.newtons
            ai.add_ai_force_bridge_two_point_lin_chan(
                s.physical_channel, role, min_val=-s.range_n, max_val=s.range_n,
                units=ForceUnits.NEWTONS, bridge_config=BridgeConfiguration.FULL_BRIDGE,
                voltage_excit_source=ExcitationSource.INTERNAL,
                voltage_excit_val=s.excitation_v,
                nominal_bridge_resistance=s.bridge_resistance_ohm,
                first_electrical_val=e1, second_electrical_val=e2,
                electrical_units=BridgeElectricalUnits.MILLIVOLTS_PER_VOLT,
                first_physical_val=p1, second_physical_val=p2,
                physical_units=BridgePhysicalUnits.NEWTONS)
        elif isinstance(s, ForceConfig):
            ai.add_ai_voltage_chan(s.physical_channel, role, TerminalConfiguration.DIFF,
                                   -10.0, 10.0, VoltageUnits.VOLTS)
        elif isinstance(s, LidConfig):
            ai.add_ai_voltage_chan(s.physical_channel, role, TerminalConfiguration.DIFF,
                                   -s.range_v, s.range_v, VoltageUnits.VOLTS)
        else:
            iepe = s.iepe_current_a > 0
            ai.add_ai_accel_chan(
                s.physical_channel, role, TerminalConfiguration.PSEUDO_DIFF,
                -s.range_g, s.range_g, AccelUnits.G, s.sensitivity_mv_per_g,
                AccelSensitivityUnits.MILLIVOLTS_PER_G,
                ExcitationSource.INTERNAL if iepe else ExcitationSource.NONE,
                s.iepe_current_a)

    def stop(self) -> None:
        """Stop acquiring; the tasks stay configured for the next `start`. The first
        error is raised after every task was stopped."""
        active, self._active = self._active, []
        first = self._each(active, "stop")
        if first is not None:
            raise first

    def _each(self, groups: list[_Group], method: str) -> InstrumentError | None:
        """Call ``task.<method>()`` on every group's task; the first error (a DaqError or
        LinkDown), after all. A task whose close fails is stale: the server may still
        hold it."""
        first: InstrumentError | None = None
        for g in groups:
            if g.task is None:  # its creation failed: nothing to stop or close
                continue
            try:
                with self._errors(g):
                    try:
                        getattr(g.task, method)()
                    except nidaqmx.errors.DaqError as exc:
                        if exc.error_code != INVALID_TASK:
                            raise  # else gone with a restarted server: nothing to do
            except InstrumentError as exc:
                first = first or exc
                if method == "close" and self.config.grpc_address is not None:
                    self._stale.add(g.name)
        return first

    def _release(self, g: _Group) -> None:
        first = self._each([g], "close")
        if first is not None:
            raise first

    def close(self) -> None:
        """Stop and release every task and the link; the first error is raised after all
        are closed. Tasks of ours the server still holds from before a lost link are
        cleared through a fresh channel if it answers again."""
        self._close(reconnect=True)

    def _close(self, *, reconnect: bool) -> None:
        first: InstrumentError | None = None
        if self._lost:
            assert self._link is not None and self._link.lost is not None
            # Nothing gets through this channel any more: the tasks become stale, for a
            # fresh channel to clear.
            self._forget_tasks()
            if not reconnect:
                first = self._link_down(self._link.lost)
        else:
            groups, self._groups, self._active = list(self._groups.values()), {}, []
            first = self._each(groups, "close")
            if self._lost:
                reconnect = False  # found unreachable just now: not asked again
        if reconnect and self._stale and self.config.grpc_address is not None:
            try:
                self._connect()
            except InstrumentError as exc:
                first = first or exc
        self._close_channel()
        if first is not None:
            raise first

    def safe_state(self) -> SafeReport:
        """Stop and release every task; never raises. Each call to the device server is
        cut short after SAFE_DEADLINE_S, and once one finds the server unreachable the
        others are not tried, so a dead server costs at most about that. Confirmed when
        every task was released, else why not (the server may still run them: the next
        `start` clears them)."""
        why = self._safe(reconnect=True)
        if why is not None:
            return SafeReport("daq", False, why)
        return SafeReport("daq", True, "acquisition stopped, tasks released")

    def _safe(self, *, reconnect: bool) -> str | None:
        """None when every task was released, else why not."""
        try:
            with self._capped(SAFE_DEADLINE_S):
                self._close(reconnect=reconnect)
        except Exception as exc:
            self._groups, self._active = {}, []
            self._close_channel()
            log.error("DAQ safe state not confirmed: %s", exc)
            return f"acquisition stop not confirmed: {exc}"
        return None

    @contextlib.contextmanager
    def _capped(self, seconds: float) -> Iterator[None]:
        """Every call of this thread to the device server waits at most ``seconds``."""
        before = getattr(self._caps, "cap", None)
        self._caps.cap = seconds
        try:
            yield
        finally:
            self._caps.cap = before

    def __enter__(self) -> NiDaq:
        return self

    def __exit__(self, *exc: object) -> None:
        self.safe_state()

    # -- reading ----------------------------------------------------------------------
    @property
    def actual_rates(self) -> dict[str, float]:
        return {role: g.rate for g in self._active for role in g.roles}

    @property
    def actual_rate(self) -> float:
        if not self._active:
            raise DaqError("the DAQ is not acquiring: start it first")
        return self.actual_rates[self._pacer]

    @property
    def roles(self) -> tuple[str, ...]:
        """The sensors being acquired, the pacing one first (empty when stopped)."""
        acquired = [r for g in self._active for r in g.roles]
        return tuple(sorted(acquired, key=lambda r: r != self._pacer))

    def read_block(self, n: int, *, watched: bool = True) -> Block:
        """The next ``n`` samples of the pacer and the same span of the other sensors;
        ``watched=False`` leaves the monitors unread this time (their samples are
        overwritten, not owed: the next read of a monitor is its most recent ones)."""
        if not self._active:
            raise DaqError("the DAQ is not acquiring: start it first")
        if n <= 0:
            raise ValueError(f"a block needs at least one sample, not {n}")
        ref_rate = self.actual_rate
        start_s = self._ref_total / ref_rate
        self._ref_total += n
        end_s = self._ref_total / ref_rate
        values: dict[str, np.ndarray] = {}
        monitors: dict[str, np.ndarray] = {}
        # Monitors last: their "most recent" samples are then those up to the block's end
        # (the pacer's read has waited for it, or moved the simulated clock there).
        for g in sorted(self._active, key=lambda g: g.watch):
            # Whole samples this module has taken by the block's end, counted from start.
            target = math.floor(end_s * g.rate + 1e-6)
            if g.watch:
                if not watched:
                    g.read_total = target
                    continue
                data = self._watch(g, target)
                for k, role in enumerate(g.roles):
                    monitors[role] = data[k]
                continue
            data = self._read(g, target - g.read_total)
            for k, role in enumerate(g.roles):
                values[role] = data[k]
        accel = values.get("accel")
        force = self._force(values["force"]) if "force" in values else None
        if "force" in monitors:
            monitors["force"] = self._force(monitors["force"])
        block = Block(
            start_s=start_s, duration_s=end_s - start_s, rates=self.actual_rates,
            force=force,
            lid=self.config.lid.curve.height(values["lid"])
            if self.config.lid is not None and "lid" in values else None,
            accel=Acceleration(accel * STANDARD_GRAVITY) if accel is not None else None,
            watch=monitors)
        for f in (force, monitors.get("force")):
            if f is not None:
                self._check_overload(f, block)
        return block

    def _set_watch(self, g: _Group, on: bool) -> None:
        """A monitor reads its latest samples, the older ones overwritten; else every
        sample from the read position, and an overflow is an error."""
        with self._errors(g):
            s = g.task.in_stream
            s.overwrite = (OverwriteMode.OVERWRITE_UNREAD_SAMPLES if on
                           else OverwriteMode.DO_NOT_OVERWRITE_UNREAD_SAMPLES)
            s.relative_to = (ReadRelativeTo.MOST_RECENT_SAMPLE if on
                             else ReadRelativeTo.CURRENT_READ_POSITION)
            if not on:
                s.offset = 0
        g.watch, g.offset = on, 0

    def _watch(self, g: _Group, target: int) -> np.ndarray:
        """A monitor's most recent samples up to ``target``: at most WATCH_S of them."""
        k = min(target - g.read_total, max(1, math.ceil(WATCH_S * g.rate)))
        if k <= 0:
            return np.empty((len(g.roles), 0))
        # the samples read end at `target` (the most recent one, as the pacer's block
        # ends there): offset -k from the most recent, set only when it changes
        if g.offset != -k:
            with self._errors(g):
                g.task.in_stream.offset = -k
            g.offset = -k
        data = self._read(g, k)
        g.read_total = target
        return data

    def _check_overload(self, force: np.ndarray, block: Block) -> None:
        # The probe's own reading (before the tare) at its range means saturation.
        s = self.config.force
        assert s is not None
        # max |f + tare| from the extremes: no temporary arrays on every block
        peak = (max(float(force.max()) + self.tare_n, -(float(force.min()) + self.tare_n))
                if force.size else 0.0)
        if peak >= s.range_n:
            raise ForceOverload(
                f"the force probe on {s.physical_channel} reads {peak:.4g} N, at its range "
                f"of {s.range_n:g} N: the drag exceeds the load cell or M2 lifted off the "
                "probe; stop the pull and check the intruder and the masses", block)

    def _read(self, g: _Group, k: int) -> np.ndarray:
        nchan = len(g.roles)
        if g.buffer.size < nchan * k:
            g.buffer = np.empty(nchan * k)
        # A fresh contiguous (channels, k) view: DAQmx fills it flat, grouped by channel.
        view = g.buffer[:nchan * k].reshape(nchan, k)
        if k > 0:
            with self._errors(g):
                # DAQmx waits for the last sample: a block takes k / rate to be taken
                # on hardware, so the time-out counts from then, not from the call.
                got = g.reader.read_many_sample(view, k, self.config.timeout_s + k / g.rate)
            g.read_total += got
        return view  # every calibration below makes a new array, so no copy here

    def _force(self, raw: np.ndarray) -> np.ndarray:
        s = self.config.force
        assert s is not None
        if s.mode == "voltage":
            raw = raw * s.newtons_per_volt + s.offset_n
        return raw - self.tare_n

    def tare(self, n: int) -> float:
        if self.config.force is None:
            raise DaqError("no force probe is configured, so there is nothing to tare")
        if not any("force" in g.roles for g in self._active):
            raise DaqError("the force probe is not being acquired: start it with "
                           "roles including 'force' before taring")
        block = self.read_block(n)
        assert block.force is not None
        self.tare_n += float(np.mean(block.force))
        return self.tare_n

    # -- errors -----------------------------------------------------------------------
    @contextlib.contextmanager
    def _errors(self, g: _Group | None, role: str | None = None, *,
                name: str = "") -> Iterator[None]:
        """Turn nidaqmx, gRPC and any other client failure into the rig's typed errors,
        in the rig's terms (`g` None: a task known by ``name`` only)."""
        where = (f"DAQ task of module {g.device} ({', '.join(g.roles)})" if g is not None
                 else f"DAQ task {name}")
        try:
            yield
        except RigError:
            raise
        except nidaqmx.errors.DaqError as exc:
            raise self._translate(exc, where, g, role) from exc
        except nidaqmx.errors.RpcError as exc:
            raise self._rpc_error(exc.rpc_code, exc.description, where) from exc
        except grpc.RpcError as exc:  # not through nidaqmx's own handling
            code = exc.code() if callable(getattr(exc, "code", None)) else None
            raise self._rpc_error(code, str(exc), where) from exc
        except Exception as exc:  # e.g. a call on a channel closed under it
            raise DaqError(f"{where}: the DAQ client failed ({type(exc).__name__}: "
                           f"{exc})") from exc

    def _rpc_error(self, code: grpc.StatusCode | None, text: str,
                   where: str) -> InstrumentError:
        if code in _UNREACHABLE:
            why = "no answer in time" if code == grpc.StatusCode.DEADLINE_EXCEEDED else text
            if self._link is not None and self._link.lost is None:
                self._link.lost = why
            return self._link_down(why)
        if code == grpc.StatusCode.ALREADY_EXISTS:
            return DaqError(f"{where}: another client holds this task name on the device "
                            f"server at {self.config.grpc_address} and keeps recreating "
                            "it: is a second sonorig using the same task_prefix?")
        return DaqError(f"{where}: the device server at {self.config.grpc_address} "
                        f"answered {code.name if code else 'an error'}: {text}")

    def _link_down(self, why: str) -> LinkDown:
        return LinkDown(f"the NI gRPC device server at {self.config.grpc_address} cannot be "
                        f"reached ({why}): check that it runs, the network to it and the "
                        "address; the tasks it holds are cleared when it answers again")

    def _translate(self, exc: nidaqmx.errors.DaqError, where: str, g: _Group | None,
                   role: str | None) -> InstrumentError:
        code = exc.error_code
        if code == INVALID_TASK and self.config.grpc_address is not None:
            # Our task vanished: the device server's process was restarted.
            return LinkDown(f"{where}: the NI gRPC device server at "
                            f"{self.config.grpc_address} no longer holds this task (DAQmx "
                            f"{code}): it was restarted; the next start builds the tasks "
                            "again")
        rate = f" ({g.rate:g} S/s)" if g is not None else ""
        if code == BUFFER_OVERFLOW:
            return DaqBufferOverflow(
                f"{where}: samples were lost (DAQmx {code}): the software did not read fast "
                f"enough: raise the block size or lower the rate{rate}")
        if code == TIMEOUT:
            partial = getattr(exc, "samps_per_chan_read", 0) or 0
            err = DaqTimeout(f"{where}: the read timed out {self.config.timeout_s} s after "
                             "the block's last sample was due, "
                             f"with {partial} samples per channel (DAQmx {code}): is the "
                             "sample clock running?")
            err.samples_read = partial  # type: ignore[attr-defined]
            return err
        if code == UNKNOWN_PHYSICAL_CHANNEL and g is not None:
            chans = ", ".join(self.sensors[r].physical_channel for r in ([role] if role else
                                                                          g.roles))
            return DaqChannelError(f"{where}: physical channel {chans} does not exist "
                                   f"(DAQmx {code}): check the device names in NI MAX "
                                   "and the rig config")
        if role is not None:
            return DaqChannelError(f"{where}: channel {role} on "
                                   f"{self.sensors[role].physical_channel} cannot be set up "
                                   f"as configured (DAQmx {code}): {exc}")
        return DaqError(f"{where}: DAQmx error {code}: {exc}")


def _name_held(exc: Exception) -> bool:
    """The server refused a new task because one of that name exists."""
    if isinstance(exc, nidaqmx.errors.RpcError):
        return exc.rpc_code == grpc.StatusCode.ALREADY_EXISTS
    return isinstance(exc, nidaqmx.errors.DaqError) and exc.error_code == DUPLICATE_TASK
