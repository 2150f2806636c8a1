"""Packing parameters, compaction under vibration and the lid height (no stick-slip needed)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from simulators.packing import (
    STANDARD_GRAVITY,
    CompactionState,
    DriveSegment,
    PackingModelError,
    PackingParams,
    VibrationHistory,
    accel_rms,
    compaction_rate,
    effective_time_for,
    lid_height,
    packing_fraction,
    prepared_state,
)

P = PackingParams()
HOUR = 3600.0
A_MAX = P.accel_rms_max


# --- parameters -------------------------------------------------------------------------
def test_derived_pressures_and_resonance_match_the_paper():
    assert P.lid_pressure == pytest.approx(150.0, rel=0.03)  # 5 rho g d
    assert P.pressure(0.013, 0.6) == pytest.approx(350.0, rel=0.02)
    assert P.natural_frequency == pytest.approx(500.0, rel=0.03)  # c / h, c = 40 m/s
    assert 0.75 < P.omega_ref < 0.85
    assert P.spring_rms_velocity == pytest.approx(1.2e-3, rel=0.1)


@pytest.mark.parametrize(
    ("name", "value", "fragment"),
    [
        ("grain_density", -1.0, "grain_density must be > 0"),
        ("wire_beta", -0.1, "wire_beta must be >= 0"),
        ("phi_final", 0.5, "phi_final=0.5"),
        ("linear_velocity", math.nan, "linear_velocity must be finite"),
        ("square_harmonics", 0, "square_harmonics"),
        ("gamma_max", 0.8, "gamma_max must be > 1"),
        ("bead_gamma_max", 1.2, "bead_gamma_max must be < 1"),
        ("drive_frequency_ref", 489.7075, "resonance"),
        ("cell_width", "wide", "cell_width must be a number"),
    ],
)
def test_invalid_parameters_are_rejected_by_name(name, value, fragment):
    with pytest.raises(PackingModelError, match=fragment):
        PackingParams(**{name: value})
    assert issubclass(PackingModelError, ValueError)


def test_replace_revalidates():
    assert P.replace(wire_mu0=2.0).wire_mu0 == 2.0
    with pytest.raises(PackingModelError, match="wire_mu0"):
        P.replace(wire_mu0=0.0)


# --- compaction law ---------------------------------------------------------------------
def test_preparation_reaches_phi_0p6_and_ten_hours_hardly_differ():
    phi4 = prepared_state(P).phi(P)
    assert phi4 == pytest.approx(0.6, abs=0.005)
    phi10 = float(packing_fraction(P, 10 * HOUR))
    assert 0 < phi10 - phi4 < 1e-3
    # The lid settles by only tens of micrometres between 4 h and 10 h.
    assert 0 < lid_height(P, phi4) - lid_height(P, phi10) < 5e-5
    # ... whereas the first 4 h compact a lot more.
    assert phi4 - P.phi_initial > 20 * (phi10 - phi4)


def test_lid_height_conserves_grain_mass():
    for phi in (0.57, 0.6):
        h = float(lid_height(P, phi))
        mass = P.grain_density * phi * h * P.cell_length * P.cell_width
        assert mass == pytest.approx(P.grain_mass, rel=1e-12)
    assert float(lid_height(P, 0.6)) == pytest.approx(0.073, rel=0.05)


def test_effective_time_inverts_the_law():
    for t in (0.0, 1.0, 100.0, 4 * HOUR):
        assert effective_time_for(P, float(packing_fraction(P, t))) == pytest.approx(
            t, rel=1e-9, abs=1e-9)
    with pytest.raises(PackingModelError, match="phi must be in"):
        effective_time_for(P, 0.61)


def test_compaction_needs_vibration_and_slows_at_weaker_drive():
    assert compaction_rate(P, 0.0) == 0.0
    assert compaction_rate(P, A_MAX) == pytest.approx(1.0)
    assert compaction_rate(P, 0.5 * A_MAX) == pytest.approx(0.25)  # energy ~ a^2
    state = CompactionState(100.0)
    assert state.advanced(P, 1e6, 0.0) == state
    # Off the resonance the same voltage delivers less vibration, so compacts less.
    off = float(accel_rms(P, 200.0, P.drive_voltage_max))
    assert compaction_rate(P, off) < 0.5


def test_accelerometer_calibration_is_0p35_g():
    rms = float(accel_rms(P, 400.0, P.drive_voltage_max))
    assert rms / STANDARD_GRAVITY == pytest.approx(0.35, rel=1e-9)


# --- piecewise history ------------------------------------------------------------------
def _history(segments, initial=None):
    return VibrationHistory(P, [DriveSegment(*s) for s in segments], initial)


def test_history_is_continuous_and_continues_where_it_was():
    h = _history([(0.0, 10.0, 400.0), (4 * HOUR, 5.0, 400.0), (5 * HOUR, 0.0, 400.0)])
    for edge in (4 * HOUR, 5 * HOUR):
        left, right = h.phi([edge - 1e-6, edge + 1e-6])
        assert right - left == pytest.approx(0.0, abs=1e-9)
    # After the preparation, phi is the prepared value; with the drive off it stays put.
    assert float(h.phi(4 * HOUR)) == pytest.approx(prepared_state(P).phi(P), abs=1e-12)
    assert float(h.phi(5 * HOUR)) == float(h.phi(50 * HOUR))
    # Half voltage: a quarter of the compaction speed, continuing from the prepared state.
    te = h.effective_time([4 * HOUR, 5 * HOUR])
    assert te[1] - te[0] == pytest.approx(0.25 * HOUR, rel=1e-9)
    # Splitting a segment in two changes nothing.
    split = _history([(0.0, 10.0, 400.0), (2 * HOUR, 10.0, 400.0), (4 * HOUR, 5.0, 400.0),
                      (5 * HOUR, 0.0, 400.0)])
    t = np.linspace(0, 6 * HOUR, 101)
    np.testing.assert_allclose(split.phi(t), h.phi(t), rtol=0, atol=1e-14)


def test_history_starts_from_the_given_state():
    prepared = prepared_state(P)
    h = _history([(100.0, 10.0, 400.0)], initial=prepared)
    assert float(h.phi(0.0)) == pytest.approx(prepared.phi(P))
    assert h.state_at(100.0 + HOUR).effective_time == pytest.approx(5 * HOUR)
    assert h.drive_at(50.0).voltage == 0.0
    assert h.drive_at(150.0).voltage == 10.0


def test_history_rejects_unsorted_segments_and_bad_drive():
    with pytest.raises(PackingModelError, match="strictly increasing"):
        _history([(10.0, 1.0, 400.0), (5.0, 1.0, 400.0)])
    with pytest.raises(PackingModelError, match="drive voltage"):
        _history([(0.0, 11.0, 400.0)])
    with pytest.raises(PackingModelError, match="effective time"):
        packing_fraction(P, -1.0)


segment = st.tuples(
    st.floats(1.0, 5 * HOUR),  # duration
    st.floats(0.0, 10.0),  # voltage
    st.floats(50.0, 2000.0),  # frequency
)


@settings(max_examples=60, deadline=None)
@given(st.lists(segment, min_size=1, max_size=8), st.floats(0.0, 1e5))
def test_compaction_is_monotone_for_any_history(pieces, initial):
    starts = np.concatenate([[0.0], np.cumsum([d for d, _, _ in pieces])[:-1]])
    h = VibrationHistory(
        P, [DriveSegment(s, v, f) for s, (_, v, f) in zip(starts, pieces, strict=True)],
        CompactionState(initial))
    t = np.linspace(-HOUR, starts[-1] + pieces[-1][0] + HOUR, 2001)
    phi = h.phi(t)
    assert np.all(np.diff(phi) >= 0)
    assert np.all(np.diff(h.lid_height(t)) <= 0)
    assert np.all((phi >= P.phi_initial) & (phi < P.phi_final))
