"""Figures of the packing model (PNG, matplotlib Agg): a visual check against the paper."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .accelerometer import accel_rms, agitation_energy
from .compaction import lid_height, packing_fraction
from .drag import DragModel
from .params import STANDARD_GRAVITY, PackingParams
from .signals import Pull, SignalGenerator

__all__ = ["write_figures"]

LEVELS = (0.0, 0.25, 0.5, 1.0)  # fractions of the maximal accelerometer rms


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _compaction(p: PackingParams, out: Path) -> Path:
    plt = _pyplot()
    t = np.geomspace(1.0, 10 * 3600.0, 400)
    phi = packing_fraction(p, t)
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.semilogx(t / 3600.0, phi, color="C0")
    ax.axvline(p.preparation_time / 3600.0, color="0.6", ls="--", lw=1)
    ax.set_xlabel("time at maximal drive [h]")
    ax.set_ylabel("packing fraction phi", color="C0")
    twin = ax.twinx()
    twin.semilogx(t / 3600.0, lid_height(p, phi) * 1e3, color="C1", ls=":")
    twin.set_ylabel("lid height [mm]", color="C1")
    ax.set_title("Compaction under vibration (preparation: 4 h)")
    return _save(fig, out / "compaction.png")


def _frequency_response(p: PackingParams, out: Path) -> Path:
    plt = _pyplot()
    f = np.linspace(50.0, 1500.0, 1200)
    energy = agitation_energy(p, f) / STANDARD_GRAVITY**2
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(f, energy)
    ax.axvline(p.drive_frequency_ref, color="0.6", ls="--", lw=1, label="drive 400 Hz")
    ax.axvline(p.natural_frequency, color="C3", ls=":", lw=1, label="elastic f0 = c/(2 pi h)")
    ax.set_xlabel("drive frequency [Hz]")
    ax.set_ylabel("accelerometer mean square [g^2]")
    ax.set_title("Frequency response at maximal drive voltage (cf. figure 2)")
    ax.legend()
    return _save(fig, out / "frequency_response.png")


def _wire(d: DragModel, out: Path, amax: float) -> Path:
    plt = _pyplot()
    p = d.params
    v = np.geomspace(1e-6, 5e-3, 28)
    fig, (ax, lin) = plt.subplots(1, 2, figsize=(11, 4.2))
    for lvl in LEVELS:
        mu = [d.wire_mu_eff(x, lvl * amax) for x in v]
        ax.semilogx(v, mu, "o-", ms=3, label=f"{lvl:.0%} of max rms")
        sel = v <= 1.2e-3
        lin.plot(v[sel] * 1e3, np.asarray(mu)[sel], "o-", ms=3)
    ax.semilogx(v, v / p.linear_velocity, "r--", lw=1, label="V / V*")
    ax.set_ylim(0, 1.15 * max(d.wire_mu_eff(v[-1], 0.0), 1.0))
    lin.plot(v[v <= 1.2e-3] * 1e3, v[v <= 1.2e-3] / p.linear_velocity, "r--", lw=1)
    lin.set_ylim(0, 1.6)
    for a in (ax, lin):
        a.set_ylabel("wire mu_eff")
    ax.set_xlabel("V [m/s]")
    lin.set_xlabel("V [mm/s]")
    ax.legend(fontsize=8)
    ax.set_title("Wire (cf. figure 3, inset)")
    lin.set_title("Wire, low velocities, linear scale (cf. figure 3)")
    return _save(fig, out / "wire_mu_eff.png")


def _bead(d: DragModel, out: Path, amax: float) -> Path:
    plt = _pyplot()
    v = np.geomspace(1e-6, 5e-3, 16)
    fig, (ax, fd) = plt.subplots(1, 2, figsize=(11, 4.2))
    for diameter, style in ((2e-3, "-"), (6e-3, "--")):
        for lvl, color in ((0.0, "C0"), (1.0, "C3")):
            mu = [d.bead_mu_eff(x, lvl * amax, diameter) for x in v]
            ax.semilogx(v, mu, style, marker="o", ms=3, color=color,
                        label=f"D = {diameter * 1e3:.0f} mm, {lvl:.0%} vibration")
    ax.set_xlabel("V [m/s]")
    ax.set_ylabel("bead mu_eff = F_b / (pi D^2 P)")
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=8)
    ax.set_title("Bead intruder (cf. figure 5a)")
    ratio = np.linspace(1.5, 5.0, 8)
    for vel, color in ((1e-5, "C0"), (5e-4, "C2"), (5e-3, "C3")):
        for lvl, style in ((0.0, "-"), (1.0, "--")):
            force = [d.steady(vel, lvl * amax, bead_diameter=r * d.params.grain_diameter).bead
                     for r in ratio]
            fd.plot(ratio, np.asarray(force) * 1e3, style, marker="o", ms=3, color=color,
                    label=f"V = {vel:.0e} m/s, {lvl:.0%}")
    fd.set_xlabel("D / d")
    fd.set_ylabel("F_b [mN]")
    fd.set_xlim(left=0)
    fd.set_ylim(bottom=0)
    fd.legend(fontsize=7)
    fd.set_title("F_b vs size (cf. figures 5b, 5c)")
    return _save(fig, out / "bead_mu_eff.png")


def _force_signal(d: DragModel, out: Path, amax: float) -> Path:
    plt = _pyplot()
    gen = SignalGenerator(d.params, d, seed=1)
    rate = 1000.0
    fig, ax = plt.subplots(figsize=(7, 4))
    for voltage, label in ((0.0, "no vibration"), (d.params.drive_voltage_max, "max vibration")):
        for bead in (None, 2e-3):
            pull = Pull(start=0.0, velocity=5e-4, voltage=voltage, bead_diameter=bead)
            f = gen.force(pull, 0.0, 20.0, rate)
            x = pull.velocity * np.arange(f.size) / rate
            name = "wire" if bead is None else "wire + 2 mm bead"
            ax.plot(x * 1e3, f * 1e3, lw=0.6, label=f"{name}, {label}")
    ax.set_xlabel("stage travel [mm]")
    ax.set_ylabel("force [mN]")
    ax.set_title("Force probe during a pull at 0.5 mm/s (cf. figure 1 inset)")
    ax.legend(fontsize=8)
    return _save(fig, out / "force_signal.png")


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    fig.clf()
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path


def write_figures(directory: str | Path, drag: DragModel | None = None) -> list[Path]:
    """Write the model's figures as PNGs into ``directory``; returns their paths."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    d = drag if drag is not None else DragModel()
    p = d.params
    amax = float(accel_rms(p, p.drive_frequency_ref, p.drive_voltage_max))
    return [
        _compaction(p, out),
        _frequency_response(p, out),
        _wire(d, out, amax),
        _bead(d, out, amax),
        _force_signal(d, out, amax),
    ]
