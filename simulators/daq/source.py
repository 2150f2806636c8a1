"""Where the simulated DAQ's samples come from.

The server asks a `SampleSource` for the samples of one physical channel, and only for
samples a client reads. What a source returns, per channel kind:
  "voltage"  volts at the module's terminals (NI 9215, NI 9234 in voltage mode)
  "bridge"   the bridge's output ratio in mV/V (NI 9237), before any DAQmx scale
  "accel"    the acceleration the sensor feels, in g (NI 9234 with IEPE excitation)
The server then applies what DAQmx would: clipping to the module's range, the force
bridge two-point linear scale (mV/V -> N), V/V or mV/V for a plain bridge, g or m/s^2
for an accelerometer. Sample index 0 is the first sample after StartTask; time of
sample i is i / rate.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol

import numpy as np

KINDS = ("voltage", "bridge", "accel")


class SampleSource(Protocol):
    """Stateless, vectorised: sample indices -> values of one physical channel."""

    def samples(self, physical_channel: str, kind: str, first_index: int, count: int,
                rate: float) -> np.ndarray:
        """`count` float64 samples of `physical_channel` from `first_index`, units by kind."""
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
                rate: float) -> np.ndarray:
        sig = self.per_channel.get(physical_channel) or self.per_kind[kind]
        if sig.amplitude == 0.0:
            return np.full(count, sig.offset)
        # Phase from the integer index keeps long runs exact (no accumulated t error).
        cycles = (np.arange(first_index, first_index + count, dtype=np.float64)
                  * (sig.frequency / rate)) % 1.0
        out = np.sin(2.0 * np.pi * cycles)
        out *= sig.amplitude
        out += sig.offset
        return out
