"""The report's tables for people: CSV files and the page's tables in the units the paper
and the figures use, with the unit in every column name.

In memory every record is SI (`PullRecord`, `Point`, `FitRow`); only what a person reads
is converted here, by the column's SI suffix: velocities ``*_m_s`` in mm/s (``*_mm_s``),
lengths ``*_m`` in mm, accelerations ``*_m_s2`` in g; forces stay in N, pressures in Pa.
A fit's value and error follow its ``unit`` (V* in mm/s).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

from rig.config import STANDARD_GRAVITY

# (SI suffix, people's suffix, factor), longest suffix first: "_m_s2" before "_m_s"
_SUFFIXES = (("_m_s2", "_g", 1.0 / STANDARD_GRAVITY), ("_m_s", "_mm_s", 1e3),
             ("_m", "_mm", 1e3))
# columns whose SI unit the name does not say
_NAMED = {"force_rms": "force_rms_n", "force_stderr": "force_stderr_n",
          "bead_force_rms": "bead_force_rms_n", "bead_force_stderr": "bead_force_stderr_n"}
# a fit's unit -> (the unit people read, factor)
_FIT_UNITS = {"m/s": ("mm/s", 1e3)}


def column(name: str) -> tuple[str, float]:
    """The people's name of SI column ``name`` and the factor its values take."""
    for si, people, factor in _SUFFIXES:
        if name.endswith(si):
            return name[: -len(si)] + people, factor
    return _NAMED.get(name, name), 1.0


def _scaled(value: object, factor: float) -> object:
    if factor != 1.0 and isinstance(value, float) and not isinstance(value, bool):
        return value * factor if math.isfinite(value) else value
    return value


def table(names: Sequence[str], rows: Iterable[Sequence[object]]
          ) -> tuple[list[str], list[list[object]]]:
    """SI columns ``names`` and their ``rows`` -> the people's header and rows."""
    cols = [column(n) for n in names]
    return ([c[0] for c in cols],
            [[_scaled(v, f) for v, (_, f) in zip(r, cols, strict=True)] for r in rows])


def fit_value(value: float, stderr: float, unit: str) -> tuple[float, float, str]:
    """A fitted value and its error in the unit people read (a velocity in mm/s)."""
    people, factor = _FIT_UNITS.get(unit, (unit, 1.0))
    return value * factor, stderr * factor, people


def fit_table(names: Sequence[str], rows: Iterable[Sequence[object]]
              ) -> tuple[list[str], list[list[object]]]:
    """FitRow fields ``names`` and rows -> the people's header and rows: value, stderr and
    unit by the fit's unit, the data's velocity in mm/s."""
    iv, ie, iu = names.index("value"), names.index("stderr"), names.index("unit")
    out = []
    for r in rows:
        r = list(r)
        r[iv], r[ie], r[iu] = fit_value(float(r[iv]), float(r[ie]), str(r[iu]))  # type: ignore[arg-type]
        out.append(r)
    return table(names, out)

