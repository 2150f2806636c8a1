"""Settings of the piezo drive generator, validated once, when the rig config is read."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from rig.errors import ConfigError
from rig.units import to_si
from rig.yamlsource import KeyPath, Source, format_path


def _problem(source: str | Source, path: KeyPath, key: str | None, value: Any,
             why: str) -> ConfigError:
    """``name: generator key = value: why``, or with a `Source` the key's own line:
    ``lab.yaml:7 generator.frequency: why (got value)``."""
    if isinstance(source, Source):
        return source.error(path if key is None else (*path, key),
                            why if value is ... else f"{why} (got {value!r})")
    if key is None:
        return ConfigError(f"{source}: {why}")
    return ConfigError(f"{source}: generator {key} = {value!r}: {why}")

ANTIPHASE_METHODS = ("phase", "polarity")
#: The keys whose value is written with its unit in a rig config ("400 Hz", "-5 V"); the
#: others are counts, words, or name their unit (max_drive_vpp: peak-to-peak volts).
UNITS = {"timeout": "s", "frequency": "Hz", "output_load": "ohm",
         "voltage_limit_low": "V", "voltage_limit_high": "V"}


@dataclass(frozen=True)
class GeneratorConfig:
    """How the 33522B is reached and how it may drive the piezos (SI units).

    Volts are those at ``output_load`` (the generator's displayed values). The voltage
    limits are programmed into VOLT:LIM so that no command, ours or a typo at the front
    panel, can over-drive the piezos.
    """

    resource: str
    timeout: float = 2.0  # s
    frequency: float = 400.0  # Hz
    channels: tuple[int, ...] = (1, 2)
    antiphase: str = "phase"
    output_load: float = math.inf  # ohm; the piezo amplifier input is high impedance
    voltage_limit_low: float = -5.0  # V
    voltage_limit_high: float = 5.0  # V
    max_drive_vpp: float = 10.0  # V peak-to-peak
    amplitude_vpp: float = 0.1  # V peak-to-peak after configure(), before any set_drive

    def __post_init__(self) -> None:
        # Same normalisation as from_dict: a list of channels, "INF", ints as floats.
        for f in fields(self):
            object.__setattr__(self, f.name, _convert(f.name, getattr(self, f.name), "<config>"))
        self.validate("<config>")

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str | Source = "<config>",
                  path: KeyPath = ()) -> GeneratorConfig:
        """Build from a YAML mapping; ConfigError names ``source``, the key and the value.
        The keys of `UNITS` carry their unit ("400 Hz", "-5 V"; a bare number but 0 is
        refused); the direct constructor takes SI numbers.
        With the document's `Source` and the section's key ``path`` in it, each error
        names the offending key's own line."""
        if not isinstance(data, Mapping):
            raise _problem(source, path, None, ...,
                           f"the generator section must be a mapping, not {data!r}")
        known = {f.name for f in fields(cls)}
        for key in data:
            if key not in known:
                msg = f"unknown generator key {key!r}; known keys: {', '.join(sorted(known))}"
                raise (source.error((*path, key), msg) if isinstance(source, Source)
                       else ConfigError(f"{source}: {msg}"))
        if "resource" not in data:
            raise _problem(source, path, None, ..., "generator key 'resource' is missing "
                           "(e.g. 'TCPIP::192.168.1.20::5025::SOCKET')")
        values: dict[str, Any] = {}
        for key, value in data.items():
            values[key] = _convert(key, _quantity(key, value, source, path), source, path)
        config = object.__new__(cls)
        for f in fields(cls):
            object.__setattr__(config, f.name, values.get(f.name, f.default))
        config.validate(source, path)
        return config

    def validate(self, source: str | Source, path: KeyPath = ()) -> None:
        def bad(key: str, why: str) -> ConfigError:
            return _problem(source, path, key, getattr(self, key), why)

        if not isinstance(self.resource, str) or "::" not in self.resource:
            raise bad("resource", "expected a VISA resource like "
                      "'TCPIP::<host>::5025::SOCKET'")
        if not (0 < self.timeout <= 60):
            raise bad("timeout", "must be in (0, 60] s")
        if not (1e-6 <= self.frequency <= 30e6):
            raise bad("frequency", "a square wave of the 33522B is 1 uHz .. 30 MHz")
        if not self.channels or any(c not in (1, 2) for c in self.channels) or (
            len(set(self.channels)) != len(self.channels)
        ):
            raise bad("channels", "channels are 1 and/or 2, each once")
        if self.antiphase not in ANTIPHASE_METHODS:
            raise bad("antiphase", f"one of {', '.join(ANTIPHASE_METHODS)}")
        if not (math.isinf(self.output_load) or 1 <= self.output_load <= 10e3):
            raise bad("output_load", "1 .. 10000 ohm or INF")
        vmax = _vmax(self.output_load)
        if not (-vmax <= self.voltage_limit_low < self.voltage_limit_high <= vmax):
            raise bad("voltage_limit_high",
                      f"limits need -{vmax:g} V <= low < high <= {vmax:g} V at this load "
                      f"(low is {self.voltage_limit_low!r})")
        room = 2 * min(self.voltage_limit_high, -self.voltage_limit_low)
        if not (0 < self.max_drive_vpp <= room):
            raise bad("max_drive_vpp", f"must be in (0, {room:g}] Vpp so that a zero-offset "
                      "square wave stays inside the voltage limits")
        if not (0 < self.amplitude_vpp <= self.max_drive_vpp):
            raise bad("amplitude_vpp", "must be in (0, max_drive_vpp]")


def _vmax(load: float) -> float:
    """Largest |level| in V the 33522B reaches at ``load`` (5 V into 50 ohm)."""
    return 10.0 if math.isinf(load) else 10.0 * load / (load + 50.0)


def _quantity(key: str, value: Any, source: str | Source, path: KeyPath) -> Any:
    """A rig config's value of a key of `UNITS` in SI ("2 s", "400 Hz", "50 ohm"); a
    number without its unit is refused (but 0, the same in every unit); an infinite load
    ("INF", ``.inf``) and every other key go to `_convert` as written."""
    infinite = value == math.inf or (isinstance(value, str) and
                                     value.strip().upper() in ("INF", "INFINITY"))
    if key not in UNITS or isinstance(value, bool) or value is None or (
            key == "output_load" and infinite):
        return value
    where = (source.where((*path, key)) if isinstance(source, Source)
             else f"{source}: {format_path((*path, key)) if path else 'generator ' + key}")
    return to_si(value, UNITS[key], where=where,
                 likely=("s", "ms") if key == "timeout" else None)


def _convert(key: str, value: Any, source: str | Source, path: KeyPath = ()) -> Any:
    def bad(why: str) -> ConfigError:
        return _problem(source, path, key, value, why)

    if key in ("resource", "antiphase"):
        if not isinstance(value, str):
            raise bad("expected a string")
        return value
    if key == "channels":
        if isinstance(value, int) and not isinstance(value, bool):
            value = [value]
        if not isinstance(value, list | tuple) or not all(
            isinstance(c, int) and not isinstance(c, bool) for c in value
        ):
            raise bad("expected a list of channel numbers, e.g. [1, 2]")
        return tuple(value)
    if key == "output_load" and value == math.inf:
        return math.inf
    if key == "output_load" and isinstance(value, str):
        if value.strip().upper() in ("INF", "INFINITY"):
            return math.inf
        raise bad("expected ohms or 'INF'")
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(
        value
    ):
        raise bad("expected a finite number")
    return float(value)
