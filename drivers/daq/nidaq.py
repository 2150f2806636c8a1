"""The rig's DAQ through the real `nidaqmx` package: local NI-DAQmx or an NI gRPC server.

One DAQmx task per module (device): modules of different timebases cannot share a
task. A start acquires some or all of the configured sensors; the first of them paces
the reads, the others read the same span of time at their own rates, counted from the
start so they never drift. Stopped tasks stay configured: starting the same sensors at
the same rates again is a DAQmx Start, not a new task (about 15 ms less per start).
"""

from __future__ import annotations

import contextlib
import math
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
    TerminalConfiguration,
    VoltageUnits,
)
from nidaqmx.grpc_session_options import GrpcSessionOptions
from nidaqmx.stream_readers import AnalogMultiChannelReader

from drivers.daq.calibration import STANDARD_GRAVITY
from drivers.daq.config import AccelConfig, DaqConfig, ForceConfig, LidConfig
from drivers.daq.roles import Acceleration, Block
from rig.errors import (
    ConfigError,
    DaqBufferOverflow,
    DaqChannelError,
    DaqError,
    DaqTimeout,
    ForceOverload,
    LinkDown,
)

BUFFER_OVERFLOW = -200279
TIMEOUT = -200284
UNKNOWN_PHYSICAL_CHANNEL = -200170
_UNLIMITED = [("grpc.max_send_message_length", -1), ("grpc.max_receive_message_length", -1)]


@dataclass
class _Group:
    """One DAQmx task: the sensors of one module, read together."""

    device: str
    roles: tuple[str, ...]
    requested: float  # S/s asked for; with `roles` it decides whether the task is reused
    task: Any = None
    reader: Any = None
    rate: float = 0.0
    read_total: int = 0  # samples per channel read since start
    buffer: np.ndarray = field(default_factory=lambda: np.empty(0))


class NiDaq:
    """Implements `drivers.daq.roles.Daq` with `nidaqmx` tasks.

    `start(roles=...)` acquires a subset of the configured sensors; `stop()` keeps the
    tasks configured, so the next start of the same roles at the same rates restarts them
    (DAQmx Stop/Start) instead of building new ones; `close()` releases everything.
    """

    def __init__(self, config: DaqConfig) -> None:
        self.config = config
        self.sensors = config.roles()
        self.tare_n = 0.0  # N
        self._channel: grpc.Channel | None = None
        self._groups: dict[str, _Group] = {}  # configured tasks by device, running or not
        self._active: list[_Group] = []  # the tasks of the current acquisition
        self._pacer = next(iter(self.sensors))
        self._ref_total = 0

    # -- lifetime ---------------------------------------------------------------------
    def start(self, rates: Mapping[str, float] | None = None, *,
              roles: Iterable[str] | None = None) -> dict[str, float]:
        """Acquire `roles` (default: every configured sensor), paced by the first listed;
        returns the actual rates of the roles acquired."""
        if self._active:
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
        by_device: dict[str, list[str]] = {}
        for role in self.sensors:  # config order inside a task: a stable reuse key
            if role in requested:
                by_device.setdefault(self._device(role), []).append(role)
        for dev, members in by_device.items():
            wanted = {requested[r] for r in members}
            if len(wanted) > 1:
                raise ConfigError(f"sensors {members} share module {dev}, so they share "
                                  f"one sample clock; give them one rate, not {sorted(wanted)}")
        active = []
        try:
            for dev, members in by_device.items():
                g = self._groups.get(dev)
                if g is None or g.roles != tuple(members) or g.requested != requested[
                        members[0]]:
                    if g is not None:  # what differs is rebuilt
                        del self._groups[dev]
                        with self._errors(g):
                            g.task.close()
                    g = _Group(dev, tuple(members), requested[members[0]])
                    self._groups[dev] = g
                    self._open(g)
                active.append(g)
            for g in active:
                with self._errors(g):
                    g.task.start()
                g.read_total = 0
        except BaseException:
            self.safe_state()
            raise
        self._active = active
        self._pacer = chosen[0]
        self._ref_total = 0
        return self.actual_rates

    def _device(self, role: str) -> str:
        return self.sensors[role].physical_channel.split("/")[0]

    def _open(self, g: _Group) -> None:
        name = f"{self.config.task_prefix}-{g.device}"
        with self._errors(g):
            if self.config.grpc_address is None:
                g.task = nidaqmx.Task(name)
            else:
                if self._channel is None:
                    self._channel = grpc.insecure_channel(self.config.grpc_address,
                                                          options=_UNLIMITED)
                # The device server requires the session name to equal the task name.
                g.task = nidaqmx.Task(name, grpc_options=GrpcSessionOptions(
                    self._channel, name))
        for role in g.roles:
            with self._errors(g, role):
                self._add_channel(g.task, role, self.sensors[role])
        with self._errors(g):
            g.task.timing.cfg_samp_clk_timing(g.requested,
                                              sample_mode=AcquisitionType.CONTINUOUS)
            g.rate = float(g.task.timing.samp_clk_rate)
            if self.config.buffer_s is not None:  # room for long blocks of slow pulls
                g.task.in_stream.input_buf_size = math.ceil(self.config.buffer_s * g.rate)
            g.reader = AnalogMultiChannelReader(g.task.in_stream)
            g.reader.verify_array_shape = False  # we size the arrays; skip an RPC per read
        g.read_total = 0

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

    def _each(self, groups: list[_Group], method: str) -> DaqError | None:
        """Call ``task.<method>()`` on every group's task; the first error, after all."""
        first: DaqError | None = None
        for g in groups:
            try:
                with self._errors(g):
                    getattr(g.task, method)()
            except DaqError as exc:
                first = first or exc
        return first

    def close(self) -> None:
        """Stop and release every task and the link; the first error is raised after all
        are closed."""
        groups, self._groups, self._active = list(self._groups.values()), {}, []
        first = self._each(groups, "close")
        if self._channel is not None:
            self._channel.close()
            self._channel = None
        if first is not None:
            raise first

    def safe_state(self) -> None:
        with contextlib.suppress(Exception):
            self.close()
        self._groups, self._active = {}, []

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

    def read_block(self, n: int) -> Block:
        if not self._active:
            raise DaqError("the DAQ is not acquiring: start it first")
        if n <= 0:
            raise ValueError(f"a block needs at least one sample, not {n}")
        ref_rate = self.actual_rate
        start_s = self._ref_total / ref_rate
        self._ref_total += n
        end_s = self._ref_total / ref_rate
        values: dict[str, np.ndarray] = {}
        for g in self._active:
            # Whole samples this module has taken by the block's end, counted from start.
            target = math.floor(end_s * g.rate + 1e-6)
            data = self._read(g, target - g.read_total)
            for k, role in enumerate(g.roles):
                values[role] = data[k]
        accel = values.get("accel")
        force = self._force(values["force"]) if "force" in values else None
        block = Block(
            start_s=start_s, duration_s=end_s - start_s, rates=self.actual_rates,
            force=force,
            lid=self.config.lid.curve.height(values["lid"])
            if self.config.lid is not None and "lid" in values else None,
            accel=Acceleration(accel * STANDARD_GRAVITY) if accel is not None else None)
        if force is not None:
            self._check_overload(force, block)
        return block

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
                got = g.reader.read_many_sample(view, k, self.config.timeout_s)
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
    def _errors(self, g: _Group, role: str | None = None) -> Iterator[None]:
        """Turn nidaqmx failures into the rig's typed errors, in the rig's terms."""
        try:
            yield
        except nidaqmx.errors.DaqError as exc:
            raise self._translate(exc, g, role) from exc
        except nidaqmx.errors.RpcError as exc:
            if exc.rpc_code == grpc.StatusCode.UNAVAILABLE:
                raise LinkDown(f"the NI gRPC device server at {self.config.grpc_address} "
                               f"cannot be reached ({exc.description}): check that it runs "
                               "and the address is right") from exc
            raise DaqError(f"DAQ task of {g.device}: {exc}") from exc

    def _translate(self, exc: nidaqmx.errors.DaqError, g: _Group,
                   role: str | None) -> DaqError:
        code = exc.error_code
        where = f"DAQ task of module {g.device} ({', '.join(g.roles)})"
        if code == BUFFER_OVERFLOW:
            return DaqBufferOverflow(
                f"{where}: samples were lost (DAQmx {code}): the software did not read fast "
                f"enough: raise the block size or lower the rate ({g.rate:g} S/s)")
        if code == TIMEOUT:
            partial = getattr(exc, "samps_per_chan_read", 0) or 0
            err = DaqTimeout(f"{where}: the read timed out after {self.config.timeout_s} s "
                             f"with {partial} samples per channel (DAQmx {code}): is the "
                             "sample clock running?")
            err.samples_read = partial  # type: ignore[attr-defined]
            return err
        if code == UNKNOWN_PHYSICAL_CHANNEL:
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
