"""The fault matrix (see faultmatrix.py): every injectable fault x every phase where it
can happen, each checked against the simulated instruments' own state."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import h5py
import pytest
from enginekit import Delivered, run
from faultmatrix import (
    FAULTS,
    PHASES,
    PROCESS_FAULTS,
    PROTOCOL,
    Injector,
    by_name,
    left_out,
    matrix_rig,
    slug,
    stored_before,
)

from rig.cli import main
from rig.protocol import load_protocol
from rig.protocol.rigload import sim_rig_config
from rig.storage import Journal, open_run
from rig.storage.schema import Attempt, Entry, Units

IN_PROCESS = [(f.name, p) for f in FAULTS for p in f.phases]
#: The unit in which each phase first runs (PROTOCOL's units, in order).
UNIT_OF = {"prepare": "u0000", "tare": "u0001", "operator": "u0002", "settle": "u0003",
           "pull": "u0003", "return": "u0003"}
HERE = Path(__file__).resolve().parent


def _protocol(tmp_path: Path) -> tuple[Path, Path, set[str]]:
    rig = matrix_rig(tmp_path)
    proto = tmp_path / "matrix.yaml"
    proto.write_text(PROTOCOL.format(rig=rig), encoding="utf-8")
    units = {u.id for u in load_protocol(proto, rig=sim_rig_config()).units}
    return proto, rig, units


def _finished(journal_path: Path) -> set[str]:
    records = Journal(journal_path).records()
    return {str(r["unit"]) for r in records
            if r.get("event") in ("unit_done", "unit_skipped") and "unit" in r}


def test_the_matrix_leaves_out_only_what_cannot_happen():
    for fault, phase, why in left_out():
        assert why, (fault, phase)
    assert len(IN_PROCESS) + len(PROCESS_FAULTS) * len(PHASES) >= 90


@pytest.mark.parametrize(("fault", "phase"), IN_PROCESS,
                         ids=[f"{slug(f)}@{p}" for f, p in IN_PROCESS])
def test_fault_in_phase(fault, phase, tmp_path):
    f = by_name(fault)
    proto, rig, units = _protocol(tmp_path)
    box: dict = {}
    at_fault: dict = {}

    def on_fault(data):
        if "t" not in at_fault:
            counts = box["delivered"].counts
            at_fault.update(t=data["t_s"], force=counts.get("force", 0),
                            lid=counts.get("lid", 0), kind=data["fault"],
                            unit=data.get("unit_id", ""))

    inject = Injector(phase, f.inject, f.heal_on, f.heal, on_fault)
    res = run(proto, on_event=inject, out=tmp_path / "runs", rig_config=rig,
              on_start=lambda sim: box.__setitem__("delivered", Delivered(sim)))
    assert inject.done, f"{phase} never ran"
    kinds = [d["fault"] for k, _, d in res.events if k == "fault"]
    # the policy and its documented outcome
    assert res.outcome.status == f.status, (res.outcome.reason, kinds)
    assert res.outcome.exit_code == {"done": 0, "faulted": 1}[f.status]
    if f.kind is None:
        assert kinds == []
    else:
        assert kinds and kinds[0] == f.kind, kinds
        if not f.later:  # tripped in the unit of the phase it was injected in
            assert at_fault["unit"].startswith(UNIT_OF[phase]), (at_fault, phase)
    # the world is safe at the end, as the simulated instruments say
    assert res.world.safe, res.world.unsafe()
    # every force and lid sample delivered before the fault is in the run file
    if at_fault:
        run_file = res.paths.run_file
        assert stored_before(run_file, "_force", at_fault["t"]) == at_fault["force"]
        assert stored_before(run_file, "_lid", at_fault["t"]) == at_fault["lid"]
    # readable, and the same units finished as without the fault
    with open_run(res.paths.run_file) as h5:
        assert h5[Entry.PATH].attrs[Entry.STATUS] == f.status
    assert _finished(res.paths.journal) == units


PROCESS_CASES = [(name, p) for name in PROCESS_FAULTS for p in PHASES]


def _child(proto: Path, out: Path, phase: str, fault: str, rig: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(HERE.parent), str(HERE), os.environ.get("PYTHONPATH", "")])}
    return subprocess.Popen([sys.executable, str(HERE / "faultchild.py"), str(proto),
                             str(out), phase, fault, str(rig)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=env)


def _resume(run_file: Path, capsys) -> tuple[int, str]:
    """`rig resume RUN` (in this process: the child's part was the fault)."""
    code = main(["resume", str(run_file)])
    out = capsys.readouterr()
    return code, out.out + out.err


@pytest.mark.parametrize(("fault", "phase"), PROCESS_CASES,
                         ids=[f"{slug(f)}@{p}" for f, p in PROCESS_CASES])
def test_process_fault_in_phase(fault, phase, tmp_path, capsys):
    proto, rig, units = _protocol(tmp_path)
    out = tmp_path / "runs"
    proc = _child(proto, out, phase, fault, rig)
    text = proc.communicate(timeout=300)[0]
    report = json.loads((out / "child.json").read_text()) if (out / "child.json").exists() \
        else {}
    assert report.get("injected"), text
    run_file = Path(report["run_file"])
    journal = run_file.with_name(run_file.stem + ".journal.jsonl")
    if fault == "kill -9":
        assert proc.returncode == -signal.SIGKILL, text
    elif fault == "SIGTERM":
        assert proc.returncode == 130, text
        assert report["world_unsafe"] == [], report
        # every way out is safe within 2 s of wall time (measured in the child)
        assert report["wall_safe"] - report["wall_injected"] < 2.0, report
        assert "interrupted" in text and "rig resume" in text
    else:  # disk full: the environment's fault (exit 3), the rig safe, a clear message
        assert proc.returncode == 3, text
        assert report["world_unsafe"] == [], report
        assert "disk_full" in text and "Traceback" not in text
    # what was flushed is readable, and the journal too
    with open_run(run_file) as h5:
        assert Units.PATH in h5
    Journal(journal).records()
    if fault != "kill -9" and report.get("at_fault"):
        at = report["at_fault"]
        assert stored_before(run_file, "_force", at["t"]) == at["force"]
    code, log = _resume(run_file, capsys)
    assert code == 0, log
    assert _finished(journal) == units
    with h5py.File(run_file, "r") as h5:
        for uid, group in h5[Units.PATH].items():
            statuses = [a.attrs[Attempt.STATUS] for a in group.values()]
            assert statuses.count("done") <= 1, (uid, statuses)
