"""The rig config: the shipped files load, and bad input names file, line and key."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from labrig import filled_lab_path

from rig.config import load_rig_config
from rig.errors import ConfigError
from tests.rigtexts import MINIMAL_RIG, PORTS

RIGS = Path(__file__).resolve().parents[1] / "protocols" / "rigs"

MINIMAL = MINIMAL_RIG


def _write(tmp_path: Path, text: str, ports: dict | None = PORTS) -> Path:
    if ports is not None:
        (tmp_path / "ports.json").write_text(json.dumps(ports))
    path = tmp_path / "rig.yaml"
    path.write_text(text)
    return path


def test_the_lab_rig_config_validates():
    cfg = load_rig_config(filled_lab_path())  # the template, filled in as a lab would
    assert cfg.name == "lab-1"
    assert cfg.generator.voltage_limit_high == 5.0
    assert cfg.stage.port == "/dev/ttyUSB0"
    assert cfg.daq.lid.curve.height(1.2) == pytest.approx(0.004)
    assert cfg.cell.force_limit == pytest.approx(0.3 * 9.80665)


def test_placeholders_come_from_the_endpoints_file(tmp_path):
    cfg = load_rig_config(_write(tmp_path, MINIMAL))
    assert cfg.generator.resource == PORTS["fgen"]
    assert cfg.stage.port == PORTS["stage"]
    assert cfg.daq.grpc_address == PORTS["daq"]
    assert cfg.daq.force.physical_channel == "cDAQ1Mod1/ai0"
    assert cfg.cell.mass_light == pytest.approx(0.2)


def test_missing_endpoints_file_says_to_start_the_simulator(tmp_path):
    path = _write(tmp_path, MINIMAL, ports=None)
    with pytest.raises(ConfigError, match=r"rig\.yaml:2 endpoints: cannot read .*rig sim serve"):
        load_rig_config(path)


@pytest.mark.parametrize("edit,message", [
    (("  resource: ${fgen}", "  resource: ${nope}"),
     r"rig\.yaml:4 generator\.resource: placeholder \$\{nope\} is not in the endpoints"),
    (("cell:", "cel:"), r"rig\.yaml:11 cel: unknown section 'cel'"),
    (("  mass_heavy: 0.5 kg", "  mass_heavy: 0.1 kg"),
     r"rig\.yaml:13 cell\.mass_heavy: M2 \(0\.1 kg\) must exceed M1"),
    (("  mass_light: 200 g", "  mass_light: 200 mm"),
     r"rig\.yaml:12 cell\.mass_light: '200 mm' is not in units of kg"),
    (("range_n: 10.0}", "range_n: 1.0}"),
     r"rig\.yaml:\d+ daq\.force\.range_n: the force channel's range 1 N is below"),
    (("  port: ${stage}", "  port: ${stage}\n  max_velocity_m_s: -1"),
     r"rig\.yaml:7 stage\.max_velocity_m_s: stage key 'max_velocity_m_s' = -1\.0: must be "
     "positive"),
    (("  port: ${stage}", "  port: ${stage}\n  baud: fast"),
     r"rig\.yaml:7 stage\.baud: stage key 'baud' has a bad value 'fast'"),
    (("  port: ${stage}", "  port: ${stage}\n  speed: 3"),
     r"rig\.yaml:7 stage\.speed: unknown stage key 'speed'"),
    (("rate_hz: 1000.0, mode", "rate_hz: -5, mode"),
     r"rig\.yaml:9 daq\.force\.rate_hz: must be positive \(got -5\)"),
    (("newtons: [0.0, 10.0]", "newtons: [0.0]"),
     r"rig\.yaml:10 daq\.force\.newtons: must have exactly 2 numbers"),
    (("  grpc_address: ${daq}", "  grpc_address: ${daq}\n  timeout_s: 0"),
     r"rig\.yaml:9 daq\.timeout_s: must be positive \(got 0\)"),
    (("  resource: ${fgen}", "  resource: ${fgen}\n  channels: [3]\n  timeout: 1 s"),
     r"rig\.yaml:5 generator\.channels: channels are 1 and/or 2"),
    (("rig: bench-test", "rig: 7"), r"rig\.yaml:1 rig: the rig needs a name"),
])
def test_bad_values_name_file_line_and_key(tmp_path, edit, message):
    old, new = edit
    assert old in MINIMAL
    with pytest.raises(ConfigError, match=message):
        load_rig_config(_write(tmp_path, MINIMAL.replace(old, new)))


def test_driver_errors_name_the_line_of_the_offending_key(tmp_path):
    text = MINIMAL.replace("  resource: ${fgen}", "  resource: ${fgen}\n  frequency: fast")
    with pytest.raises(ConfigError) as err:
        load_rig_config(_write(tmp_path, text))
    assert re.search(r"rig\.yaml:5 generator\.frequency: cannot read 'fast' as a "
                     r"quantity", str(err.value))


def test_a_key_on_its_own_line_deep_in_the_daq_section_is_named_by_that_line(tmp_path):
    block = ("  lid:\n    physical_channel: cDAQ1Mod2/ai0\n    rate_hz: 100.0\n"
             "    volts: [0.5, 2.0]\n    metres: [0.01, 0.02]\n    range_v: -3\n")
    text = MINIMAL.replace("cell:\n", block + "cell:\n")
    lines = text.splitlines()
    expected = next(i for i, line in enumerate(lines, 1) if "range_v" in line)
    with pytest.raises(ConfigError, match=rf"rig\.yaml:{expected} daq\.lid\.range_v: must be "
                       r"positive \(got -3\)"):
        load_rig_config(_write(tmp_path, text))
    missing = text.replace("    metres: [0.01, 0.02]\n", "")
    with pytest.raises(ConfigError, match=r"rig\.yaml:11 daq\.lid\.metres: is missing"):
        load_rig_config(_write(tmp_path, missing))


def test_sim_rig_config_matches_the_simulator_and_reaches_it(tmp_path):
    """protocols/rigs/sim.yaml + the endpoints `rig sim serve` writes -> working drivers."""
    from drivers.daq import NiDaq
    from drivers.fgen33500 import Generator33500
    from drivers.zaber import ZaberStage
    from simulators.packing import PackingParams, prepared_state
    from simulators.simrig import SimRigConfig, SimulatedRig, lid_table

    volts, metres = lid_table(SimRigConfig().lid)
    with SimulatedRig() as sim:
        ports = tmp_path / "ports.json"
        ports.write_text(json.dumps(sim.endpoints()))
        cfg = load_rig_config(RIGS / "sim.yaml", endpoints=ports)
        assert cfg.daq.lid.curve.volts == pytest.approx(volts, abs=1e-6)
        assert cfg.daq.lid.curve.metres == pytest.approx(metres, abs=1e-9)
        p = PackingParams()  # the cell the report computes phi from is the simulator's
        assert (cfg.cell.cell_length, cfg.cell.cell_width, cfg.cell.grain_mass) == \
            pytest.approx((p.cell_length, p.cell_width, p.grain_mass))
        with Generator33500(cfg.generator) as gen:
            assert "33522B" in gen.identity().model
        with ZaberStage(cfg.stage) as stage:
            assert stage.position() == pytest.approx(sim.axis.position_m(), abs=1e-7)
        with NiDaq(cfg.daq) as daq:
            daq.start()
            block = daq.read_block(100)
            expected = prepared_state(PackingParams()).lid_height(PackingParams())
            assert block.lid.size > 0
            assert float(block.lid.mean()) == pytest.approx(expected, abs=1e-5)
