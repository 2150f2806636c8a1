"""Steady drag on the wire and on a bead intruder, from the paper's spring-block model.

mu_eff = mu(V) <F~>(V~, gamma, w): a local friction with logarithmic hardening,
mu(V) = mu0 + beta ln(1 + V / V0) (log above V0, a dynamical threshold mu0 below),
times the rescaled mean force of the spring-block model (:mod:`simulators.stickslip`):

    V~    = V / V_c                    spring-block velocity scale V_c (per intruder)
    gamma = gamma_max * a_rms / a_max  vibration delivered (accelerometer rms)
    w     = f_drive / f0               f0 = c / (2 pi h), w = 0.82 at 400 Hz

Without vibration <F~> = 1 exactly and mu_eff = mu(V). Below gamma = 1 the model keeps
a threshold, <F~> ~ 1 - gamma, rising slowly with V~ (stick-slip): vibration lowers the
drag and the log slope of mu_eff barely changes (the bead, gamma_max < 1). Above
gamma = 1 and at low V the spring always slips, <F~> = s0 V~ with s0 the model's slope
(7.6 % above the paper's (2/pi)/A, as the friction damps the spring), so
mu_eff -> mu0 s0 V / V_c = V / V*: the wire's V_c is calibrated on the solver so that
this low-V slope is exactly the configured V* (gamma_max > 1).

Bead: mu_eff_b = (l / D) mu_b(V) <F~>, so F_b = mu_eff_b pi D^2 P(h) = pi D l mu_b <F~> P
grows as D while <F~> does not depend on D. The bead's V_c goes as 1 / D (friction
force ~ D^2, mass set moving ~ D^3), so at high vibration and high V, where <F~> still
rises with V~, larger beads drag relatively more: F_b departs from linearity in D.
Each (V~, gamma, w) is solved once and cached: a solve costs up to ~0.3 s.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from .accelerometer import vibration_level
from .compaction import prepared_state
from .params import PackingModelError, PackingParams

__all__ = [
    "DragModel",
    "MeanForce",
    "SpringBlockPoint",
    "SteadyDrag",
    "bead_point",
    "local_friction",
    "wire_point",
]

#: Signature of :func:`simulators.stickslip.mean_force`; the result needs ``.value``,
#: ``.error`` and ``.regime``.
MeanForce = Callable[..., Any]


def local_friction(velocity: float, mu0: float, beta: float, v0: float) -> float:
    """mu(V) = mu0 + beta ln(1 + V / V0): log hardening above V0, threshold mu0 below."""
    return mu0 + beta * math.log1p(velocity / v0)


@dataclass(frozen=True)
class SpringBlockPoint:
    """Where a pull sits in the spring-block model, and the friction that scales it."""

    velocity: float  # rescaled block velocity V~
    gamma: float  # rescaled vibration force amplitude
    omega: float  # drive frequency / natural frequency
    friction: float  # local friction mu(V) that multiplies <F~>
    geometry: float = 1.0  # l / D for a bead, 1 for the wire


def _check(velocity: float, rms: float, frequency: float) -> None:
    if not math.isfinite(velocity) or velocity < 0:
        raise PackingModelError(f"pulling velocity must be >= 0 m/s, got {velocity!r}")
    if not math.isfinite(frequency) or frequency <= 0:
        raise PackingModelError(f"drive frequency must be > 0 Hz, got {frequency!r}")
    if not math.isfinite(rms) or rms < 0:
        raise PackingModelError(f"accelerometer rms must be >= 0 m/s^2, got {rms!r}")


def wire_point(
    params: PackingParams, velocity: float, rms: float, frequency: float, velocity_scale: float
) -> SpringBlockPoint:
    """Spring-block coordinates of the wire pulled at ``velocity`` under vibration ``rms``.

    ``velocity_scale`` is the wire's V_c (see :attr:`DragModel.wire_velocity_scale`).
    """
    _check(velocity, rms, frequency)
    return SpringBlockPoint(
        velocity=velocity / velocity_scale,
        gamma=params.gamma_max * vibration_level(params, rms),
        omega=params.omega_ratio(frequency),
        friction=local_friction(velocity, params.wire_mu0, params.wire_beta, params.wire_v0),
    )


def bead_point(
    params: PackingParams, velocity: float, rms: float, frequency: float, diameter: float
) -> SpringBlockPoint:
    """Spring-block coordinates of a bead of ``diameter`` [m] (its own contribution)."""
    _check(velocity, rms, frequency)
    if not math.isfinite(diameter) or diameter <= 0:
        raise PackingModelError(f"bead diameter must be > 0 m, got {diameter!r}")
    scale = params.bead_velocity_scale * params.bead_reference_diameter / diameter
    return SpringBlockPoint(
        velocity=velocity / scale,
        gamma=params.bead_gamma_max * vibration_level(params, rms),
        omega=params.omega_ratio(frequency),
        friction=local_friction(velocity, params.bead_mu0, params.bead_beta, params.bead_v0),
        geometry=params.bead_hardening_length / diameter,
    )


@dataclass(frozen=True)
class SteadyDrag:
    """Steady mean drag of one pull: forces [N], pressure [Pa], effective frictions."""

    wire: float
    bead: float  # 0 without a bead
    pressure: float
    wire_mu_eff: float
    bead_mu_eff: float  # NaN without a bead
    regimes: tuple[str, ...]  # spring-block regime of the wire, then of the bead

    @property
    def total(self) -> float:
        """What the force probe reads in steady state: wire plus bead."""
        return self.wire + self.bead


def _context(kind: str, velocity: float, rms: float, frequency: float) -> str:
    return (f" ({kind} at V={velocity:.4g} m/s, accelerometer rms={rms:.4g} m/s^2, "
            f"drive {frequency:.6g} Hz)")


def _key(x: float) -> float:
    # Round so that float noise in a caller's arithmetic does not defeat the cache.
    return float(f"{x:.12g}")


class DragModel:
    """Steady drag of the wire and bead intruders, with a cache of spring-block solves.

    ``mean_force`` defaults to :func:`simulators.stickslip.mean_force`; pass another
    callable with the same signature (e.g. an analytic stand-in) to work without it.
    """

    def __init__(
        self,
        params: PackingParams | None = None,
        mean_force: MeanForce | None = None,
        *,
        rtol: float = 1e-6,
    ) -> None:
        self.params = params if params is not None else PackingParams()
        if mean_force is None:
            from ..stickslip import mean_force as stickslip_mean_force

            mean_force = stickslip_mean_force
        self._mean_force = mean_force
        self._rtol = rtol
        self._cache: dict[tuple[float, float, float], tuple[float, str]] = {}
        self._phi_prepared = prepared_state(self.params).phi(self.params)
        self._wire_scale: float | None = None

    @property
    def linear_slope(self) -> float:
        """s0 = lim <F~> / V~ at V~ -> 0, at gamma_max and the reference frequency."""
        p = self.params
        probe = 1e-3 * p.sliding_amplitude_max  # deep in the linear (always slipping) part
        value, _ = self.rescaled_force(SpringBlockPoint(probe, p.gamma_max, p.omega_ref, 1.0))
        return value / probe

    @property
    def wire_velocity_scale(self) -> float:
        """The wire's V_c [m/s], chosen so that mu_eff -> V / V* at the maximal drive.

        mu_eff -> mu0 s0 V / V_c at V -> 0, hence V_c = mu0 s0 V*.
        """
        if self._wire_scale is None:
            p = self.params
            self._wire_scale = p.wire_mu0 * self.linear_slope * p.linear_velocity
        return self._wire_scale

    def wire_point(self, velocity: float, rms: float, frequency: float | None = None
                   ) -> SpringBlockPoint:
        """Spring-block coordinates of the wire (see :func:`wire_point`)."""
        f = self.params.drive_frequency_ref if frequency is None else frequency
        return wire_point(self.params, velocity, rms, f, self.wire_velocity_scale)

    @property
    def cache_size(self) -> int:
        """Number of distinct spring-block solves done so far."""
        return len(self._cache)

    def rescaled_force(self, point: SpringBlockPoint, context: str = "") -> tuple[float, str]:
        """(<F~>, regime) at a spring-block point, solved once then cached.

        ``context`` names the physical pull in error messages.
        """
        key = (_key(point.velocity), _key(point.gamma), _key(point.omega))
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        if key[1] == 0.0:
            # No vibration: the spring loads to the Coulomb force and slides on, <F~> = 1.
            self._cache[key] = (1.0, "sliding")
            return self._cache[key]
        try:
            r = self._mean_force(key[0], key[1], key[2], rtol=self._rtol)
        except ValueError as exc:
            raise PackingModelError(
                f"spring-block model rejected V~={key[0]:.6g}, gamma={key[1]:.6g}, "
                f"w={key[2]:.6g}{context}: {exc}") from exc
        regime = str(getattr(r.regime, "value", r.regime))
        value = float(r.value)
        if regime == "unbounded" or not math.isfinite(value):
            raise PackingModelError(
                f"spring-block model unbounded (regime {regime!r}) at V~={key[0]:.6g}, "
                f"gamma={key[1]:.6g}, w={key[2]:.6g}{context}: the drive frequency is too "
                f"close to the elastic resonance f0={self.params.natural_frequency:.1f} Hz "
                f"for this vibration level")
        self._cache[key] = (value, regime)
        return value, regime

    def wire_mu_eff(self, velocity: float, rms: float, frequency: float | None = None) -> float:
        """Effective friction of the wire, sigma_t / P(h)."""
        point = self.wire_point(velocity, rms, frequency)
        f = self.params.drive_frequency_ref if frequency is None else frequency
        ctx = _context("wire", velocity, rms, f)
        return point.friction * self.rescaled_force(point, ctx)[0]

    def bead_mu_eff(
        self, velocity: float, rms: float, diameter: float, frequency: float | None = None
    ) -> float:
        """Effective friction of a bead, F_b / (pi D^2 P(h))."""
        f = self.params.drive_frequency_ref if frequency is None else frequency
        point = bead_point(self.params, velocity, rms, f, diameter)
        ctx = _context(f"bead D={diameter:.4g} m", velocity, rms, f)
        return point.geometry * point.friction * self.rescaled_force(point, ctx)[0]

    def steady(
        self,
        velocity: float,
        rms: float,
        *,
        frequency: float | None = None,
        bead_diameter: float | None = None,
        depth: float | None = None,
        phi: float | None = None,
    ) -> SteadyDrag:
        """Steady mean drag of a pull (wire alone, or wire plus bead of ``bead_diameter``).

        ``depth`` defaults to the wire depth, ``phi`` to the prepared packing.
        """
        p = self.params
        f = p.drive_frequency_ref if frequency is None else frequency
        h = p.wire_depth if depth is None else depth
        phi_ = self._phi_prepared if phi is None else phi
        if not 0 < phi_ < 0.74:
            raise PackingModelError(f"phi must be in (0, 0.74), got {phi_!r}")
        pressure = p.pressure(h, phi_)
        wp = self.wire_point(velocity, rms, f)
        wire_f, wire_regime = self.rescaled_force(wp, _context("wire", velocity, rms, f))
        wire_mu = wp.friction * wire_f
        regimes: tuple[str, ...] = (wire_regime,)
        bead_force, bead_mu = 0.0, math.nan
        if bead_diameter is not None:
            bp = bead_point(p, velocity, rms, f, bead_diameter)
            ctx = _context(f"bead D={bead_diameter:.4g} m", velocity, rms, f)
            bead_f, bead_regime = self.rescaled_force(bp, ctx)
            bead_mu = bp.geometry * bp.friction * bead_f
            bead_force = bead_mu * math.pi * bead_diameter**2 * pressure
            regimes += (bead_regime,)
        return SteadyDrag(
            wire=wire_mu * pressure * p.wire_surface,
            bead=bead_force,
            pressure=pressure,
            wire_mu_eff=wire_mu,
            bead_mu_eff=bead_mu,
            regimes=regimes,
        )
