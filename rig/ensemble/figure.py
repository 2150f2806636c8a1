"""ensemble.png: for every quantity with a truth, the coverage of its stated 1-sigma
error (with its binomial error bar) against the 68.3 % line, and the distribution of its
pulls (value - truth) / stderr against N(0, 1)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rig.ensemble.summary import ONE_SIGMA_COVERAGE, QuantityRow, pulls_of

MAX_PULL_PANELS = 12


def label(r: QuantityRow) -> str:
    where = f"{r.series}, {r.vibration}" if r.vibration else r.series
    if math.isfinite(r.velocity_m_s):
        where += f", {r.velocity_m_s * 1e3:.3g} mm/s"
    fit = r.fit.split(":")[0].split(",")[-1].strip() if r.fit.startswith("log") else ""
    return f"{r.parameter} [{where}{'; ' + fit if fit else ''}] ({r.variant})"


def write_figure(path: Path, rows: Sequence[QuantityRow], results: Sequence[dict[str, Any]]
                 ) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    judged = [r for r in rows if math.isfinite(r.coverage)]
    shown = judged[:MAX_PULL_PANELS]
    ncols = 4
    nrows = 1 + max(1, math.ceil(len(shown) / ncols))
    fig = plt.figure(figsize=(4.0 * ncols, 2.6 * nrows + 0.25 * len(judged)))
    top_h = 0.3 * len(judged) + 1.0
    grid = fig.add_gridspec(nrows, ncols, height_ratios=[top_h] + [2.6] * (nrows - 1))
    ax = fig.add_subplot(grid[0, :])
    y = np.arange(len(judged))
    if judged:
        ax.errorbar([r.coverage * 100 for r in judged], y,
                    xerr=[r.coverage_err * 100 for r in judged], fmt="o", color="C0",
                    capsize=3, label="coverage of the stated 1-sigma error")
        ax.set_yticks(y, [f"{label(r)}  n={r.n}" for r in judged], fontsize=8)
    ax.axvline(ONE_SIGMA_COVERAGE * 100, color="k", ls="--", lw=1, label="68.3 %")
    ax.set_xlim(-2, 102)
    ax.set_ylim(-0.7, max(len(judged), 1) - 0.3)
    ax.invert_yaxis()
    ax.set_xlabel("campaigns with |value - truth| <= stated error [%]")
    ax.legend(loc="lower right", fontsize=8, framealpha=0.9)
    ax.set_title("coverage of the stated errors over the ensemble")
    xs = np.linspace(-4, 4, 200)
    gauss = np.exp(-xs**2 / 2) / math.sqrt(2 * math.pi)
    for k, r in enumerate(shown):
        a = fig.add_subplot(grid[1 + k // ncols, k % ncols])
        pulls = pulls_of(results, r)
        lo = min(-4.0, float(pulls.min()) if pulls.size else -4.0)
        hi = max(4.0, float(pulls.max()) if pulls.size else 4.0)
        bins = np.linspace(lo, hi, max(8, min(40, 2 * int(math.sqrt(max(pulls.size, 1)))
                                              + 6)))
        if pulls.size:
            a.hist(pulls, bins=bins, density=True, color="C1", alpha=0.7,
                   label=f"{pulls.size} campaigns")
        a.plot(xs, gauss, "k-", lw=1, label="N(0, 1)")
        a.set_title(label(r), fontsize=7)
        a.set_xlabel("(value - truth) / stated error (dimensionless)", fontsize=7)
        a.set_ylabel("density (dimensionless)", fontsize=7)
        a.tick_params(labelsize=7)
        a.legend(fontsize=6, loc="upper right")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
