"""The dashboard in a real headless Chromium (Debian's, driven by Playwright): the page
loads, the live trace updates and the progress of a running simulated protocol shows.
A screenshot is saved (SONORIG_SCREENSHOT_DIR, else the test's tmp dir)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from rig.daemon.testing import DaemonProcess

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic"]

pytestmark = [
    pytest.mark.skipif(not Path(CHROMIUM).exists(),
                       reason="Debian's chromium is not installed (.ci/run installs it)"),
]

SLOW_SWEEP = """\
protocol: dash
seed: 2
steps:
  - sweep:
      over: {velocity: [20 um/s, 30 um/s, 40 um/s, 80 um/s], vibration: [0 %, 100 %]}
      each:
        - pull: {intruder: wire, distance: 1.5 mm, settle: 1 s,
                 record: {force: raw, lid: auto, accel: 1 s every 10 s}}
"""


def test_dashboard_shows_live_trace_and_progress(tmp_path):
    sync_api = pytest.importorskip("playwright.sync_api",
                                   reason="playwright is in the [test] extra")
    proto = tmp_path / "dash.yaml"
    proto.write_text(SLOW_SWEEP)
    shots = Path(os.environ.get("SONORIG_SCREENSHOT_DIR", tmp_path))
    shots.mkdir(parents=True, exist_ok=True)
    with DaemonProcess(tmp_path / "state") as d, sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS, headless=True)
        try:
            page = browser.new_page(viewport={"width": 1180, "height": 1000})
            errors: list[str] = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(d.info["url"] + "/")
            page.wait_for_function("document.getElementById('conn').textContent"
                                   ".includes('live')", timeout=15000)
            assert page.text_content("#state") == "idle"
            job = d.client.post("/api/jobs", {"protocol": str(proto)})
            # the trace grows while the run goes on
            page.wait_for_function("Number(document.getElementById('trace-info')"
                                   ".dataset.samples || 0) >= 3", timeout=30000)
            first = int(page.get_attribute("#trace-info", "data-samples"))
            page.wait_for_function(f"Number(document.getElementById('trace-info')"
                                   f".dataset.samples) > {first + 3}", timeout=30000)
            # progress: units done out of the plan's 8, the unit's label, a state
            page.wait_for_function("/^[2-7] \\/ 8 units$/.test(document.getElementById("
                                   "'progress-text').textContent)", timeout=30000)
            shot = shots / "dashboard.png"
            page.screenshot(path=str(shot), full_page=True)  # mid-run, for a person to look at
            assert page.text_content("#state") in ("running", "paused", "suspended")
            assert "pull" in page.text_content("#unit")
            width = page.evaluate("parseFloat(document.getElementById('bar-fill').style.width)")
            assert 0 < width < 100
            assert "force" in page.text_content("#last")
            body = page.text_content("body")  # one unit convention: g, µm/s, N, mm
            assert "accelerometer rms (g)" in body and "m/s²" not in body
            events = page.text_content("#events")
            assert "unit_start" in events and "unit_end" in events
            assert shot.stat().st_size > 10_000
            assert not errors, errors
            d.wait_job(job["id"], ("done", "faulted"), timeout=60)
            page.wait_for_function("document.getElementById('state').textContent"
                                   " === 'idle'", timeout=15000)
            assert page.text_content("#progress-text") == "8 / 8 units"
            # 1.5 mm pulls reach no steady state under the report's rule: the mu_eff
            # plot draws them hollow and grey and says so beside the plot
            page.wait_for_function("document.getElementById('mu-legend').textContent"
                                   ".includes('not steady')", timeout=15000)
            page.screenshot(path=str(shots / "dashboard-done.png"), full_page=True)
            # a long run's clock reads in hours (as in the report's figures), not 1e4 s
            page.evaluate("""() => { for (const t of [10, 3600, 9000]) {
                onSample({t_s: t, force_n: 1.0, lid_m: 0.07, accel_rms_m_s2: 3.4,
                          state: 'idle', units_done: 8, units_total: 8}); } }""")
            page.wait_for_function("document.getElementById('trace-info').textContent"
                                   ".includes('2.50 h')", timeout=15000)
        finally:
            browser.close()


ATTENDED = """\
protocol: dash-attended
attended: true
steps:
  - pull: {intruder: wire, velocity: 2 mm/s, distance: 2 mm, return: true, vibration: 50 %}
  - operator: {message: "glue the 2 mm bead"}
  - pull: {intruder: wire, velocity: 2 mm/s, distance: 2 mm, return: true, vibration: 50 %}
"""


def test_each_state_is_shown_as_such_on_the_dashboard(tmp_path):
    """Running, paused, waiting for the operator, faulted: the badge, the job line and the
    ETA say it; a screenshot of each for a person to look at."""
    sync_api = pytest.importorskip("playwright.sync_api",
                                   reason="playwright is in the [test] extra")
    slow, attended = tmp_path / "dash.yaml", tmp_path / "attended.yaml"
    slow.write_text(SLOW_SWEEP)
    attended.write_text(ATTENDED)
    shots = Path(os.environ.get("SONORIG_SCREENSHOT_DIR", tmp_path))
    shots.mkdir(parents=True, exist_ok=True)

    def badge(page, text: str) -> None:
        page.wait_for_function(f"document.getElementById('state').textContent"
                               f".startsWith({text!r})", timeout=30000)

    with DaemonProcess(tmp_path / "state") as d, sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS, headless=True)
        try:
            page = browser.new_page(viewport={"width": 1180, "height": 1000})
            page.goto(d.info["url"] + "/")
            job = d.client.post("/api/jobs", {"protocol": str(slow)})
            badge(page, "running")
            page.screenshot(path=str(shots / "dashboard-running.png"), full_page=True)
            d.client.post("/api/pause")
            badge(page, "paused")
            assert "(paused)" in page.text_content("#job")
            assert "frozen: paused" in page.text_content("#eta")
            page.wait_for_function("document.querySelector('#queue tbody').textContent"
                                   ".includes('paused')", timeout=15000)  # the queue row
            page.screenshot(path=str(shots / "dashboard-paused.png"), full_page=True)
            d.client.post("/api/abort", {"reason": "test"})
            d.wait_job(job["id"], ("aborted",), timeout=60)
            d.client.post("/api/resume")
            op = d.client.post("/api/jobs", {"protocol": str(attended)})
            badge(page, "waiting for the operator")
            assert "glue the 2 mm bead" in page.text_content("#prompt")
            assert "frozen: waiting for operator" in page.text_content("#eta")
            page.wait_for_function("document.querySelector('#queue tbody').textContent"
                                   ".includes('waiting for operator')", timeout=15000)
            page.screenshot(path=str(shots / "dashboard-operator.png"), full_page=True)
            prompt = d.status()["prompt"]
            d.client.post("/api/confirm", {"prompt": prompt["id"]})
            d.wait_job(op["id"], ("done",), timeout=60)
            # a job whose protocol changed after it was queued faults before it runs
            d.client.post("/api/pause")
            bad = d.client.post("/api/jobs", {"protocol": str(slow)})
            slow.write_text(SLOW_SWEEP.replace("seed: 2", "seed: 3"))
            d.client.post("/api/resume")
            d.wait_job(bad["id"], ("faulted",), timeout=60)
            badge(page, "faulted")
            assert "faulted" in page.text_content("#queue-state")
            assert f"#{bad['id']} faulted" in page.text_content("#job")
            page.wait_for_function("document.querySelector('#queue tbody').textContent"
                                   ".includes('faulted')", timeout=15000)
            page.screenshot(path=str(shots / "dashboard-faulted.png"), full_page=True)
        finally:
            browser.close()
