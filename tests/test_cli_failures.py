"""Every `rig` verb through the failures of its environment: a missing file, an
instrument that does not answer, a read-only or full disk, a permission refused, no
daemon, another writer. Each answers `rig <verb>: <what> <where> <what to do>` with its
documented exit code (README, "Exit codes"), never a traceback.

A read-only and a full disk are real ones: a tmpfs in a user and mount namespace of our
own (``unshare -rm``). A refused permission is real too: as root the command runs
without the capability to override file permissions (``setpriv``).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from enginekit import FAST, SIM_RIG, run

from rig.errors import EXIT_ENVIRONMENT, EXIT_INVALID

RIG = [sys.executable, "-m", "rig.cli"]


def _ok(cmd: list[str]) -> bool:
    try:
        return subprocess.run(cmd, capture_output=True, timeout=20).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


HAVE_NS = _ok(["unshare", "-rm", "true"])
NO_DAC = (["setpriv", "--bounding-set=-dac_override,-dac_read_search"]
          if os.geteuid() == 0 else [])
HAVE_NO_DAC = os.geteuid() != 0 or _ok([*NO_DAC, "true"])


def rig(*args: str, prefix: list[str] | None = None, cwd: Path | None = None,
        env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*(prefix or []), *RIG, *args], capture_output=True, text=True,
                          timeout=120, cwd=cwd, env={**os.environ, **(env or {})})


def in_tmpfs(mount: Path, args: list[str], *, size: str = "4m", ro: bool = False
             ) -> subprocess.CompletedProcess[str]:
    """`rig ARGS` with a fresh tmpfs of ``size`` on ``mount`` (read-only if asked)."""
    mount.mkdir(parents=True, exist_ok=True)
    opts = f"size={size}" + (",ro" if ro else "")
    script = (f'mount -t tmpfs -o {opts} tmpfs "$1" && shift && exec "$@"')
    return subprocess.run(["unshare", "-rm", "sh", "-c", script, "sh", str(mount), *RIG,
                           *args], capture_output=True, text=True, timeout=120)


def says(proc: subprocess.CompletedProcess[str], verb: str, *fragments: str) -> None:
    err = proc.stderr + proc.stdout
    assert "Traceback" not in err, err
    assert f"rig {verb}:" in proc.stderr or "rig: " in proc.stderr, err
    for f in fragments:
        assert f.lower() in err.lower(), (f, err)


@pytest.fixture(scope="module")
def lab(tmp_path_factory) -> dict[str, Path]:
    """A protocol, a run that was interrupted, and a rig config whose instruments do not
    answer (closed ports)."""
    root = tmp_path_factory.mktemp("lab")
    proto = root / "p.yaml"
    proto.write_text(FAST.format(rig=SIM_RIG, policy="default: abort"))

    def stop(sim, engine, kind, message, data):
        if kind == "unit_start" and message.startswith("u0003"):
            engine.request_abort("SIGTERM received")

    cut = run(proto, on_event=stop, out=root / "runs")
    closed = root / "closed.json"
    closed.write_text(json.dumps({
        "fgen": "TCPIP::127.0.0.1::9::SOCKET", "stage": "socket://127.0.0.1:9",
        "daq": "127.0.0.1:9", "daq_channels": {
            "force": "cDAQ1Mod1/ai0", "lid": "cDAQ1Mod2/ai0",
            "accelerometer": "cDAQ1Mod3/ai0"}}))
    rig_cfg = root / "closed.yaml"
    rig_cfg.write_text(SIM_RIG.read_text().replace("endpoints: sim-endpoints.json",
                                                   "endpoints: closed.json"))
    dead = root / "dead.yaml"
    dead.write_text(proto.read_text().replace(f"rig: {SIM_RIG}", f"rig: {rig_cfg}"))
    return {"root": root, "protocol": proto, "run": cut.paths.run_file, "dead": dead}


# ---- a missing file: exit 2 --------------------------------------------------------
@pytest.mark.parametrize("args", [
    ["validate", "nothere.yaml"], ["run", "nothere.yaml", "--sim"],
    ["resume", "nothere.h5"], ["report", "nothere.h5"],
    ["daemon", "--rig", "nothere.yaml", "--state-dir", "STATE"],
    ["sim", "serve", "--config", "nothere.yaml"],
    ["run", "PROTOCOL", "--sim", "--sim-config", "nothere.yaml"],
])
def test_a_missing_file(args, lab, tmp_path):
    args = [str(tmp_path / "state") if a == "STATE" else str(lab["protocol"])
            if a == "PROTOCOL" else a for a in args]
    proc = rig(*args, cwd=tmp_path)
    assert proc.returncode == EXIT_INVALID, proc.stderr + proc.stdout
    assert "nothere" in proc.stderr + proc.stdout and "Traceback" not in proc.stderr


# ---- instruments that do not answer: exit 3 ----------------------------------------
def test_run_on_instruments_that_do_not_answer(lab, tmp_path):
    proc = rig("run", str(lab["dead"]), "--out", str(tmp_path / "runs"))
    assert proc.returncode == EXIT_ENVIRONMENT, proc.stderr
    says(proc, "run", "127.0.0.1:9", "Check that")


# ---- no daemon: exit 3 -------------------------------------------------------------
@pytest.mark.parametrize("args", [
    ["status"], ["queue"], ["pause"], ["abort"], ["cancel", "1"], ["confirm"], ["clear"],
    ["logs"], ["continue"], ["submit", "PROTOCOL"]])
def test_no_daemon(args, lab, tmp_path):
    args = [str(lab["protocol"]) if a == "PROTOCOL" else a for a in args]
    proc = rig(*args, "--state-dir", str(tmp_path / "nostate"))
    assert proc.returncode == EXIT_ENVIRONMENT, proc.stderr
    says(proc, args[0], "no daemon", "rig daemon")


# ---- another writer: exit 3 --------------------------------------------------------
def test_resume_while_another_process_writes_the_run(lab, tmp_path):
    from rig.storage import RunLock

    run_file = tmp_path / lab["run"].name
    shutil.copytree(lab["run"].parent, tmp_path, dirs_exist_ok=True)
    with RunLock.acquire(run_file):
        proc = rig("resume", str(run_file))
    assert proc.returncode == EXIT_ENVIRONMENT, proc.stderr
    says(proc, "resume", "pid", str(os.getpid()))


# ---- a damaged journal: exit 2 -----------------------------------------------------
def test_resume_of_a_damaged_journal(lab, tmp_path):
    shutil.copytree(lab["run"].parent, tmp_path, dirs_exist_ok=True)
    run_file = tmp_path / lab["run"].name
    journal = run_file.with_name(run_file.stem + ".journal.jsonl")
    lines = journal.read_text().splitlines()
    lines[1] = lines[1][:20] + "#garbled#"
    journal.write_text("\n".join(lines) + "\n")
    proc = rig("resume", str(run_file))
    assert proc.returncode == EXIT_INVALID, proc.stderr
    says(proc, "resume", f"{journal.name}:2")


# ---- read-only and full disks, refused permissions: exit 3 -------------------------
needs_ns = pytest.mark.skipif(not HAVE_NS, reason="unprivileged user and mount namespaces "
                              "(unshare -rm) are not available on this machine")


@needs_ns
@pytest.mark.parametrize("verb", ["run", "report", "demo"])
def test_a_read_only_disk(verb, lab, tmp_path):
    mount = tmp_path / "ro"
    args = {"run": ["run", str(lab["protocol"]), "--sim", "--out", str(mount / "runs")],
            "report": ["report", str(lab["run"]), "--out", str(mount / "report")],
            "demo": ["demo", "--out", str(mount / "out")]}[verb]
    proc = in_tmpfs(mount, args, ro=True)
    assert proc.returncode == EXIT_ENVIRONMENT, proc.stderr + proc.stdout
    says(proc, verb, str(mount), "read-only")


@needs_ns
def test_a_disk_too_full_for_the_plan_refuses_before_anything_moves(lab, tmp_path):
    mount = tmp_path / "small"
    proc = in_tmpfs(mount, ["run", str(lab["protocol"]), "--sim", "--out",
                            str(mount / "runs")], size="1m")
    assert proc.returncode == EXIT_ENVIRONMENT, proc.stderr + proc.stdout
    says(proc, "run", "not started", "Free at least")


@pytest.mark.skipif(not HAVE_NO_DAC, reason="cannot drop the capability to override file "
                    "permissions (setpriv) on this machine")
@pytest.mark.parametrize("verb", ["run", "report", "resume"])
def test_a_refused_permission(verb, lab, tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    if verb == "resume":
        shutil.copytree(lab["run"].parent, locked, dirs_exist_ok=True)
        target = locked / lab["run"].name
        args = ["resume", str(target)]
    elif verb == "run":
        args = ["run", str(lab["protocol"]), "--sim", "--out", str(locked / "runs")]
    else:
        args = ["report", str(lab["run"]), "--out", str(locked / "report")]
    locked.chmod(0o555)
    try:
        proc = rig(*args, prefix=NO_DAC)
    finally:
        locked.chmod(0o755)
    assert proc.returncode == EXIT_ENVIRONMENT, proc.stderr + proc.stdout
    says(proc, verb, str(locked))
