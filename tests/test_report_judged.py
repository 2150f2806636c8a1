"""The demo's report judged as a person would: every axis that carries data names its
quantity with a unit (or is a named dimensionless quantity), no text of a figure lies
over its plotted data, and the page renders in headless Chromium (a screenshot is saved
to SONORIG_SCREENSHOT_DIR, else the test's tmp dir)."""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")

from rig.cli import main
from rig.report import figures
from rig.report.fitting import fits
from rig.report.runs import Options, load_campaign
from rig.report.tables import points

#: A unit in parentheses, or a quantity that has none (friction coefficients, counts).
UNIT = re.compile(r"\([^)]*[A-Za-zµ°%][^)]*\)")
DIMENSIONLESS = ("mu_eff", "μ", "phi", "φ", "packing fraction", "beta", "count", "fraction")


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("judged")
    assert main(["run", "demo", "--sim", "--out", str(tmp / "runs")]) == 0
    (run,) = (tmp / "runs").glob("demo-*.h5")
    return tmp, run


def drawn_figures(run: Path, out: Path, monkeypatch) -> dict[str, object]:
    kept: dict[str, object] = {}

    def keep(fig, path):
        kept[Path(path).stem] = fig
        fig.canvas.draw()  # the layout as saved, for the overlap check
        return path

    monkeypatch.setattr(figures, "_save", keep)
    campaign = load_campaign([run], Options(None, None, None))
    pts = points(campaign)
    figures.write_figures(out, campaign, pts, fits(pts))
    return kept


def has_unit(label: str) -> bool:
    return bool(UNIT.search(label)) or any(d in label for d in DIMENSIONLESS)


def test_every_axis_with_data_names_its_unit(demo, monkeypatch):
    tmp, run = demo
    kept = drawn_figures(run, tmp / "figs", monkeypatch)
    assert {"figure3-wire", "pulls"} <= set(kept)
    for name, fig in kept.items():
        for ax in fig.axes:
            if not (ax.lines or ax.collections) or not ax.get_visible():
                continue
            for which, label in (("x", ax.get_xlabel()), ("y", ax.get_ylabel())):
                shared = (ax.get_shared_x_axes() if which == "x" else
                          ax.get_shared_y_axes()).get_siblings(ax)
                labels = [label] + [(a.get_xlabel() if which == "x" else a.get_ylabel())
                                    for a in shared]
                assert any(has_unit(t) for t in labels if t), \
                    f"{name}: {ax.get_title()!r} {which} axis {label!r} names no unit"


def test_no_legend_or_annotation_lies_over_the_plotted_points(demo, monkeypatch):
    tmp, run = demo
    kept = drawn_figures(run, tmp / "figs2", monkeypatch)
    for name, fig in kept.items():
        renderer = fig.canvas.get_renderer()
        for ax in fig.axes:
            legend = ax.get_legend()
            if legend is None:
                continue
            box = legend.get_window_extent(renderer)
            for line in ax.lines:
                xy = ax.transData.transform(line.get_xydata()) if len(line.get_xdata()) else []
                inside = [p for p in xy if box.contains(*p)]
                assert not inside, f"{name}: the legend of {ax.get_title()!r} covers data"


CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"


@pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="Debian's chromium (.ci/run)")
def test_the_report_page_renders_with_its_figures(demo):
    sync_api = pytest.importorskip("playwright.sync_api")
    tmp, run = demo
    assert main(["report", str(run), "--out", str(tmp / "report")]) == 0
    shots = Path(os.environ.get("SONORIG_SCREENSHOT_DIR", tmp))
    shots.mkdir(parents=True, exist_ok=True)
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True,
                                     args=["--headless", "--no-sandbox", "--disable-gpu"])
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 1000})
            page.goto((tmp / "report" / "report.html").as_uri())
            images = page.eval_on_selector_all(
                "img", "els => els.map(e => [e.naturalWidth, e.getAttribute('src')])")
            assert images and all(w > 100 for w, _ in images), images  # every figure loaded
            page.screenshot(path=str(shots / "report.png"), full_page=True)
            assert "Figure 3" in page.text_content("body")
        finally:
            browser.close()


def _texts(fig) -> list[tuple[str, object]]:
    """Every visible, non-empty text of a drawn figure with its box on the canvas: the
    tick labels only of the ticks drawn (matplotlib keeps labels for ticks out of view)."""
    from matplotlib.text import Text

    renderer = fig.canvas.get_renderer()
    ticks, drawn = set(), []
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            for t in axis.get_major_ticks() + axis.get_minor_ticks():
                ticks.update((id(t.label1), id(t.label2)))
            if ax.get_visible() and ax.axison:
                drawn += [lab for t in axis._update_ticks() for lab in (t.label1, t.label2)]
    out = []
    for t in [t for t in fig.findobj(Text) if id(t) not in ticks] + drawn:
        if t.get_visible() and t.get_text().strip() and t.get_figure() is not None:
            box = t.get_window_extent(renderer)
            if box.width > 0 and box.height > 0:
                out.append((t.get_text(), box.shrunk(0.96, 0.9)))  # ink, not padding
    return out


def _overlaps(fig) -> list[tuple[str, str]]:
    boxes = _texts(fig)
    return [(a, b) for i, (a, ba) in enumerate(boxes) for b, bb in boxes[i + 1:]
            if ba.overlaps(bb)]


def _text_over_data(fig) -> list[str]:
    """Titles, labels, annotations and legends that cover a plotted point of any panel."""
    renderer = fig.canvas.get_renderer()
    hits = []
    boxes = _texts(fig) + [(f"legend of {ax.get_title()!r}", ax.get_legend().get_window_extent(
        renderer)) for ax in fig.axes if ax.get_legend() is not None]
    for ax in fig.axes:
        for line in ax.lines:
            if not len(line.get_xdata()) or not line.get_visible():
                continue
            xy = ax.transData.transform(line.get_xydata())
            for text, box in boxes:
                if any(box.contains(*p) for p in xy):
                    hits.append(f"{text!r} over data of {ax.get_title()!r}")
    return sorted(set(hits))


def test_no_text_of_the_demo_s_figures_overlaps_another_or_the_data(demo, monkeypatch):
    tmp, run = demo
    kept = drawn_figures(run, tmp / "figs3", monkeypatch)
    for name, fig in kept.items():
        assert not _overlaps(fig), f"{name}: texts overlap: {_overlaps(fig)}"
        assert not _text_over_data(fig), f"{name}: {_text_over_data(fig)}"


def _bead_points(diameters_mm: list[float], n_velocities: int) -> list:
    """Points of a bead campaign (wire partners included) for figure 5's layout: F_b
    linear in D, mu_eff ~ 1/D, a weak log hardening, lowered by vibration."""
    import math

    from rig.report.tables import Point

    def pt(series, intruder, d, vib, level, v, mu, fb):
        return Point(series=series, intruder=intruder, bead_diameter_m=d, vibration=vib,
                     level=level, velocity_m_s=v, count=3, n_not_steady=0, force_n=0.1,
                     force_rms=0.002, force_stderr=0.001, mu_eff=mu, mu_rms=0.02 * mu,
                     mu_stderr=0.01 * mu, bead_force_n=fb, bead_force_rms=0.02 * fb,
                     bead_force_stderr=0.01 * fb, lid_height_m=0.07, pressure_pa=350.0,
                     units="u")
    out = []
    for vib, level in (("0 %", 0.0), ("50 %", 0.5), ("100 %", 1.0)):
        for i in range(n_velocities):
            v = 1e-6 * 10 ** (i * 3.5 / max(n_velocities - 1, 1))
            out.append(pt("wire", "wire", math.nan, vib, level, v, 1 + 0.1 * i, math.nan))
            for d in diameters_mm:
                fb = 7.0 * d * 1e-3 * (1 + 0.05 * i) * (1.2 - level / 2)
                out.append(pt(f"bead {d:g} mm", "bead", d * 1e-3, vib, level, v,
                              0.1 / d * (1 + 0.05 * i), fb))
    return out


@pytest.mark.parametrize("diameters", [[4.0], [2.0, 3.0, 4.0, 6.0]], ids=["one D", "four D"])
def test_figure5_says_what_one_bead_size_cannot_show_and_keeps_legends_short(
        diameters, tmp_path, monkeypatch):
    """With one bead size F_b(D) and mu_eff(D) cannot be drawn: the panels say so (no
    empty legend); with 8 velocities the colours are a colour bar, not 16 legend rows."""
    kept: dict[str, object] = {}

    def keep(fig, path):
        kept["f"] = fig
        fig.canvas.draw()
        return path

    monkeypatch.setattr(figures, "_save", keep)
    pts = _bead_points(diameters, 8)
    figures.figure5(pts, fits(pts), tmp_path / "f5.png")
    fig = kept["f"]
    panels = {ax.get_title().split(")")[0] + ")": ax for ax in fig.axes if ax.get_title()}
    for ax in fig.axes:
        legend = ax.get_legend()
        if legend is not None:
            assert 0 < len(legend.get_texts()) <= 8, (ax.get_title(), len(legend.get_texts()))
    if len(diameters) == 1:
        for key in ("(b)", "(c)"):
            ax = panels[key]
            assert "not drawn" in ax.get_title() and not ax.lines
            assert any("one bead diameter" in t.get_text() for t in ax.texts)
    else:
        assert len(panels["(b)"].lines) >= 16  # 8 velocities x 2 levels, each a fitted line
        assert "N/m" in panels["(b)"].get_title()
    assert not _overlaps(fig), _overlaps(fig)
    assert not _text_over_data(fig), _text_over_data(fig)
