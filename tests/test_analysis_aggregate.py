"""Statistics across repeats and pooled errors."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rig.analysis.aggregate import Repeat, aggregate, pooled_stderr
from rig.analysis.estimate import AnalysisError


def test_mean_rms_stderr_count_per_point() -> None:
    rng = np.random.default_rng(0)
    rows = []
    truth = {}
    for vib in (0.0, 1.0):
        for v in (1e-5, 1e-4):
            vals = rng.normal(1.0 + vib + v * 1e4, 0.1, 5)
            truth[(vib, v)] = vals
            rows += [Repeat("wire", vib, v * (1 + 1e-12 * k), float(x))
                     for k, x in enumerate(vals)]
    rows.append(Repeat("bead", 1.0, 1e-5, 3.0, stderr=0.2))
    rows.append(Repeat("wire", 0.0, 1e-5, math.nan))  # a failed pull is left out
    pts = aggregate(rows)
    assert [(p.intruder, p.vibration, p.velocity_m_s) for p in pts] == [
        ("bead", 1.0, pytest.approx(1e-5)),
        ("wire", 0.0, pytest.approx(1e-5)), ("wire", 0.0, pytest.approx(1e-4)),
        ("wire", 1.0, pytest.approx(1e-5)), ("wire", 1.0, pytest.approx(1e-4)),
    ]
    for p in pts[1:]:
        vals = truth[(p.vibration, round(p.velocity_m_s, 8))]
        assert p.count == 5
        assert p.mean == pytest.approx(vals.mean())
        assert p.rms == pytest.approx(vals.std(ddof=1))
        assert p.stderr == pytest.approx(vals.std(ddof=1) / math.sqrt(5))
        assert math.isnan(p.within_stderr)
    single = pts[0]
    assert single.count == 1 and math.isnan(single.rms)
    assert single.stderr == pytest.approx(0.2)
    assert single.as_estimate().value == 3.0


@settings(max_examples=50, deadline=None, derandomize=True)
@given(
    values=st.lists(st.floats(-1e3, 1e3), min_size=2, max_size=8),
    shift=st.floats(-1e3, 1e3),
)
def test_rms_invariant_to_offset(values: list[float], shift: float) -> None:
    a = aggregate([Repeat("wire", 1.0, 1e-4, x) for x in values])[0]
    b = aggregate([Repeat("wire", 1.0, 1e-4, x + shift) for x in values])[0]
    assert b.mean == pytest.approx(a.mean + shift, abs=1e-9)
    assert b.rms == pytest.approx(a.rms, rel=1e-6, abs=1e-9)


def test_pooled_stderr_relative_and_absolute() -> None:
    rng = np.random.default_rng(1)
    rows = []
    for v in np.geomspace(1e-6, 1e-3, 7):
        rows += [Repeat("wire", 1.0, float(v), float(v * 1e3 * (1 + 0.1 * rng.normal())))
                 for _ in range(5)]
    pts = aggregate(rows)
    rel = pooled_stderr(pts)
    means = np.array([p.mean for p in pts])
    # relative scatter of 10 %: the pooled error is 10 % / sqrt(5) of each mean
    assert rel / np.abs(means) == pytest.approx(np.full(7, 0.1 / math.sqrt(5)), rel=0.25)
    ab = pooled_stderr(pts, model="absolute")
    assert np.allclose(ab, ab[0])
    with pytest.raises(AnalysisError):
        pooled_stderr(pts, model="guess")
