"""Every protocol of the operator's library validates against both rig configs."""

from __future__ import annotations

from pathlib import Path

import pytest
from labrig import filled_lab_path

from rig.config import load_rig_config
from rig.protocol import Operator, Prepare, ProtocolError, Pull, load_protocol

ROOT = Path(__file__).resolve().parents[1]
LIBRARY = sorted((ROOT / "protocols").glob("*.yaml"))
RIGS = {"sim": None, "lab": filled_lab_path()}  # the template, filled in
PAPER_V = [1e-6, 3.3e-6, 1e-5, 3.3e-5, 1e-4, 3.3e-4, 1e-3, 5e-3]


def _load(name: str, rig: str):
    cfg = None if RIGS[rig] is None else load_rig_config(RIGS[rig])
    return load_protocol(ROOT / "protocols" / name, rig=cfg, seed=1)


def test_the_library_is_complete():
    names = {p.name for p in LIBRARY}
    assert {"demo.yaml", "paper-wire.yaml", "paper-bead.yaml", "paper-bead-sizes.yaml",
            "frequency-response.yaml"} <= names


@pytest.mark.parametrize("rig", sorted(RIGS))
@pytest.mark.parametrize("path", LIBRARY, ids=lambda p: p.name)
def test_every_library_protocol_is_valid(path: Path, rig: str):
    plan = _load(path.name, rig)
    ids = [u.id for u in plan.units]
    assert len(ids) == len(set(ids)) > 0
    assert [u.index for u in plan.units] == list(range(len(ids)))
    assert plan.estimated_s > 0 and plan.estimated_bytes > 0
    if rig == "sim":  # no simulator is running: the addresses are stand-ins, and it says so
        assert any("endpoints" in w for w in plan.warnings)


def test_sim_rig_limits_apply_without_a_simulator(tmp_path: Path):
    # The sim rig's generator allows 5 Vpp: 6 Vpp is refused though no endpoints exist.
    (tmp_path / "p.yaml").write_text(
        f"protocol: p\nrig: {ROOT / 'protocols/rigs/sim.yaml'}\n"
        "steps:\n  - prepare: {vibration: 6 Vpp, duration: 1 min}\n")
    with pytest.raises(ProtocolError, match=r"p\.yaml:4 steps\[0\]\.prepare\.vibration: .*5 Vpp"):
        load_protocol(tmp_path / "p.yaml")


def test_demo_is_short():
    plan = _load("demo.yaml", "sim")
    pulls = [s for u in plan.units for s in u.steps if isinstance(s, Pull)]
    assert len(pulls) == 12  # 3 velocities x 2 vibration levels x 2 repeats
    got = sorted((round(p.velocity_m_s, 9), p.vibration.value) for p in pulls)
    assert got == sorted((v, f) for v in (3.3e-5, 1e-4, 3.3e-4) for f in (0.0, 1.0)
                         for _ in range(2))
    # long enough for the report's steady-window rule: about 7 mm past the peak
    assert all(p.distance_m >= 10e-3 and p.return_to_start for p in pulls)
    assert plan.estimated_s < 35 * 60  # half an hour of virtual time


def test_paper_wire_is_figure_3():
    plan = _load("paper-wire.yaml", "lab")
    assert len(plan.units) == 8 * 2 * 5
    for unit in plan.units:
        prepare, _, pull = unit.steps
        assert isinstance(prepare, Prepare) and prepare.duration_s == 4 * 3600
        assert prepare.vibration.value == 1.0
        assert isinstance(pull, Pull) and pull.distance_m == pytest.approx(0.02)
        assert pull.return_to_start and pull.intruder.name == "wire"
    combos = sorted((u.params["velocity_m_s"], u.params["vibration_value"]) for u in plan.units)
    want = sorted((v, f) for v in PAPER_V for f in (0.0, 1.0) for _ in range(5))
    assert [c[1] for c in combos] == [w[1] for w in want]
    assert [c[0] for c in combos] == pytest.approx([w[0] for w in want], rel=1e-12)
    assert plan.on_fault.action("overload") == "skip_unit"
    assert plan.on_fault.action("link_lost") == "suspend"
    assert plan.resume.reprepare_after_idle_s == 1800
    assert plan.resume.prepare is not None


def test_paper_bead_has_the_wire_reference_then_the_bead():
    plan = _load("paper-bead.yaml", "lab")
    assert plan.attended
    kinds = [type(u.steps[0]) for u in plan.units]
    op = kinds.index(Operator)
    # 9 velocities (the paper's 8 and 500 um/s, for beta_est) x 2 vibrations x 3 repeats
    assert op == 9 * 2 * 3 and len(plan.units) == 2 * 54 + 1
    before = {s.intruder for u in plan.units[:op] for s in u.steps if isinstance(s, Pull)}
    after = {s.intruder for u in plan.units[op + 1:] for s in u.steps if isinstance(s, Pull)}
    assert [i.name for i in before] == ["wire"]
    assert [i.bead_diameter_m for i in after] == [pytest.approx(2e-3)]


def test_paper_bead_sizes_changes_bead_only_after_an_operator():
    plan = _load("paper-bead-sizes.yaml", "lab")
    diameters = []
    for u in plan.units:
        for s in u.steps:
            if isinstance(s, Operator):
                diameters.append(None)
            elif isinstance(s, Pull) and diameters[-1] != s.intruder.bead_diameter_m:
                assert diameters[-1] is None
                diameters.append(s.intruder.bead_diameter_m)
    assert [d for d in diameters if d is not None] == pytest.approx([2e-3, 3e-3, 4e-3, 6e-3])


def test_frequency_response_is_figure_2():
    plan = _load("frequency-response.yaml", "sim")
    fr = plan.units[-1].steps[0]
    assert fr.frequencies_hz[0] == 50 and fr.frequencies_hz[-1] == pytest.approx(1000)
    assert len(fr.frequencies_hz) == 96
    assert fr.vibration.kind == "fraction" and fr.vibration.value == 1.0
