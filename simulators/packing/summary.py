"""Numbers that summarise the packing model at given parameters (for the CLI and docs)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .accelerometer import accel_rms, agitation_energy
from .compaction import lid_height, packing_fraction, prepared_state
from .drag import DragModel
from .params import STANDARD_GRAVITY, PackingParams

__all__ = ["SUMMARY_VELOCITIES", "Summary", "summarize"]

#: Pulling velocities of the summary table [m/s], spanning the paper's range.
SUMMARY_VELOCITIES = (1e-6, 1e-5, 1e-4, 5e-4, 1e-3, 5e-3)


@dataclass(frozen=True)
class Summary:
    """Headline numbers of the model (SI units, except where named _g)."""

    phi_prepared: float
    phi_10h: float
    lid_height: float
    lid_settling_4h_to_10h: float
    lid_pressure: float
    pressure_at_wire: float
    accel_rms_max_g: float
    accel_peak_frequency: float
    natural_frequency: float
    omega_ref: float
    v_star_configured: float
    v_star_model: float
    wire_velocity_scale: float
    spring_rms_velocity: float
    velocities: tuple[float, ...]
    wire_mu_still: tuple[float, ...]
    wire_mu_max: tuple[float, ...]
    bead2_mu_still: tuple[float, ...]
    bead2_mu_max: tuple[float, ...]

    def lines(self) -> list[str]:
        """Human-readable report."""
        out = [
            "Packing model summary",
            f"  phi after preparation (4 h, max drive) : {self.phi_prepared:.4f}",
            f"  phi after 10 h                         : {self.phi_10h:.4f}",
            f"  lid height after preparation           : {self.lid_height * 1e3:.2f} mm "
            f"(settles {self.lid_settling_4h_to_10h * 1e6:.0f} um more by 10 h)",
            f"  lid pressure P0 / P(h) at the wire     : {self.lid_pressure:.0f} / "
            f"{self.pressure_at_wire:.0f} Pa",
            f"  accelerometer rms at max drive, 400 Hz : {self.accel_rms_max_g:.3f} g",
            f"  accelerometer response peak            : {self.accel_peak_frequency:.0f} Hz",
            f"  elastic estimate f0 = c/(2 pi h), w    : {self.natural_frequency:.0f} Hz, "
            f"w = {self.omega_ref:.3f}",
            f"  V* configured / from the model         : {self.v_star_configured:.3e} / "
            f"{self.v_star_model:.3e} m/s",
            f"  wire spring-block velocity scale V_c   : {self.wire_velocity_scale:.3e} m/s",
            f"  paper's V_s = sqrt(2) mu0 V* / pi      : {self.spring_rms_velocity:.3e} m/s",
            "",
            "  mu_eff vs V        wire          bead D = 2 mm",
            "    V [m/s]      0 %     100 %      0 %     100 %",
        ]
        for row in zip(self.velocities, self.wire_mu_still, self.wire_mu_max,
                       self.bead2_mu_still, self.bead2_mu_max, strict=True):
            out.append("    {:8.1e} {:8.4g}  {:8.4g} {:8.4g}  {:8.4g}".format(*row))
        return out


def summarize(params: PackingParams | None = None, drag: DragModel | None = None) -> Summary:
    """Compute the summary (a dozen spring-block solves; cached in ``drag``)."""
    p = params if params is not None else (drag.params if drag else PackingParams())
    d = drag if drag is not None else DragModel(p)
    amax = float(accel_rms(p, p.drive_frequency_ref, p.drive_voltage_max))
    phi4 = prepared_state(p).phi(p)
    phi10 = float(packing_fraction(p, 10 * 3600.0))
    f = np.linspace(0.25, 2.5, 4501) * p.accel_peak_frequency
    v_probe = 1e-3 * p.linear_velocity
    return Summary(
        phi_prepared=phi4,
        phi_10h=phi10,
        lid_height=float(lid_height(p, phi4)),
        lid_settling_4h_to_10h=float(lid_height(p, phi4) - lid_height(p, phi10)),
        lid_pressure=p.lid_pressure,
        pressure_at_wire=p.pressure(p.wire_depth, phi4),
        accel_rms_max_g=amax / STANDARD_GRAVITY,
        accel_peak_frequency=float(f[np.argmax(agitation_energy(p, f))]),
        natural_frequency=p.natural_frequency,
        omega_ref=p.omega_ref,
        v_star_configured=p.linear_velocity,
        v_star_model=v_probe / d.wire_mu_eff(v_probe, amax),
        wire_velocity_scale=d.wire_velocity_scale,
        spring_rms_velocity=p.spring_rms_velocity,
        velocities=SUMMARY_VELOCITIES,
        wire_mu_still=tuple(d.wire_mu_eff(v, 0.0) for v in SUMMARY_VELOCITIES),
        wire_mu_max=tuple(d.wire_mu_eff(v, amax) for v in SUMMARY_VELOCITIES),
        bead2_mu_still=tuple(d.bead_mu_eff(v, 0.0, 2e-3) for v in SUMMARY_VELOCITIES),
        bead2_mu_max=tuple(d.bead_mu_eff(v, amax, 2e-3) for v in SUMMARY_VELOCITIES),
    )
