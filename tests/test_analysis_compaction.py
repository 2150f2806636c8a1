"""Packing fraction from the lid height, plateau detection, frequency response peak."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rig.analysis.compaction import (
    accel_rms,
    bed_height,
    frequency_response,
    packing_fraction,
    plateau,
)
from rig.analysis.estimate import AnalysisError

CELL = {"rho_kg_m3": 2600.0, "length_m": 0.19, "width_m": 0.023}


def test_packing_fraction_of_the_paper_bed() -> None:
    h_bed = 0.05
    mass = 0.6 * 2600.0 * 0.19 * 0.023 * h_bed  # a bed at phi = 0.6
    phi = packing_fraction(h_bed + 0.01, mass_kg=mass, offset_m=0.01, **CELL)
    assert float(phi) == pytest.approx(0.6)
    assert float(bed_height(0.06, offset_m=0.01)) == pytest.approx(0.05)
    with pytest.raises(AnalysisError):
        packing_fraction(0.01, mass_kg=mass, offset_m=0.01, **CELL)


@settings(max_examples=50, deadline=None, derandomize=True)
@given(h=st.floats(0.01, 0.2), k=st.floats(0.5, 2.0), offset=st.floats(-0.01, 0.005))
def test_packing_fraction_inverse_to_bed_height(h: float, k: float, offset: float) -> None:
    a = packing_fraction(h + offset, mass_kg=1.0, offset_m=offset, **CELL)
    b = packing_fraction(k * h + offset, mass_kg=1.0, offset_m=offset, **CELL)
    assert float(a / b) == pytest.approx(k, rel=1e-9)


def test_plateau_of_a_compaction_curve() -> None:
    rng = np.random.default_rng(0)
    t = np.arange(0.0, 4 * 3600.0, 10.0)
    tau = 1800.0
    lid = 0.06 + 2e-3 * np.exp(-t / tau) + 2e-6 * rng.normal(size=t.size)
    tol = 5e-6
    res = plateau(t, lid, window_s=600.0, tolerance=tol)
    assert res.reached
    # a straight-line change over the window of about |d lid/dt| * window < tol
    t_expected = tau * math.log(2e-3 * 600.0 / (tau * tol))
    assert res.t_start_s == pytest.approx(t_expected, rel=0.2)
    assert res.value == pytest.approx(0.06, abs=1e-5)
    assert res.change < tol
    still = plateau(t[: t.size // 4], lid[: t.size // 4], window_s=600.0, tolerance=tol)
    assert not still.reached


def test_plateau_must_last() -> None:
    t = np.arange(0.0, 1000.0, 1.0)
    y = np.where(t < 400, 1.0, np.where(t < 600, 1.0 - (t - 400) * 1e-3, 0.8))
    res = plateau(t, y, window_s=50.0, tolerance=1e-3)
    assert res.reached and res.t_start_s >= 590.0  # the early flat part is not the end


def test_frequency_response_peak_by_local_parabola() -> None:
    f0 = 412.0
    freqs = np.arange(200.0, 700.0, 25.0)
    resp = 3.4 / np.sqrt(1.0 + ((freqs - f0) / 60.0) ** 2)
    # two passes over the frequencies, the second slightly noisy: averaged
    rng = np.random.default_rng(1)
    f_all = np.concatenate([freqs, freqs])
    r_all = np.concatenate([resp, resp * (1 + 1e-3 * rng.normal(size=freqs.size))])
    fr = frequency_response(f_all, r_all)
    assert fr.count == (2,) * freqs.size
    assert not fr.peak_on_edge
    assert abs(fr.peak_hz - f0) < 25.0 / 4  # well inside a grid step
    assert fr.peak_rms_m_s2 == pytest.approx(3.4, rel=0.02)
    edge = frequency_response(freqs[:5], resp[:5])
    assert edge.peak_on_edge and edge.peak_hz == freqs[4]


def test_accel_rms_removes_the_mean() -> None:
    t = np.arange(0, 1.0, 1e-4)
    a = 9.81 + 2.0 * np.sin(2 * np.pi * 400 * t)
    assert accel_rms(a) == pytest.approx(2.0 / math.sqrt(2), rel=1e-3)
