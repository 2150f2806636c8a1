"""Reproductions of the paper's figure 4: CSV tables and PNG plots."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from .api import Regime, mean_force_grid, threshold_estimate
from .constants import FIGURE4A_GAMMAS, FIGURE4A_OMEGA, FIGURE4A_VELOCITIES, FIGURE4B_OMEGAS

FIGURE4B_GAMMAS = np.round(np.linspace(0.05, 2.0, 40), 4)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")  # files only: no display on the lab server or in CI
    import matplotlib.pyplot as plt

    return plt


def sliding_limit(velocity: np.ndarray, gamma: float, omega: float) -> np.ndarray:
    """The paper's always-sliding mean force (2/pi) arcsin(V/A), A = w gamma/|w^2 - 1|."""
    amp = omega * gamma / abs(omega * omega - 1.0)
    return 2.0 / math.pi * np.arcsin(np.clip(np.asarray(velocity) / amp, 0.0, 1.0))


def figure4a(out: Path, *, rtol: float = 1e-6) -> tuple[Path, Path]:
    """<F~> against V~ at w = 10 for the paper's six gammas: linear and log V axes."""
    out.mkdir(parents=True, exist_ok=True)
    grid = mean_force_grid(FIGURE4A_VELOCITIES, FIGURE4A_GAMMAS, FIGURE4A_OMEGA, rtol=rtol)
    csv_path = out / "figure4a.csv"
    with csv_path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["omega", "gamma", "velocity", "mean_force", "error", "regime"])
        for i, g in enumerate(grid.gammas):
            for j, v in enumerate(grid.velocities):
                w.writerow([grid.omega, g, f"{v:.10g}", f"{grid.values[i, j]:.12g}",
                            f"{grid.errors[i, j]:.3g}", grid.regimes[i, j]])
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4), constrained_layout=True)
    colors = plt.cm.viridis(np.linspace(0.0, 0.9, len(grid.gammas)))
    dense = np.logspace(-3, 0.5, 400)
    for ax, log in zip(axes, (False, True), strict=True):
        for i, g in enumerate(grid.gammas):
            ax.plot(grid.velocities, grid.values[i], "o-", ms=3, lw=1.2, color=colors[i],
                    label=f"$\\gamma$ = {g:g}")
            if g > 1.0:
                ax.plot(dense, sliding_limit(dense, g, grid.omega), ":", lw=1, color=colors[i])
            else:
                ax.axhline(1.0 - g, color=colors[i], lw=0.6, ls="--")
        ax.set_xlabel(r"rescaled pulling velocity $\tilde V$")
        ax.set_ylabel(r"mean drag force $\langle \tilde F \rangle$")
        ax.set_ylim(0.0, 1.05)
        if log:
            ax.set_xscale("log")
            ax.set_title("lin-log: the low-velocity threshold")
        else:
            ax.set_xlim(0.0, 1.6)
            ax.set_title(rf"spring-block model, $\omega/\omega_0$ = {grid.omega:g}")
    axes[0].legend(loc="lower right", fontsize=8)
    axes[1].text(0.02, 0.97, "dashed: threshold 1 - $\\gamma$\ndotted: always-sliding limit "
                 r"$(2/\pi)\arcsin(\tilde V/A)$", transform=axes[1].transAxes, fontsize=8,
                 va="top")
    png_path = out / "figure4a.png"
    fig.savefig(png_path, dpi=130)
    plt.close(fig)
    return csv_path, png_path


def figure4b(out: Path) -> tuple[Path, Path]:
    """The V -> 0 threshold against gamma for w = 1, 2, 10, with the line 1 - gamma."""
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for omega in FIGURE4B_OMEGAS:
        for g in FIGURE4B_GAMMAS:
            t = threshold_estimate(float(g), omega)
            rows.append((omega, float(g), t.value, t.error, t.exponent))
    csv_path = out / "figure4b.csv"
    with csv_path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["omega", "gamma", "threshold", "error", "approach_exponent", "regime"])
        for omega, g, val, err, expo in rows:
            regime = Regime.UNBOUNDED.value if math.isnan(val) else ""
            w.writerow([omega, g, f"{val:.12g}", f"{err:.3g}", f"{expo:.4g}", regime])
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4.4), constrained_layout=True)
    gs = np.linspace(0.0, 2.0, 201)
    ax.plot(gs, np.maximum(1.0 - gs, 0.0), "-", color="0.6", lw=3, label=r"$1 - \gamma$")
    markers = {1.0: "s", 2.0: "^", 10.0: "o"}
    for omega in FIGURE4B_OMEGAS:
        sel = [r for r in rows if r[0] == omega]
        g = np.array([r[1] for r in sel])
        val = np.array([r[2] for r in sel])
        ax.plot(g, val, markers.get(omega, "x"), mfc="none", ms=6,
                label=rf"$\omega/\omega_0$ = {omega:g}")
        bad = np.isnan(val)
        if bad.any():
            # Shade from the first unbounded gamma computed; at w = 1 it sits at 4/pi.
            start = g[bad].min() - 0.5 * (g[1] - g[0])
            ax.axvspan(start, 2.0, color="tab:red", alpha=0.08)
            ax.text(start + 0.02, 0.85, f"w = {omega:g}: no steady state\n"
                    r"(amplitude grows: $\gamma > 4/\pi$)", fontsize=8, color="tab:red")
    ax.set_xlabel(r"rescaled vibration amplitude $\gamma$")
    ax.set_ylabel(r"low-velocity threshold $\langle \tilde F_{th} \rangle$")
    ax.set_xlim(0.0, 2.0)
    ax.set_ylim(-0.02, 1.0)
    ax.legend()
    png_path = out / "figure4b.png"
    fig.savefig(png_path, dpi=130)
    plt.close(fig)
    return csv_path, png_path
