"""Recording policies per channel, and what "auto" means.

`Record` is the vocabulary's (`rig.vocabulary.values`): the same type the protocol
writes and the engine passes on; ``auto_rate`` and what "auto" stands for are said
there once.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from rig.errors import ConfigError
from rig.vocabulary.values import Record, RecordMode, auto_rate, resolve_auto

Mode = RecordMode
MODES = ("off", "raw", "auto", "decimate", "stats", "snapshot")

__all__ = ["MODES", "Mode", "Record", "auto_rate", "auto_record", "check_policy",
           "needed_roles"]


def auto_record(velocity_m_s: float | None, rate_hz: float) -> Record:
    """The concrete policy "auto" stands for at `velocity_m_s` and hardware rate `rate_hz`:
    raw when the hardware rate is not above the auto rate, decimated otherwise."""
    return resolve_auto(Record("auto"), velocity_m_s, rate_hz)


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
