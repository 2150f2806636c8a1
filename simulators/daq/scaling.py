"""What DAQmx does between a channel's raw signal and the value a read returns.

Each builder validates a Create*Chan request's settings and returns the function that
maps the source's values (see `simulators.daq.source`) to the channel's units, writing
into `out` (a slice of the reply) so a large read makes no extra copies.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from simulators.daq import ni
from simulators.daq.ni import NiFault

Scale = Callable[[np.ndarray, np.ndarray], None]  # (raw, out)


def _bad(what: str, value: object) -> NiFault:
    return NiFault(ni.INVALID_ATTRIBUTE_VALUE, f"Invalid value for {what}: {value!r}.")


def voltage(units_raw: int, range_v: float) -> Scale:
    if units_raw not in (ni.UNITS_VOLTS, 0):
        raise _bad("voltage units", units_raw)
    return lambda v, out: np.clip(v, -range_v, range_v, out=out)


def accel(units_raw: int, sensitivity: float, sens_units_raw: int, excit_source_raw: int,
          excit_val: float, range_v: float) -> Scale:
    """Source values are in g; the sensor's output is assumed to match `sensitivity`."""
    if sens_units_raw not in (12509, 0):  # mV/g
        raise _bad("sensitivity units (only mV/g is simulated)", sens_units_raw)
    if not sensitivity > 0:
        raise _bad("accelerometer sensitivity", sensitivity)
    factor = {ni.UNITS_G: 1.0, 0: 1.0, ni.UNITS_M_PER_S2: ni.STANDARD_GRAVITY}.get(units_raw)
    if factor is None:
        raise _bad("acceleration units", units_raw)
    if excit_source_raw == ni.EXCIT_NONE or excit_val == 0.0:
        return lambda g, out: out.fill(0.0)  # an unpowered IEPE sensor puts out nothing
    if abs(excit_val - 0.002) > 1e-9:
        raise _bad("IEPE excitation current (the NI 9234 gives 2 mA or none)", excit_val)
    g_max = range_v / (sensitivity * 1e-3)  # the input saturates at +/- range volts
    def scale(g: np.ndarray, out: np.ndarray) -> None:
        np.clip(g, -g_max, g_max, out=out)
        if factor != 1.0:
            out *= factor

    return scale


def _ratio_factor(units_raw: int, what: str) -> float:
    """Multiplier from mV/V (the source's bridge unit) to the requested unit."""
    if units_raw in (ni.UNITS_MV_PER_V, 0):
        return 1.0
    if units_raw == ni.UNITS_V_PER_V:
        return 1e-3
    raise _bad(what, units_raw)


def bridge(units_raw: int, range_mv_per_v: float) -> Scale:
    f = _ratio_factor(units_raw, "bridge units")
    def scale(r: np.ndarray, out: np.ndarray) -> None:
        np.clip(r, -range_mv_per_v, range_mv_per_v, out=out)
        if f != 1.0:
            out *= f

    return scale


def force_two_point(units_raw: int, electrical_units_raw: int, e1: float, e2: float,
                    p1: float, p2: float, range_mv_per_v: float) -> Scale:
    """DAQmx's two-point linear scale: (e1 -> p1, e2 -> p2), electrical in mV/V or V/V."""
    if units_raw not in (ni.UNITS_NEWTONS, 0):
        raise _bad("force units (only newtons are simulated)", units_raw)
    if e1 == e2:
        raise _bad("two-point scale: the electrical values must differ", (e1, e2))
    f = _ratio_factor(electrical_units_raw, "electrical units")
    slope = (p2 - p1) / (e2 - e1)

    gain, offset = f * slope, p1 - e1 * slope  # one multiply-add after the clip

    def scale(r: np.ndarray, out: np.ndarray) -> None:
        np.clip(r, -range_mv_per_v, range_mv_per_v, out=out)
        out *= gain
        out += offset

    return scale
