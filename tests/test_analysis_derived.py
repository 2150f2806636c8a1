"""Pressure, wire and bead effective friction, bead-force pairing."""

import math
from types import SimpleNamespace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rig.analysis.derived import (
    Cell,
    G,
    bead_force,
    bead_mu,
    lid_pressure,
    pressure,
    wire_mu,
    wire_stress,
)
from rig.analysis.estimate import AnalysisError, Estimate

PAPER = Cell(S_t=6e-5, h=1.3e-2, d=1.2e-3, rho=2600.0, phi=0.6)


def est(value: float, err: float = 0.0) -> Estimate:
    return Estimate(value=value, stderr=err, n_eff=10.0, method="test")


def test_pressure_of_the_paper_cell_is_about_350_pa() -> None:
    # physics.md: P0 = 5 rho g d ~ 150 Pa, P(1.3 cm) ~ 350 Pa
    assert lid_pressure(PAPER) == pytest.approx(150, rel=0.05)
    assert pressure(PAPER) == pytest.approx(350, rel=0.05)


def test_given_p0_and_overrides() -> None:
    cell = Cell(P0=100.0, rho=2000.0, phi=0.5, h=0.01)
    assert pressure(cell) == pytest.approx(100.0 + 0.5 * 2000.0 * G * 0.01)
    assert pressure(cell, h=0.02, phi=0.6) == pytest.approx(100.0 + 0.6 * 2000.0 * G * 0.02)
    assert pressure(cell, h=0.0) == 100.0
    with pytest.raises(AnalysisError):
        pressure(cell, h=-1e-3)


def test_duck_typed_cell() -> None:
    duck = SimpleNamespace(S_t=6e-5, h=1.3e-2, d=1.2e-3, rho=2600.0, phi=0.6)
    f = est(0.02, 1e-4)
    assert wire_mu(f, duck).value == pytest.approx(wire_mu(f, PAPER).value)


def test_wire_stress_and_mu() -> None:
    f = est(0.021, 2e-4)
    s = wire_stress(f, PAPER)
    assert s.value == pytest.approx(0.021 / 6e-5)
    assert s.stderr == pytest.approx(2e-4 / 6e-5)
    mu = wire_mu(f, PAPER)
    assert mu.value == pytest.approx(s.value / pressure(PAPER))
    assert mu.stderr / mu.value == pytest.approx(f.stderr / f.value)
    assert wire_mu(0.021, PAPER).stderr == 0.0


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    force=st.floats(1e-4, 10.0),
    err=st.floats(0.0, 1.0),
    k=st.floats(1e-3, 1e3),
    diameter=st.floats(1e-3, 1e-2),
)
def test_scaling_force_scales_mu(force: float, err: float, k: float, diameter: float) -> None:
    a = wire_mu(est(force, err), PAPER)
    b = wire_mu(est(k * force, k * err), PAPER)
    assert b.value == pytest.approx(k * a.value, rel=1e-9)
    assert b.stderr == pytest.approx(k * a.stderr, rel=1e-9, abs=1e-300)
    c = bead_mu(est(force, err), diameter, PAPER)
    d = bead_mu(est(k * force, k * err), diameter, PAPER)
    assert d.value == pytest.approx(k * c.value, rel=1e-9)
    # mu_eff ~ 1 / D^2 at a fixed bead force
    e = bead_mu(est(force, err), 2 * diameter, PAPER)
    assert e.value == pytest.approx(c.value / 4, rel=1e-9)


def test_bead_mu_formula() -> None:
    fb = est(0.1, 0.01)
    d = 4e-3
    mu = bead_mu(fb, d, PAPER)
    assert mu.value == pytest.approx(0.1 / (math.pi * d**2) / pressure(PAPER))
    with pytest.raises(AnalysisError):
        bead_mu(fb, 0.0, PAPER)


def test_bead_force_pairs_by_velocity_and_vibration() -> None:
    with_bead = {
        (1e-5, 1.0): est(0.30, 0.03),
        (1e-4 * (1 + 1e-9), 1.0): est(0.40, 0.04),  # float noise on V still pairs
        (1e-4, 0.5): est(0.50, 0.01),               # no wire run at vibration 0.5
    }
    wire = {
        (1e-5, 1.0): est(0.10, 0.04),
        (1e-4, 1.0): est(0.12, 0.03),
        (1e-3, 1.0): est(0.20, 0.01),               # no bead run at 1e-3
    }
    pairing = bead_force(with_bead, wire)
    assert set(pairing.forces) == {(1e-5, 1.0), (1e-4 * (1 + 1e-9), 1.0)}
    fb = pairing.forces[(1e-5, 1.0)]
    assert fb.value == pytest.approx(0.20)
    assert fb.stderr == pytest.approx(0.05)
    assert pairing.unpaired_bead == ((1e-4, 0.5),)
    assert pairing.unpaired_wire == ((1e-3, 1.0),)
