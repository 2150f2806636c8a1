"""``python -m simulators.simrig``: endpoints on stdout and in the ports file; SIGTERM stops it."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import serial

from simulators.simrig.serve import main

ROOT = Path(__file__).resolve().parents[1]


def _wait_for(path: Path, proc: subprocess.Popen, timeout: float = 20.0) -> dict:
    """Bounded poll of the filesystem for the ports file (the server writes it atomically)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists():
            return json.loads(path.read_text())
        if proc.poll() is not None:
            raise AssertionError(f"serve exited early: {proc.communicate()}")
        os.sched_yield()
    raise AssertionError(f"no ports file after {timeout} s")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_serve_writes_the_ports_file_and_stops_cleanly_on_a_signal(tmp_path: Path,
                                                                   sig: int) -> None:
    ports = tmp_path / "ports.json"
    config = tmp_path / "sim.yaml"
    config.write_text("force:\n  preload_n: 2.0\n")
    proc = subprocess.Popen(
        [sys.executable, "-m", "simulators.simrig", "--config", str(config),
         "--ports-file", str(ports)],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        endpoints = _wait_for(ports, proc)
        assert set(endpoints) == {"fgen", "stage", "stage_pty", "daq", "daq_channels"}
        port = serial.serial_for_url(endpoints["stage"], timeout=1.0)
        port.write(b"/1 1\n")
        assert port.readline().startswith(b"@01 1 OK IDLE")
        port.close()
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert json.loads(out.splitlines()[0]) == endpoints
    assert not ports.exists()  # a stale ports file would point clients at nothing


def test_serve_refuses_a_bad_config_with_exit_2(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "sim.yaml"
    bad.write_text("drive:\n  channel: 7\n")
    assert main(["--config", str(bad)]) == 2
    assert "drive.channel" in capsys.readouterr().err
