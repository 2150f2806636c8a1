"""The distribution of every fitted quantity over an ensemble's campaigns.

One row per variant and quantity (key: fit, series, vibration, velocity, parameter),
over the variant's campaigns that ran to the end (status ``done``) and gave the quantity
a finite value:

- ``n`` campaigns, ``mean``, ``sd`` (the scatter, ddof 1), ``mean_stderr`` (the mean
  stated error) and ``sd_over_stderr`` (1 when the stated errors are the scatter);
- against ``truth`` (`rig.ensemble.truth`, ``truth_kind`` model or noise-free fit):
  ``bias`` = mean - truth with ``bias_stderr`` = sd / sqrt(n); ``coverage``, the fraction
  of campaigns with |value - truth| <= stderr (68.3 % for honest Gaussian errors), and
  its binomial 1-sigma ``coverage_err`` = sqrt(c (1 - c) / n) (sqrt(0.683 x 0.317 / n)
  when c is 0 or 1, where the plug-in says 0); ``pull_mean`` and ``pull_sd`` of
  (value - truth) / stderr (0 and 1 for honest errors);
- the same against the ``estimand`` (the report's fit on the noise-free means), where
  the truth is the model's closed form: ``bias_estimand``, ``coverage_estimand``;
- ``n_missing``: campaigns done where the quantity has no finite value (a fit refused).

A quantity with no truth has empty bias, coverage and pull columns.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from rig.ensemble.truth import MODEL

ONE_SIGMA_COVERAGE = 0.6827


@dataclass(frozen=True)
class QuantityRow:
    variant: str
    fit: str
    series: str
    vibration: str
    velocity_m_s: float
    parameter: str
    unit: str
    n: int
    n_missing: int
    mean: float
    sd: float
    mean_stderr: float
    sd_over_stderr: float
    truth: float
    truth_kind: str
    bias: float
    bias_stderr: float
    coverage: float
    coverage_err: float
    pull_mean: float
    pull_sd: float
    estimand: float
    bias_estimand: float
    coverage_estimand: float
    truth_definition: str


COLUMNS = tuple(f.name for f in fields(QuantityRow))


def _f(x: Any) -> float:
    return math.nan if x is None else float(x)


def coverage(values: np.ndarray, errors: np.ndarray, truth: float) -> tuple[float, float]:
    """(fraction with |value - truth| <= error, its binomial 1-sigma error)."""
    ok = np.isfinite(values) & np.isfinite(errors)
    n = int(ok.sum())
    if n == 0 or not math.isfinite(truth):
        return math.nan, math.nan
    c = float(np.mean(np.abs(values[ok] - truth) <= errors[ok]))
    p = c if 0.0 < c < 1.0 else ONE_SIGMA_COVERAGE
    return c, math.sqrt(p * (1.0 - p) / n)


def _key(row: dict[str, Any]) -> tuple[str, str, str, str, str]:
    v = row.get("velocity_m_s")
    return (row["fit"], row["series"], row["vibration"],
            "" if v is None else f"{float(v):.6g}", row["parameter"])


def summarize(results: Iterable[dict[str, Any]]) -> list[QuantityRow]:
    """The rows of ensemble.csv (see the module doc), by variant then quantity."""
    done: dict[str, list[dict[str, Any]]] = {}
    for r in results:
        if r.get("status") == "done":
            done.setdefault(r["variant"], []).append(r)
    out: list[QuantityRow] = []
    for variant in sorted(done):
        runs = done[variant]
        by: dict[tuple[str, ...], list[dict[str, Any]]] = {}
        order: list[tuple[str, ...]] = []
        for r in sorted(runs, key=lambda r: r["index"]):
            for f in r.get("fits", []):
                k = _key(f)
                if k not in by:
                    by[k] = []
                    order.append(k)
                by[k].append(f)
        for k in order:
            out.append(_row(variant, k, by[k], len(runs)))
    return out


def _row(variant: str, key: tuple[str, ...], rows: Sequence[dict[str, Any]],
         n_runs: int) -> QuantityRow:
    vals = np.array([_f(r.get("value")) for r in rows])
    errs = np.array([_f(r.get("stderr")) for r in rows])
    fin = np.isfinite(vals)
    v, e = vals[fin], errs[fin]
    n = int(fin.sum())
    truths = np.array([_f(r.get("truth")) for r in rows])[fin]
    truth = float(np.mean(truths)) if truths.size and np.all(np.isfinite(truths)) else math.nan
    kinds = {r.get("truth_kind") or "" for r in rows}
    kind = kinds.pop() if len(kinds) == 1 else ("mixed" if kinds else "")
    ests = np.array([_f(r.get("estimand")) for r in rows])[fin]
    est = float(np.mean(ests)) if ests.size and np.all(np.isfinite(ests)) else math.nan
    mean = float(v.mean()) if n else math.nan
    sd = float(v.std(ddof=1)) if n > 1 else math.nan
    fe = e[np.isfinite(e)]
    mean_err = float(fe.mean()) if fe.size else math.nan
    bias = mean - truth if math.isfinite(truth) else math.nan
    cov, cov_err = coverage(v, e, truth)
    with np.errstate(divide="ignore", invalid="ignore"):
        pulls = (v - truth) / e
    pulls = pulls[np.isfinite(pulls)]
    est_cov = coverage(v, e, est)[0] if kind == MODEL else math.nan
    first = rows[0]
    vel = first.get("velocity_m_s")
    return QuantityRow(
        variant=variant, fit=key[0], series=key[1], vibration=key[2],
        velocity_m_s=_f(vel), parameter=key[4], unit=first.get("unit") or "",
        n=n, n_missing=n_runs - n, mean=mean, sd=sd, mean_stderr=mean_err,
        sd_over_stderr=sd / mean_err if mean_err and math.isfinite(sd) else math.nan,
        truth=truth, truth_kind=kind if math.isfinite(truth) else "", bias=bias,
        bias_stderr=sd / math.sqrt(n) if n > 1 and math.isfinite(bias) else math.nan,
        coverage=cov, coverage_err=cov_err,
        pull_mean=float(pulls.mean()) if pulls.size else math.nan,
        pull_sd=float(pulls.std(ddof=1)) if pulls.size > 1 else math.nan,
        estimand=est, bias_estimand=mean - est if math.isfinite(est) and n else math.nan,
        coverage_estimand=est_cov,
        truth_definition=next((r.get("truth_definition") for r in rows
                               if r.get("truth_definition")), "") or "")


def write_csv(path: Path, rows: Sequence[QuantityRow]) -> Path:
    from rig.report.tables import write_csv as report_csv

    return report_csv(path, COLUMNS, ([getattr(r, c) for c in COLUMNS] for r in rows))


def pulls_of(results: Iterable[dict[str, Any]], row: QuantityRow) -> np.ndarray:
    """(value - truth) / stderr of ``row``'s quantity over its variant's campaigns."""
    key = (row.fit, row.series, row.vibration,
           "" if not math.isfinite(row.velocity_m_s) else f"{row.velocity_m_s:.6g}",
           row.parameter)
    out = []
    for r in results:
        if r.get("status") != "done" or r["variant"] != row.variant:
            continue
        for f in r.get("fits", []):
            if _key(f) == key:
                v, e = _f(f.get("value")), _f(f.get("stderr"))
                if math.isfinite(v) and math.isfinite(e) and e > 0:
                    out.append((v - row.truth) / e)
    return np.array(out)
