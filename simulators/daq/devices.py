"""The simulated chassis: which modules sit where, what channels they offer, which rates.

Default layout (`DEFAULT_MODULES`), a cDAQ chassis "cDAQ1":
  cDAQ1Mod1  NI 9237  bridge (force probe on ai0)        rates 50 kS/s / n, n = 1..31
  cDAQ1Mod2  NI 9215  voltage (lid height sensor on ai0)  rates 80 MHz / d, <= 100 kS/s
  cDAQ1Mod3  NI 9234  IEPE (accelerometer on ai0)         rates 51.2 kS/s / n, n = 1..31
Each module has four channels ai0..ai3. Delta-sigma modules (9237, 9234) each run on
their own timebase; the 9215 is clocked by the chassis' 80 MHz timebase. A task may
only hold channels of one timebase (real DAQmx refuses other mixes as well).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from simulators.daq import ni
from simulators.daq.ni import NiFault


@dataclass(frozen=True)
class ModuleModel:
    """What a C-series module type can do."""

    product: str
    timebase: str  # modules of different timebases cannot share a task
    kinds: frozenset[str]  # channel kinds: "voltage", "bridge", "accel"
    n_channels: int
    base_rate: float  # S/s; delta-sigma: base / n, chassis: base / divisor
    max_divisor: int  # 0 = any integer divisor
    max_rate: float
    range_v: float  # input range, +/- volts (bridge: +/- mV/V)


MODELS: dict[str, ModuleModel] = {
    "NI 9237": ModuleModel("NI 9237", "dsa-50k", frozenset({"bridge"}), 4, 50_000.0, 31,
                           50_000.0, 25.0),
    "NI 9234": ModuleModel("NI 9234", "dsa-51.2k", frozenset({"accel", "voltage"}), 4,
                           51_200.0, 31, 51_200.0, 5.0),
    "NI 9215": ModuleModel("NI 9215", "chassis-80M", frozenset({"voltage"}), 4, 80e6, 0,
                           100_000.0, 10.0),
}

DEFAULT_MODULES: dict[str, str] = {
    "cDAQ1Mod1": "NI 9237",
    "cDAQ1Mod2": "NI 9215",
    "cDAQ1Mod3": "NI 9234",
}


def coerce_rate(model: ModuleModel, requested: float) -> float:
    """The rate the module really runs at: the slowest allowed rate >= requested.

    Below the slowest allowed rate the slowest is used; above the fastest is an error.
    """
    if not math.isfinite(requested) or requested <= 0:
        raise NiFault(ni.INVALID_ATTRIBUTE_VALUE, f"Requested sample rate {requested!r} "
                      "is not valid: it must be positive.")
    if requested > model.max_rate * (1 + 1e-12):
        raise NiFault(ni.INVALID_ATTRIBUTE_VALUE,
                      f"Requested sample rate {requested} S/s exceeds the maximum of the "
                      f"{model.product}, {model.max_rate} S/s.")
    divisor = max(1, math.floor(model.base_rate / requested * (1 + 1e-12)))
    if model.max_divisor:
        divisor = min(divisor, model.max_divisor)
    return model.base_rate / divisor


def default_buffer_size(rate: float, samps_per_chan: int = 0) -> int:
    """DAQmx's automatic input buffer per channel for continuous acquisition."""
    if rate <= 100:
        size = 1_000
    elif rate <= 10_000:
        size = 10_000
    elif rate <= 1_000_000:
        size = 100_000
    else:
        size = 1_000_000
    return max(size, int(samps_per_chan))


@dataclass(frozen=True)
class PhysicalChannel:
    name: str  # "cDAQ1Mod1/ai0"
    device: str
    model: ModuleModel


class Chassis:
    """Looks up physical channels by name; unknown names raise DAQmx error -200170."""

    def __init__(self, modules: Mapping[str, str] | None = None) -> None:
        modules = DEFAULT_MODULES if modules is None else modules
        unknown = sorted(set(modules.values()) - set(MODELS))
        if unknown:
            raise ValueError(f"unknown module types {unknown}; known: {sorted(MODELS)}")
        self.modules = {dev: MODELS[product] for dev, product in modules.items()}

    def physical_channels(self, spec: str) -> list[PhysicalChannel]:
        """Resolve "Dev/ai0", "Dev/ai0:2" or a comma list of those."""
        out = []
        for part in (p.strip() for p in spec.split(",")):
            dev, _, chan = part.partition("/")
            model = self.modules.get(dev)
            indices = _ai_indices(chan)
            if model is None or indices is None or any(i >= model.n_channels for i in indices):
                raise NiFault(ni.PHYSICAL_CHAN_DOES_NOT_EXIST,
                              f"Physical channel specified does not exist on this device.\n"
                              f"Physical Channel Name: {part}\n"
                              f"Devices: {', '.join(self.modules)}")
            out.extend(PhysicalChannel(f"{dev}/ai{i}", dev, model) for i in indices)
        return out


def _ai_indices(chan: str) -> list[int] | None:
    if not chan.startswith("ai"):
        return None
    first, _, last = chan[2:].partition(":")
    if not first.isdigit() or (last and not last.isdigit()):
        return None
    lo, hi = int(first), int(last or first)
    return list(range(lo, hi + 1)) if hi >= lo else None
