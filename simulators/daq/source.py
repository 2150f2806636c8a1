"""Where the simulated DAQ's samples come from.

The server asks a `SampleSource` for the samples of one physical channel, and only for
samples a client reads. What a source returns, per channel kind:
  "voltage"  volts at the module's terminals (NI 9215, NI 9234 in voltage mode)
  "bridge"   the bridge's output ratio in mV/V (NI 9237), before any DAQmx scale
  "accel"    the acceleration the sensor feels, in g (NI 9234 with IEPE excitation)
The server then applies what DAQmx would: clipping to the module's range, the force
bridge two-point linear scale (mV/V -> N), V/V or mV/V for a plain bridge, g or m/s^2
for an accelerometer. Sample index 0 is the first sample after StartTask, taken at
`start_s` on the rig's clock (each StartTask of a task starts its count again); time of
sample i is start_s + i / rate.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from fractions import Fraction
from typing import Protocol

import numpy as np

KINDS = ("voltage", "bridge", "accel")


class SampleSource(Protocol):
    """Stateless, vectorised: sample indices -> values of one physical channel."""

    def samples(self, physical_channel: str, kind: str, first_index: int, count: int,
                rate: float, start_s: float) -> np.ndarray:
        """`count` float64 samples of `physical_channel` from `first_index` of a task
        started at clock time `start_s`, units by kind."""
        ...


@dataclass(frozen=True)
class Sine:
    """offset + amplitude * sin(2 pi frequency t), in the kind's unit."""

    offset: float = 0.0
    amplitude: float = 0.0
    frequency: float = 0.0  # Hz


DEFAULT_SIGNALS: dict[str, Sine] = {
    "voltage": Sine(2.0, 0.5, 1.0),  # V: a lid sensor breathing slowly
    "bridge": Sine(0.5, 0.1, 2.0),  # mV/V
    "accel": Sine(0.0, 3.0, 60.0),  # g: 60 Hz vibration, rms 3/sqrt(2) g
}


class DefaultSource:
    """Deterministic sines per kind, or per physical channel where one is given."""

    def __init__(self, per_channel: Mapping[str, Sine] | None = None,
                 per_kind: Mapping[str, Sine] | None = None) -> None:
        self.per_channel = dict(per_channel or {})
        self.per_kind = {**DEFAULT_SIGNALS, **(per_kind or {})}

    def samples(self, physical_channel: str, kind: str, first_index: int, count: int,
                rate: float, start_s: float = 0.0) -> np.ndarray:
        # Phase counted from the task's start: every start reads the same sine.
        sig = self.per_channel.get(physical_channel) or self.per_kind[kind]
        if sig.amplitude == 0.0:
            return np.full(count, sig.offset)
        out = sine(first_index, count, sig.frequency / rate)
        out *= sig.amplitude
        out += sig.offset
        return out


_ROW = 1024  # samples per row of the angle-addition table


def sine(first_index: int, count: int, cycles_per_sample: float) -> np.ndarray:
    """sin(2 pi r i) for i = first_index .. first_index + count - 1, r = cycles_per_sample.

    By angle addition, sin(a + b) = sin a cos b + cos a sin b, over rows of 1024 samples:
    2 * rows + 2 * 1024 sines instead of `count`, about 6x faster than np.sin for large
    blocks. Phases are reduced modulo one cycle exactly enough (to ~1e-15 cycles) that
    hours-long runs at any index keep full accuracy.
    """
    rows = -(-count // _ROW)
    r = float(cycles_per_sample)
    start = float(Fraction(r) * first_index % 1)  # exact: the index may be ~1e10
    within = 2.0 * np.pi * _cycles(r, np.arange(_ROW))
    row_phase = 2.0 * np.pi * ((start + _cycles(r * _ROW, np.arange(rows))) % 1.0)
    out = np.multiply.outer(np.sin(row_phase), np.cos(within))
    out += np.multiply.outer(np.cos(row_phase), np.sin(within))
    return out.ravel()[:count]


def _cycles(r: float, k: np.ndarray) -> np.ndarray:
    """(r * k) mod 1 for integers k < 2**29, without the rounding of a plain product."""
    hi = float(np.float32(r))  # 24-bit mantissa: hi * k is exact
    lo = r - hi
    return ((hi * k) % 1.0 + lo * k) % 1.0
