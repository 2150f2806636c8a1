"""Every number of the packing model, in one frozen dataclass (SI units throughout).

Defaults are the seed paper's numbers where it gives them (sections 2-5) and documented
choices where it does not; everything else in :mod:`simulators.packing` is derived from
a :class:`PackingParams` instance, so changing a default here changes the whole rig.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields, replace

from scipy.constants import g as scipy_g

__all__ = ["STANDARD_GRAVITY", "PackingModelError", "PackingParams"]

STANDARD_GRAVITY = scipy_g  # m/s^2 (scipy.constants): the g of P(h) and of the accelerometer


class PackingModelError(ValueError):
    """A parameter or request is outside what the packing model can answer."""


# Fields that must be strictly positive (finite); other constraints are checked by name.
_POSITIVE = (
    "cell_length", "cell_width", "grain_diameter", "grain_density", "grain_mass", "gravity",
    "lid_layers", "compaction_tau", "compaction_b", "compaction_exponent", "preparation_time",
    "drive_voltage_max", "drive_frequency_ref", "accel_rms_max", "accel_peak_frequency",
    "accel_quality", "sound_speed", "elastic_depth", "wire_surface", "wire_depth",
    "wire_mu0", "wire_v0", "linear_velocity", "gamma_max", "bead_mu0", "bead_v0",
    "bead_hardening_length", "bead_gamma_max", "bead_velocity_scale",
    "bead_reference_diameter", "rise_length", "wire_relax_length", "bead_relax_length",
    "slip_spacing", "fluctuation_length", "creep_time",
)
_NON_NEGATIVE = (
    "wire_beta", "bead_beta", "wire_overshoot", "bead_overshoot", "slip_amplitude",
    "vibrated_fluctuation", "run_scatter", "force_noise", "lid_noise", "accel_noise",
)


@dataclass(frozen=True)
class PackingParams:
    """Parameters of the simulated packing, wire and bead intruders, and sensors.

    Apparatus (paper, section 2):
        cell_length, cell_width: inner horizontal section L x W of the cell [m].
        grain_diameter: mean grain diameter d of the bidisperse glass beads [m].
        grain_density: glass density rho [kg/m^3].
        grain_mass: mass of grains in the cell [kg]; not in the paper, chosen so that the
            prepared packing stands about 7 cm high.
        gravity: g [m/s^2].
        lid_layers: the lid weighs as many grain layers: P0 = lid_layers * rho * g * d.

    Compaction, phi(t) = phi_final - (phi_final - phi_initial) / (1 + b ln(1 + t/tau))
    with t the effective time at the maximal drive (Knight et al. form):
        phi_initial, phi_final: packing fraction after filling and the log-law asymptote.
        compaction_tau [s], compaction_b: time scale and log-rate of the law; with the
            defaults phi(4 h) = 0.6006 and phi(10 h) - phi(4 h) = 1.5e-4.
        compaction_exponent: effective time runs at (a_rms / accel_rms_max) ** exponent
            times real time (2: proportional to the vibration energy; 0 without vibration).
        preparation_time: protocol's preparation at the maximal drive [s] (4 h).

    Vibration and buried accelerometer (section 2, figure 2):
        drive_voltage_max: generator amplitude giving the maximal piezo drive [V].
        drive_frequency_ref: square-wave drive frequency of the experiments [Hz].
        accel_rms_max: accelerometer rms at the maximal drive at drive_frequency_ref
            [m/s^2] (0.35 g); the response gain is calibrated on it.
        accel_peak_frequency, accel_quality: resonance the accelerometer sees (peak of
            figure 2, near 400 Hz) and its quality factor.
        square_harmonics: number of odd harmonics of the square drive passed through.
        sound_speed, elastic_depth: the paper's elastic estimate omega0 = c / h of the mode
            coupled to the wire (c = 40 m/s, h = 1.3 cm, f0 = 490 Hz); it sets the
            spring-block frequency ratio w = f / f0. The paper says it does not know which
            mode couples to the wire, so this f0 and the accelerometer peak are kept apart.

    Wire intruder (section 3) and its spring-block mapping (section 4):
        wire_surface: outer surface S_t [m^2]; wire_depth: default depth h [m].
        wire_mu0, wire_beta, wire_v0: local friction mu(V) = mu0 + beta ln(1 + V / V0):
            log hardening above V0, a dynamical threshold mu0 below it. mu0 = 3 makes
            the paper's V* and its measured grain velocity V_s = 1.2e-3 m/s agree through
            its mu_eff = mu (sqrt 2 / pi) V / V_s (which gives mu = 3.1). beta is weak
            (2 % of mu0 per e-fold) and V0 = 3e-5 m/s, so the log law spans the two
            decades below 5e-3 m/s while mu(V) tilts the linear regime by < 6 %.
        linear_velocity: V*, the low-V slope mu_eff = V / V* at the maximal drive at
            drive_frequency_ref [m/s]; the wire's spring-block velocity scale V_c is
            derived from it (:attr:`DragModel.wire_velocity_scale`).
        gamma_max: rescaled vibration force amplitude of the spring-block model at the
            maximal drive (> 1, so that the threshold has vanished); gamma is
            proportional to the accelerometer rms. Order of magnitude: M a / (mu N) with
            M = rho phi h W L the mass set moving, a the peak acceleration and mu N the
            wire's drag gives ~7.

    Bead intruder (section 5), F_b = pi D l mu_b(V) <F~> P(h):
        bead_mu0, bead_beta, bead_v0: bead friction mu_b(V), same form as the wire's.
        bead_hardening_length: l [m]; mu_eff = (l / D) mu_b <F~>, so F_b grows as D.
        bead_gamma_max: the bead's rescaled vibration amplitude at the maximal drive (< 1:
            vibration lowers the threshold but never removes it, no linear regime).
        bead_velocity_scale: spring-block velocity scale of a bead of diameter
            bead_reference_diameter [m/s]; it scales as 1 / D. Chosen so that at the
            maximal drive and 5 mm/s a 6 mm bead drags 13 % more than linearity in D
            predicts, while staying below the model's sliding onset (a jump in <F~>).

    Force signal (section 2 and 5): rise_length, *_overshoot, *_relax_length: start-up
    rise, relative overshoot and its relaxation length in travel [m]; slip_spacing and
    slip_amplitude: mean travel between slips and relative loading per slip_spacing of the
    sawtooth without vibration; vibrated_fluctuation, fluctuation_length: relative rms and
    correlation length of the Gaussian fluctuations at the maximal drive; run_scatter:
    relative rms of the steady force between independent pulls; creep_time: relaxation
    time of the force once the stage stops [s].

    Sensor noise (rms, white): force_noise [N], lid_noise [m], accel_noise [m/s^2].
    """

    cell_length: float = 0.19
    cell_width: float = 0.023
    grain_diameter: float = 1.2e-3
    grain_density: float = 2600.0
    grain_mass: float = 0.5
    gravity: float = STANDARD_GRAVITY
    lid_layers: float = 5.0

    phi_initial: float = 0.57
    phi_final: float = 0.602
    compaction_tau: float = 10.0
    compaction_b: float = 3.0
    compaction_exponent: float = 2.0
    preparation_time: float = 4 * 3600.0

    drive_voltage_max: float = 10.0
    drive_frequency_ref: float = 400.0
    accel_rms_max: float = 0.35 * STANDARD_GRAVITY
    accel_peak_frequency: float = 400.0
    accel_quality: float = 3.0
    square_harmonics: int = 4
    sound_speed: float = 40.0
    elastic_depth: float = 0.013

    wire_surface: float = 6e-5
    wire_depth: float = 0.013
    wire_mu0: float = 3.0
    wire_beta: float = 0.06
    wire_v0: float = 3e-5
    linear_velocity: float = 8.5e-4
    gamma_max: float = 3.0

    bead_mu0: float = 0.72
    bead_beta: float = 0.04
    bead_v0: float = 1e-7
    bead_hardening_length: float = 12e-3
    bead_gamma_max: float = 0.5
    bead_velocity_scale: float = 1.5e-2
    bead_reference_diameter: float = 2e-3

    rise_length: float = 5e-5
    wire_overshoot: float = 0.3
    wire_relax_length: float = 1e-3
    bead_overshoot: float = 0.5
    bead_relax_length: float = 4e-4
    slip_spacing: float = 3e-4
    slip_amplitude: float = 0.15
    vibrated_fluctuation: float = 0.03
    fluctuation_length: float = 1e-4
    run_scatter: float = 0.05
    creep_time: float = 30.0

    force_noise: float = 2e-5
    lid_noise: float = 1e-6
    accel_noise: float = 0.03

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise PackingModelError(f"{f.name} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise PackingModelError(f"{f.name} must be finite, got {value!r}")
        for name in _POSITIVE:
            if getattr(self, name) <= 0:
                raise PackingModelError(f"{name} must be > 0, got {getattr(self, name)!r}")
        for name in _NON_NEGATIVE:
            if getattr(self, name) < 0:
                raise PackingModelError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if not 0 < self.phi_initial < self.phi_final < 0.74:
            raise PackingModelError(
                f"need 0 < phi_initial < phi_final < 0.74 (close packing), got "
                f"phi_initial={self.phi_initial!r}, phi_final={self.phi_final!r}")
        n_h = self.square_harmonics
        if not isinstance(n_h, numbers.Integral) or not 1 <= n_h <= 50:
            raise PackingModelError(
                f"square_harmonics must be an integer in 1..50, got {self.square_harmonics!r}")
        if abs(self.omega_ref - 1.0) < 1e-3:
            raise PackingModelError(
                f"drive_frequency_ref={self.drive_frequency_ref!r} Hz sits on the elastic "
                f"resonance f0={self.natural_frequency:.1f} Hz (w = 1): the model is singular")
        if self.gamma_max <= 1.0:
            raise PackingModelError(
                f"gamma_max must be > 1 for the wire's linear regime, got {self.gamma_max!r}")
        if self.bead_gamma_max >= 1.0:
            raise PackingModelError(
                f"bead_gamma_max must be < 1 (no linear regime for the bead), got "
                f"{self.bead_gamma_max!r}")

    def replace(self, **changes: float) -> PackingParams:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    # --- derived quantities -------------------------------------------------------------
    @property
    def lid_pressure(self) -> float:
        """P0 = lid_layers * rho * g * d [Pa] (about 150 Pa)."""
        return self.lid_layers * self.grain_density * self.gravity * self.grain_diameter

    def pressure(self, depth: float, phi: float) -> float:
        """Confining pressure P(h) = P0 + phi rho g h at depth h below the surface [Pa]."""
        if depth < 0:
            raise PackingModelError(f"depth must be >= 0, got {depth!r}")
        return self.lid_pressure + phi * self.grain_density * self.gravity * depth

    @property
    def natural_frequency(self) -> float:
        """Elastic estimate f0 = c / (2 pi h) of the mode coupled to the wire [Hz]."""
        return self.sound_speed / (2.0 * math.pi * self.elastic_depth)

    def omega_ratio(self, frequency: float) -> float:
        """Spring-block frequency ratio w = f / f0."""
        return frequency / self.natural_frequency

    @property
    def omega_ref(self) -> float:
        """w at the experiments' drive frequency (0.82 with the defaults)."""
        return self.omega_ratio(self.drive_frequency_ref)

    @property
    def sliding_amplitude_max(self) -> float:
        """A = w gamma / |w^2 - 1| of the wire's spring at the maximal drive (rescaled)."""
        w = self.omega_ref
        return w * self.gamma_max / abs(w * w - 1.0)

    @property
    def spring_rms_velocity(self) -> float:
        """The paper's rms spring velocity at the maximal drive, V_s = sqrt(2) mu0 V* / pi.

        From its always-sliding result mu_eff = mu (sqrt 2 / pi) V / V_s: 1.15e-3 m/s with
        the defaults, against the 1.2e-3 m/s grain velocity the paper measured.
        """
        return math.sqrt(2.0) * self.wire_mu0 * self.linear_velocity / math.pi
