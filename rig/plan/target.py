"""``--target "V*: 2 %"``: what error the operator wants, and the cheapest protocol that
buys it among the changes the operator allows.

A target is ``NAME [QUALIFIER]: VALUE``: NAME one of the report's quantities (`NAMES`),
the optional qualifier a part of the forecast's key that picks some of its fits
(``beta [0 %, all velocities]: 0.01``), VALUE a relative error (``2 %``), a bare number
for a dimensionless quantity (``0.01``) or a number with its unit (``0.02 mm/s``). A
target holds for every forecast quantity it names.

The search for the cheapest protocol that meets the targets is `rig.plan.search`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

from rig.errors import ConfigError
from rig.plan.forecast import Forecast, Quantity
from rig.plan.model import PlanError
from rig.units import to_si

#: Names a target may use -> (the report's parameter, its SI unit).
NAMES: dict[str, tuple[str, str]] = {
    "v*": ("V*", "m/s"),
    "v* (v -> 0)": ("V* (V -> 0)", "m/s"),
    "beta": ("beta", ""),
    "mu_eff(v0)": ("mu_eff(V0)", ""),
    "mu0": ("mu_eff(V0)", ""),  # its name before the report called it what it is
    "beta_est": ("beta_est", ""),
    "slope b": ("slope b", "N/m"),
    "slope": ("slope b", "N/m"),
    "intercept a": ("intercept a", "N"),
    "intercept": ("intercept a", "N"),
    "exponent p": ("exponent p", ""),
    "p": ("exponent p", ""),
    "threshold": ("drive fraction", ""),
    "drive fraction": ("drive fraction", ""),
}

_TARGET = re.compile(r"^\s*(?P<name>[^:\[\]]+?)\s*(?:\[(?P<qual>[^\]]*)\])?\s*:\s*"
                     r"(?P<value>.+?)\s*$")
_NUMBER = re.compile(r"^[+]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$")


@dataclass(frozen=True)
class Target:
    text: str
    parameter: str
    qualifier: str | None
    value: float  # relative (0.02) when ``relative``, else absolute in ``unit``
    relative: bool
    unit: str

    def matches(self, q: Quantity) -> bool:
        # the qualifier as a whole word ("0 %" is not the end of "100 %")
        return q.parameter == self.parameter and (
            self.qualifier is None or re.search(r"(?<![0-9A-Za-z.])" + re.escape(
                self.qualifier), q.key, re.IGNORECASE) is not None)

    def error_of(self, q: Quantity) -> float:
        return q.relative if self.relative else q.sd

    def shown(self, err: float) -> str:
        if not math.isfinite(err):
            return "not fitted"
        if self.relative:
            return f"{err * 100:.3g} %"
        if self.unit == "m/s":
            return f"{err * 1e3:.3g} mm/s"
        return f"{err:.3g}" + (f" {self.unit}" if self.unit else "")


def _normal_name(name: str) -> str:
    n = re.sub(r"\s+", " ", name.strip().lower())
    n = re.sub(r"\(\s*v\s*-?>\s*0\s*\)", "(v -> 0)", n)
    return re.sub(r"v\*\s*\(", "v* (", n)


def parse_target(text: str) -> Target:
    """One ``--target`` (see the module doc); PlanError naming the text otherwise."""
    m = _TARGET.match(text or "")
    if not m:
        raise PlanError(f"--target {text!r}: expected 'QUANTITY: ERROR', e.g. 'V*: 2 %' or "
                        "'beta: 0.01'")
    name = _normal_name(m.group("name"))
    if name not in NAMES:
        known = ", ".join(sorted({v[0] for v in NAMES.values()}))
        raise PlanError(f"--target {text!r}: unknown quantity {m.group('name').strip()!r}; "
                        f"the report fits {known}")
    parameter, unit = NAMES[name]
    qual = m.group("qual")
    qual = qual.strip() if qual is not None and qual.strip() else None
    raw = m.group("value").strip()
    if raw.endswith("%"):
        number = raw[:-1].strip()
        if not _NUMBER.match(number):
            raise PlanError(f"--target {text!r}: {raw!r} is not an error: write a positive "
                            "number, e.g. '2 %'")
        value, relative = float(number) / 100.0, True
    elif _NUMBER.match(raw):
        if unit:
            raise PlanError(f"--target {text!r}: {parameter} has a unit ({unit}): write the "
                            f"error with its unit (e.g. '0.02 mm/s' for V*) or as a "
                            "percentage ('2 %')")
        value, relative = float(raw), False
    else:
        if not unit:
            raise PlanError(f"--target {text!r}: {raw!r} is not an error for {parameter} "
                            "(a pure number): write e.g. '0.01' or '5 %'")
        try:
            value = to_si(raw, unit, where=f"--target {text!r}")
        except ConfigError as exc:
            raise PlanError(str(exc)) from None
        relative = False
    if not (math.isfinite(value) and value > 0):
        raise PlanError(f"--target {text!r}: the error must be > 0, got {raw!r}")
    return Target(text, parameter, qual, value, relative, unit)


@dataclass(frozen=True)
class Check:
    target: Target
    error: float  # the worst error among the quantities the target names
    key: str
    met: bool
    #: the relative uncertainty of ``error`` from the Monte Carlo's draws alone: a target
    #: met by less than this is met by the draws' luck as much as by the design
    rel_se: float = math.nan

    def shown(self) -> str:
        """The error with its Monte Carlo uncertainty ("0.957 % (± 5 %)")."""
        mc = f" (± {self.rel_se * 100:.2g} %)" if math.isfinite(self.rel_se) else ""
        return self.target.shown(self.error) + mc


def check(targets: Sequence[Target], fc: Forecast, *, min_fitted: float = 0.95
          ) -> list[Check]:
    """Each target against a forecast: met when every quantity it names is fitted in at
    least ``min_fitted`` of the draws with an error at or below the target."""
    out = []
    for t in targets:
        qs = [q for q in fc.quantities if t.matches(q)]
        if not qs:
            out.append(Check(t, math.nan, "", False))
            continue
        worst = max(qs, key=lambda q: (q.fitted < min_fitted * q.draws,
                                       t.error_of(q) if math.isfinite(t.error_of(q))
                                       else math.inf))
        err = t.error_of(worst)
        ok = all(q.fitted >= min_fitted * q.draws and t.error_of(q) <= t.value for q in qs)
        out.append(Check(t, err if worst.fitted >= min_fitted * worst.draws else math.nan,
                         worst.key, ok, worst.sd_rel_se))
    return out
