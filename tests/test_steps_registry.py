"""The step kinds' registry: a kind registered from outside the package is read, expanded,
estimated, checked and run like a built-in one, through the same registry; a kind that
is not whole, or clashes, is refused; a new module in rig/steps is a new kind."""

from __future__ import annotations

import sys
import textwrap
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import h5py
import pytest
from enginekit import SIM_RIG, run

from rig.errors import ConfigError
from rig.protocol import ProtocolError, loads_protocol
from rig.protocol.parse import step_keys
from rig.steps import StepKind, StepReader, StepRun, commands_of, kind_named, kinds, registry
from rig.vocabulary import commands as c
from rig.vocabulary.rig_limits import RigLimits
from rig.vocabulary.values import (
    RECORD_OFF,
    Record,
    Vibration,
    format_duration,
    vibration_text,
)


@dataclass(frozen=True)
class Ramp:
    peak: Vibration
    levels: int
    dwell_s: float
    record: Mapping[str, Record]
    where: str = ""
    name: str | None = None


class RampKind(StepKind[Ramp]):
    """``ramp: {vibration: 100 %, levels: 4, dwell: 10 s}``: the drive up to ``vibration``
    in equal steps, dwelling at each (a kind this test adds)."""

    name = "ramp"
    step_type = Ramp
    keys = ("vibration", "levels", "dwell", "record", "name")
    default_record: ClassVar[Mapping[str, Record]] = {
        "force": RECORD_OFF, "lid": Record("stats", interval_s=1.0), "accel": RECORD_OFF}
    sweep_fields: ClassVar[Mapping[str, str]] = {"vibration": "peak"}

    def parse(self, r: StepReader) -> Ramp | None:
        peak = r.vibration(required=True)
        levels: int | None = 4
        if "levels" in r.body:
            levels = r.integer(r.body["levels"], ("levels",), 1, 100)
            if levels is None:
                r.fail()
        dwell = r.duration("dwell", default=10.0)
        rec = r.record()
        if not r.ok or peak is None or levels is None or dwell is None:
            return None
        return Ramp(peak, levels, dwell, rec, r.where, r.name)

    def label(self, step: Ramp) -> str:
        return (f"ramp to {vibration_text(step.peak)} in {step.levels} levels of "
                f"{format_duration(step.dwell_s)}")

    def seconds(self, step: Ramp, limits: RigLimits) -> float:
        return step.levels * step.dwell_s

    def commands(self, step: Ramp) -> StepRun:
        for k in range(1, step.levels + 1):
            yield c.SetDrive(Vibration(step.peak.kind, step.peak.value * k / step.levels))
            yield c.Acquire("ramp", step.dwell_s, step.record)


@pytest.fixture
def ramp() -> Iterator[RampKind]:
    kind = RampKind()
    registry.register(kind)
    try:
        yield kind
    finally:
        registry.unregister(kind.name)


PROTOCOL = f"""\
protocol: ramps
rig: {SIM_RIG}
steps:
  - ramp: {{vibration: 50 %, levels: 2, dwell: 5 s}}
  - sweep:
      over: {{vibration: [0 %, 100 %]}}
      each:
        - ramp: {{levels: 2, dwell: 3 s}}
"""


def test_a_kind_from_a_test_module_is_read_expanded_estimated_and_run(ramp, tmp_path):
    plan = loads_protocol(PROTOCOL, tmp_path / "p.yaml")
    assert [u.id for u in plan.units] == ["u0000-ramp", "u0001-s1-vib0pct-r1",
                                          "u0002-s1-vib100pct-r1"]
    assert plan.units[0].label == "ramp to 50 % in 2 levels of 5 s"
    assert plan.units[0].params == {"kind": "ramp"}
    assert plan.units[2].label == "sweep 1 ramp vib=100 % repeat 1/1"
    first, _, full = (u.steps[0] for u in plan.units)
    assert isinstance(first, Ramp) and first.where.endswith(":4 steps[0].ramp")
    assert full.peak == Vibration("fraction", 1.0)  # filled by the sweep, through peak
    # the estimate: its seconds, and the lid's stats (4 values of 8 bytes a second)
    assert [u.estimated_s for u in plan.units] == [10.0, 6.0, 6.0]
    assert [u.estimated_bytes for u in plan.units] == [10 * 32, 6 * 32, 6 * 32]
    assert list(commands_of(first)) == [
        c.SetDrive(Vibration("fraction", 0.25)), c.Acquire("ramp", 5.0, first.record),
        c.SetDrive(Vibration("fraction", 0.5)), c.Acquire("ramp", 5.0, first.record)]

    path = tmp_path / "p.yaml"
    path.write_text(PROTOCOL, encoding="utf-8")
    res = run(path)
    assert res.outcome.status == "done", res.outcome.reason
    drives = [d["amplitude_vpp"] for k, _, d in res.events if k == "drive"]
    max_vpp = 5.0  # protocols/rigs/sim.yaml: max_drive_vpp
    assert drives[:2] == pytest.approx([0.25 * max_vpp, 0.5 * max_vpp])
    with h5py.File(res.paths.run_file, "r") as f:
        attempt = f["/entry/units/u0000-ramp/attempt1"]
        assert attempt.attrs["status"] == "done"
        assert attempt.attrs["param_kind"] == "ramp"
        # one phase per level, each with the lid's stats, one row a second for 5 s
        assert sorted(attempt) == ["ramp2_lid_stats", "ramp_lid_stats"]
        assert [attempt[g]["mean"].shape[0] for g in sorted(attempt)] == [5, 5]


def test_its_problems_are_file_line_key_messages_like_any_kind(ramp):
    text = textwrap.dedent("""\
        protocol: bad
        steps:
          - ramp: {levels: 0, dwel: 2 s}
          - rmap: {vibration: 1 %}
        """)
    with pytest.raises(ProtocolError) as err:
        loads_protocol(text, "f.yaml")
    assert err.value.problems == [
        "f.yaml:3 steps[0].ramp.dwel: unknown key 'dwel'; did you mean 'dwell'? (known: "
        "vibration, levels, dwell, record, name)",
        "f.yaml:3 steps[0].ramp: ramp needs 'vibration' (e.g. 100 %, 3 Vpp or 0.2 g, here "
        "or in a sweep)",
        "f.yaml:3 steps[0].ramp.levels: must be an integer >= 1, got 0",
        "f.yaml:4 steps[1]: unknown step 'rmap'; did you mean 'ramp'? (known: prepare, "
        "tare, pull, sweep, frequency_response, wait, home, operator, ramp)",
    ]
    assert "ramp" in step_keys()


def test_an_unregistered_kind_is_no_word_of_the_language():
    assert kind_named("ramp") is None
    with pytest.raises(ProtocolError, match="unknown step 'ramp'"):
        loads_protocol("protocol: p\nsteps:\n  - ramp: {vibration: 1 %}\n", "f.yaml")
    with pytest.raises(TypeError, match="no step kind is registered for Ramp"):
        commands_of(Ramp(Vibration("fraction", 1.0), 1, 1.0, {}))


def test_the_language_lists_its_kinds_in_the_order_it_always_has():
    assert [k.name for k in kinds()] == ["prepare", "tare", "pull", "frequency_response",
                                         "wait", "home", "operator"]
    assert list(step_keys()) == ["prepare", "tare", "pull", "sweep", "frequency_response",
                                 "wait", "home", "operator"]


@pytest.mark.parametrize("change, message", [
    ({"name": "sweep"}, "a step kind's name must be a word other than sweep"),
    ({"name": "pull"}, "a step kind 'pull' is already registered"),
    ({"keys": ("vibration", "levels")}, "its keys must include 'name'"),
    ({"keys": ("vibration", "levels", "name")}, "it needs a 'record' key and field"),
    ({"default_record": {"lid": RECORD_OFF}}, "default_record must name each of force, lid"),
    ({"sweep_fields": {"velocity": "peak"}}, "sweep_fields 'velocity' -> 'peak'"),
    ({"sweep_fields": {"vibration": "top"}}, "sweep_fields 'vibration' -> 'top'"),
    ({"step_type": dict}, "step_type must be a dataclass"),
])
def test_the_registry_refuses_a_kind_that_is_not_whole_or_clashes(change, message):
    kind = type("Bad", (RampKind,), change)()
    with pytest.raises(ConfigError, match=message):
        registry.register(kind)
    assert kind_named(kind.name) is not kind


def test_a_type_is_the_step_of_one_kind_only(ramp):
    with pytest.raises(ConfigError, match="Ramp is already the step of 'ramp'"):
        registry.register(type("Again", (RampKind,), {"name": "ramp2"})())


def test_a_new_module_in_the_package_is_a_new_kind(tmp_path, monkeypatch):
    """What ``rig/steps/<kind>.py`` gets: found by the registry, no other file touched
    (here the module sits in a folder added to the package's path)."""
    import rig.steps

    (tmp_path / "shake.py").write_text(textwrap.dedent("""\
        from dataclasses import dataclass

        from rig.steps.base import StepKind
        from rig.vocabulary import commands as c


        @dataclass(frozen=True)
        class Shake:
            where: str = ""
            name: str | None = None


        class ShakeKind(StepKind[Shake]):
            name = "shake"
            step_type = Shake
            keys = ("name",)

            def parse(self, r):
                return Shake(r.where, r.name)

            def label(self, step):
                return "shake"

            def seconds(self, step, limits):
                return 0.0

            def commands(self, step):
                yield c.Home()


        KIND = ShakeKind()
        """), encoding="utf-8")
    monkeypatch.setattr(rig.steps, "__path__", [*rig.steps.__path__, str(tmp_path)])
    try:
        found = registry.discover(rig.steps.__path__)
        assert [k.name for k in found] == ["shake"]
        assert registry.discover(rig.steps.__path__) == []  # once
        plan = loads_protocol("protocol: p\nsteps:\n  - shake\n", Path("f.yaml"))
        assert [u.label for u in plan.units] == ["shake"]
        assert list(commands_of(plan.units[0].steps[0])) == [c.Home()]
    finally:
        registry.unregister("shake")
        sys.modules.pop("rig.steps.shake", None)
