"""The simulated rig's config, lid curve, drive mapping and the cutting of motion into pulls."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drivers.daq import LidCurve
from simulators.packing import PackingParams
from simulators.simrig import (
    ForceProbe,
    SimConfigError,
    SimRigConfig,
    lid_table,
    pulls_of,
)
from simulators.simrig.serve import load_config

INF = math.inf


def test_defaults_are_a_10_newton_cell_at_2_mv_per_v_and_a_prepared_packing() -> None:
    c = SimRigConfig()
    assert (c.force.full_scale_n, c.force.mv_per_v_at_full_scale) == (10.0, 2.0)
    assert c.force.saturation_n == 15.0
    assert c.preparation == "prepared" and c.bead_diameter_m is None
    # 5 Vpp from the generator x 20 = 100 Vpp at the piezos: the model's maximal drive.
    assert c.drive.model_voltage(5.0, c.packing) == pytest.approx(10.0)


def test_the_probe_output_is_linear_then_saturates() -> None:
    probe = ForceProbe()
    out = probe.output(np.array([-20.0, 0.0, 5.0, 10.0, 20.0]))
    assert out.tolist() == pytest.approx([-3.0, 0.0, 1.0, 2.0, 3.0])
    volts = ForceProbe(mode="voltage").output(np.array([2.0]))
    assert volts[0] == pytest.approx(1.0)


def test_the_lid_curve_is_monotone_non_linear_and_its_table_inverts_it() -> None:
    c = SimRigConfig()
    volts, metres = lid_table(c.lid)
    assert np.all(np.diff(volts) > 0) and np.all(np.diff(metres) < 0)
    slopes = np.diff(volts) / -np.diff(metres)
    assert slopes[0] > 5 * slopes[-1]  # an eddy-current response flattens with the gap
    curve = LidCurve.from_points(volts, metres)
    h = np.linspace(c.lid.mount_height_m - 11e-3, c.lid.mount_height_m - 1e-3, 101)
    assert np.max(np.abs(curve.height(c.lid.volts(h)) - h)) < 1e-7
    # The packing's whole range of heights sits inside the table.
    p = c.packing
    for phi in (p.phi_initial, p.phi_final):
        height = p.grain_mass / p.grain_density / (phi * p.cell_length * p.cell_width)
        assert metres[-1] < height < metres[0]


def test_beyond_its_range_the_lid_sensor_holds_at_the_ends() -> None:
    lid = SimRigConfig().lid
    volts, _ = lid_table(lid)
    ends = lid.volts(np.array([lid.mount_height_m + 1.0, 0.0]))
    assert ends.tolist() == pytest.approx([volts[0], volts[-1]])


def test_from_dict_builds_every_section() -> None:
    c = SimRigConfig.from_dict({
        "force": {"mode": "voltage", "volts_per_newton": 0.25, "preload_n": 0.5},
        "lid": {"table_points": 9},
        "accelerometer": {"sensitivity_mv_per_g": 10},
        "drive": {"channel": 2, "amplifier_gain": 10},
        "stage": {"start_position_m": 0.02},
        "packing": {"preparation": "fresh", "params": {"force_noise": 0.0}},
        "intruder": {"bead_diameter_m": 4e-3, "depth_m": 0.02},
    })
    assert c.force.mode == "voltage" and c.force.volts_per_newton == 0.25
    assert len(lid_table(c.lid)[0]) == 9
    assert c.accel_sensitivity_mv_per_g == 10.0 and c.drive.channel == 2
    assert c.start_position_m == 0.02 and c.preparation == "fresh"
    assert c.packing == PackingParams(force_noise=0.0)
    assert (c.bead_diameter_m, c.depth_m) == (4e-3, 0.02)
    assert SimRigConfig.from_dict(None) == SimRigConfig()


@pytest.mark.parametrize(("data", "key"), [
    ({"force": {"mode": "strain"}}, "force.mode"),
    ({"force": {"full_scale_n": -1}}, "force.full_scale_n"),
    ({"force": {"full_scale_n": "ten"}}, "force.full_scale_n"),
    ({"force": {"overload_fraction": 0.5}}, "force.overload_fraction"),
    ({"lid": {"gap_max_m": 0.2}}, "lid.gap_min_m, gap_max_m"),
    ({"lid": {"volts_at_gap_max": 12}}, "lid.volts_at_gap_max"),
    ({"lid": {"table_points": 1.5}}, "lid.table_points"),
    ({"drive": {"channel": 3}}, "drive.channel"),
    ({"stage": {"microstep_m": 0}}, "stage.microstep_m"),
    ({"stage": {"start_position_m": 1.0}}, "stage.start_position_m"),
    ({"stage": {"speed": 1.0}}, "stage.speed"),
    ({"packing": {"preparation": "shaken"}}, "packing.preparation"),
    ({"packing": {"params": {"gamma_max": 0.5}}}, "gamma_max"),
    ({"packing": {"params": {"colour": 1}}}, "packing.params.colour"),
    ({"intruder": {"bead_diameter_m": -2e-3}}, "intruder.bead_diameter_m"),
    ({"intruder": {"depth_m": True}}, "intruder.depth_m"),
    ({"clock": {}}, "clock"),
    ([1, 2], "mapping"),
])
def test_from_dict_errors_name_the_source_and_the_key(data: object, key: str) -> None:
    with pytest.raises(SimConfigError) as info:
        SimRigConfig.from_dict(data, "sim.yaml")
    assert "sim.yaml" in str(info.value) and key in str(info.value)


def test_load_config_reads_yaml_and_reports_bad_files(tmp_path) -> None:
    good = tmp_path / "sim.yaml"
    good.write_text("force:\n  preload_n: 2.5\n")
    assert load_config(str(good)).force.preload_n == 2.5
    bad = tmp_path / "bad.yaml"
    bad.write_text("force: [\n")
    with pytest.raises(SimConfigError, match=r"bad\.yaml:\d+: not valid YAML"):  # its line
        load_config(str(bad))
    with pytest.raises(SimConfigError, match="cannot read"):
        load_config(str(tmp_path / "missing.yaml"))


# ---- motion -> pulls ------------------------------------------------------------------
def test_a_ramp_belongs_to_the_cruise_after_it_and_the_stop_to_the_cruise_before() -> None:
    a = 0.06
    segs = [
        (0.0, 0.0, 0.0, 0.0, 10.0),  # at rest
        (10.0, 0.0, 0.0, a, 10.001),  # ramp up to 6e-5 m/s
        (10.001, 3e-8, 6e-5, 0.0, 100.0),  # cruise
        (100.0, 5.4e-3, 6e-5, -a, 100.001),  # ramp down
        (100.001, 5.40003e-3, 0.0, 0.0, INF),
    ]
    (m,) = pulls_of(segs)
    assert (m.start, m.until, m.velocity) == (10.0, INF, 6e-5)
    assert m.travel == pytest.approx(5.40003e-3)


def test_a_velocity_change_starts_a_new_pull_and_a_triangle_is_one_at_its_peak() -> None:
    segs = [
        (0.0, 0.0, 1e-5, 0.0, 10.0),
        (10.0, 1e-4, 1e-5, 0.01, 10.001),
        (10.001, 1.1e-4, 2e-5, 0.0, 20.0),  # planned on: the move is still going
        (20.0, 3.1e-4, 2e-5, 0.0, INF),
    ]
    moves = pulls_of(segs)
    assert [(m.start, m.velocity) for m in moves] == [(0.0, 1e-5), (10.0, 2e-5), (20.0, 2e-5)]
    assert moves[0].until == 10.0 and moves[0].travel is None and moves[-1].travel is None
    tri = [(0.0, 0.0, 0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 1.0, 2.0), (2.0, 0.5, 1.0, -1.0, 3.0),
           (3.0, 1.0, 0.0, 0.0, INF)]
    (m,) = pulls_of(tri)
    assert (m.start, m.velocity, m.travel) == (1.0, 1.0, pytest.approx(1.0))


def test_a_stage_at_rest_makes_no_pull() -> None:
    assert pulls_of([(0.0, 0.0, 0.0, 0.0, INF)]) == []
