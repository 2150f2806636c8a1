"""A force beyond the load cell's range is a typed error that keeps the samples."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from drivers.daq import NiDaq
from rig.config import load_rig_config
from rig.errors import DaqError, ForceOverload
from simulators.simrig import SimulatedRig

SIM_YAML = Path(__file__).resolve().parents[1] / "protocols" / "rigs" / "sim.yaml"


def test_overloaded_probe_raises_with_the_block_and_recovers(tmp_path):
    with SimulatedRig() as sim:
        ports = tmp_path / "ports.json"
        ports.write_text(json.dumps(sim.endpoints()))
        cfg = load_rig_config(SIM_YAML, endpoints=ports)
        with NiDaq(cfg.daq) as daq:
            daq.start()
            daq.tare(200)
            calm = daq.read_block(100)  # at rest: the tared force is ~0
            assert abs(float(calm.force.mean())) < 0.05
            sim.overload_force(20.0)  # far beyond the 10 N cell
            with pytest.raises(ForceOverload, match=r"reads .* N, at its range of 10 N") as err:
                daq.read_block(100)
            assert isinstance(err.value, DaqError)
            kept = err.value.block
            assert kept is not None and kept.force.size == 100 and kept.lid.size > 0
            sim.clear_overload()
            after = daq.read_block(100)  # the acquisition goes on once the load is gone
            assert abs(float(after.force.mean())) < 0.05
