"""kill -9 at random moments of a simulated run, then `rig resume`: the same units as an
uninterrupted run, and everything flushed before the kill still readable."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import pytest
from enginekit import FAST, SIM_RIG

from rig.protocol import load_protocol
from rig.protocol.rigload import sim_rig_config
from rig.storage import Journal, open_run
from rig.storage.schema import PULL_FORCE, Attempt, Entry, Events, Units, unit_path

LONGER = FAST.replace("order: sequential", "order: shuffled\n      repeats: 3")


def _rig(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "rig.cli", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            **kw)


def _wait_for(pattern: str, folder: Path, proc: subprocess.Popen, timeout: float = 60.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:  # bounded poll of a real child process
        found = sorted(folder.glob(pattern))
        if found:
            return found[0]
        if proc.poll() is not None:
            return None
        time.sleep(0.02)
    raise AssertionError(f"no {pattern} in {folder} after {timeout} s")


def _start_run(tmp_path: Path) -> tuple[set[str], subprocess.Popen, Path]:
    """`rig run --sim` of LONGER in a child: the unit ids, the child, its run file."""
    proto = tmp_path / "p.yaml"
    proto.write_text(LONGER.format(rig=SIM_RIG, policy="default: abort"))
    expected = {u.id for u in load_protocol(proto, rig=sim_rig_config()).units}
    out = tmp_path / "runs"
    proc = _rig("run", str(proto), "--sim", "--out", str(out))
    run_file = _wait_for("*.h5", out, proc)
    assert run_file is not None, proc.communicate()[0]
    return expected, proc, run_file


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_kill_9_then_resume_finishes_the_same_units(tmp_path, seed):
    expected, proc, run_file = _start_run(tmp_path)
    time.sleep(random.Random(seed).uniform(0.0, 2.5))  # a moment of the run, seeded
    if proc.poll() is None:
        os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=30)
    journal = Journal(run_file.with_name(run_file.stem + ".journal.jsonl"))
    done_before = journal.done()
    # Every unit the journal calls done is complete in the file, as written then.
    with open_run(run_file) as f:
        for uid in done_before:
            attempts = f[unit_path(uid)]
            assert any(attempts[a].attrs.get(Attempt.STATUS) == "done" for a in attempts)
            for a in attempts.values():
                if a.attrs.get(Attempt.STATUS) == "done" and PULL_FORCE in a:
                    assert len(a[PULL_FORCE]) > 0
    if done_before == expected:
        return  # the kill came after the last unit: nothing to resume
    resumed = _rig("resume", str(run_file))
    text = resumed.communicate(timeout=120)[0]
    assert resumed.returncode == 0, text
    assert journal.done() == expected
    with h5py.File(run_file, "r") as f:
        assert set(f[Units.PATH]) == expected
        for uid in expected:
            statuses = [g.attrs.get(Attempt.STATUS) for g in f[unit_path(uid)].values()]
            assert statuses.count("done") == 1, (uid, statuses)
        assert f[Entry.PATH].attrs[Entry.STATUS] == "done"


def test_sigint_stops_in_the_safe_state_with_exit_130_and_resume_finishes(tmp_path):
    expected, proc, run_file = _start_run(tmp_path)
    journal = Journal(run_file.with_name(run_file.stem + ".journal.jsonl"))
    end = time.monotonic() + 60
    while not journal.done() and time.monotonic() < end:  # wait for a unit to finish
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    text = proc.communicate(timeout=60)[0]
    if proc.returncode == 0:
        pytest.skip("the run finished before the signal arrived")
    assert proc.returncode == 130, text
    assert "interrupted: SIGINT received" in text and "rig resume" in text
    records = journal.records()
    assert records[-1]["event"] == "run_end" and records[-1]["status"] == "interrupted"
    with open_run(run_file) as f:
        assert f[Entry.PATH].attrs[Entry.STATUS] == "interrupted"
        kinds = [k.decode() for k in f[Events.at(Events.KIND_FIELD)][:]]
        assert kinds[-1] == "safe_state"
    resumed = _rig("resume", str(run_file))
    assert resumed.wait(timeout=120) == 0, resumed.communicate()[0]
    assert journal.done() == expected


def test_exit_code_2_names_the_file_and_line_and_touches_nothing(tmp_path):
    proto = tmp_path / "bad.yaml"
    proto.write_text(LONGER.format(rig=SIM_RIG, policy="default: abort")
                     .replace("duration: 30 s", "duration: -30 s"))
    out = tmp_path / "runs"
    proc = _rig("run", str(proto), "--sim", "--out", str(out))
    text = proc.communicate(timeout=60)[0]
    assert proc.returncode == 2
    assert f"{proto}:6" in text and "-30 s" in text
    assert not out.exists()
