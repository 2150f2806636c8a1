"""Quantities as people write them ("4 h", "33 um/s", "13 mm", "60 %", "0.2 g"), in SI.

Everything inside the code is SI; units live only at the edges (YAML, CLI, plots).

A quantity is a number and a unit, nothing else: "1e-5 m/s", "-30 s", "kg/m**3" as a
unit. The text is read by a small grammar of its own (a signed decimal number, then unit
names joined by ``*``, ``/``, ``·`` or spaces, each with an optional small integer power
``**2`` or ``^-1``), and pint only looks up the names and converts. pint's own parser
evaluates arithmetic ("9**9**9 m" never finishes), so no text reaches it whole.

A number without a unit where a dimensional quantity is expected (``duration: 4``) is an
error naming where it is and the forms meant (``"4 h" or "4 s"``): read in SI, it would
be a valid and wrong protocol. 0 is accepted bare (the same in every unit), and where a
pure number is expected (a fraction: ``0.1`` or ``10 %``) a bare number is that number.
"""

from __future__ import annotations

import contextlib
import contextvars
import math
import re
from collections.abc import Iterator
from functools import lru_cache

import pint

from rig.errors import ConfigError

MAX_QUANTITY_CHARS = 64  # "0.000033 m/s" is 12; nothing longer than a line of a table
_NUMBER = re.compile(r"\s*([-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?)\s*")
_NAME = re.compile(r"%|[A-Za-z_µμΩ]+")  # um, µm, g_n, Vpp, ohm, Ω; or %
_POWER = re.compile(r"\s*(?:\*\*|\^)\s*([-+]?\d)")  # one digit: m**2, s^-1
_OPERATOR = re.compile(r"\s*([*/·])\s*|\s+")


@lru_cache(maxsize=1)
def registry() -> pint.UnitRegistry:
    reg = pint.UnitRegistry()
    # Peak-to-peak volts are volts to the arithmetic; the name is the generator's.
    reg.define("volt_peak_to_peak = volt = Vpp")
    return reg


def parse_quantity(text: str) -> tuple[float, tuple[tuple[str, int], ...]]:
    """``"33 um/s"`` -> ``(33.0, (("um", 1), ("s", -1)))``; ValueError when ``text`` is
    not a number followed by an optional unit."""
    if len(text) > MAX_QUANTITY_CHARS:
        raise ValueError(f"longer than the {MAX_QUANTITY_CHARS} characters a quantity may be")
    m = _NUMBER.match(text)
    if m is None:
        raise ValueError("expected a number, then a unit (e.g. '33 um/s')")
    return float(m.group(1)), parse_unit(text[m.end():])


def parse_unit(text: str) -> tuple[tuple[str, int], ...]:
    """``"kg/m**3"`` -> ``(("kg", 1), ("m", -3))``; ``""`` -> ``()`` (no unit)."""
    if len(text) > MAX_QUANTITY_CHARS:
        raise ValueError(f"longer than the {MAX_QUANTITY_CHARS} characters a unit may be")
    text = text.strip()
    terms: list[tuple[str, int]] = []
    pos, sign = 0, 1
    if text.startswith("/"):  # "1/s"
        pos, sign = len(text) - len(text[1:].lstrip()), -1
    while pos < len(text):
        name = _NAME.match(text, pos)
        if name is None:
            raise ValueError(f"unexpected {text[pos:pos + 10]!r}: a quantity is a number and "
                             "a unit, names joined by '*', '/' or spaces with powers like "
                             "'**2', without arithmetic")
        pos = name.end()
        power = _POWER.match(text, pos)
        exponent = 1
        if power is not None:
            exponent, pos = int(power.group(1)), power.end()
        terms.append((name.group(), sign * exponent))
        if pos == len(text):
            break
        op = _OPERATOR.match(text, pos)
        if op is None or op.end() == len(text):
            raise ValueError(f"unexpected {text[pos:pos + 10]!r} in the unit")
        sign = -1 if op.group(1) == "/" else 1
        pos = op.end()
    return tuple(terms)


@lru_cache(maxsize=512)
def _unit(terms: tuple[tuple[str, int], ...]) -> pint.Unit:
    reg = registry()
    unit = reg.dimensionless
    for name, exponent in terms:
        unit = unit * reg.Unit(name) ** exponent  # a bare name: nothing to evaluate
    return unit


@lru_cache(maxsize=64)
def _target(unit: str) -> pint.Unit:
    return _unit(parse_unit(unit))


def to_si(value: object, unit: str, *, where: str = "value",
          likely: tuple[str, ...] | None = None) -> float:
    """``value`` (a number already in ``unit``, or a string with its own unit) in ``unit``.

    ``unit`` is the SI unit expected, e.g. "m/s", "s", "m", "V", "Hz", "m/s**2", "" for a
    pure number (so "60 %" is 0.6). A bare "g" means standard gravity where an
    acceleration is expected (in the lab "0.2 g" is never 0.2 gram).

    A number without a unit (``4``, ``"4"``) is a ConfigError naming ``where`` and the
    likely forms (``"4 h" or "4 s"``, or those of ``likely``: ``("s", "ms")`` for a
    time-out) wherever ``unit`` has a dimension, except 0; where a pure number is
    expected it is the number itself.
    """
    target = _target(unit)
    if isinstance(value, bool) or value is None:
        raise ConfigError(f"{where}: expected a quantity in {unit or 'no unit'}, got {value!r}")
    if isinstance(value, int | float):
        number = _unitless(float(value), value, unit, target, where, likely)
    elif isinstance(value, str):
        number = _from_text(value, unit, target, where, likely)
    else:
        raise ConfigError(f"{where}: expected a quantity in {unit or 'no unit'}, got "
                          f"{_shown(value)}")
    if not math.isfinite(number):
        raise ConfigError(f"{where}: {_shown(value)} is not a finite number")
    return number


_BARE_IN_SI = contextvars.ContextVar("bare_numbers_in_si", default=False)


@contextlib.contextmanager
def bare_numbers_in_si() -> Iterator[None]:
    """Within: a bare number where a dimensional quantity is expected is read in SI, as
    before units were required. Only for a protocol a run already started with (its
    copy in the run file), so that resuming it measures what it measured; never for a
    new protocol."""
    token = _BARE_IN_SI.set(True)
    try:
        yield
    finally:
        _BARE_IN_SI.reset(token)


def _unitless(number: float, written: object, unit: str, target: pint.Unit,
              where: str, likely: tuple[str, ...] | None = None) -> float:
    """What a number written without a unit means: itself where a pure number is expected
    (a count, a fraction: ``0.1`` is ``10 %``), and 0 in any unit (0 s, 0 m: the same in
    every unit, and ``settle: 0`` is what people write). Any other bare number where a
    dimensional quantity is expected is refused: ``duration: 4`` would be 4 s to the code
    and 4 h to the person who forgot the unit."""
    if target.dimensionless or number == 0 or not math.isfinite(number) or _BARE_IN_SI.get():
        return number  # not finite: refused by the caller, as with a unit
    raise ConfigError(f"{where}: {_bare(written)} has no unit: write e.g. "
                      f"{_suggest(written, unit, likely)}")


def _bare(written: object) -> str:
    """The number as written: 4, 0.001, '4' (a quoted one, as YAML gave it)."""
    return _shown(written) if isinstance(written, str) else (
        str(written) if isinstance(written, int) else repr(written))


#: The forms a person likely meant, per SI unit: a bare 4 as a duration is 4 h or 4 s.
_LIKELY = {"s": ("h", "s"), "m/s": ("mm/s", "um/s"), "m": ("mm",), "Hz": ("Hz",),
           "m/s**2": ("g", "m/s**2"), "V": ("Vpp", "V"), "m**2": ("mm**2", "m**2"),
           "kg": ("kg",), "kg/m**3": ("kg/m**3",), "N": ("N", "mN"),
           "N/m": ("N/m",), "ohm": ("ohm",)}


def _suggest(written: object, unit: str, likely: tuple[str, ...] | None = None) -> str:
    """``"4 h" or "4 s"``; and, where the SI unit is not among those, the number read in
    SI: a bare velocity 0.001 adds ``("1 mm/s" if it was meant in m/s)``."""
    number = written.strip() if isinstance(written, str) else _bare(written)
    likely = likely or _LIKELY.get(unit, (unit,))
    text = " or ".join(f'"{number} {u}"' for u in likely)
    si = None if unit in likely else _in_si(number, unit, likely)
    if si is not None:
        text += f' ("{si}" if it was meant in {unit})'
    return text


def _in_si(number: str, unit: str, likely: tuple[str, ...]) -> str | None:
    """``number`` read in ``unit``, said in the one of ``likely`` (or ``unit``) where it
    reads between 1 and 1000: 0.001 m/s is "1 mm/s"."""
    try:
        value = float(number)
        target = _target(unit)
        for name in (*likely, unit):
            scale, offset = _conversion(target, _target(name))
            said = value * scale + offset
            if 1 <= abs(said) < 1000:
                return f"{said:.6g} {name}"
    except (ValueError, pint.errors.PintError, OverflowError, ZeroDivisionError):
        pass
    return None


def _from_text(value: str, unit: str, target: pint.Unit, where: str,
               likely: tuple[str, ...] | None = None) -> float:
    try:
        number, terms = parse_quantity(value)
    except ValueError as exc:
        raise ConfigError(f"{where}: cannot read {_shown(value)} as a quantity ({exc})") from None
    if not terms:
        return _unitless(number, value, unit, target, where, likely)
    if target.dimensionality == _target("m/s**2").dimensionality:
        terms = tuple(("g_n" if n == "g" else n, e) for n, e in terms)
    try:
        written = _unit(terms)
    except (pint.errors.PintError, AttributeError, ValueError, TypeError) as exc:
        raise ConfigError(f"{where}: cannot read {_shown(value)} as a quantity "
                          f"({exc})") from None
    try:
        scale, offset = _conversion(written, target)
    except pint.errors.DimensionalityError:
        raise ConfigError(f"{where}: {_shown(value)} is not in units of "
                          f"{unit or 'a pure number'} (e.g. {_example(unit)!r})") from None
    except (pint.errors.PintError, OverflowError, ValueError, TypeError) as exc:
        raise ConfigError(f"{where}: cannot convert {_shown(value)} to {unit or 'a pure number'}"
                          f" ({exc})") from None
    return number * scale + offset


@lru_cache(maxsize=512)
def _conversion(written: pint.Unit, target: pint.Unit) -> tuple[float, float]:
    """(scale, offset) from ``written`` to ``target``: pint converts 0 and 1 once, and a
    protocol's thousand values of one unit cost a multiplication each."""
    reg = registry()
    zero = float(reg.Quantity(0.0, written).to(target).magnitude)
    return float(reg.Quantity(1.0, written).to(target).magnitude) - zero, zero


def _shown(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _example(unit: str) -> str:
    return {"m/s": "33 um/s", "s": "4 h", "m": "13 mm", "Hz": "400 Hz", "V": "5 V",
            "m/s**2": "0.2 g", "N": "0.5 N", "": "60 %"}.get(unit, f"1 {unit}")
