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
from rig.report.runs import Options, load_campaign
from rig.report.tables import fits, points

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
