"""The rig config sections that point the real drivers at a running simulated rig.

Plain mappings in the drivers' YAML shapes (the generator model's config, `StageConfig`,
`DaqConfig` `.from_dict`), so this module needs no driver import: the calibrations
(load cell two-point scale, lid table, accelerometer sensitivity) and the generator's
drive ceiling come from the same `SimRigConfig` the simulation uses; the generator
section's shape from its model (`simulators.simrig.models`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from simulators.simrig.config import SimRigConfig, lid_table
from simulators.simrig.models import DEFAULT_GENERATOR, generator

DEFAULT_RATES = {"force": 1000.0, "lid": 100.0, "accel": 25_600.0}


def driver_sections(endpoints: Mapping[str, Any], config: SimRigConfig | None = None, *,
                    rates: Mapping[str, float] | None = None, stage_via_pty: bool = False,
                    sensors: tuple[str, ...] = ("force", "lid", "accel"),
                    generator_model: str = DEFAULT_GENERATOR) -> dict[str, dict[str, Any]]:
    """{"generator": ..., "stage": ..., "daq": ...} for `endpoints` of a running rig;
    the generator section is that of ``generator_model``'s driver (no ``model`` key: it
    goes to the model's config class as it is)."""
    c = config if config is not None else SimRigConfig()
    r = {**DEFAULT_RATES, **(rates or {})}
    chans = endpoints["daq_channels"]
    # The drive that reaches the model's maximal voltage is the generator's ceiling.
    max_vpp = c.drive.piezo_vpp_at_max_drive / c.drive.amplifier_gain
    gen = generator(generator_model).section(endpoints["fgen"], max_vpp)
    stage = {"port": endpoints["stage_pty" if stage_via_pty else "stage"],
             "microstep_m": c.microstep_m}
    f = c.force
    if f.mode == "bridge":
        force: dict[str, Any] = {"mode": "bridge",
                                 "electrical_mv_per_v": [0.0, f.mv_per_v_at_full_scale],
                                 "newtons": [0.0, f.full_scale_n]}
    else:
        force = {"mode": "voltage", "newtons_per_volt": 1.0 / f.volts_per_newton}
    volts, metres = lid_table(c.lid)
    daq: dict[str, Any] = {"grpc_address": endpoints["daq"]}
    all_sections = {
        "force": {"physical_channel": chans["force"], "rate_hz": r["force"], **force},
        "lid": {"physical_channel": chans["lid"], "rate_hz": r["lid"],
                "volts": list(volts), "metres": list(metres)},
        "accel": {"physical_channel": chans["accelerometer"], "rate_hz": r["accel"],
                  "sensitivity_mv_per_g": c.accel_sensitivity_mv_per_g},
    }
    for name in sensors:
        daq[name] = all_sections[name]
    return {"generator": gen, "stage": stage, "daq": daq}
