"""The deterministic figures the README quotes are what the code computes now.

Each figure here comes from a computation with no seed and no wall clock (the
spring-block solver, the packing model, the test suite's own parameter lists), and the
text names the command that reproduces it; these tests recompute it and compare it with
the digits the README shows, so it cannot drift. Timing figures and seeded campaigns are
not here: the campaigns' figures are checked where they are run
(tests/test_report_campaigns.py), and docs/protocols.md's table in
tests/test_docs_protocols.py.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from simulators.packing.drag import DragModel
from simulators.packing.params import PackingParams
from simulators.packing.summary import summarize
from simulators.stickslip import mean_force, threshold

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"


def _readme() -> str:
    return README.read_text(encoding="utf-8")


def _flat(text: str) -> str:
    """The text with its line breaks and runs of spaces made single spaces."""
    return " ".join(text.split())


def _sci(x: float, digits: int) -> str:
    """x as the README writes it: 2.6e-2, 2e-3 (no zero-padded exponent)."""
    mantissa, exponent = f"{x:.{digits}e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def _section(text: str, heading: str) -> str:
    return text.split(heading, 1)[1].split("\n## ", 1)[0]


def test_the_usage_example_prints_what_the_readme_says() -> None:
    text = _readme()
    (line,) = [x for x in text.splitlines() if x.startswith("r.value, r.error, r.regime")]
    shown_value, shown_error, _ = (s.strip() for s in line.split("#", 1)[1].split(","))
    r = mean_force(0.1, 7.0, 10.0)
    assert f"{r.value:.10f}" == shown_value, f"README: mean_force(0.1, 7, 10) is {r.value}"
    assert _sci(r.error, 0) == shown_error, (
        f"README: its error is now {r.error:.1e}")
    (line,) = [x for x in text.splitlines() if x.startswith("threshold(0.28, 10.0)")]
    shown = line.split("#", 1)[1].split()[0]
    assert f"{threshold(0.28, 10.0):.8f}" == shown


def test_always_sliding_table_is_the_median_deviation() -> None:
    """The README's 1/gamma^2 table: the median over 8 log-spaced V/A in 0.01 .. 0.6 at
    w = 10 of |<F> / ((2/pi) arcsin(V/A)) - 1|, two significant digits."""
    section = _section(_readme(), "**Always-sliding limit.**")
    rows = dict(re.findall(r"^\| (\d+) \| ([\d.e-]+) \|$", section, re.M))
    assert sorted(map(int, rows)) == [7, 20, 50, 200, 1000]
    omega = 10.0
    for gamma, shown in rows.items():
        amp = omega * float(gamma) / abs(omega ** 2 - 1.0)
        dev = [abs(mean_force(f * amp, float(gamma), omega).value
                   / (2 / math.pi * math.asin(f)) - 1.0)
               for f in np.geomspace(0.01, 0.6, 8)]
        median = float(np.median(dev))
        assert _sci(median, 1) == shown, f"README: gamma {gamma} now gives {median:.2g}"
    low = float(rows["7"]) * 100
    assert f"At the paper's γ = 7 the formula is therefore {low:.1f} % low" in _flat(section)


def test_threshold_approach_figures() -> None:
    text = _flat(_readme())
    gap_small = mean_force(1e-6, 0.28, 10.0).value - 0.72
    gap_large = mean_force(0.01, 0.28, 10.0).value - 0.72
    assert (f"At V = 1e-6 the gap is still {_sci(gap_small, 0)} (ω = 10, γ = 0.28), and at "
            f"V = 0.01 it is {gap_large:.2f}") in text
    off = abs(threshold(0.28, 10.0) - 0.72)
    assert off < 2e-8 and f"It recovers 1 - γ to {_sci(off, 0)}" in text


def test_packing_summary_block_is_the_summary() -> None:
    """Every number of the README's `python -m simulators.packing` block is printed by it."""
    block = _readme().split("numbers:\n\n```\n", 1)[1].split("```", 1)[0]
    out = "\n".join(summarize(drag=DragModel(PackingParams())).lines())  # what __main__ prints
    numbers = re.findall(r"(?<![\w.])\d[\d.e+-]*", block.split(":", 1)[1])
    assert len(numbers) > 10
    for line in block.strip().splitlines():
        label, values = (s.strip() for s in line.split(":", 1))
        for number in re.findall(r"(?<![\w.])\d[\d.e+-]*\d|(?<![\w.])\d", values):
            assert number in out, f"README's packing summary, {label}: {number} not printed"


def test_drag_figures() -> None:
    """7.6 % (the paper's (2/pi)/A against the solver's slope) and the bead's mu_eff at
    V = 1e-4 m/s without vibration."""
    text = _flat(_readme())
    d = DragModel(PackingParams())
    p = d.params
    miss = d.linear_slope * p.sliding_amplitude_max * math.pi / 2 - 1.0
    assert f"would miss V* by {miss * 100:.1f} %" in text.replace("V\\*", "V*")
    two, six = d.bead_mu_eff(1e-4, 0.0, 2e-3), d.bead_mu_eff(1e-4, 0.0, 6e-3)
    assert f"mu_eff(2 mm) = {two:.2f} and mu_eff(6 mm) = {six:.2f}" in text


def test_noise_free_beta_of_paper_wire() -> None:
    """docs/report.md: the simulator's noise-free wire curve at 0 %, fitted like the
    report's log law (unweighted, ln V), over paper-wire's 8 velocities and its top two
    decades."""
    text = _flat((ROOT / "docs" / "report.md").read_text(encoding="utf-8"))
    d = DragModel(PackingParams())
    v = np.array([1e-6, 3.3e-6, 1e-5, 3.3e-5, 1e-4, 3.3e-4, 1e-3, 5e-3])
    mu = np.array([d.wire_mu_eff(x, 0.0) for x in v])
    top = float(np.polyfit(np.log(v[-4:]), mu[-4:], 1)[0])
    every = float(np.polyfit(np.log(v), mu, 1)[0])
    assert f"noise-free curve gives {top:.3f} by the same (unweighted) fit" in text
    assert f"The noise-free curve gives {every:.3f}." in text


def test_fault_matrix_count() -> None:
    pytest.importorskip("test_fault_matrix")
    from test_fault_matrix import IN_PROCESS, PROCESS_CASES

    cases = len(IN_PROCESS) + len(PROCESS_CASES)
    text = _flat(_readme())
    assert f"a child `rig run`: {cases} cases" in text
    assert f"the fault matrix ({cases} cases" in text


def test_largest_library_protocol() -> None:
    text = _flat((ROOT / "docs" / "protocols.md").read_text(encoding="utf-8"))
    largest = max(p.stat().st_size for p in (ROOT / "protocols").glob("*.yaml"))
    assert f"the library's largest protocol is {round(largest / 1000)} kB" in text
