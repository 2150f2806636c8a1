"""Sampled signals: start-up transient, steady state, fluctuations, statelessness, cost.

The steady drag comes from the closed-form stand-in of the spring-block model here, so
these tests exercise the signal machinery alone (the physics is in test_packing_drag).
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from simulators.packing import (
    DriveSegment,
    PackingModel,
    PackingModelError,
    PackingParams,
    Pull,
    approximate_mean_force,
    prepared_state,
    sample_grid,
)

P = PackingParams()
VMAX = P.drive_voltage_max
D = P.grain_diameter
QUIET = {"force_noise": 0.0, "slip_amplitude": 0.0, "vibrated_fluctuation": 0.0,
         "run_scatter": 0.0}


def _model(seed=7, **changes):
    return PackingModel(P.replace(**changes), seed=seed, mean_force=approximate_mean_force)


def _travel(pull, n, rate):
    return np.clip(pull.velocity * (np.arange(n) / rate - pull.start), 0.0, None)


# --- start-up transient and steady state ------------------------------------------------
def test_wire_overshoots_then_relaxes_within_a_few_mm():
    m = _model(**QUIET)
    pull = Pull(start=1.0, velocity=1e-4)
    f = m.force(pull, 0.0, 101.0, 1000.0)
    x = _travel(pull, f.size, 1000.0)
    steady = m.signals.steady_force(pull)
    assert np.all(f[x == 0] == 0)  # nothing before the stage moves
    assert f.max() > 1.2 * steady  # overshoot
    assert x[np.argmax(f)] < 0.5e-3  # early in the travel
    late = x > 4e-3
    np.testing.assert_allclose(f[late], steady, rtol=0.02)
    assert abs(f[x > 9e-3].mean() / steady - 1) < 1e-3


def test_bead_contribution_relaxes_over_about_one_grain_diameter():
    m = _model(**QUIET)
    wire = Pull(start=0.0, velocity=1e-4)
    bead = Pull(start=0.0, velocity=1e-4, bead_diameter=2e-3)
    rate = 1000.0
    fw, fb = m.force(wire, 0.0, 60.0, rate), m.force(bead, 0.0, 60.0, rate)
    x = _travel(bead, fb.size, rate)
    excess = (fb - fw) / m.signals.model_drag(bead).bead - 1.0  # relative bead overshoot
    assert excess[np.searchsorted(x, 0.2 * D)] > 0.2
    assert abs(excess[np.searchsorted(x, D)]) < 0.05
    assert abs(excess[np.searchsorted(x, 3 * D)]) < 1e-3
    # The wire part is still relaxing at x = d: the bead's transient is the faster one.
    wire_excess = fw / m.signals.model_drag(wire).wire - 1.0
    assert wire_excess[np.searchsorted(x, D)] > 0.05


def test_steady_mean_with_fluctuations_and_noise_is_the_model_value():
    m = _model()
    pull = Pull(start=0.0, velocity=1e-3, voltage=5.0)
    f = m.force(pull, 0.0, 60.0, 1000.0)
    x = _travel(pull, f.size, 1000.0)
    assert f[x > 5e-3].mean() == pytest.approx(m.signals.steady_force(pull), rel=0.01)


def test_repeats_scatter_around_the_model_mean():
    m = _model()
    k = np.array([m.signals.run_factor(Pull(0.0, 1e-4, realization=r)) for r in range(400)])
    assert k.mean() == pytest.approx(1.0, abs=0.01)
    assert k.std() == pytest.approx(P.run_scatter, rel=0.15)


def _fluct(voltage):
    m = _model(force_noise=0.0, run_scatter=0.0)
    pull = Pull(start=0.0, velocity=1e-3, voltage=voltage)  # 1000 knots, 330 slips
    f = m.force(pull, 0.0, 100.0, 1000.0)
    x = _travel(pull, f.size, 1000.0)
    return f[x > 5e-3] / m.signals.steady_force(pull) - 1.0


def _skew(d):
    d = d - d.mean()
    return float(np.mean(d**3) / np.mean(d**2) ** 1.5)


def test_sawtooth_without_vibration_gaussian_with_it():
    still, shaken = _fluct(0.0), _fluct(VMAX)
    # Stick-slip: slow loading, sudden drops -> strongly negative skew of the increments.
    assert _skew(np.diff(still)) < -3.0
    assert abs(_skew(np.diff(shaken))) < 0.5
    assert abs(_skew(shaken)) < 0.3
    assert 0 < shaken.std() < 0.7 * still.std()


def test_force_creeps_away_after_the_stage_stops():
    m = _model(**QUIET)
    pull = Pull(start=0.0, velocity=1e-3, travel=5e-3)  # stops at t = 5 s
    f = m.force(pull, 0.0, 5.0 + P.creep_time, 100.0)
    held = f[np.searchsorted(np.arange(f.size) / 100.0, 5.0)]
    assert held == pytest.approx(m.signals.steady_force(pull), rel=0.01)
    assert f[-1] == pytest.approx(held * np.exp(-1.0), rel=0.01)


# --- lid ----------------------------------------------------------------------------------
def test_lid_signal_follows_compaction_plus_small_noise():
    m = _model()
    h = m.history([DriveSegment(0.0, VMAX, 400.0), DriveSegment(4 * 3600.0, 0.0, 400.0)])
    lid = m.lid(h, 0.0, 5 * 3600.0, 1.0)
    model = h.lid_height(np.arange(lid.size, dtype=float))
    assert np.std(lid - model) == pytest.approx(P.lid_noise, rel=0.05)
    assert lid[:10].mean() - lid[-3600:].mean() > 1e-3  # sank by millimetres
    assert lid[-3600:].mean() == pytest.approx(prepared_state(P).lid_height(P), abs=1e-7)


# --- statelessness ------------------------------------------------------------------------
def _all_channels(m, t0, span, rate):
    pull = Pull(start=0.3, velocity=2e-3, voltage=5.0, bead_diameter=3e-3, travel=4e-3)
    h = m.history([DriveSegment(0.1, VMAX, 400.0), DriveSegment(1.7, 4.0, 433.0)])
    return m.force(pull, t0, span, rate), m.lid(h, t0, span, rate), m.accel(h, t0, span, rate)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 19_000), st.integers(0, 12_000), st.sampled_from([1000.0, 5120.0]))
def test_sub_span_gives_the_same_samples(offset, length, rate):
    m = _model()
    whole = _all_channels(m, 0.0, 35_000 / rate, rate)
    part = _all_channels(m, offset / rate, length / rate, rate)
    for w, p in zip(whole, part, strict=True):
        assert np.array_equal(w[offset : offset + length], p)


def test_long_requests_agree_with_daq_sized_blocks():
    # Long requests are computed in chunks; DAQ blocks cut them elsewhere.
    m = _model()
    whole = _all_channels(m, 0.0, 150.0, 1000.0)
    blocks = [_all_channels(m, k * 0.5, 0.5, 1000.0) for k in range(120, 150)]
    for i, w in enumerate(whole):
        assert np.array_equal(w[60_000:75_000], np.concatenate([b[i] for b in blocks]))
    part = _all_channels(m, 65.0, 70.0, 1000.0)
    for w, p in zip(whole, part, strict=True):
        assert np.array_equal(w[65_000:135_000], p)


def test_fast_pull_sampled_slowly_is_still_consistent():
    m = _model()
    pull = Pull(start=0.0, velocity=5e-3)  # ~2 slips per sample at 10 S/s
    whole = m.force(pull, 0.0, 100.0, 10.0)
    assert np.array_equal(whole[317:512], m.force(pull, 31.7, 19.5, 10.0))


def test_seed_and_realization_fix_the_randomness():
    pull = Pull(start=0.0, velocity=1e-4)
    a = _model(seed=1).force(pull, 0.0, 10.0, 100.0)
    assert np.array_equal(a, _model(seed=1).force(pull, 0.0, 10.0, 100.0))
    assert not np.array_equal(a, _model(seed=2).force(pull, 0.0, 10.0, 100.0))
    other = Pull(start=0.0, velocity=1e-4, realization=1)
    assert not np.array_equal(a, _model(seed=1).force(other, 0.0, 10.0, 100.0))


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 5000), st.integers(-10_000, 10_000),
       st.sampled_from([1.0, 10.0, 1000.0, 25_600.0]))
def test_signal_length_is_span_times_rate(count, first, rate):
    m = _model()
    for sig in _all_channels(m, first / rate, count / rate, rate):
        assert sig.shape == (count,)
        assert np.all(np.isfinite(sig))


class _LineCounter:
    """Counts Python lines executed inside simulators.packing while active."""

    def __init__(self):
        self.lines = 0

    def _trace(self, frame, event, arg):
        if "simulators/packing" not in frame.f_code.co_filename:
            return None
        if event == "line":
            self.lines += 1
        return self._trace

    def __enter__(self):
        sys.settrace(self._trace)
        return self

    def __exit__(self, *exc):
        sys.settrace(None)


def test_cost_is_vectorised_no_python_work_per_sample():
    m = _model()
    _all_channels(m, 0.0, 1.0, 1000.0)  # warm the drag cache
    counts = []
    sizes = (20_000, 400_000)  # both past every phase of the pull and drive history
    for n in sizes:
        with _LineCounter() as c:
            _all_channels(m, 0.0, n / 1000.0, 1000.0)
        counts.append(c.lines)
    # 20x the samples: only more random-number blocks (8192 samples each), far below
    # one Python line per sample.
    assert counts[1] - counts[0] < (sizes[1] - sizes[0]) / 100


def test_bad_requests_are_rejected():
    with pytest.raises(PackingModelError, match="whole numbers of samples"):
        sample_grid(0.00005, 1.0, 1000.0)
    with pytest.raises(PackingModelError, match="span"):
        sample_grid(0.0, -1.0, 1000.0)
    with pytest.raises(PackingModelError, match="sample rate"):
        sample_grid(0.0, 1.0, 0.0)
    with pytest.raises(PackingModelError, match="pull velocity"):
        Pull(start=0.0, velocity=0.0)
    with pytest.raises(PackingModelError, match="seed"):
        _model(seed=-1)
    assert sample_grid(1.5, 2.0, 1000.0) == (1500, 2000)


def test_force_into_a_given_array_is_the_same_and_checked():
    m = _model()
    pull = Pull(start=1.0, velocity=1e-5, voltage=0.5 * VMAX, travel=2e-5)
    want = m.signals.force_samples(pull, 100, 5000, 1000.0)
    buf = np.full(7000, np.nan)
    got = m.signals.force_samples(pull, 100, 5000, 1000.0, out=buf[1000:6000])
    assert got.base is buf and np.array_equal(buf[1000:6000], want)
    assert np.isnan(buf[:1000]).all() and np.isnan(buf[6000:]).all()
    for bad in (np.empty(4999), np.empty(5000, np.float32), np.empty(10000)[::2]):
        with pytest.raises(PackingModelError):
            m.signals.force_samples(pull, 100, 5000, 1000.0, out=bad)


def test_lid_samples_are_the_history_lid_height_across_segments():
    m = _model(lid_noise=0.0)
    h = m.history([DriveSegment(10.0, VMAX, 400.0), DriveSegment(500.0, 0.0, 400.0),
                   DriveSegment(900.5, 0.5 * VMAX, 300.0)], prepared_state(P))
    rate = 10.0
    got = m.signals.lid_samples(h, 0, 12_000, rate)
    np.testing.assert_allclose(got, h.lid_height(np.arange(12_000) / rate), rtol=1e-14)
    np.testing.assert_array_equal(m.signals.lid_samples(h, 4990, 30, rate), got[4990:5020])
    assert m.signals.lid_samples(h, 0, 0, rate).size == 0
