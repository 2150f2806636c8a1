"""Finding the daemon and talking to it: its state dir holds ``daemon.json`` (address)
and ``token``."""

from __future__ import annotations

import http.client
import json
import socket
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from rig.daemon import DEFAULT_PORT
from rig.daemon import token as tokens
from rig.daemon.service import INFO_FILE, default_state_dir
from rig.errors import RigError


class NoDaemon(RigError):
    """No daemon runs on that state dir, or it does not answer."""


class NoToken(RigError):
    """The token file is missing or not readable by this user."""


class ApiRefused(RigError):
    """The daemon answered with a 4xx/5xx: ``status``, ``data`` (its JSON)."""

    def __init__(self, status: int, data: dict[str, Any]) -> None:
        super().__init__(str(data.get("error", f"HTTP {status}")))
        self.status, self.data = status, data


class _UnixConnection(http.client.HTTPConnection):
    """HTTP over a Unix socket (the daemon's ``--socket``)."""

    def __init__(self, path: str, timeout: float) -> None:
        super().__init__("localhost", timeout=timeout)
        self.unix_path = path

    def connect(self) -> None:
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        sock.settimeout(self.timeout)
        try:
            sock.connect(self.unix_path)
        except OSError:
            sock.close()
            raise
        self.sock = sock


class Client:
    """``url`` (http://host:port) or ``unix`` (a socket path, used when url is None)."""

    def __init__(self, url: str | None, token: str | None, state_dir: Path | None = None,
                 timeout: float = 10.0, unix: str | None = None) -> None:
        self.url, self.token, self.state_dir, self.timeout = url, token, state_dir, timeout
        self.unix = unix
        parts = urlsplit(url or "")
        self.host, self.port = parts.hostname or "127.0.0.1", parts.port or 80
        self.where = url or f"unix:{unix}"

    @classmethod
    def find(cls, state_dir: Path | None = None) -> Client:
        sd = (state_dir or default_state_dir()).expanduser()
        info_path = sd / INFO_FILE
        try:
            info = json.loads(info_path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            elsewhere = daemon_answering_elsewhere(sd)
            hint = (f"; but a daemon answers at 127.0.0.1:{DEFAULT_PORT} with its state dir "
                    f"{elsewhere}: use --state-dir {elsewhere} (or set SONORIG_STATE_DIR)"
                    if elsewhere else "; start one with `rig daemon --sim` or `rig daemon "
                    "--rig RIG.yaml`")
            raise NoDaemon(f"no daemon is running on {sd} (no {INFO_FILE}){hint}") from None
        except ValueError as exc:
            raise NoDaemon(f"{info_path} is unreadable ({exc}): is a daemon starting?") from None
        return cls(info.get("url"), tokens.read(sd), sd, unix=info.get("socket"))

    def request(self, method: str, path: str, body: dict[str, Any] | None = None, *,
                auth: bool = False) -> dict[str, Any]:
        conn = (http.client.HTTPConnection(self.host, self.port, timeout=self.timeout)
                if self.url or not self.unix else _UnixConnection(self.unix, self.timeout))
        headers = {"Accept": "application/json"}
        data = None
        if body is not None:
            data = json.dumps(body).encode()
            headers["Content-Type"] = "application/json"
        if auth:
            if self.token is None:
                raise NoToken(f"no token readable in {self.state_dir}: control requests "
                              "must run as the daemon's user")
            headers["Authorization"] = f"Bearer {self.token}"
        try:
            conn.request(method, path, body=data, headers=headers)
            resp = conn.getresponse()
            raw = resp.read()
        except (ConnectionRefusedError, FileNotFoundError) as exc:
            raise NoDaemon(f"no daemon answers at {self.where} (state dir {self.state_dir}): "
                           f"{exc.strerror or exc}; is it running?") from None
        except OSError as exc:
            raise NoDaemon(f"the daemon at {self.where} did not answer: {exc}") from None
        finally:
            conn.close()
        try:
            out = json.loads(raw) if raw else {}
        except ValueError:
            out = {"error": raw.decode(errors="replace")}
        if resp.status >= 400:
            raise ApiRefused(resp.status, out)
        return out

    def get(self, path: str) -> dict[str, Any]:
        return self.request("GET", path)

    def post(self, path: str, body: dict[str, Any] | None = None) -> dict[str, Any]:
        return self.request("POST", path, body or {}, auth=True)


def daemon_answering_elsewhere(state_dir: Path, port: int = DEFAULT_PORT,
                                timeout: float = 0.5) -> str | None:
    """The state dir of a daemon that answers on the default port when it is not the one
    asked for (a client given the wrong --state-dir), else None. Loopback only, a short
    time-out: it only adds a hint to a message."""
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=timeout)
    try:
        conn.request("GET", "/api/status", headers={"Host": f"127.0.0.1:{port}"})
        answer = json.loads(conn.getresponse().read() or b"{}")
    except (OSError, ValueError, http.client.HTTPException):
        return None
    finally:
        conn.close()
    other = (answer.get("daemon") or {}).get("state_dir") if isinstance(answer, dict) else None
    if not isinstance(other, str) or Path(other) == state_dir:
        return None
    return other
