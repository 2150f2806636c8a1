"""Quantities as people write them ("4 h", "33 um/s", "13 mm", "60 %", "0.2 g"), in SI.

Everything inside the code is SI; units live only at the edges (YAML, CLI, plots).
"""

from __future__ import annotations

import math
import re
from functools import lru_cache

import pint

from rig.errors import ConfigError

_BARE_G = re.compile(r"(?<![A-Za-z_])g(?![A-Za-z_0-9])")


@lru_cache(maxsize=1)
def registry() -> pint.UnitRegistry:
    reg = pint.UnitRegistry()
    # Peak-to-peak volts are volts to the arithmetic; the name is the generator's.
    reg.define("volt_peak_to_peak = volt = Vpp")
    return reg


def to_si(value: object, unit: str, *, where: str = "value") -> float:
    """``value`` (a number already in ``unit``, or a string with its own unit) in ``unit``.

    ``unit`` is the SI unit expected, e.g. "m/s", "s", "m", "V", "Hz", "m/s**2", "" for a
    pure number (so "60 %" is 0.6). A bare "g" means standard gravity where an
    acceleration is expected (in the lab "0.2 g" is never 0.2 gram).
    """
    reg = registry()
    target = reg.Unit(unit) if unit else reg.dimensionless
    if isinstance(value, bool) or value is None:
        raise ConfigError(f"{where}: expected a quantity in {unit or 'no unit'}, got {value!r}")
    if isinstance(value, int | float):
        number = float(value)
    elif isinstance(value, str):
        text = value.strip()
        if target.dimensionality == reg.Unit("m/s**2").dimensionality:
            text = _BARE_G.sub("g_n", text)
        try:
            q = reg.Quantity(text)
        except (pint.errors.UndefinedUnitError, pint.errors.DefinitionSyntaxError,
                ValueError, TypeError, AttributeError, AssertionError) as exc:
            raise ConfigError(f"{where}: cannot read {value!r} as a quantity ({exc})") from None
        if not isinstance(q, pint.Quantity):  # a bare number in a string
            q = reg.Quantity(float(q), target)
        if q.dimensionless and not target.dimensionless and q.units == reg.dimensionless:
            q = reg.Quantity(q.magnitude, target)  # "400" where Hz is expected: take as Hz
        try:
            number = float(q.to(target).magnitude)
        except pint.errors.DimensionalityError:
            raise ConfigError(f"{where}: {value!r} is not in units of {unit or 'a pure number'}"
                              f" (e.g. {_example(unit)!r})") from None
    else:
        raise ConfigError(f"{where}: expected a quantity in {unit or 'no unit'}, got {value!r}")
    if not math.isfinite(number):
        raise ConfigError(f"{where}: {value!r} is not a finite number")
    return number


def _example(unit: str) -> str:
    return {"m/s": "33 um/s", "s": "4 h", "m": "13 mm", "Hz": "400 Hz", "V": "5 V",
            "m/s**2": "0.2 g", "N": "0.5 N", "": "60 %"}.get(unit, f"1 {unit}")
