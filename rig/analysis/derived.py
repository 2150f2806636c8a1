"""Derived quantities: confining pressure, wire stress and effective friction, bead force.

Formulas (physics.md, derived quantities), SI units:
  P(h)        = P0 + phi rho g h,     P0 = 5 rho g d unless given (the lid: 5 grain layers)
  wire        sigma_t = F / S_t,      mu_eff = sigma_t / P(h)
  bead        F_b = F(wire + bead) - F(wire), paired by (velocity, vibration)
              mu_eff = F_b / (pi D^2) / P(h)
Errors: only the force's statistical error is propagated; the cell's geometry (S_t, h, d,
rho, phi) is taken as exact -- a systematic scale common to every point of a curve.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Mapping
from dataclasses import dataclass
from typing import Protocol

from scipy.constants import g as scipy_g

from rig.analysis.estimate import AnalysisError, Estimate

G = scipy_g  # standard gravity, m/s^2 (scipy.constants: the simulator's too)


class CellLike(Protocol):
    """Anything with the cell's attributes (a `Cell`, or a config object); read-only, so
    that a frozen `Cell` is one."""

    @property
    def S_t(self) -> float: ...
    @property
    def h(self) -> float: ...
    @property
    def d(self) -> float: ...
    @property
    def rho(self) -> float: ...
    @property
    def phi(self) -> float: ...


@dataclass(frozen=True)
class Cell:
    """The cell as the analysis needs it.

    S_t: wire outer surface (m^2); h: wire depth below the free surface (m); d: mean grain
    diameter (m); rho: grain density (kg/m^3); phi: packing fraction; P0: lid pressure
    (Pa), None for 5 rho g d.
    """

    S_t: float = 6e-5
    h: float = 1.3e-2
    d: float = 1.2e-3
    rho: float = 2600.0
    phi: float = 0.6
    P0: float | None = None


def lid_pressure(cell: CellLike) -> float:
    """P0: given on the cell, or the weight of 5 grain layers, 5 rho g d."""
    p0 = getattr(cell, "P0", None)
    return float(p0) if p0 is not None else 5.0 * cell.rho * G * cell.d


def pressure(cell: CellLike, *, h: float | None = None, phi: float | None = None) -> float:
    """P(h) = P0 + phi rho g h in Pa; ``h``/``phi`` override the cell's (e.g. measured)."""
    depth = cell.h if h is None else float(h)
    packing = cell.phi if phi is None else float(phi)
    if depth < 0:
        raise AnalysisError(f"depth h must be >= 0, got {depth} m")
    return lid_pressure(cell) + packing * cell.rho * G * depth


def _as_estimate(force: Estimate | float) -> Estimate:
    if isinstance(force, Estimate):
        return force
    return Estimate(value=float(force), stderr=0.0, n_eff=math.nan, method="exact")


def _scaled(est: Estimate, factor: float, what: str) -> Estimate:
    return Estimate(
        value=est.value * factor,
        stderr=abs(est.stderr * factor),
        n_eff=est.n_eff,
        method=f"{what} from force ({est.method})",
        corr=est.corr,
    )


def wire_stress(force: Estimate | float, cell: CellLike) -> Estimate:
    """sigma_t = F / S_t in Pa."""
    if not cell.S_t > 0:
        raise AnalysisError(f"wire surface S_t must be > 0, got {cell.S_t}")
    return _scaled(_as_estimate(force), 1.0 / cell.S_t, "sigma_t")


def wire_mu(
    force: Estimate | float, cell: CellLike, *, h: float | None = None,
    phi: float | None = None,
) -> Estimate:
    """mu_eff = F / S_t / P(h) of the wire."""
    p = pressure(cell, h=h, phi=phi)
    return _scaled(_as_estimate(force), 1.0 / (cell.S_t * p), "wire mu_eff")


def bead_mu(
    bead_force: Estimate | float, diameter_m: float, cell: CellLike, *,
    h: float | None = None, phi: float | None = None,
) -> Estimate:
    """mu_eff = F_b / (pi D^2) / P(h) of the bead of diameter D."""
    if not diameter_m > 0:
        raise AnalysisError(f"bead diameter must be > 0, got {diameter_m}")
    p = pressure(cell, h=h, phi=phi)
    return _scaled(_as_estimate(bead_force), 1.0 / (math.pi * diameter_m**2 * p), "bead mu_eff")


Key = tuple[float, Hashable]  # (velocity m/s, vibration level)


@dataclass(frozen=True)
class BeadPairing:
    """F_b per (velocity, vibration) and the points that found no partner."""

    forces: dict[Key, Estimate]
    unpaired_bead: tuple[Key, ...]
    unpaired_wire: tuple[Key, ...]


def _match(v: float, vib: Hashable, pool: Mapping[Key, Estimate], rtol: float) -> Key | None:
    for key in pool:
        kv, kvib = key
        if kvib == vib and math.isclose(kv, v, rel_tol=rtol, abs_tol=0.0):
            return key
    return None


def bead_force(
    with_bead: Mapping[Key, Estimate],
    wire_alone: Mapping[Key, Estimate],
    *,
    velocity_rtol: float = 1e-6,
) -> BeadPairing:
    """F_b = F(wire + bead) - F(wire), paired by (velocity, vibration), errors in quadrature.

    Velocities match within ``velocity_rtol`` (relative); vibration levels match exactly.
    The two measurements are separate runs, hence independent.
    """
    forces: dict[Key, Estimate] = {}
    used: set[Key] = set()
    unpaired: list[Key] = []
    for key, fb in with_bead.items():
        partner = _match(key[0], key[1], wire_alone, velocity_rtol)
        if partner is None:
            unpaired.append(key)
            continue
        used.add(partner)
        fw = wire_alone[partner]
        forces[key] = Estimate(
            value=fb.value - fw.value,
            stderr=math.hypot(fb.stderr, fw.stderr),
            n_eff=min(fb.n_eff, fw.n_eff),
            method="F(wire+bead) - F(wire), errors in quadrature",
        )
    return BeadPairing(
        forces=forces,
        unpaired_bead=tuple(unpaired),
        unpaired_wire=tuple(k for k in wire_alone if k not in used),
    )
