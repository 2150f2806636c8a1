"""Recording policies per channel, and what "auto" means.

`Record` is the minimal stand-in for `rig.protocol.Record` (same fields, same meaning) so
that acquisition does not wait for the protocol module; the two are reconciled there.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

from rig.errors import ConfigError

Mode = Literal["off", "raw", "auto", "decimate", "stats", "snapshot"]
MODES = ("off", "raw", "auto", "decimate", "stats", "snapshot")

#: "auto" stores one force sample per this much travel of the stage
AUTO_TRAVEL_PER_SAMPLE_M = 1e-6
AUTO_MIN_RATE_HZ = 1.0


@dataclass(frozen=True)
class Record:
    mode: Mode
    rate_hz: float | None = None  # raw/decimate: stored rate (S/s)
    interval_s: float | None = None  # stats: one row per interval; snapshot: every interval_s
    length_s: float | None = None  # snapshot length


def auto_rate(velocity_m_s: float | None, hardware_rate_hz: float) -> float:
    """Stored rate for "auto": one sample per micrometre of travel, clamped to
    [1 S/s, hardware rate]; no motion (None or 0) stores 1 S/s."""
    v = abs(velocity_m_s or 0.0)
    return min(max(v / AUTO_TRAVEL_PER_SAMPLE_M, AUTO_MIN_RATE_HZ), hardware_rate_hz)


def auto_record(velocity_m_s: float | None, rate_hz: float) -> Record:
    """The concrete policy "auto" stands for at `velocity_m_s` and hardware rate `rate_hz`:
    raw when the hardware rate is not above the auto rate, decimated otherwise."""
    r = auto_rate(velocity_m_s, rate_hz)
    if r >= rate_hz:
        return Record("raw")
    return Record("decimate", rate_hz=r)


def check_policy(name: str, rec: Any) -> None:
    """Raise ConfigError when a policy lacks what its mode needs."""
    mode = getattr(rec, "mode", None)
    if mode not in MODES:
        raise ConfigError(f"record {name}: mode {mode!r} is not one of {', '.join(MODES)}")
    if mode == "decimate" and not (rec.rate_hz and rec.rate_hz > 0):
        raise ConfigError(f"record {name}: decimate needs a rate > 0")
    if mode == "raw" and rec.rate_hz is not None and rec.rate_hz <= 0:
        raise ConfigError(f"record {name}: raw rate must be > 0")
    if mode == "stats" and not (rec.interval_s and rec.interval_s > 0):
        raise ConfigError(f"record {name}: stats needs an interval > 0")
    if mode == "snapshot" and not (rec.interval_s and rec.length_s
                                   and 0 < rec.length_s <= rec.interval_s):
        raise ConfigError(f"record {name}: snapshot needs 0 < length <= interval")


def needed_roles(policies: Mapping[str, Any]) -> set[str]:
    """The sensors that must be acquired for these policies (every channel not "off")."""
    return {name for name, rec in policies.items() if getattr(rec, "mode", "off") != "off"}
