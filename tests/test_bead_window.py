"""A bead pull drags the wire too: its steady window must wait for the wire's overshoot
as well as the bead's (about a grain diameter). Chosen at the bead's scale alone, the
window kept the tail of the wire's overshoot: +0.2 .. 0.4 % on every bead pull's force,
more with a longer overshoot. Here the simulated rig has no run-to-run scatter, so a
pull's mean force can be held to the model's steady drag."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rig.analysis.steady import steady_window
from rig.cli import main
from rig.protocol.rigload import SIM_RIG
from rig.report.runs import Options, load_campaign
from simulators.packing import PackingModel, Pull
from simulators.packing.drag import DragModel

PROTOCOL = """\
protocol: bead-window
rig: {rig}
attended: true
steps:
  - prepare: {{vibration: 100 %, duration: 2 min, record: {{lid: {{stats: 1 s}}}}}}
  - tare: {{duration: 1 s}}
  - operator: {{message: "glue the 4 mm bead"}}
  - pull: {{intruder: {{bead: 4 mm}}, velocity: 33 um/s, distance: {distance}, vibration: 0 %,
           return: true, settle: 2 s, record: {{force: auto}}}}
on_fault: {{default: abort}}
"""


def _bead_pull(tmp_path: Path, relax: float | None, distance: str = "12 mm"):
    """(the pull's record, the model's steady force) of one bead pull on a quiet
    simulated rig whose wire overshoot relaxes over ``relax`` (None: the default)."""
    params = "run_scatter: 0.0, force_noise: 1.0e-6"
    if relax is not None:
        params += f", wire_relax_length: {relax}"
    sim = tmp_path / "quiet.yaml"
    sim.write_text(f"packing: {{params: {{{params}}}}}\n")
    proto = tmp_path / "p.yaml"
    proto.write_text(PROTOCOL.format(rig=SIM_RIG, distance=distance))
    assert main(["run", str(proto), "--sim", "--sim-config", str(sim), "--sim-seed", "3",
                 "--out", str(tmp_path / "runs")]) == 0
    (run,) = (tmp_path / "runs").glob("*.h5")
    (rec,) = load_campaign([run], Options()).pulls
    from rig.simulated import load_sim_config

    model = DragModel(load_sim_config(sim).packing)
    return rec, model.steady(rec.velocity_m_s, 0.0, bead_diameter=4e-3).total


@pytest.mark.parametrize(("relax", "distance"), [(None, "12 mm"), (3e-3, "30 mm")],
                         ids=["default", "longer"])
def test_a_bead_pull_s_window_leaves_the_wire_s_overshoot_out(tmp_path: Path, relax,
                                                              distance):
    """With the wire's overshoot relaxing over 3 mm instead of the 1 mm the window
    assumes, the window at 1 mm kept +0.7 to 1.0 % of it (4-5 times the error, called
    steady); it now waits by the pull's own fitted relaxation."""
    rec, truth = _bead_pull(tmp_path, relax, distance)
    assert rec.steady, rec.note
    bias = rec.force_n / truth - 1
    # the window's own error is about 0.2 %: the wire's overshoot left +0.2 .. 1.0 %
    assert abs(bias) < max(3 * rec.force_stderr / truth, 1e-3), (bias, rec.force_stderr,
                                                                rec.window_start_m)


def test_a_pull_too_short_for_its_own_overshoot_is_not_steady(tmp_path: Path):
    """12 mm is too short to wait for a 3 mm relaxation: the pull is said not steady,
    and why, instead of steady with +0.7 % of overshoot in its mean."""
    rec, _ = _bead_pull(tmp_path, 3e-3, "12 mm")
    assert not rec.steady
    assert "relaxes over" in rec.window_rule and "too short" in rec.window_rule, rec.window_rule


@pytest.mark.parametrize("level_volts", [0.0, 1.6, 10.0], ids=["0 %", "16 %", "100 %"])
@pytest.mark.parametrize(("velocity", "travel"), [(1e-4, 0.01), (1e-3, 0.02)])
def test_the_default_overshoot_is_never_taken_for_a_slower_one(level_volts, velocity,
                                                               travel):
    """On the default simulated physics (the wire's overshoot relaxing over the 1 mm the
    window assumes) the relaxation fit moves no window: 20 pulls per case."""
    signals = PackingModel(seed=7).signals
    rate = velocity / 1e-6
    n = int(travel / velocity * rate)
    x = velocity * np.arange(n) / rate
    for k in range(20):
        pull = Pull(0.0, velocity, voltage=level_volts, travel=travel, realization=k)
        window = steady_window(x, signals.force_samples(pull, 0, n, rate),
                               overshoot_scale_m=1e-3)
        assert "relaxation_length_m" not in window.numbers, window.rule
