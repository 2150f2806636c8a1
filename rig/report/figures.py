"""The paper's figures from the points and fits (matplotlib, Agg backend, PNG).

- figure 2: accelerometer rms against drive frequency (frequency responses);
- figure 3: wire mu_eff against V at each vibration level: linear axes, the same zoomed
  on the fitted linear regime, and lin-log axes; error bars = rms over repeats; the fitted
  line mu = V / V*;
- figure 5: beads: (a) mu_eff against V per D, (b) F_b against D with the fitted lines,
  (c) mu_eff against D on log-log axes with a 1/D guide, (d) beta_est against vibration;
- compaction: lid height and packing fraction against time during the preparations;
- pulls: force against travel of a few pulls with the window the mean was taken over.

A point that is not steady (`Point.steady` False: none of its pulls reached a steady
state) is never drawn like a measurement: a hollow grey marker (alpha `NOT_STEADY_ALPHA`),
not joined to its curve, with a legend entry saying it is left out of the fits (which
`rig.report.fitting.fits` does). A pull that is not steady has its averaged part shaded
grey and labelled as such, never as a "steady window".

Each function returns the written path, or None when the campaign has no data for it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.lines import Line2D

from rig.config import STANDARD_GRAVITY
from rig.report.runs import Campaign, PullRecord
from rig.report.tables import FitRow, Point, curves

G = STANDARD_GRAVITY
DPI = 110


def _bar(p: Point, attr: str = "mu") -> float:
    """The paper's error bar (rms over repeats), 0 for a single pull."""
    v = getattr(p, f"{attr}_rms")
    return float(v) if math.isfinite(v) else 0.0


def _spaced(fig: plt.Figure, rows: int) -> None:
    """Room between panels for their labels and above them for the suptitle; the outer
    margins are `_save`'s tight bounding box. (Cheaper than tight_layout, which lays the
    text out once more: a third of a small figure's time.)"""
    height = fig.get_figheight()
    fig.subplots_adjust(wspace=0.28, hspace=0.55 if rows > 1 else 0.2,
                        top=1.0 - 0.62 / height, bottom=0.5 / height)


def _save(fig: plt.Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI, bbox_inches="tight")
    plt.close(fig)
    return path


NOT_STEADY_ALPHA = 0.7
NOT_STEADY_COLOR = "0.35"  # grey: whatever the curve's colour (a pale one would vanish)
NOT_STEADY_LABEL = "not steady (hollow, grey): left out of the fits"
NOT_STEADY_GID = "not steady"


def _not_steady(ax: plt.Axes, x: Sequence[float], y: Sequence[float],
                yerr: Sequence[float], color: object, ms: float = 5) -> None:
    """Points that are not steady: hollow, grey, faded, not joined (see the module doc);
    the error bar keeps the curve's ``color``, the marker does not."""
    if len(x):
        ax.errorbar(x, y, yerr=yerr, fmt="o", ls="none", ms=ms + 2, mfc="none",
                    mec=NOT_STEADY_COLOR, mew=1.3, color=NOT_STEADY_COLOR, ecolor=color,
                    alpha=NOT_STEADY_ALPHA, capsize=3, lw=1, gid=NOT_STEADY_GID,
                    label="_nolegend_")


def _not_steady_handle() -> Line2D:
    return Line2D([], [], marker="o", ls="none", ms=7, mfc="none", mec=NOT_STEADY_COLOR,
                  mew=1.3, alpha=NOT_STEADY_ALPHA, label=NOT_STEADY_LABEL)


def _split(pts: Sequence[Point]) -> tuple[list[Point], list[Point]]:
    """(steady, not steady)."""
    return [p for p in pts if p.steady], [p for p in pts if not p.steady]


def _level_label(vib: str, pts: Sequence[Point]) -> str:
    n = sum(p.count for p in pts)
    return f"vibration {vib} ({len(pts)} velocities, {n} pulls)"


def _colors(n: int, cmap: str = "viridis") -> list[tuple[float, float, float, float]]:
    cm = plt.get_cmap(cmap)
    return [cm(x) for x in (np.linspace(0.0, 0.85, n) if n > 1 else [0.0])]


def figure2(campaign: Campaign, path: Path) -> Path | None:
    """Accelerometer rms (g) against drive frequency (Hz), peak marked."""
    if not campaign.responses:
        return None
    from rig.analysis import frequency_response

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for r, c in zip(campaign.responses, _colors(len(campaign.responses), "tab10"),
                    strict=True):
        fr = frequency_response(r.frequency_hz, r.rms_m_s2)
        f = np.array(fr.frequencies_hz)
        g = np.array(fr.rms_m_s2) / G
        ax.plot(f, g, "o-", ms=3, color=c, label=f"{r.run_id} {r.unit_id}")
        ax.axvline(fr.peak_hz, color=c, ls=":", lw=1)
        ax.annotate(f"peak {fr.peak_hz:.0f} Hz, {fr.peak_rms_m_s2 / G:.3f} g",
                    (fr.peak_hz, fr.peak_rms_m_s2 / G), textcoords="offset points",
                    xytext=(8, -4), fontsize=8, color=c)
    ax.set_xlabel("drive frequency f (Hz)")
    ax.set_ylabel("accelerometer rms (g)")
    ax.set_title("Figure 2: frequency response of the packing")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return _save(fig, path)


def _vstar(fits: Sequence[FitRow]) -> FitRow | None:
    return next((f for f in fits if f.parameter == "V*" and math.isfinite(f.value)), None)


def _linear_range(fit: FitRow, wire: dict[str, list[Point]]) -> tuple[float, float]:
    """The velocities the V* fit spans: its ``n`` lowest steady points at its level (the
    points `rig.report.fitting.fits` gave it)."""
    used = [p.velocity_m_s for p in wire.get(fit.vibration, [])
            if p.steady and math.isfinite(p.mu_eff)][:fit.n]
    return (min(used), max(used)) if used else (math.nan, math.nan)


def figure3(pts: Sequence[Point], fits: Sequence[FitRow], path: Path) -> Path | None:
    """Wire mu_eff against V: (a) linear axes, (b) linear axes on the linear regime,
    (c) lin-log; error bars rms over repeats; the fitted mu = V / V*."""
    wire = curves(pts, "wire")
    if not wire:
        return None
    vs = _vstar(fits)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    colors = _colors(len(wire), "plasma")
    lo, hi = _linear_range(vs, wire) if vs is not None else (math.nan, math.nan)
    any_bad = False
    for (vib, cp), c in zip(wire.items(), colors, strict=True):
        good, bad = _split([p for p in cp if math.isfinite(p.mu_eff)])
        any_bad = any_bad or bool(bad)
        for ax, scale in zip(axes, (1e3, 1e3, 1e3), strict=True):  # V in mm/s on all three
            if good:
                ax.errorbar([p.velocity_m_s * scale for p in good], [p.mu_eff for p in good],
                            yerr=[_bar(p) for p in good], fmt="o-", ms=4, lw=1, capsize=3,
                            color=c, label=_level_label(vib, good))
            else:  # the level's colour still needs its legend entry
                ax.plot([], [], "o", mfc="none", color=c,
                        label=f"vibration {vib}: no steady point")
            _not_steady(ax, [p.velocity_m_s * scale for p in bad], [p.mu_eff for p in bad],
                        [_bar(p) for p in bad], c, ms=4)
    if vs is not None:
        label = (f"fit mu = V / V*, V* = {vs.value * 1e3:.4g} ± {vs.stderr * 1e3:.2g} mm/s "
                 f"({vs.n} points, vibration {vs.vibration})")
        vmax = max(p.velocity_m_s for cp in wire.values() for p in cp)
        for ax, scale, top in ((axes[0], 1e3, min(vmax, hi * 3)), (axes[1], 1e3, hi * 1.15),
                               (axes[2], 1e3, hi * 3)):
            xx = np.linspace(0, top, 200) if ax is not axes[2] else np.geomspace(lo / 2, top)
            yy = xx / vs.value
            ymax = max(p.mu_eff + _bar(p) for cp in wire.values() for p in cp
                       if math.isfinite(p.mu_eff))
            keep = yy <= 1.05 * ymax
            ax.plot(xx[keep] * scale, yy[keep], "k--", lw=1.2, label=label)
        zoom = [p for cp in wire.values() for p in cp if p.velocity_m_s <= hi * 1.15
                and math.isfinite(p.mu_eff)]
        axes[1].set_xlim(0, hi * 1.15e3)
        axes[1].set_ylim(0, 1.15 * max(p.mu_eff + _bar(p) for p in zoom
                                       if p.vibration == vs.vibration))
        axes[1].set_title(f"(b) the linear regime, V ≤ {hi * 1e3:.3g} mm/s")
    else:
        axes[1].set_title("(b) no linear regime fitted")
        axes[1].set_xscale("log")
    axes[0].set_title("(a) linear axes")
    axes[2].set_title("(c) lin-log axes")
    axes[0].set_xlabel("pulling velocity V (mm/s)")
    axes[1].set_xlabel("pulling velocity V (mm/s)")
    axes[2].set_xlabel("pulling velocity V (mm/s), log scale")
    axes[2].set_xscale("log")
    for ax in axes:
        ax.set_ylabel("wire effective friction mu_eff = sigma_t / P(h)")
        ax.grid(alpha=0.3)
        if ax is not axes[1] or vs is None:
            ax.set_ylim(bottom=0)
    axes[0].set_xlim(left=0)
    handles, labels = axes[0].get_legend_handles_labels()
    if any_bad:
        handles.append(_not_steady_handle())
        labels.append(NOT_STEADY_LABEL)
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 4), fontsize=8,
               bbox_to_anchor=(0.5, -0.06), frameon=False)
    fig.suptitle("Figure 3: wire, effective friction against velocity "
                 "(error bars: rms over repeats)")
    return _save(fig, path)


def _bead_series(pts: Sequence[Point]) -> list[str]:
    return sorted({p.series for p in pts if p.intruder == "bead"},
                  key=lambda s: next(p.bead_diameter_m for p in pts if p.series == s))


_LINES = ("--", ":", "-.", "-")


def _vib_styles(levels: list[str]) -> dict[str, tuple[str, str]]:
    """(linestyle, marker fill) per vibration: the highest level solid and filled."""
    out = {}
    for i, vib in enumerate(levels):
        last = i == len(levels) - 1
        out[vib] = ("-" if last else _LINES[i % 3], "full" if last else "none")
    return out


def _bead_fit(fits: Sequence[FitRow], vib: str, v: float, parameter: str) -> FitRow | None:
    return next((f for f in fits if f.fit.startswith("F_b") and f.vibration == vib
                 and f.parameter == parameter
                 and math.isclose(f.velocity_m_s, v, rel_tol=1e-3)), None)


def _below(ax: plt.Axes, handles: list, ncol: int) -> None:
    """A legend under the panel's x label: never over the data, whatever its number."""
    if handles:
        ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.16),
                  ncol=ncol, fontsize=7, frameon=False)


def _velocity_bar(fig: plt.Figure, ax: plt.Axes, vels: Sequence[float]) -> dict[float, object]:
    """Colour by velocity on a log colour bar (mm/s) beside ``ax``: one legend entry per
    velocity would outnumber the points."""
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import ListedColormap, LogNorm, Normalize

    cmap = ListedColormap(plt.get_cmap("plasma")(np.linspace(0.0, 0.85, 256)))  # as _colors
    lo, hi = min(vels) * 1e3, max(vels) * 1e3
    norm = LogNorm(lo / 1.5, hi * 1.5) if hi > lo else Normalize(lo * 0.5, hi * 1.5)
    bar = fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=ax, pad=0.02, fraction=0.05)
    bar.set_label("pulling velocity V (mm/s)")
    return {v: cmap(float(norm(v * 1e3))) for v in vels}


def figure5(pts: Sequence[Point], fits: Sequence[FitRow], path: Path) -> Path | None:
    """Beads: (a) mu_eff vs V per D, (b) F_b vs D with the line fits, (c) mu_eff vs D on
    log-log axes with a 1/D guide, (d) beta_est vs vibration level. Colours: D in (a),
    V in (b) and (c) (a colour bar); line style and fill: the vibration level. With one
    bead diameter, (b) and (c) say so instead of drawing a fit that cannot exist."""
    beads = [p for p in pts if p.intruder == "bead" and math.isfinite(p.mu_eff)]
    if not beads:
        return None
    series = _bead_series(beads)
    levels = sorted({p.vibration for p in beads},
                    key=lambda v: np.nanmean([p.level for p in beads if p.vibration == v]))
    styles = _vib_styles(levels)
    dcol = dict(zip(series, _colors(len(series), "viridis"), strict=True))
    fig, axes = plt.subplots(2, 2, figsize=(13, 11), layout="constrained")
    fig.get_layout_engine().set(h_pad=0.12, hspace=0.08)
    any_bad = any(not p.steady for p in beads)
    vib_handles = [Line2D([], [], color="k", ls=styles[v][0], marker="o",
                          fillstyle=styles[v][1], label=f"vibration {v}") for v in levels]
    bad_handles = [_not_steady_handle()] if any_bad else []

    ax = axes[0, 0]
    for s in series:
        for vib, cp in curves(beads, s).items():
            ls, fill = styles[vib]
            good, bad = _split(cp)
            ax.errorbar([p.velocity_m_s * 1e3 for p in good], [p.mu_eff for p in good],
                        yerr=[_bar(p) for p in good], fmt="o", ls=ls, fillstyle=fill, ms=5,
                        lw=1, capsize=3, color=dcol[s])
            _not_steady(ax, [p.velocity_m_s * 1e3 for p in bad], [p.mu_eff for p in bad],
                        [_bar(p) for p in bad], dcol[s])
    ax.set_xscale("log")
    ax.set_xlabel("pulling velocity V (mm/s), log scale")
    ax.set_ylabel("bead mu_eff = F_b / (pi D^2) / P(h)")
    ax.set_title("(a) bead effective friction against velocity")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    d_handles = [Line2D([], [], color=dcol[s], marker="o", ls="-", label=f"D = {s[5:]}")
                 for s in series]
    _below(ax, d_handles + vib_handles + bad_handles, 4)

    ax, ax3 = axes[0, 1], axes[1, 0]
    dd = np.array(sorted({p.bead_diameter_m for p in beads}))
    if dd.size < 2:
        for a, what in ((ax, "(b) F_b against D"), (ax3, "(c) mu_eff against D")):
            a.set_title(f"{what}: not drawn")
            a.text(0.5, 0.5, f"one bead diameter measured (D = {dd[0] * 1e3:.3g} mm):\n"
                   "a dependence on D needs two or more;\nits mu_eff against V is in (a)",
                   ha="center", va="center", transform=a.transAxes, fontsize=10)
            a.set_axis_off()
    else:
        vels = sorted({round(p.velocity_m_s, 12) for p in beads})
        vcol = _velocity_bar(fig, ax, vels)
        _velocity_bar(fig, ax3, vels)
        slopes = []
        # (b) and (c) at the lowest and the highest level only: every level is in (a) and
        # the fits table, and more lines would hide the straight lines
        for vib in sorted({levels[0], levels[-1]}, key=levels.index):
            ls, fill = styles[vib]
            for v in vels:
                grp = sorted((p for p in beads if p.vibration == vib
                              and math.isclose(p.velocity_m_s, v, rel_tol=1e-3)),
                             key=lambda p: p.bead_diameter_m)
                if not grp:
                    continue
                good, bad = _split(grp)
                d = np.array([p.bead_diameter_m for p in grp])
                ax.errorbar([p.bead_diameter_m * 1e3 for p in good],
                            [p.bead_force_n * 1e3 for p in good],
                            yerr=[_bar(p, "bead_force") * 1e3 for p in good],
                            fmt="o", fillstyle=fill, ms=5, capsize=3, color=vcol[v])
                _not_steady(ax, [p.bead_diameter_m * 1e3 for p in bad],
                            [p.bead_force_n * 1e3 for p in bad],
                            [_bar(p, "bead_force") * 1e3 for p in bad], vcol[v])
                fit = _bead_fit(fits, vib, v, "slope b")
                icpt = _bead_fit(fits, vib, v, "intercept a")
                if fit is not None and icpt is not None:
                    xx = np.linspace(0, d.max() * 1.05, 50)
                    ax.plot(xx * 1e3, (icpt.value + fit.value * xx) * 1e3, ls=ls, lw=1,
                            color=vcol[v])
                    slopes.append(fit.value)
                ax3.errorbar([p.bead_diameter_m * 1e3 for p in good],
                             [p.mu_eff for p in good], yerr=[_bar(p) for p in good],
                             fmt="o", ls=ls, fillstyle=fill, ms=5, lw=1, capsize=3,
                             color=vcol[v])
                _not_steady(ax3, [p.bead_diameter_m * 1e3 for p in bad],
                            [p.mu_eff for p in bad], [_bar(p) for p in bad], vcol[v])
        ax.set_xlim(left=0)
        ax.set_ylim(bottom=min(0.0, ax.get_ylim()[0]))
        ax.set_xlabel("bead diameter D (mm)")
        ax.set_ylabel("bead force F_b = F(wire + bead) - F(wire) (mN)")
        span = (f"slopes {min(slopes):.3g} .. {max(slopes):.3g} N/m" if len(slopes) > 1
                else f"slope {slopes[0]:.3g} N/m" if slopes else "no line fitted")
        ax.set_title(f"(b) F_b against D, straight-line fits: {span}\n"
                     "(each slope with its error in fits.csv)", fontsize=10)
        ax.grid(alpha=0.3)
        shown = [h for h in vib_handles if h.get_label()[10:] in (levels[0], levels[-1])]
        _below(ax, shown + bad_handles, 3)
        mid = np.exp(np.mean(np.log([p.mu_eff for p in beads if p.mu_eff > 0])))
        guide = mid * np.exp(np.mean(np.log(dd))) / dd
        ax3.plot(dd * 1e3, guide, "k:", lw=1.5)
        ax3.set_xscale("log")
        ax3.set_yscale("log")
        from matplotlib.ticker import FormatStrFormatter, NullFormatter, ScalarFormatter

        ax3.set_xticks(dd * 1e3)
        ax3.xaxis.set_major_formatter(ScalarFormatter())
        ax3.xaxis.set_minor_formatter(NullFormatter())
        ax3.yaxis.set_major_formatter(FormatStrFormatter("%g"))
        ax3.yaxis.set_minor_formatter(FormatStrFormatter("%g"))
        ax3.set_xlabel("bead diameter D (mm), log scale")
        ax3.set_ylabel("bead mu_eff, log scale")
        ax3.set_title("(c) mu_eff against D (1/D: geometrical hardening)")
        ax3.grid(alpha=0.3, which="both")
        _below(ax3, [Line2D([], [], color="k", ls=":", label="~ 1/D"), *shown,
                     *bad_handles], 3)

    ax = axes[1, 1]
    rows = [f for f in fits if f.fit == "beta_est"]
    lev = {vib: float(np.nanmean([p.level for p in pts if p.vibration == vib]))
           for vib in {f.vibration for f in rows}}
    for s in series:  # the wire's is not a log slope once vibrated (linear regime)
        sr = sorted((f for f in rows if f.series == s), key=lambda f: lev[f.vibration])
        if not sr:
            continue
        ax.errorbar([lev[f.vibration] * 100 for f in sr], [f.value for f in sr],
                    yerr=[f.stderr for f in sr], fmt="s-", ms=5, capsize=3,
                    color=dcol.get(s, "grey"), label=s)
    if rows:
        ax.set_title("(d) beta_est against vibration\n" + rows[0].note.replace(
            " (the paper's", "\n(the paper's"), fontsize=9)
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("vibration level (% of the maximal drive)")
    ax.set_ylabel("beta_est = d mu_eff / d ln V")
    if rows:
        _below(ax, ax.get_legend_handles_labels()[0], 4)
    else:
        ax.set_title("(d) beta_est: needs two velocities per bead")
    ax.grid(alpha=0.3)
    fig.suptitle("Figure 5: bead intruders (error bars: rms over repeats; open symbols and "
                 "broken lines: lower vibration)")
    return _save(fig, path)


def compaction(campaign: Campaign, path: Path) -> Path | None:
    """Lid height (mm) and packing fraction against the run's time (h): every
    preparation of a run on the run's DAQ clock, one colour per run, so the compaction
    carried over from one preparation to the next shows."""
    preps = [p for p in campaign.prepares if p.t_s.size]
    if not preps:
        return None
    has_phi = any(p.phi is not None for p in preps)
    fig, axes = plt.subplots(1, 2 if has_phi else 1, figsize=(12 if has_phi else 6.4, 4.4),
                             squeeze=False)
    runs = list(dict.fromkeys(p.run_id for p in preps))
    colors = dict(zip(runs, _colors(len(runs), "tab10"), strict=True))
    span = max(float(p.t_s[-1]) for p in preps)
    unit, scale = ("h", 3600.0) if span > 2 * 3600 else ("min", 60.0)
    for run in runs:
        mine = [p for p in preps if p.run_id == run]
        for i, p in enumerate(mine):
            lab = f"{run} ({len(mine)} preparations)" if i == 0 else None
            axes[0, 0].plot(p.t_s / scale, p.lid_m * 1e3, ".-", ms=2, lw=0.8,
                            color=colors[run], label=lab)
            if has_phi and p.phi is not None:
                axes[0, 1].plot(p.t_s / scale, p.phi, ".-", ms=2, lw=0.8, color=colors[run],
                                label=lab)
    axes[0, 0].set_ylabel("lid height (mm)")
    axes[0, 0].set_title("lid height during the preparations")
    if has_phi:
        axes[0, 1].set_ylabel("packing fraction phi")
        axes[0, 1].set_title("packing fraction phi = M / (rho L W h)")
    for ax in axes[0]:
        ax.set_xlabel(f"run time on the DAQ clock ({unit}); gaps: pulls")
        ax.grid(alpha=0.3)
        ax.ticklabel_format(axis="y", useOffset=False)
        ax.legend(fontsize=7)
    fig.suptitle("Compaction curve" + ("" if has_phi else
                                       " (no packing fraction: grain mass and cell section "
                                       "unknown)"))
    _spaced(fig, rows=1)
    return _save(fig, path)


def pulls(campaign: Campaign, path: Path, max_panels: int = 6) -> Path | None:
    """Force against travel of a few pulls with the steady window shaded."""
    from rig.report.runs import read_trace

    by: dict[str, list] = {}
    for r in campaign.pulls:
        by.setdefault(r.series, []).append(r)
    # per intruder: the slowest pull at the lowest and at the highest drive, then the
    # fastest at the highest, so every intruder shows before a second pull of any
    def key(r: PullRecord) -> tuple[float, int]:
        return (r.velocity_m_s, r.repeat)

    rounds: list[list] = [[], [], []]
    for series in sorted(by, key=lambda s: (s != "wire", s)):
        rs = by[series]
        levels = [r.drive_fraction for r in rs if math.isfinite(r.drive_fraction)]
        lo, hi = (min(levels), max(levels)) if levels else (math.nan, math.nan)
        if not levels:
            rounds[0].append(min(rs, key=key))
            continue
        rounds[0].append(min((r for r in rs if r.drive_fraction == hi), key=key))
        rounds[1].append(min((r for r in rs if r.drive_fraction == lo), key=key))
        rounds[2].append(max((r for r in rs if r.drive_fraction == hi), key=key))
    chosen = list(dict.fromkeys(r for rnd in rounds for r in rnd))
    chosen = chosen[:max_panels]
    if not chosen:
        return None
    ncol = min(3, len(chosen))
    nrow = math.ceil(len(chosen) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(5.2 * ncol, 3.6 * nrow), squeeze=False)
    for ax, r in zip(axes.flat, chosen, strict=False):
        trace = read_trace(campaign, r)
        if trace is None:
            continue
        x, f = trace
        ax.plot(x * 1e3, f * 1e3, lw=0.6, color="tab:blue")
        if r.steady:
            ax.axvspan(r.window_start_m * 1e3, r.window_end_m * 1e3, color="tab:green",
                       alpha=0.15, label="steady window")
            mean = f"mean {r.force_n * 1e3:.4g} ± {r.force_stderr * 1e3:.2g} mN"
        else:  # what was averaged, named as what it is
            ax.axvspan(r.window_start_m * 1e3, r.window_end_m * 1e3, facecolor="0.85",
                       edgecolor="0.6", hatch="//", alpha=0.5,
                       label="averaged, NO steady state reached")
            mean = (f"mean {r.force_n * 1e3:.4g} ± {r.force_stderr * 1e3:.2g} mN "
                    "(not a steady value)")
        ax.axhline(r.force_n * 1e3, color="k" if r.steady else "0.5", lw=1, ls="--",
                   label=mean)
        ax.set_title(f"{r.series}, vib {r.vibration}, V = {r.velocity_m_s * 1e3:.3g} mm/s"
                     + ("" if r.steady else " (NOT steady)"), fontsize=9)
        ax.set_xlabel("travel (mm)")
        ax.set_ylabel("force (mN)")
        ax.legend(fontsize=7, loc="lower right")
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(chosen):]:
        ax.set_visible(False)
    n_bad = sum(not r.steady for r in chosen)
    fig.suptitle("Pulls: force against travel, the steady window and its mean "
                 "(error: blocking)" + (f"; {n_bad} of these {len(chosen)} pulls did not "
                                        "reach a steady state (hatched)" if n_bad else ""))
    _spaced(fig, rows=nrow)
    return _save(fig, path)


def write_figures(out: Path, campaign: Campaign, pts: Sequence[Point],
                  fits: Sequence[FitRow]) -> dict[str, Path]:
    """Every figure the campaign has data for, by name."""
    makers = {
        "figure2": lambda: figure2(campaign, out / "figure2-frequency-response.png"),
        "figure3": lambda: figure3(pts, fits, out / "figure3-wire.png"),
        "figure5": lambda: figure5(pts, fits, out / "figure5-bead.png"),
        "compaction": lambda: compaction(campaign, out / "compaction.png"),
        "pulls": lambda: pulls(campaign, out / "pulls.png"),
    }
    made: dict[str, Path] = {}
    for name, make in makers.items():
        try:
            path = make()
        except Exception as exc:  # one broken figure must not cost the whole report
            plt.close("all")
            campaign.notes.append(f"{name}: not drawn ({type(exc).__name__}: {exc})")
            continue
        if path is not None:
            made[name] = path
    return made
