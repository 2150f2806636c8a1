"""A daemon in a child process, for tests and the benchmark: start it on the simulated
rig, wait for its address, talk to it, stop it (SIGTERM) or kill it (SIGKILL)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from rig.daemon.client import Client
from rig.daemon.service import INFO_FILE

ROOT = Path(__file__).resolve().parents[2]


def _die_with_parent() -> None:
    """In the child: SIGTERM when the test process dies, so no daemon is left behind."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


class DaemonProcess:
    def __init__(self, state_dir: Path, *extra: str, log: Path | None = None) -> None:
        self.state_dir = Path(state_dir)
        self.extra = extra
        self.log_path = log or self.state_dir.parent / f"{self.state_dir.name}-daemon.log"
        self.proc: subprocess.Popen[bytes] | None = None
        self.client: Client | None = None

    def start(self, timeout: float = 60.0) -> DaemonProcess:
        self.state_dir.mkdir(parents=True, exist_ok=True)
        info = self.state_dir / INFO_FILE
        if info.exists():
            info.unlink()  # left by a killed daemon: wait for the new one's
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH"))
                                            if p)
        with open(self.log_path, "ab") as log:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "rig.daemon", "--sim", "--state-dir",
                 str(self.state_dir), "--port", "0", *self.extra],
                stdout=log, stderr=subprocess.STDOUT, env=env, preexec_fn=_die_with_parent)
        end = time.monotonic() + timeout
        while not info.exists():  # bounded poll of a real child process
            if self.proc.poll() is not None:
                raise RuntimeError(f"the daemon exited ({self.proc.returncode}):\n"
                                   + self.log_text())
            if time.monotonic() > end:
                self.proc.kill()  # never leave a half-started daemon behind
                self.proc.wait(10)
                raise RuntimeError("the daemon did not start:\n" + self.log_text())
            time.sleep(0.02)
        self.client = Client.find(self.state_dir)
        return self

    @property
    def info(self) -> dict[str, Any]:
        return json.loads((self.state_dir / INFO_FILE).read_text())

    def log_text(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""

    def kill9(self) -> None:
        assert self.proc is not None
        os.kill(self.proc.pid, signal.SIGKILL)
        self.proc.wait(30)

    def stop(self, timeout: float = 60.0) -> int:
        if self.proc is None or self.proc.poll() is not None:
            return self.proc.returncode if self.proc else 0
        self.proc.send_signal(signal.SIGTERM)
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            return self.proc.wait(10)

    def status(self) -> dict[str, Any]:
        assert self.client is not None
        return self.client.get("/api/status")

    def job(self, job_id: int) -> dict[str, Any]:
        assert self.client is not None
        return self.client.get(f"/api/jobs/{job_id}")

    def wait(self, predicate: Any, timeout: float = 60.0, what: str = "condition") -> Any:
        """Poll the status until ``predicate(status)`` is truthy; its value."""
        end = time.monotonic() + timeout
        last: Any = None
        while time.monotonic() < end:  # bounded poll of a real child process
            assert self.proc is not None
            if self.proc.poll() is not None:
                raise AssertionError(f"the daemon died waiting for {what}:\n{self.log_text()}")
            last = self.status()
            value = predicate(last)
            if value:
                return value
            time.sleep(0.05)
        raise AssertionError(f"timed out waiting for {what}; last status {last}\n"
                             + self.log_text()[-3000:])

    def wait_job(self, job_id: int, statuses: tuple[str, ...], timeout: float = 60.0
                 ) -> dict[str, Any]:
        end = time.monotonic() + timeout
        job: dict[str, Any] = {}
        while time.monotonic() < end:  # bounded poll of a real child process
            job = self.job(job_id)
            if job["status"] in statuses:
                return job
            time.sleep(0.05)
        raise AssertionError(f"job {job_id} not in {statuses} after {timeout} s: {job}\n"
                             + self.log_text()[-3000:])

    def __enter__(self) -> DaemonProcess:
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.stop()
