"""The simulator's true value of each quantity the report fits (`rig.report.fitting.fits`).

Two kinds, named in every result row (``truth_kind``):

- ``model``: a closed form of the simulator's parameters (`simulators.packing`), where the
  model defines the quantity the report's fit names:

  - **V\\*** and **V\\* (V -> 0)** (wire, highest vibration level of the campaign): the
    model's low-velocity slope, mu_eff -> V / V\\* as V -> 0. mu_eff = mu(V) <F~>(V / V_c,
    gamma, w) (`simulators.packing.drag`), so 1 / V\\* = mu(0) s(gamma, w) / V_c with
    s = lim <F~> / V~ (solved by the spring-block model, as `DragModel.linear_slope` does
    at gamma_max), mu(0) = wire_mu0 and V_c = `DragModel.wire_velocity_scale`. At full
    drive at the reference frequency this is ``packing.params.linear_velocity``; below,
    gamma(level) is smaller, so is the always-sliding amplitude A = w gamma / |w^2 - 1|:
    the slope is steeper and V\\* smaller (about as gamma, less so near gamma = 1); at
    gamma <= 1 there is no linear regime (no truth).
  - gamma(level): the protocol's drive fraction f gives the generator f x max_drive_vpp
    (the rig config), the piezos that times ``drive.amplifier_gain``, the model voltage
    u x drive_voltage_max with u = piezo Vpp / ``drive.piezo_vpp_at_max_drive``; the
    accelerometer rms is linear in u (and set by the frequency's response), and
    gamma = gamma_max x rms / accel_rms_max (`simulators.packing.drag.wire_point`).
  - **drive fraction** (threshold vanishing): the level where gamma(level) = 1. The
    spring-block threshold is <F~>(V -> 0) = 1 - gamma below gamma = 1 and 0 above
    (`simulators.stickslip.threshold`; a test checks it), so the wire's threshold
    vanishes there. gamma is linear in the level: f* = 1 / gamma(1).
  - **beta** and **beta_est** without vibration (level 0): <F~> = 1 exactly, so
    mu_eff = mu0 + beta ln(1 + V / V0): the log hardening's beta is ``wire_beta`` (for a
    bead series of diameter D, mu_eff = (l / D) mu_b(V): (l / D) ``bead_beta``). The
    report's log law mu0 + beta ln(V / V0') reaches it only for V >> V0 (the local slope
    is beta V / (V + V0)): the estimand below says what the fit gives at the campaign's
    velocities.
  - **slope b**, **intercept a**, **exponent p** of the bead against D without vibration:
    F_b = pi D l mu_b(V) P(h) exactly linear in D: b = pi l mu_b(V) P(h) (P at the
    prepared packing's phi and the intruder's depth), a = 0, p = -1.

- ``noise-free fit`` (the estimand): the report's own fits (`rig.report.fitting.fits`) on
  the campaign's points with each mean replaced by the model's noise-free mean at the
  same intruder, drive level and velocity (and the run scatter ``run_scatter`` as each
  point's rms over its repeats, the weights the report would use). It exists for every
  quantity; it is the truth of those with no closed form (mu0, beta and beta_est under
  vibration, the bead's fits under vibration, where <F~> depends on D), and for the
  others it separates the definition's bias (estimand - model) from the estimator's
  (value - estimand).

A quantity with neither (no fit on the noise-free points) has no truth: the summary gives
its distribution without bias or coverage.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

from simulators.packing import PackingParams
from simulators.packing.accelerometer import accel_rms
from simulators.packing.compaction import prepared_state
from simulators.packing.drag import DragModel, SpringBlockPoint, local_friction
from simulators.simrig.config import SimRigConfig

MODEL = "model"
ESTIMAND = "noise-free fit"


@functools.lru_cache(maxsize=8)
def _drag(params: PackingParams) -> DragModel:
    return DragModel(params)  # one per physics and process: its spring-block solves cached


@dataclass(frozen=True)
class TruthModel:
    """The simulated rig's physics as the report's quantities see it.

    ``max_drive_vpp`` and ``frequency_hz`` are the rig config's (a drive fraction of 1 is
    max_drive_vpp at the generator)."""

    sim: SimRigConfig
    max_drive_vpp: float
    frequency_hz: float

    @property
    def params(self) -> PackingParams:
        return self.sim.packing

    @property
    def drag(self) -> DragModel:
        return _drag(self.params)

    def rms(self, level: float) -> float:
        """Accelerometer rms [m/s^2] at drive fraction ``level``."""
        p = self.params
        volts = self.sim.drive.model_voltage(level * self.max_drive_vpp, p)
        return float(accel_rms(p, self.frequency_hz, volts))

    def gamma(self, level: float) -> float:
        """The wire's rescaled vibration amplitude at drive fraction ``level``."""
        return self.drag.wire_point(1e-6, self.rms(level), self.frequency_hz).gamma

    def v_star(self, level: float) -> float:
        """The wire's low-V slope's V* [m/s] at ``level`` (NaN: no linear regime)."""
        g = self.gamma(level)
        if not g > 1.0:
            return math.nan
        w = self.params.omega_ratio(self.frequency_hz)
        amplitude = w * g / abs(w * w - 1.0)
        probe = 1e-3 * amplitude  # deep in the always-slipping part, as linear_slope does
        value, _ = self.drag.rescaled_force(SpringBlockPoint(probe, g, w, 1.0))
        slope = value / probe
        return self.drag.wire_velocity_scale / (self.params.wire_mu0 * slope)

    def vanishing_level(self) -> float:
        """The drive fraction where gamma = 1 (gamma is linear in the level)."""
        return 1.0 / self.gamma(1.0)

    def pressure(self, depth_m: float | None = None) -> float:
        p = self.params
        return p.pressure(self.sim.depth_m if depth_m is None else depth_m,
                          prepared_state(p).phi(p))

    def wire_mu(self, velocity: float, level: float) -> float:
        return self.drag.wire_mu_eff(velocity, self.rms(level), self.frequency_hz)

    def bead_mu(self, velocity: float, level: float, diameter: float) -> float:
        return self.drag.bead_mu_eff(velocity, self.rms(level), diameter, self.frequency_hz)


def closed_form(row: Any, model: TruthModel, pts: Sequence[Any]) -> tuple[float, str] | None:
    """(value, definition) of a fit row's quantity where the model has a closed form
    (see the module doc), else None. ``pts`` the campaign's points (their levels)."""
    p = model.params
    par = row.parameter
    curve = [q for q in pts if q.series == row.series and q.vibration == row.vibration]
    level = _mean_level(curve)
    if par in ("V*", "V* (V -> 0)") and row.series == "wire" and curve:
        v = model.v_star(level)
        if math.isfinite(v):
            return v, (f"low-V slope of the model's mu_eff at drive fraction {level:.4g} "
                       f"(gamma = {model.gamma(level):.4g})")
        return None
    if par == "drive fraction":
        return model.vanishing_level(), "drive fraction where the model's gamma = 1"
    if par in ("beta", "beta_est") and curve and level == 0.0:
        if row.series == "wire":
            return p.wire_beta, "the model's wire_beta (asymptote of d mu_eff / d ln V)"
        d = _diameter(curve)
        if d:
            return (p.bead_hardening_length / d * p.bead_beta,
                    "(l / D) bead_beta: the bead's log hardening in mu_eff")
        return None
    if row.series == "bead" and par in ("slope b", "intercept a", "exponent p"):
        beads = [q for q in pts if q.intruder == "bead" and q.vibration == row.vibration]
        if not beads or _mean_level(beads) != 0.0:
            return None
        if par == "slope b":
            mu_b = local_friction(row.velocity_m_s, p.bead_mu0, p.bead_beta, p.bead_v0)
            return (math.pi * p.bead_hardening_length * mu_b * model.pressure(),
                    "pi l mu_b(V) P(h): F_b exactly linear in D without vibration")
        if par == "intercept a":
            return 0.0, "F_b through the origin without vibration"
        return -1.0, "mu_eff = (l / D) mu_b(V) without vibration"
    return None


def _mean_level(points: Sequence[Any]) -> float:
    levels = [q.level for q in points if math.isfinite(q.level)]
    if not levels:
        return math.nan
    mean = sum(levels) / len(levels)
    return 0.0 if abs(mean) < 1e-9 else mean


def _diameter(points: Sequence[Any]) -> float:
    ds = {round(q.bead_diameter_m, 9) for q in points}
    return ds.pop() if len(ds) == 1 else 0.0


def noise_free_points(pts: Sequence[Any], model: TruthModel) -> list[Any]:
    """The campaign's points with the model's noise-free means (see the module doc)."""
    p = model.params
    scatter = p.run_scatter
    wire_mu: dict[tuple[str, float], float] = {}
    out = []
    for q in pts:
        if q.intruder == "bead":
            continue
        mu = model.wire_mu(q.velocity_m_s, q.level)
        wire_mu[(q.vibration, round(q.velocity_m_s, 12))] = mu
        force = mu * model.pressure(p.wire_depth) * p.wire_surface
        out.append(_with(q, mu, force, scatter))
    for q in pts:
        if q.intruder != "bead":
            continue
        d = q.bead_diameter_m
        mu_b = model.bead_mu(q.velocity_m_s, q.level, d)
        pres = model.pressure()
        fb = mu_b * math.pi * d * d * pres
        wire = wire_mu.get((q.vibration, round(q.velocity_m_s, 12)), math.nan)
        f_total = fb + wire * pres * p.wire_surface
        pt = _with(q, mu_b, f_total, scatter)
        n = max(q.count, 1)
        out.append(replace(pt, bead_force_n=fb, bead_force_rms=scatter * fb,
                           bead_force_stderr=scatter * fb / math.sqrt(n)))
    return out


def _with(q: Any, mu: float, force: float, scatter: float) -> Any:
    n = max(q.count, 1)
    return replace(q, mu_eff=mu, mu_rms=scatter * mu, mu_stderr=scatter * mu / math.sqrt(n),
                   force_n=force, force_rms=scatter * force,
                   force_stderr=scatter * force / math.sqrt(n))


def row_key(row: Any) -> tuple[str, str, str, str, str]:
    """What identifies one fitted quantity across campaigns."""
    v = row.velocity_m_s
    vel = "" if v is None or not math.isfinite(v) else f"{v:.6g}"
    return (row.fit, row.series, row.vibration, vel, row.parameter)


def estimands(pts: Sequence[Any], model: TruthModel) -> dict[tuple[str, ...], float]:
    """Each quantity's value from the report's fits on `noise_free_points`."""
    from rig.report.fitting import LEFT_OUT, fits

    rows = fits(noise_free_points(pts, model))
    return {row_key(r): r.value for r in rows if r.fit != LEFT_OUT and math.isfinite(r.value)}
