"""The daemon process: ``python -m rig.daemon [--rig RIG.yaml | --sim] [--state-dir DIR]``.

Runs in the foreground and logs to stdout (for systemd's journal). SIGTERM or SIGINT
stops the running job at once in the rig's safe state; the next start resumes it (or
leaves it waiting) as its protocol's resume policy says.
"""

from __future__ import annotations

import argparse
import contextlib
import fcntl
import json
import logging
import os
import signal
import stat
import sys
import threading
import time
from pathlib import Path
from typing import Any

from rig.daemon import DEFAULT_PORT
from rig.daemon.token import TOKEN_FILE
from rig.daemon.validation import DEFAULT_MEMORY_MIB, DEFAULT_TIME_LIMIT_S
from rig.errors import RigError

log = logging.getLogger("rig.daemon")

INFO_FILE = "daemon.json"
LOCK_FILE = "daemon.lock"
DB_FILE = "daemon.sqlite"
REQUEST_TIMEOUT_S = 10.0  # request line + headers + body; an idle connection's life
#: the state dir's own files, tightened to 0600 at start (the queue, the log and the
#: token are nobody else's business)
PRIVATE_FILES = (TOKEN_FILE, DB_FILE, DB_FILE + "-wal", DB_FILE + "-shm", INFO_FILE,
                 LOCK_FILE)


def default_state_dir() -> Path:
    env = os.environ.get("SONORIG_STATE_DIR")
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(base) / "sonorig"


def add_arguments(p: argparse.ArgumentParser) -> None:
    src = p.add_mutually_exclusive_group()
    src.add_argument("--rig", type=Path, help="rig config YAML of the real rig")
    src.add_argument("--sim", action="store_true",
                     help="run the simulated rig in this process for the daemon's lifetime")
    p.add_argument("--state-dir", type=Path, default=None,
                   help="queue, history, token (default $SONORIG_STATE_DIR or "
                        "~/.local/state/sonorig)")
    p.add_argument("--runs-dir", type=Path, default=None,
                   help="where run files go (default STATE_DIR/runs)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1; anything else is "
                        "reachable from the network: the daemon warns)")
    p.add_argument("--port", type=int, default=DEFAULT_PORT,
                   help=f"TCP port (default {DEFAULT_PORT}; 0 picks a free one)")
    p.add_argument("--socket", type=Path, default=None,
                   help="also serve the API on this Unix socket (mode 0600)")
    p.add_argument("--no-tcp", action="store_true",
                   help="serve on the Unix socket only (needs --socket)")
    p.add_argument("--on-failure", choices=("stop", "continue"), default="stop",
                   help="a faulted job stops the queue (default) or the next job starts")
    p.add_argument("--sim-seed", type=int, default=0, help="noise seed of the simulated rig")
    p.add_argument("--validate-timeout", type=_positive, default=DEFAULT_TIME_LIMIT_S,
                   metavar="S", help="wall time a submitted protocol's validation may take "
                   f"before it is refused (default {DEFAULT_TIME_LIMIT_S:g} s)")
    p.add_argument("--validate-memory", type=_positive_int, default=DEFAULT_MEMORY_MIB,
                   metavar="MIB", help="memory one validation may use, on top of the "
                   f"validator's own (default {DEFAULT_MEMORY_MIB} MiB)")
    p.add_argument("--request-timeout", type=_positive, default=REQUEST_TIMEOUT_S,
                   metavar="S", help="a client's request (line, headers, body) must arrive "
                   "within this time, and an idle connection is closed after it (default "
                   f"{REQUEST_TIMEOUT_S:g} s)")
    p.add_argument("--notify", action="append", default=[], metavar="URL",
                   help="send a message there when a job faults, stays suspended, waits "
                        "for the operator, cannot confirm the safe state, or ends: an "
                        "Apprise URL (mailtos://, ntfy://, matrixs://, slack://, json:// ...), "
                        "env:NAME or file:PATH; repeatable, added to the rig config's "
                        "notify: section")
    p.add_argument("--log-level", default="INFO")


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, not {text!r}")
    return value


def _positive_int(text: str) -> int:
    if not text.isdigit() or int(text) == 0:
        raise argparse.ArgumentTypeError(f"expected a positive whole number, not {text!r}")
    return int(text)


class _Lock:
    """One daemon per state dir (an flock held for the process's life)."""

    def __init__(self, path: Path) -> None:
        self.fh = os.fdopen(os.open(path, os.O_RDWR | os.O_CREAT | os.O_APPEND, 0o600), "a+")
        try:
            fcntl.flock(self.fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self.fh.seek(0)
            other = self.fh.read().strip() or "?"
            self.fh.close()
            raise RigError(f"a daemon already runs on {path.parent} (pid {other})") from None
        self.fh.seek(0)
        self.fh.truncate()
        self.fh.write(str(os.getpid()))
        self.fh.flush()


def _write_info(path: Path, info: dict[str, Any]) -> None:
    tmp = path.with_suffix(".tmp")
    with contextlib.suppress(FileNotFoundError):
        tmp.unlink()  # left by a killed daemon, perhaps with another mode
    with os.fdopen(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600), "w",
                   encoding="utf-8") as fh:
        fh.write(json.dumps(info, indent=1))
    os.replace(tmp, path)


def tighten_state_dir(state_dir: Path) -> list[str]:
    """Make the state dir 0700 and its files (`PRIVATE_FILES`) 0600, logging a warning
    for each one changed; what was changed, in words. RigError when one cannot be."""
    changed: list[str] = []
    targets = [(state_dir, 0o700)] + [(state_dir / n, 0o600) for n in PRIVATE_FILES]
    for path, mode in targets:
        try:
            st = os.lstat(path)
        except FileNotFoundError:
            continue
        if stat.S_ISLNK(st.st_mode):
            raise RigError(f"{path} is a symbolic link: the daemon's state must be its own "
                           "files; remove the link")
        old = stat.S_IMODE(st.st_mode)
        if (old & ~mode & 0o777) == 0:
            continue
        try:
            os.chmod(path, old & mode)
        except OSError as exc:
            raise RigError(f"{path} is mode {old:04o} and cannot be made private "
                           f"({exc.strerror or exc}): give it to the daemon's user or "
                           "choose another --state-dir") from None
        what = f"{path} was mode {old:04o} (readable by others): set to {old & mode:04o}"
        log.warning("%s", what)
        changed.append(what)
    return changed


def serve(args: argparse.Namespace) -> int:
    logging.basicConfig(level=args.log_level.upper(), stream=sys.stdout,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    if not args.sim and args.rig is None:
        print("rig daemon: give --rig RIG.yaml (the real rig) or --sim", file=sys.stderr)
        return 2
    if args.no_tcp and args.socket is None:
        print("rig daemon: --no-tcp needs --socket PATH", file=sys.stderr)
        return 2
    state_dir = (args.state_dir or default_state_dir()).expanduser().resolve()
    state_dir.mkdir(parents=True, exist_ok=True, mode=0o700)
    try:
        tighten_state_dir(state_dir)
        lock = _Lock(state_dir / LOCK_FILE)
    except RigError as exc:
        print(f"rig daemon: {exc}", file=sys.stderr)
        return 2
    try:
        return _serve(args, state_dir)
    except RigError as exc:
        print(f"rig daemon: {exc}", file=sys.stderr)
        return 2
    finally:
        lock.fh.close()


def _serve(args: argparse.Namespace, state_dir: Path) -> int:
    from rig.daemon import token as tokens
    from rig.daemon.api import DaemonServer, UnixDaemonServer, is_loopback
    from rig.daemon.rigs import RigHandle
    from rig.daemon.state import StateDB
    from rig.daemon.stream import Broadcaster
    from rig.daemon.validation import Validator
    from rig.daemon.worker import Worker

    token = tokens.load_or_create(state_dir)
    # created 0600 before SQLite opens it: its -wal and -shm files take the same mode
    os.close(os.open(state_dir / DB_FILE, os.O_RDWR | os.O_CREAT, 0o600))
    db = StateDB(state_dir / DB_FILE)
    runs_dir = (args.runs_dir or state_dir / "runs").resolve()
    stop = threading.Event()
    why: list[str] = []

    def on_signal(signum: int, frame: Any) -> None:
        why.append(signal.Signals(signum).name)
        stop.set()

    for s in (signal.SIGTERM, signal.SIGINT):
        signal.signal(s, on_signal)
    # A file-size limit is a DiskFull of the write (the run made safe), not a kill.
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    bus = Broadcaster()
    with RigHandle(sim=args.sim, rig_path=args.rig, sim_seed=args.sim_seed) as rig:
        validator = Validator.for_rig(rig, time_limit_s=args.validate_timeout,
                                      memory_mib=args.validate_memory)
        notifier = _notifier(rig, getattr(args, "notify", None) or [])
        worker = Worker(db, rig, bus, runs_dir, on_failure=args.on_failure,
                        validator=validator, notifier=notifier)
        validator.warm()
        notes = worker.recover()  # safe state, decisions about interrupted runs: first
        if notifier is not None:
            notifier.restarted(notes)
        if not args.no_tcp and not is_loopback(args.host):
            log.warning("listening on %s: the API and dashboard are reachable from the "
                        "network (reads need the token from non-loopback clients)", args.host)
        info: dict[str, Any] = {"pid": os.getpid(), "started": time.time(),
                                "state_dir": str(state_dir), "runs_dir": str(runs_dir),
                                "rig": rig.description, "sim": bool(args.sim)}
        servers: list[Any] = []
        if not args.no_tcp:
            tcp = DaemonServer((args.host, args.port), worker, bus, token, info,
                               request_timeout=args.request_timeout)
            host, port = tcp.server_address[:2]
            url_host = f"[{host}]" if ":" in str(host) else host
            info.update(host=args.host, port=port, url=f"http://{url_host}:{port}")
            servers.append(tcp)
        if args.socket is not None:
            sock = args.socket.expanduser().resolve()
            servers.append(UnixDaemonServer(sock, worker, bus, token, info,
                                            request_timeout=args.request_timeout))
            info["socket"] = str(sock)
        worker.start()
        for server in servers:
            threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.2},
                             name="rig-http", daemon=True).start()
        where = " and ".join(x for x in (info.get("url"), info.get("socket")) if x)
        log.info("daemon on %s (%s), state in %s", where, rig.description, state_dir)
        print(f"listening on {where}", flush=True)
        # Last: a client (or a test) that finds this file finds the daemon serving and
        # its log line written.
        _write_info(state_dir / INFO_FILE, info)
        try:
            while not stop.wait(1.0):
                if not worker.alive:
                    log.error("the worker thread ended; stopping")
                    break
        finally:
            reason = f"daemon stopping ({why[0] if why else 'worker ended'})"
            log.info("%s: the running job stops in the safe state", reason)
            worker.stop(reason)
            validator.close()
            for server in servers:
                server.stopping.set()
                server.shutdown()
                server.server_close()
            with contextlib.suppress(FileNotFoundError):
                (state_dir / INFO_FILE).unlink()
            if "socket" in info:
                with contextlib.suppress(FileNotFoundError):
                    Path(info["socket"]).unlink()
            db.log("stop", reason)
            db.close()
            if notifier is not None:
                notifier.close()
    log.info("stopped")
    return 0


def _notifier(rig: Any, urls: list[str]) -> Any:
    """The daemon's `rig.notify.Notifier`: its rig config's ``notify:`` section and the
    ``--notify`` URLs; None when there is none. Its problems are logged, never fatal."""
    from rig.notify import from_options

    notifier = from_options(getattr(rig.config, "notify", None), urls, daemon=True)
    if not notifier:
        return None
    log.info("notifications to %s", ", ".join(notifier.labels))
    return notifier


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m rig.daemon", description=__doc__.splitlines()[0])
    add_arguments(p)
    return serve(p.parse_args(argv))
