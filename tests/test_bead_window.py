"""A bead pull drags the wire too: its steady window must wait for the wire's overshoot
as well as the bead's (about a grain diameter). Chosen at the bead's scale alone, the
window kept the tail of the wire's overshoot: +0.2 .. 0.4 % on every bead pull's force,
more with a longer overshoot. Here the simulated rig has no run-to-run scatter, so a
pull's mean force can be held to the model's steady drag."""

from __future__ import annotations

from pathlib import Path

import pytest

from rig.cli import main
from rig.protocol.rigload import SIM_RIG
from rig.report.runs import Options, load_campaign
from simulators.packing.drag import DragModel

PROTOCOL = """\
protocol: bead-window
rig: {rig}
attended: true
steps:
  - prepare: {{vibration: 100 %, duration: 2 min, record: {{lid: {{stats: 1 s}}}}}}
  - tare: {{duration: 1 s}}
  - operator: {{message: "glue the 4 mm bead"}}
  - pull: {{intruder: {{bead: 4 mm}}, velocity: 33 um/s, distance: 12 mm, vibration: 0 %,
           return: true, settle: 2 s, record: {{force: auto}}}}
on_fault: {{default: abort}}
"""


LONGER = pytest.param(3e-3, id="longer", marks=pytest.mark.xfail(strict=True, reason=(
    "a known defect (issue 13): with the wire's overshoot relaxing over 3 mm instead of "
    "the 1 mm the window assumes, a 12 mm bead pull keeps +0.7 to 1.0 % of it, 4-5 times "
    "its error, and the drift test does not flag it. This passed while a stick-slip "
    "pull's error was stated 4-5 times too large.")))


@pytest.mark.parametrize("overshoot_relax", [None, LONGER])
def test_a_bead_pull_s_window_leaves_the_wire_s_overshoot_out(tmp_path: Path,
                                                              overshoot_relax):
    params = "run_scatter: 0.0, force_noise: 1.0e-6"
    if overshoot_relax is not None:
        params += f", wire_relax_length: {overshoot_relax}"
    sim = tmp_path / "quiet.yaml"
    sim.write_text(f"packing: {{params: {{{params}}}}}\n")
    proto = tmp_path / "p.yaml"
    proto.write_text(PROTOCOL.format(rig=SIM_RIG))
    assert main(["run", str(proto), "--sim", "--sim-config", str(sim), "--sim-seed", "3",
                 "--out", str(tmp_path / "runs")]) == 0
    (run,) = (tmp_path / "runs").glob("*.h5")
    (rec,) = load_campaign([run], Options()).pulls
    assert rec.steady, rec.note
    from rig.simulated import load_sim_config

    packing = load_sim_config(sim).packing
    model = DragModel(packing)
    truth = model.steady(rec.velocity_m_s, 0.0, bead_diameter=4e-3).total
    bias = rec.force_n / truth - 1
    # the window's own error is about 0.05 %: the wire's overshoot left +0.2 .. 0.5 %
    assert abs(bias) < max(3 * rec.force_stderr / truth, 1e-3), (bias, rec.force_stderr,
                                                                rec.window_start_m)
