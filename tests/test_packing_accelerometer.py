"""The buried accelerometer: calibration, frequency response, square-wave harmonics, signal."""

from __future__ import annotations

import numpy as np
import pytest

from simulators.packing import (
    STANDARD_GRAVITY,
    DriveSegment,
    PackingModel,
    PackingModelError,
    PackingParams,
    accel_rms,
    agitation_energy,
    approximate_mean_force,
    harmonics,
)

P = PackingParams()
VMAX = P.drive_voltage_max


def _model(**changes):
    return PackingModel(P.replace(**changes), seed=3, mean_force=approximate_mean_force)


def test_rms_is_0p35_g_at_max_drive_and_linear_in_voltage():
    assert float(accel_rms(P, 400.0, VMAX)) == pytest.approx(0.35 * STANDARD_GRAVITY, rel=1e-12)
    v = np.array([0.0, 2.5, 5.0, 10.0])
    rms = np.array([float(accel_rms(P, 400.0, x)) for x in v])
    np.testing.assert_allclose(rms, 0.35 * STANDARD_GRAVITY * v / VMAX, rtol=1e-12)


def test_frequency_response_peaks_near_400_hz_like_figure_2():
    f = np.linspace(100.0, 2000.0, 3801)
    energy = agitation_energy(P, f)
    peak = f[np.argmax(energy)]
    assert peak == pytest.approx(400.0, abs=10.0)
    # A clear resonance: the energy falls by > 10x an octave away on either side.
    assert float(agitation_energy(P, 800.0)) < 0.1 * energy.max()
    assert float(agitation_energy(P, 200.0)) < 0.1 * energy.max()
    # The square wave's 3rd harmonic hits the resonance when driving at f_peak / 3.
    bump = (f > 120) & (f < 150)
    assert energy[bump].max() > 1.5 * float(agitation_energy(P, 180.0))


def test_peak_moves_with_the_configured_resonance():
    p = P.replace(accel_peak_frequency=450.0, drive_frequency_ref=450.0)
    f = np.linspace(300.0, 600.0, 601)
    assert f[np.argmax(agitation_energy(p, f))] == pytest.approx(450.0, abs=5.0)


def test_square_wave_harmonics_are_odd_and_fall_off():
    freqs, amp, _ = harmonics(P, 400.0, VMAX)
    np.testing.assert_allclose(freqs, [400.0, 1200.0, 2000.0, 2800.0])
    assert np.all(np.diff(amp) < 0)
    # rms of the sum of harmonics is the reported rms.
    assert np.sqrt(0.5 * np.sum(amp**2)) == pytest.approx(float(accel_rms(P, 400.0, VMAX)))
    # Off resonance, the 3rd harmonic is filtered less than the 4/(3 pi) of a square wave.
    assert amp[1] / amp[0] < 1.0 / 3.0


def test_drive_outside_range_is_rejected():
    with pytest.raises(PackingModelError, match="drive voltage"):
        accel_rms(P, 400.0, 10.5)
    with pytest.raises(PackingModelError, match="drive frequency"):
        accel_rms(P, 0.0, 5.0)


def test_signal_rms_and_spectrum_match_the_model():
    m = _model()
    h = m.history([DriveSegment(0.0, VMAX, 400.0)])
    rate = 25_600.0
    a = m.accel(h, 10.0, 1.0, rate)
    assert a.size == 25_600
    expected = np.hypot(float(accel_rms(P, 400.0, VMAX)), P.accel_noise)
    assert np.sqrt(np.mean(a**2)) == pytest.approx(expected, rel=2e-3)
    spec = np.abs(np.fft.rfft(a)) * 2 / a.size  # 1 Hz bins, 400 Hz is periodic in 1 s
    _, amp, _ = harmonics(P, 400.0, VMAX)
    # Noise-free, the harmonics are the model's exactly; with the sensor noise, each
    # bin's amplitude departs by white noise of rms accel_noise sqrt(2 / N) (per component).
    clean = _model(accel_noise=0.0).accel(h, 10.0, 1.0, rate)
    spec_clean = np.abs(np.fft.rfft(clean)) * 2 / clean.size
    np.testing.assert_allclose(spec_clean[[400, 1200, 2000, 2800]], amp, rtol=1e-9)
    sigma_bin = P.accel_noise * np.sqrt(2.0 / a.size)
    np.testing.assert_allclose(spec[[400, 1200, 2000, 2800]], amp, rtol=0, atol=5 * sigma_bin)
    assert spec[800] < 0.01 * amp[0]  # no even harmonics
    assert spec_clean[800] < 1e-9 * amp[0]


def test_signal_is_noise_only_with_the_drive_off_and_follows_changes():
    m = _model()
    h = m.history([DriveSegment(0.0, VMAX, 400.0), DriveSegment(1.0, 0.0, 400.0),
                   DriveSegment(2.0, 5.0, 400.0)])
    a = m.accel(h, 0.0, 3.0, 25_600.0).reshape(3, -1)
    rms = np.sqrt(np.mean(a**2, axis=1))
    assert rms[1] == pytest.approx(P.accel_noise, rel=0.05)
    assert rms[2] == pytest.approx(0.5 * rms[0], rel=0.01)


def test_drive_phase_runs_on_across_segments():
    # Splitting a constant drive into segments must not change the signal.
    m = _model(accel_noise=0.0)
    one = m.history([DriveSegment(0.0, VMAX, 400.0)])
    split = m.history([DriveSegment(0.0, VMAX, 400.0), DriveSegment(0.123, VMAX, 400.0),
                       DriveSegment(0.5, VMAX, 400.0)])
    np.testing.assert_allclose(m.accel(split, 0.0, 1.0, 10_000.0),
                               m.accel(one, 0.0, 1.0, 10_000.0), rtol=0, atol=1e-9)
    # ... and a frequency step keeps the drive phase continuous (no jump in the drive).
    step = m.history([DriveSegment(0.0, VMAX, 400.0), DriveSegment(0.5, VMAX, 401.0)])
    a = m.accel(step, 0.499, 0.002, 100_000.0)
    assert np.max(np.abs(np.diff(a))) < 2 * np.max(np.abs(np.diff(a[:90])))
