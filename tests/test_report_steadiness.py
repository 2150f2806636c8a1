"""A point that is not steady is never drawn or fitted like a measurement.

Synthetic campaigns (PullRecords, no run file) with pulls flagged not steady, through the
report's own points, fits and figure functions; the figures' artists are inspected
before they are written.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.colors import to_rgba

from rig.report import figures, fitting, tables
from rig.report.runs import Campaign, PullRecord

VELOCITIES = (1e-4, 3.3e-4, 1e-3)
VSTAR = 2.5e-3  # mu_eff 0.04 .. 0.4: all three velocities in the linear regime (<= 1/2)


def _pull(i: int, vib: str, v: float, mu: float, *, steady: bool = True) -> PullRecord:
    frac = 1.0 if vib == "100 %" else 0.0
    return PullRecord(
        run_id="r", unit_id=f"u{i:04d}", attempt=1, index=i, label="", intruder="wire",
        bead_diameter_m=0.0, vibration=vib, vibration_kind="fraction",
        vibration_value=frac, drive_fraction=frac, velocity_m_s=v, repeat=1,
        travel_m=10e-3, window_start_m=4e-3 if steady else 1.5e-3, window_end_m=10e-3,
        steady=steady, window_rule="" if steady else "record too short",
        force_n=mu * 0.021, force_stderr=mu * 1e-4, force_n_eff=50.0, lid_height_m=0.073,
        phi=math.nan, pressure_pa=352.0, mu_eff=mu, mu_stderr=0.005 * mu,
        accel_rms_m_s2=3.4 * frac, note="" if steady else "not steady: no steady state")


def _campaign(not_steady: set[tuple[str, float, int]]) -> Campaign:
    """Two levels x 3 velocities x 2 repeats; (vibration, V, repeat) in ``not_steady``
    are flagged not steady. 100 %: mu = V / V* (1 +- 2 %); 0 %: about 3."""
    c = Campaign()
    i = 0
    for vib in ("0 %", "100 %"):
        for v in VELOCITIES:
            for rep, z in enumerate((1.02, 0.98)):
                mu = (v / VSTAR if vib == "100 %" else 3.0 + 0.1 * math.log(v / 1e-4)) * z
                c.pulls.append(_pull(i, vib, v, mu, steady=(vib, v, rep) not in not_steady))
                i += 1
    return c


def _point(pts: list[tables.Point], vib: str, v: float) -> tables.Point:
    (p,) = [p for p in pts if p.vibration == vib and math.isclose(p.velocity_m_s, v)]
    return p


def test_a_not_steady_pull_is_left_out_of_its_points_mean():
    c = _campaign({("0 %", 1e-4, 0)})
    p = _point(tables.points(c), "0 %", 1e-4)
    kept = [r for r in c.pulls if r.vibration == "0 %" and r.velocity_m_s == 1e-4
            and r.steady]
    assert p.steady and p.count == 1 and p.n_not_steady == 1
    assert p.mu_eff == pytest.approx(kept[0].mu_eff)
    assert "1 of 2 pulls not steady, left out of the mean" in p.note


def test_a_point_with_no_steady_pull_is_marked_and_left_out_of_the_fits():
    bad = {("100 %", 1e-3, 0), ("100 %", 1e-3, 1)}
    pts = tables.points(_campaign(bad))
    p = _point(pts, "100 %", 1e-3)
    assert not p.steady and p.count == 2 and p.n_not_steady == 2
    assert p.note.startswith("NOT steady")
    rows = fitting.fits(pts)
    (vstar,) = [r for r in rows if r.parameter == "V*"]
    # the same campaign, all steady: the fit takes the 3 velocities
    (full,) = [r for r in fitting.fits(tables.points(_campaign(set()))) if r.parameter == "V*"]
    assert full.n == 3 and "not-steady" not in full.note
    # 2 velocities are left: a line through them tests nothing, so no V* (and why)
    assert vstar.value != vstar.value and "not fitted" in vstar.note, vstar
    assert "1 not-steady point(s) left out (V = 1 mm/s)" in vstar.note
    (left,) = [r for r in rows if r.fit == fitting.LEFT_OUT]
    assert (left.vibration, left.velocity_m_s, left.value) == ("100 %", 1e-3, p.mu_eff)
    # the unvibrated curve's fits are untouched
    assert all("not-steady" not in r.note for r in rows if r.vibration == "0 %")


@pytest.fixture()
def drawn(monkeypatch: pytest.MonkeyPatch) -> list[plt.Figure]:
    """The figures the report functions make, kept open instead of written."""
    kept: list[plt.Figure] = []

    def keep(fig: plt.Figure, path: Path) -> Path:
        kept.append(fig)
        return path

    monkeypatch.setattr(figures, "_save", keep)
    yield kept
    for fig in kept:
        plt.close(fig)


def _hollow(line) -> bool:
    return line.get_markerfacecolor() == "none" or to_rgba(line.get_markerfacecolor())[3] == 0


def test_figure3_draws_a_not_steady_point_hollow_and_faded(drawn, tmp_path: Path):
    bad = {("100 %", 1e-3, 0), ("100 %", 1e-3, 1)}
    pts = tables.points(_campaign(bad))
    rows = fitting.fits(pts)
    assert figures.figure3(pts, rows, tmp_path / "f3.png") is not None
    (fig,) = drawn
    ax = fig.axes[0]  # (a) linear axes, V in mm/s
    lines = [ln for ln in ax.get_lines() if ln.get_marker() == "o" and len(ln.get_xdata())]
    faded = [ln for ln in lines if ln.get_gid() == figures.NOT_STEADY_GID]
    assert len(faded) == 1
    (ln,) = faded
    assert list(ln.get_xdata()) == pytest.approx([1.0])  # 1 mm/s
    assert list(ln.get_ydata()) == pytest.approx([_point(pts, "100 %", 1e-3).mu_eff])
    assert _hollow(ln) and ln.get_alpha() == figures.NOT_STEADY_ALPHA < 1
    assert to_rgba(ln.get_markeredgecolor()) == to_rgba(figures.NOT_STEADY_COLOR)  # grey
    assert ln.get_linestyle() in ("None", "none", "")  # not joined to its curve
    curves = {c.get_label(): c.lines[0] for c in ax.containers
              if c.lines[0].get_gid() != figures.NOT_STEADY_GID}
    assert len(curves) == 2  # one curve per level, filled and opaque, joined
    for m in curves.values():
        assert not _hollow(m) and m.get_alpha() in (None, 1.0)
        assert m.get_linestyle() == "-"
    (top,) = [m for label, m in curves.items() if label.startswith("vibration 100 %")]
    assert list(top.get_xdata()) == pytest.approx([0.1, 0.33])  # the steady ones only
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert figures.NOT_STEADY_LABEL in labels


def test_figure3_without_a_not_steady_point_has_no_such_legend(drawn, tmp_path: Path):
    pts = tables.points(_campaign(set()))
    figures.figure3(pts, fitting.fits(pts), tmp_path / "f3.png")
    labels = [t.get_text() for t in drawn[0].legends[0].get_texts()]
    assert figures.NOT_STEADY_LABEL not in labels
    assert not [ln for ln in drawn[0].axes[0].get_lines()
                if ln.get_gid() == figures.NOT_STEADY_GID]


def test_the_pulls_figure_names_no_steady_window_on_a_pull_that_is_not_steady(
        drawn, tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    from rig.report import runs

    c = Campaign()
    c.pulls = [_pull(0, "100 %", 1e-4, 0.12), _pull(1, "0 %", 1e-4, 3.0, steady=False)]

    def trace(campaign: Campaign, rec: PullRecord):
        x = np.linspace(0.0, rec.travel_m, 200)
        return x, np.full_like(x, rec.force_n)

    monkeypatch.setattr(runs, "read_trace", trace)
    assert figures.pulls(c, tmp_path / "p.png") is not None
    (fig,) = drawn
    panels = {("NOT steady" in ax.get_title()): ax for ax in fig.axes if ax.get_visible()}
    assert set(panels) == {True, False}
    good = [t.get_text() for t in panels[False].get_legend().get_texts()]
    bad = [t.get_text() for t in panels[True].get_legend().get_texts()]
    assert "steady window" in good
    assert "steady window" not in bad
    assert any("NO steady state" in t for t in bad)
    (span,) = panels[True].patches
    assert span.get_hatch() == "//"
