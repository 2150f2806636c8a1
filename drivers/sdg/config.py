"""Settings of a Siglent SDG generator as the piezo drive, validated when the rig
config is read (the rig config's ``generator: {model: siglent-sdg, ...}``)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from rig.errors import ConfigError
from rig.units import to_si
from rig.yamlsource import KeyPath, Source, format_path

ANTIPHASE_METHODS = ("phase", "polarity")
#: The SDG's output impedance and the numeric loads it accepts (OUTP LOAD).
SOURCE_IMPEDANCE = 50.0  # ohm
LOAD_MIN, LOAD_MAX = 50.0, 100_000.0  # ohm
#: A square wave of the SDG1000X / SDG2000X (the SDG2042X's 25 MHz is the lowest top).
FREQUENCY_MIN, FREQUENCY_MAX = 1e-6, 25e6  # Hz
LEVEL_MAX_OPEN = 10.0  # V: +-10 V into a high impedance, 20 Vpp
#: The keys whose value is written with its unit in a rig config ("400 Hz", "50 ohm");
#: the others are counts, words, or name their unit (max_drive_vpp: peak-to-peak volts).
UNITS = {"timeout": "s", "frequency": "Hz", "output_load": "ohm"}


def level_max(load: float) -> float:
    """Largest |level| in V the SDG reaches at ``load`` (10 V open, 5 V into 50 ohm)."""
    return LEVEL_MAX_OPEN if math.isinf(load) else LEVEL_MAX_OPEN * load / (
        load + SOURCE_IMPEDANCE)


@dataclass(frozen=True)
class SdgConfig:
    """How the SDG is reached and how it may drive the piezos (SI units).

    Volts are those at ``output_load`` (the generator's displayed values). The SDG has
    no voltage limit of its own that it is known to enforce, so ``max_drive_vpp`` is
    checked by the driver before anything is sent, and every setting is read back.
    """

    resource: str  # VISA: 'TCPIP::<ip>::5025::SOCKET' (raw socket) or 'TCPIP::<ip>::INSTR'
    timeout: float = 2.0  # s, every reply
    frequency: float = 400.0  # Hz
    channels: tuple[int, ...] = (1, 2)
    antiphase: str = "phase"  # channel 2 at PHSE 180 (phase-locked), or PLRT INVT
    output_load: float = math.inf  # ohm; the piezo amplifier input is high impedance
    max_drive_vpp: float = 10.0  # V peak-to-peak
    amplitude_vpp: float = 0.1  # V peak-to-peak after configure(), before any set_drive

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, _convert(f.name, getattr(self, f.name),
                                                      "<config>", ()))
        self.validate("<config>")

    @classmethod
    def from_dict(cls, data: Any, source: str | Source = "<config>",
                  path: KeyPath = ()) -> SdgConfig:
        """Build from a YAML mapping (the keys of `UNITS` with their unit, "400 Hz":
        a bare number but 0 is refused); every ConfigError names the key (with the
        document's `Source`, the key's own line) and the value."""
        if not isinstance(data, Mapping):
            raise _problem(source, path, None, f"the generator section must be a mapping, "
                                               f"not {data!r}")
        known = [f.name for f in fields(cls)]
        for key in data:
            if key not in known:
                raise _problem(source, path, key, f"unknown key of a siglent-sdg generator "
                                                  f"{key!r}; known keys: {', '.join(known)}")
        if "resource" not in data:
            raise _problem(source, path, None, "generator key 'resource' is missing (e.g. "
                                               "'TCPIP::192.168.1.21::5025::SOCKET')")
        config = object.__new__(cls)
        for f in fields(cls):
            value = _quantity(f.name, data[f.name], source, path) if f.name in data \
                else f.default
            object.__setattr__(config, f.name, _convert(f.name, value, source, path))
        config.validate(source, path)
        return config

    def validate(self, source: str | Source, path: KeyPath = ()) -> None:
        def bad(key: str, why: str) -> ConfigError:
            return _problem(source, path, key, f"{why} (got {getattr(self, key)!r})")

        if "::" not in self.resource:
            raise bad("resource", "expected a VISA resource like "
                                  "'TCPIP::<host>::5025::SOCKET'")
        if not 0 < self.timeout <= 60:
            raise bad("timeout", "must be in (0, 60] s")
        if not FREQUENCY_MIN <= self.frequency <= FREQUENCY_MAX:
            raise bad("frequency", "a square wave of the SDG is 1 uHz .. 25 MHz")
        if not self.channels or any(c not in (1, 2) for c in self.channels) or len(
                set(self.channels)) != len(self.channels):
            raise bad("channels", "channels are 1 and/or 2, each once")
        if self.antiphase not in ANTIPHASE_METHODS:
            raise bad("antiphase", f"one of {', '.join(ANTIPHASE_METHODS)}")
        if not (math.isinf(self.output_load) or LOAD_MIN <= self.output_load <= LOAD_MAX):
            raise bad("output_load", f"{LOAD_MIN:g} .. {LOAD_MAX:g} ohm or INF (high "
                                     "impedance, the SDG's HZ)")
        if not math.isinf(self.output_load) and self.output_load != int(self.output_load):
            raise bad("output_load", "the SDG takes whole ohms")
        room = 2 * level_max(self.output_load)
        if not 0 < self.max_drive_vpp <= room:
            raise bad("max_drive_vpp", f"must be in (0, {room:g}] Vpp, what the SDG gives "
                                       "at this load")
        if not 0 < self.amplitude_vpp <= self.max_drive_vpp:
            raise bad("amplitude_vpp", "must be in (0, max_drive_vpp]")


def _problem(source: str | Source, path: KeyPath, key: str | None, why: str) -> ConfigError:
    if isinstance(source, Source):
        return source.error(path if key is None else (*path, key), why)
    return ConfigError(f"{source}: {why}" if key is None else
                       f"{source}: generator {key}: {why}")


def _quantity(key: str, value: Any, source: str | Source, path: KeyPath) -> Any:
    """A rig config's value of a key of `UNITS` in SI ("2 s", "400 Hz", "50 ohm"); a
    number without its unit is refused (but 0, the same in every unit); a high impedance
    ("INF", "HZ", ``.inf``) and every other key go to `_convert` as written."""
    infinite = value == math.inf or (isinstance(value, str) and
                                     value.strip().upper() in ("INF", "INFINITY", "HZ"))
    if key not in UNITS or isinstance(value, bool) or value is None or (
            key == "output_load" and infinite):
        return value
    where = (source.where((*path, key)) if isinstance(source, Source)
             else f"{source}: {format_path((*path, key)) if path else 'generator ' + key}")
    return to_si(value, UNITS[key], where=where,
                 likely=("s", "ms") if key == "timeout" else None)


def _convert(key: str, value: Any, source: str | Source, path: KeyPath) -> Any:
    def bad(why: str) -> ConfigError:
        return _problem(source, path, key, f"{why} (got {value!r})")

    if key in ("resource", "antiphase"):
        if not isinstance(value, str):
            raise bad("expected a string")
        return value
    if key == "channels":
        if isinstance(value, int) and not isinstance(value, bool):
            value = [value]
        if not isinstance(value, list | tuple) or not all(
                isinstance(c, int) and not isinstance(c, bool) for c in value):
            raise bad("expected a list of channel numbers, e.g. [1, 2]")
        return tuple(value)
    if key == "output_load" and isinstance(value, str):
        if value.strip().upper() in ("INF", "INFINITY", "HZ"):
            return math.inf
        raise bad("expected ohms, or 'INF' for a high impedance")
    if isinstance(value, bool) or not isinstance(value, int | float) or (
            math.isnan(value) or (math.isinf(value) and key != "output_load")):
        raise bad("expected a finite number")
    return float(value)
