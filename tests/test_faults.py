"""rig.vocabulary.faults: one class per condition, read by the parser, the engine and the docs."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from rig.errors import (
    DaqBufferOverflow,
    DiskFull,
    ForceOverload,
    LinkDown,
    RigError,
    StageStalled,
)
from rig.vocabulary import faults

DOCS = Path(__file__).resolve().parents[1] / "docs" / "protocols.md"


def test_the_docs_table_is_the_generated_one():
    text = DOCS.read_text(encoding="utf-8")
    m = re.search(r"<!-- faults-table[^>]*-->\n(.*?)<!-- /faults-table -->", text, re.S)
    assert m, "docs/protocols.md lost its faults-table markers"
    assert m.group(1) == faults.markdown_table(), "run: python -m rig.vocabulary.faults"


@pytest.mark.parametrize(("exc", "kind"), [
    (LinkDown("x"), "link_lost"), (ForceOverload("x"), "overload"),
    (StageStalled("x"), "stage_fault"), (DaqBufferOverflow("x"), "daq_fault"),
    (DiskFull("x"), "disk_full"), (faults.InterlockTrip("lid_jump", "x"), "lid_jump"),
    (RigError("x"), "error"), (OSError("x"), "error"),
])
def test_each_exception_is_the_kind_of_its_condition(exc, kind):
    assert faults.kind_of(exc) == kind


def test_only_a_full_disk_has_an_action_no_protocol_can_change():
    assert faults.fixed_action("disk_full") == "abort"
    assert all(faults.fixed_action(k) is None for k in faults.FAULT_KINDS)


def test_a_lost_link_clears_at_once_the_others_after_settle():
    assert faults.clears_at_once("link_lost")
    assert not any(faults.clears_at_once(k) for k in faults.FAULT_KINDS if k != "link_lost")
    assert faults.LidJump.clear_for_s(30.0) == 30.0 and faults.LostLink.clear_for_s(30.0) == 0


def test_the_watching_conditions_trip_on_their_limit():
    faults.Tension(2.94).check(np.array([0.1, 2.9]))
    with pytest.raises(faults.InterlockTrip) as trip:
        faults.Tension(2.94).check(np.array([0.1, -3.0]))
    assert trip.value.kind == "overload" and trip.value.value == 3.0
    lid = faults.LidJump(0.5e-3)
    lid.check(np.array([0.0815]))
    lid.check(np.array([0.0817]))
    with pytest.raises(faults.InterlockTrip, match="jumped"):
        lid.check(np.array([0.0830]))
    band = faults.VibrationBand((2.0, float("inf")), hysteresis=0.1)  # only min:
    assert band.in_band(2.05, full_drive=True)
    assert not band.in_band(2.05, full_drive=True, recovering=True)  # needs 2.2
    assert band.in_band(0.0, full_drive=False)
    with pytest.raises(faults.InterlockTrip, match=r"above 0\.204 g"):
        band.check(1.0, full_drive=True)


def test_no_condition_is_shadowed_by_a_more_general_one_listed_before_it():
    # Exceptions are matched in CONDITIONS order: a general class listed first would take
    # the specific one's exceptions (a LinkDown read as an instrument fault).
    seen: list[type[BaseException]] = []
    for cond in faults.CONDITIONS:
        for exc in cond.raised_as:
            assert not any(issubclass(exc, earlier) for earlier in seen), cond
        seen.extend(cond.raised_as)
    assert faults.FAULT_KINDS == tuple(dict.fromkeys(
        c.kind for c in faults.CONDITIONS if c.configurable))
