"""The DAQ's configuration: where the DAQ is, which channels, rates and calibrations.

`DaqConfig.from_dict(data, source)` validates a plain mapping (from YAML) and raises
ConfigError naming the source, the key and the offending value. Units are SI except
where the sensor's own convention is the key's name (mV/V, mV/g).

    grpc_address: "127.0.0.1:31763"   # or null for a local NI-DAQmx device
    timeout_s: 10.0
    buffer_s: 120.0                   # optional: each task's buffer holds this long
                                      # (default: DAQmx's automatic size, ~1-10 s)
    task_prefix: sonorig
    force:  {physical_channel: cDAQ1Mod1/ai0, rate_hz: 1612.9, mode: bridge,
             electrical_mv_per_v: [0.0, 2.0], newtons: [0.0, 100.0],
             excitation_v: 2.5, bridge_resistance_ohm: 350.0}
             # or mode: voltage, newtons_per_volt: 10.0, offset_n: 0.0
    lid:    {physical_channel: cDAQ1Mod2/ai0, rate_hz: 1000.0,
             volts: [0.5, 2.0, 4.5], metres: [0.010, 0.020, 0.040]}
    accel:  {physical_channel: cDAQ1Mod3/ai0, rate_hz: 1652.0,
             sensitivity_mv_per_g: 100.0, iepe_current_a: 0.002}
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from drivers.daq.calibration import LidCurve
from rig.errors import ConfigError
from rig.yamlsource import KeyPath, Source, format_path


class _Reader:
    """Typed look-ups in one mapping that name source and key in every error.

    ``source`` is a name (messages: ``name: force.rate_hz = -5: why``) or a
    `rig.yamlsource.Source` with ``path`` the mapping's key path in that document
    (messages: ``lab.yaml:14 daq.force.rate_hz: why (got -5)``, the key's own line).
    """

    def __init__(self, data: Any, source: str | Source, path: KeyPath) -> None:
        self.data, self.source, self.path = data, source, tuple(path)
        if not isinstance(data, Mapping):
            what = format_path(self.path) or "the DAQ section"
            if isinstance(source, Source):
                raise source.error(self.path, f"must be a mapping, got {data!r}")
            raise ConfigError(f"{source}: {what} must be a mapping, got {data!r}")

    def _key(self, key: str) -> str:
        return format_path((*self._shown(), key))

    def _shown(self) -> KeyPath:
        # By name only, keys are shown within the DAQ section (as before Source).
        return self.path if isinstance(self.source, Source) else self.path[-1:]

    def where(self, key: str | None = None) -> str:
        """``file:line key`` (with a Source) or ``name: key`` for a message."""
        keys = self.path if key is None else (*self.path, key)
        if isinstance(self.source, Source):
            return self.source.where(keys)
        shown = format_path(keys[len(self.path) - len(self._shown()):])
        return f"{self.source}: {shown}" if shown else f"{self.source}"

    def fail(self, key: str, value: Any, why: str) -> ConfigError:
        if isinstance(self.source, Source):
            return self.source.error((*self.path, key), f"{why} (got {value!r})")
        return ConfigError(f"{self.source}: {self._key(key)} = {value!r}: {why}")

    def missing(self, key: str) -> ConfigError:
        if isinstance(self.source, Source):
            return self.source.error((*self.path, key), "is missing")
        return ConfigError(f"{self.source}: {self._key(key)} is missing")

    def has(self, key: str) -> bool:
        return self.data.get(key) is not None

    def raw(self, key: str, default: Any = ...) -> Any:
        if key not in self.data or self.data[key] is None:
            if default is ...:
                raise self.missing(key)
            return default
        return self.data[key]

    def number(self, key: str, default: Any = ..., *, positive: bool = False) -> float:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, int | float) \
                or not math.isfinite(value):
            raise self.fail(key, value, "must be a finite number")
        if positive and value <= 0:
            raise self.fail(key, value, "must be positive")
        return float(value)

    def text(self, key: str, default: Any = ...) -> str:
        value = self.raw(key, default)
        if not isinstance(value, str) or not value.strip():
            raise self.fail(key, value, "must be a non-empty string")
        return value.strip()

    def numbers(self, key: str, length: int | None = None) -> tuple[float, ...]:
        value = self.raw(key)
        if not isinstance(value, list | tuple) or not all(
                isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
                for x in value):
            raise self.fail(key, value, "must be a list of finite numbers")
        if length is not None and len(value) != length:
            raise self.fail(key, value, f"must have exactly {length} numbers")
        return tuple(float(x) for x in value)



def _channel(r: _Reader) -> str:
    chan = r.text("physical_channel")
    if "/" not in chan:
        raise r.fail("physical_channel", chan, "must look like 'cDAQ1Mod1/ai0'")
    return chan


@dataclass(frozen=True)
class ForceConfig:
    """Force probe. Bridge mode: DAQmx's two-point linear scale mV/V -> N. Voltage mode:
    N = newtons_per_volt * V + offset_n. Either way the driver subtracts the tare."""

    physical_channel: str
    rate_hz: float
    mode: str  # "bridge" or "voltage"
    electrical_mv_per_v: tuple[float, float] = (0.0, 2.0)
    newtons: tuple[float, float] = (0.0, 100.0)
    excitation_v: float = 2.5
    bridge_resistance_ohm: float = 350.0
    newtons_per_volt: float = 1.0
    offset_n: float = 0.0
    range_n: float = 1000.0

    @classmethod
    def from_dict(cls, data: Any, source: str | Source = "<config>",
                  path: str | KeyPath = "force") -> ForceConfig:
        r = _Reader(data, source, (path,) if isinstance(path, str) else path)
        mode = r.text("mode", "bridge")
        if mode not in ("bridge", "voltage"):
            raise r.fail("mode", mode, "must be 'bridge' or 'voltage'")
        common: dict[str, Any] = dict(
            physical_channel=_channel(r), rate_hz=r.number("rate_hz", positive=True),
            mode=mode, range_n=r.number("range_n", 1000.0, positive=True))
        if mode == "voltage":
            gain = r.number("newtons_per_volt")
            if gain == 0:
                raise r.fail("newtons_per_volt", gain, "must not be zero")
            return cls(**common, newtons_per_volt=gain, offset_n=r.number("offset_n", 0.0))
        e = r.numbers("electrical_mv_per_v", 2)
        if e[0] == e[1]:
            raise r.fail("electrical_mv_per_v", list(e), "the two points must differ")
        excit = r.number("excitation_v", 2.5, positive=True)
        if not 2.0 <= excit <= 10.0:
            raise r.fail("excitation_v", excit, "the NI 9237 excites bridges at 2..10 V")
        n = r.numbers("newtons", 2)
        return cls(**common, electrical_mv_per_v=(e[0], e[1]),
                   newtons=(n[0], n[1]), excitation_v=excit,
                   bridge_resistance_ohm=r.number("bridge_resistance_ohm", 350.0,
                                                  positive=True))


@dataclass(frozen=True)
class LidConfig:
    """Induction lid-height sensor: a voltage channel and its volts -> metres curve."""

    physical_channel: str
    rate_hz: float
    curve: LidCurve
    range_v: float = 10.0

    @classmethod
    def from_dict(cls, data: Any, source: str | Source = "<config>",
                  path: str | KeyPath = "lid") -> LidConfig:
        r = _Reader(data, source, (path,) if isinstance(path, str) else path)
        volts, metres = r.numbers("volts"), r.numbers("metres")
        try:
            curve = LidCurve.from_points(volts, metres)
        except ConfigError as exc:
            raise r.fail("volts", f"{list(volts)}/{list(metres)}",
                         f"volts/metres: {exc}") from None
        return cls(_channel(r), r.number("rate_hz", positive=True), curve,
                   r.number("range_v", 10.0, positive=True))


@dataclass(frozen=True)
class AccelConfig:
    """Buried IEPE accelerometer: sensitivity in mV/g, excitation 2 mA (or 0 = off)."""

    physical_channel: str
    rate_hz: float
    sensitivity_mv_per_g: float
    iepe_current_a: float = 0.002
    range_g: float = 50.0

    @classmethod
    def from_dict(cls, data: Any, source: str | Source = "<config>",
                  path: str | KeyPath = "accel") -> AccelConfig:
        r = _Reader(data, source, (path,) if isinstance(path, str) else path)
        current = r.number("iepe_current_a", 0.002)
        if current not in (0.0, 0.002):
            raise r.fail("iepe_current_a", current, "the NI 9234 gives 0.002 A or 0 (off)")
        return cls(_channel(r), r.number("rate_hz", positive=True),
                   r.number("sensitivity_mv_per_g", positive=True), current,
                   r.number("range_g", 50.0, positive=True))


@dataclass(frozen=True)
class DaqConfig:
    grpc_address: str | None
    force: ForceConfig | None = None
    lid: LidConfig | None = None
    accel: AccelConfig | None = None
    timeout_s: float = 10.0
    task_prefix: str = "sonorig"
    buffer_s: float | None = None  # None: DAQmx sizes the input buffers from the rate

    @classmethod
    def from_dict(cls, data: Any, source: str | Source = "<config>",
                  path: KeyPath = ()) -> DaqConfig:
        """Validate the DAQ section; ``source`` a name, or the `Source` of the document
        with ``path`` the section's key path in it (errors then name each key's line)."""
        r = _Reader(data, source, path)
        address = r.raw("grpc_address", None)
        if address is not None and (not isinstance(address, str) or ":" not in address):
            raise r.fail("grpc_address", address, "must be 'host:port' or null")
        sections: dict[str, Any] = {}
        for key, kind in (("force", ForceConfig), ("lid", LidConfig), ("accel", AccelConfig)):
            if r.has(key):
                sections[key] = kind.from_dict(r.data[key], source, (*r.path, key))
        if not sections:
            raise ConfigError(f"{r.where()}: the DAQ needs at least one of force, lid, accel")
        chans = [s.physical_channel for s in sections.values()]
        if len(set(chans)) != len(chans):
            raise r.fail("physical_channel", chans, "two sensors on one physical channel")
        buffer_s = r.number("buffer_s", None, positive=True) if r.has("buffer_s") else None
        return cls(address, **sections, timeout_s=r.number("timeout_s", 10.0, positive=True),
                   task_prefix=r.text("task_prefix", "sonorig"), buffer_s=buffer_s)

    def roles(self) -> dict[str, ForceConfig | LidConfig | AccelConfig]:
        """Configured sensors by role name, in a fixed order."""
        items = (("force", self.force), ("lid", self.lid), ("accel", self.accel))
        return {k: v for k, v in items if v is not None}
