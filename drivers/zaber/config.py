"""The translation stage's configuration, checked once when it is read."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from rig.errors import ConfigError
from rig.yamlsource import KeyPath, Source

_DIRECT = "<StageConfig>"


@dataclass(frozen=True)
class StageConfig:
    """Where the stage is and what it may do; SI units."""

    port: str  # any pyserial URL: /dev/ttyUSB0, /dev/pts/3, socket://127.0.0.1:55551
    baud: int = 115200
    device: int = 1
    axis: int = 1
    microstep_m: float = 0.047625e-6
    travel_min_m: float = 0.0
    travel_max_m: float = 0.1
    max_velocity_m_s: float = 5e-3
    accel_m_s2: float | None = None  # None: keep the device's own setting
    # speed of home and move_to (maxspeed); None: the device's own, restored after move_by
    positioning_velocity_m_s: float | None = None
    reply_timeout_s: float = 0.5

    def __post_init__(self) -> None:
        _check(self, lambda key, message: ConfigError(f"{_DIRECT}: {message}"))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str | Source = "<config>",
                  path: KeyPath = ()) -> StageConfig:
        """Build from a mapping (e.g. parsed YAML); errors name ``source``, key and value.
        With the document's `Source` and the section's key ``path`` in it, each error
        names the offending key's own line (``lab.yaml:9 stage.baud: ...``)."""
        def at(key: str | None, message: str) -> ConfigError:
            if isinstance(source, Source):
                return source.error(path if key is None else (*path, key), message)
            return ConfigError(f"{source}: {message}")

        if not isinstance(data, Mapping):
            raise at(None, f"the stage section must be a mapping, got {data!r}")
        fields = {f.name: f for f in dataclasses.fields(cls)}
        for key, value in data.items():
            if key not in fields:
                raise at(key, f"unknown stage key {key!r} (value {value!r}); "
                              f"known keys: {', '.join(fields)}")
        if "port" not in data:
            raise at(None, "stage key 'port' is missing (a pyserial URL)")
        kwargs: dict[str, Any] = {}
        for key, value in data.items():
            kwargs[key] = _coerce(at, key, value, fields[key].type)
        config = object.__new__(cls)
        for f in dataclasses.fields(cls):
            object.__setattr__(config, f.name, kwargs.get(f.name, f.default))
        _check(config, at)
        return config


def _coerce(at: Any, key: str, value: Any, type_name: Any) -> Any:
    kind = str(type_name)
    bad = at(key, f"stage key {key!r} has a bad value {value!r} (expected {kind})")
    if kind == "str":
        if not isinstance(value, str) or not value:
            raise bad
        return value
    if isinstance(value, bool):
        raise bad
    if kind == "int":
        if not isinstance(value, int):
            raise bad
        return value
    if value is None and "None" in kind:
        return None
    if not isinstance(value, int | float) or not math.isfinite(value):
        raise bad
    return float(value)


def _check(c: StageConfig, at: Any) -> None:
    """Raise ``at(key, message)`` for the first bad value."""
    def fail(key: str, why: str) -> ConfigError:
        return at(key, f"stage key {key!r} = {getattr(c, key)!r}: {why}")

    if not isinstance(c.port, str) or not c.port:
        raise fail("port", "must be a pyserial URL or device path")
    if c.baud <= 0:
        raise fail("baud", "must be positive")
    if not 1 <= c.device <= 99:
        raise fail("device", "device numbers run 1..99")
    if not 0 <= c.axis <= 9:
        raise fail("axis", "axis numbers run 0..9")
    for key in ("microstep_m", "max_velocity_m_s", "reply_timeout_s"):
        if not getattr(c, key) > 0:
            raise fail(key, "must be positive")
    if c.accel_m_s2 is not None and not c.accel_m_s2 > 0:
        raise fail("accel_m_s2", "must be positive (or omitted to keep the device's)")
    v = c.positioning_velocity_m_s
    if v is not None and not 0 < v <= 0.1:
        raise fail("positioning_velocity_m_s", "must be in (0, 0.1] m/s (or omitted)")
    if not c.travel_min_m < c.travel_max_m:
        raise fail("travel_max_m", f"must exceed travel_min_m = {c.travel_min_m!r}")
