"""Validating a submitted protocol where a runaway parse cannot stall the daemon.

The daemon's threads share one interpreter: a parse that spins inside one C call (a
unit expression such as ``9**9**9 um/s``) holds the GIL, so status stops answering, the
running job's engine thread stops and SIGTERM is never handled; one that expands an
enormous plan takes the daemon's memory. So the daemon never parses a submitted protocol
itself: a few warm child processes (``python -m rig.daemon.validation``, started with
exec, never a fork of the threaded daemon) do it, one protocol at a time each, with

- a wall-time limit (``--validate-timeout``): past it the child is killed, and the
  protocol refused as invalid (HTTP 422) with a problem naming the limit;
- a memory limit (``--validate-memory``): RLIMIT_AS of the child, the validator's own
  footprint plus this budget, set for each protocol; MemoryError refuses the protocol;
- the same ``file:line key: message`` problems as ``rig validate`` otherwise.

A child also arms its own timer (SIGALRM, whose default action ends the process) a
second past the limit, so it cannot outlive a daemon that died while it spun. A child
that was killed, ran out of memory or grew is replaced by a fresh one.
"""

from __future__ import annotations

import contextlib
import json
import os
import select
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rig.errors import RigError

DEFAULT_TIME_LIMIT_S = 5.0
DEFAULT_MEMORY_MIB = 512
CHILDREN = 2  # protocols validated at once; more wait for a free child
WAIT_FOR_CHILD_S = 4.0  # the wait plus the time limit stays under the client's 10 s
STARTUP_S = 60.0  # importing the protocol code on a loaded machine
MIB = 1 << 20
_ROOT = Path(__file__).resolve().parents[2]


class ValidatorUnavailable(RigError):
    """No validator process could take the protocol: all busy past the wait, or one
    could not start, or the daemon is stopping (HTTP 503: try again)."""


@dataclass(frozen=True)
class Checked:
    """What the queue keeps of a valid protocol (the plan itself stays in the child)."""

    path: Path
    name: str
    sha256: str
    units_total: int
    estimated_s: float


def read_checked(path: Path, sha256: str) -> str:
    """The protocol's text if it is still the text that was validated (same sha256 as
    the plan's), else ConfigError: parse only text that passed the bounded validation."""
    import hashlib

    from rig.errors import ConfigError

    text = Path(path).read_text(encoding="utf-8")
    if hashlib.sha256(text.encode("utf-8")).hexdigest() != sha256:
        raise ConfigError(f"{path} changed since it was submitted; submit it again")
    return text


class _Child:
    """One validator process, ready for requests (JSON lines on its stdin / stdout)."""

    def __init__(self, argv: list[str], env: dict[str, str]) -> None:
        self.proc = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     env=env, close_fds=True, start_new_session=True)
        self._buf = b""
        self.served = 0
        try:
            hello = self._line(time.monotonic() + STARTUP_S)
        except _Gone as exc:
            self.kill()
            raise ValidatorUnavailable(f"the protocol validator could not start: {exc}"
                                       ) from None
        if hello is None or not hello.get("ready"):
            self.kill()
            why = "no answer" if hello is None else hello.get("error", hello)
            raise ValidatorUnavailable(f"the protocol validator could not start: {why}")

    def ask(self, request: dict[str, Any], deadline: float) -> dict[str, Any] | None:
        """The child's answer, or None when the deadline passed first."""
        assert self.proc.stdin is not None
        try:
            self.proc.stdin.write(json.dumps(request).encode() + b"\n")
            self.proc.stdin.flush()
        except OSError as exc:
            raise _Gone(self._death(f"its pipe broke: {exc}")) from None
        self.served += 1
        return self._line(deadline)

    def _line(self, deadline: float) -> dict[str, Any] | None:
        assert self.proc.stdout is not None
        fd = self.proc.stdout.fileno()
        while b"\n" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            ready, _, _ = select.select([fd], [], [], left)
            if not ready:
                continue
            chunk = os.read(fd, 1 << 16)
            if not chunk:
                raise _Gone(self._death("it ended"))
            self._buf += chunk
        line, _, self._buf = self._buf.partition(b"\n")
        return json.loads(line)

    def _death(self, what: str) -> str:
        try:
            code = self.proc.wait(5)
        except subprocess.TimeoutExpired:
            return what
        if code < 0:
            with contextlib.suppress(ValueError):
                return f"{what}, killed by {signal.Signals(-code).name}"
        return f"{what} with exit code {code}"

    def kill(self) -> None:
        with contextlib.suppress(OSError):
            self.proc.kill()
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.proc.wait(10)
        for f in (self.proc.stdin, self.proc.stdout):
            with contextlib.suppress(OSError):
                if f is not None:
                    f.close()


class _Gone(Exception):
    """The child ended (crashed, killed) while we waited for it."""


class Validator:
    """A pool of at most `CHILDREN` validator processes (see the module's doc)."""

    def __init__(self, rig_config: Path | None = None, *,
                 time_limit_s: float = DEFAULT_TIME_LIMIT_S,
                 memory_mib: int = DEFAULT_MEMORY_MIB, children: int = CHILDREN,
                 wait_s: float = WAIT_FOR_CHILD_S) -> None:
        if time_limit_s <= 0 or memory_mib <= 0 or children < 1:
            raise ValueError("the validator needs a positive time limit, memory budget "
                             "and number of children")
        self.rig_config = None if rig_config is None else Path(rig_config)
        self.time_limit_s, self.memory_mib = float(time_limit_s), int(memory_mib)
        self.children, self.wait_s = children, wait_s
        self._idle: list[_Child] = []
        self._busy: set[_Child] = set()
        self._alive = 0  # children running or starting
        self._cond = threading.Condition()
        self._closed = False

    @classmethod
    def for_rig(cls, rig: Any, **limits: Any) -> Validator:
        """A validator that checks protocols against ``rig.validation`` (a RigHandle's)."""
        return cls(getattr(getattr(rig, "validation", None), "path", None), **limits)

    # ---- use -----------------------------------------------------------------------
    def validate(self, path: Path, seed: int | None = None) -> Checked:
        """`Checked`, or ProtocolError with the file:line problems (also for a protocol
        whose validation ran past the time or memory limit); ValidatorUnavailable."""
        from rig.protocol import ProtocolError

        child = self._take()
        healthy = False
        try:
            deadline = time.monotonic() + self.time_limit_s
            try:
                answer = child.ask({"path": str(path), "seed": seed}, deadline)
            except _Gone as exc:
                if self._closed:  # killed by close(): not the protocol's fault
                    raise ValidatorUnavailable("the daemon is stopping") from None
                raise ProtocolError([f"{path}: refused: the protocol validator died while "
                                     f"reading it ({exc}); a memory limit too small "
                                     f"(rig daemon --validate-memory, now {self.memory_mib}"
                                     " MiB) or a bug in sonorig"]) from None
            if answer is None:
                raise ProtocolError([f"{path}: refused: validating it took more than "
                                     f"{self.time_limit_s:g} s (rig daemon "
                                     "--validate-timeout); look for a sweep, repeat count or "
                                     "frequency list that expands to a huge plan, or a value "
                                     "written as an expression (9**9**9 um/s)"])
            healthy = not answer.get("retire")
            return self._result(path, answer)
        finally:
            self._give(child, healthy)

    def _result(self, path: Path, answer: dict[str, Any]) -> Checked:
        from rig.protocol import ProtocolError

        if answer.get("ok"):
            return Checked(path, str(answer["name"]), str(answer["sha256"]),
                           int(answer["units_total"]), float(answer["estimated_s"]))
        if answer.get("memory"):
            raise ProtocolError([f"{path}: refused: validating it needed more than "
                                 f"{self.memory_mib} MiB (rig daemon --validate-memory); "
                                 "look for a sweep, repeat count or frequency list that "
                                 "expands to a huge plan"])
        if "problems" in answer:
            raise ProtocolError([str(p) for p in answer["problems"]])
        raise RigError(f"{path}: the validator failed on it: {answer.get('error')} (a bug in "
                       "sonorig: please report it with the protocol)")

    def warm(self) -> None:
        """Start a child in the background, so that the first submit finds one ready."""
        threading.Thread(target=self._spare, name="rig-validator-start", daemon=True).start()

    def close(self) -> None:
        """Kill every child; later requests get ValidatorUnavailable (the daemon stops)."""
        with self._cond:
            self._closed = True
            doomed = self._idle + list(self._busy)
            self._idle = []
            self._cond.notify_all()
        for child in doomed:
            child.kill()

    # ---- the pool ------------------------------------------------------------------
    def _take(self) -> _Child:
        end = time.monotonic() + self.wait_s
        with self._cond:
            while True:
                if self._closed:
                    raise ValidatorUnavailable("the daemon is stopping")
                if self._idle:
                    child = self._idle.pop()
                    self._busy.add(child)
                    return child
                if self._alive < self.children:
                    self._alive += 1
                    break
                left = end - time.monotonic()
                if left <= 0:
                    raise ValidatorUnavailable(
                        f"the daemon is busy validating {self.children} other protocols; "
                        "try again in a few seconds")
                self._cond.wait(left)
        child = self._start()
        with self._cond:
            self._busy.add(child)
        return child

    def _start(self) -> _Child:
        """A new child; the caller has counted it in ``_alive``."""
        try:
            return _Child(self._argv(), self._env())
        except BaseException:
            with self._cond:
                self._alive -= 1
                self._cond.notify()
            raise

    def _give(self, child: _Child, healthy: bool) -> None:
        with self._cond:
            self._busy.discard(child)
            keep = healthy and not self._closed and child.proc.poll() is None
            if keep:
                self._idle.append(child)
            else:
                self._alive -= 1
            self._cond.notify()
        if not keep:
            child.kill()
            self.warm()  # a spare for the next submit, off this request's time

    def _spare(self) -> None:
        with self._cond:
            if self._closed or self._idle or self._alive >= self.children:
                return
            self._alive += 1
        try:
            child = self._start()
        except ValidatorUnavailable as exc:
            import logging

            logging.getLogger("rig.daemon").error("%s", exc)
            return
        self._give(child, True)

    def _argv(self) -> list[str]:
        argv = [sys.executable, "-m", "rig.daemon.validation",
                "--time-limit", repr(self.time_limit_s), "--memory-mib", str(self.memory_mib)]
        if self.rig_config is not None:
            argv += ["--rig", str(self.rig_config)]
        return argv

    def _env(self) -> dict[str, str]:
        env = dict(os.environ)
        # the same rig package as the daemon's, whatever the working directory
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(_ROOT), env.get("PYTHONPATH"))
                                            if p)
        for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            env[name] = "1"  # numpy's thread pools would count against RLIMIT_AS
        return env


# ---- the child process ---------------------------------------------------------------
def _vm_bytes() -> int | None:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _answer(request: dict[str, Any], rig: Any) -> dict[str, Any]:
    from rig.protocol import ProtocolError, load_protocol

    try:
        plan = load_protocol(Path(request["path"]), seed=request.get("seed"), rig=rig)
    except ProtocolError as exc:
        return {"ok": False, "problems": list(exc.problems)}
    except RigError as exc:
        return {"ok": False, "problems": [str(exc)]}
    except MemoryError:
        return {"ok": False, "memory": True, "retire": True}
    except Exception as exc:  # a bug in the parser: said, and this child is replaced
        return {"ok": False, "error": f"{type(exc).__name__}: {exc}", "retire": True}
    return {"ok": True, "name": plan.name, "sha256": plan.sha256,
            "units_total": len(plan.units), "estimated_s": plan.estimated_s}


def child_main(argv: list[str] | None = None) -> int:
    """The validator process: one JSON request a line on stdin, one answer a line."""
    import argparse
    import resource

    p = argparse.ArgumentParser(prog="python -m rig.daemon.validation")
    p.add_argument("--rig", type=Path, default=None)
    p.add_argument("--time-limit", type=float, required=True)
    p.add_argument("--memory-mib", type=int, required=True)
    args = p.parse_args(argv)
    out = os.fdopen(os.dup(1), "w", encoding="utf-8")
    os.dup2(2, 1)  # a stray print of the parser must not garble the answers
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the daemon decides when we stop
    with contextlib.suppress(ValueError, OSError):
        resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    try:
        rig = None
        if args.rig is not None:
            from rig.protocol.rigload import load_rig_for_validation

            rig = load_rig_for_validation(args.rig)[0]
        from rig.protocol import load_protocol  # noqa: F401  (loaded before the first ask)
    except Exception as exc:
        out.write(json.dumps({"ready": False, "error": f"{type(exc).__name__}: {exc}"}) + "\n")
        out.flush()
        return 1
    out.write(json.dumps({"ready": True}) + "\n")
    out.flush()
    _, hard = resource.getrlimit(resource.RLIMIT_AS)
    base = _vm_bytes()
    budget = args.memory_mib * MIB
    for line in sys.stdin:
        request = json.loads(line)
        vm = _vm_bytes()
        if vm is not None:
            resource.setrlimit(resource.RLIMIT_AS, (vm + budget, hard))
        signal.setitimer(signal.ITIMER_REAL, args.time_limit + 1.0)  # if the daemon died
        try:
            answer = _answer(request, rig)
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
            resource.setrlimit(resource.RLIMIT_AS, (hard, hard))
        grown = _vm_bytes()
        if base is not None and grown is not None and grown - base > budget // 2:
            answer["retire"] = True  # freed memory is seldom returned: start afresh
        out.write(json.dumps(answer) + "\n")
        out.flush()
        if answer.get("retire"):
            return 0
    return 0


if __name__ == "__main__":
    raise SystemExit(child_main())
