"""The daemon's HTTP + JSON API and its dashboard, on stdlib `http.server`.

Reads (status, jobs, logs, stream, dashboard) are open to loopback clients; every
request that changes anything needs ``Authorization: Bearer <token>`` (401 without one,
403 with a wrong one), and so does every request from a non-loopback client. Bodies are
JSON objects, answers are JSON; errors are ``{"error": message, ...}`` with a 4xx.

Hardening, in the order a request meets it: the request line, headers and body must all
arrive within ``request_timeout`` of the connection becoming ready for a request (408
otherwise; an idle keep-alive connection is closed), the Host header must name this
daemon (421: a web page reached through DNS rebinding carries its own site's name), a
body must be announced by a Content-Length no larger than `MAX_BODY` (411, 413, before
any of it is read). An answer given before the body was read closes the connection.
"""

from __future__ import annotations

import io
import ipaddress
import json
import logging
import os
import re
import socket
import socketserver
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

from rig import __version__
from rig.daemon import openapi
from rig.daemon import token as tokens
from rig.daemon.controls import Refused, UnknownJob
from rig.daemon.service import REQUEST_TIMEOUT_S
from rig.daemon.stream import Broadcaster
from rig.daemon.validation import ValidatorUnavailable
from rig.daemon.worker import Worker
from rig.errors import RigError

log = logging.getLogger("rig.daemon")

DASHBOARD = Path(__file__).resolve().parent / "dashboard"
STATIC_TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8",
                ".css": "text/css; charset=utf-8", ".svg": "image/svg+xml"}
MAX_BODY = 1 << 20
HEARTBEAT_S = 15.0
WRITE_TIMEOUT_S = 30.0  # a client (a stalled dashboard) that reads nothing for this long
BACKLOG = 128  # connections the kernel holds until accepted (50 simultaneous submits)
LOOPBACK_NAMES = frozenset({"localhost", "127.0.0.1", "::1"})
_CONTENT_LENGTH = re.compile(r"\d{1,18}")


class ApiError(Exception):
    def __init__(self, status: int, message: str, **extra: Any) -> None:
        super().__init__(message)
        self.status, self.message, self.extra = status, message, extra


def is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host.split("%")[0]).is_loopback
    except ValueError:
        return host in ("localhost", "")


def host_name(header: str) -> str | None:
    """The name in a Host header without its port ("[::1]:8473" -> "::1"), lowercased;
    None when it is not a host[:port]."""
    header = header.strip().lower()
    if header.startswith("["):
        name, sep, rest = header[1:].partition("]")
        if not sep or (rest and not (rest[0] == ":" and rest[1:].isdigit())):
            return None
        return name
    name, _, port = header.partition(":")
    if not name or (port and not port.isdigit()) or header.count(":") > 1:
        return None
    return name


def host_allowed(name: str, names: frozenset[str], local_ip: str | None) -> bool:
    """A Host that only a client of this daemon sends: a loopback name, the configured
    --host, or the address the client connected to. Any other name is a web page's
    own (DNS rebinding). Any port: a tunnel (ssh -L 9000:127.0.0.1:8473) changes it."""
    if name in names or name in LOOPBACK_NAMES or (local_ip and name == local_ip.lower()):
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False


class DaemonServer(ThreadingHTTPServer):
    daemon_threads = True
    block_on_close = False
    request_queue_size = BACKLOG

    def __init__(self, address: tuple[str, int], worker: Worker, bus: Broadcaster,
                 token: str, info: dict[str, Any], *,
                 request_timeout: float = REQUEST_TIMEOUT_S) -> None:
        if ":" in address[0]:
            self.address_family = socket.AF_INET6
        super().__init__(address, Handler)
        self.worker, self.bus, self.token, self.info = worker, bus, token, info
        self.request_timeout = request_timeout
        configured = address[0].strip("[]").lower()
        wildcard = configured in ("", "0.0.0.0", "::")
        self.host_names = LOOPBACK_NAMES | (frozenset() if wildcard else {configured})
        self.stopping = threading.Event()


class UnixDaemonServer(socketserver.ThreadingMixIn, socketserver.UnixStreamServer):
    """The same API on a Unix socket, created 0600: only the daemon's user connects."""

    daemon_threads = True
    block_on_close = False
    request_queue_size = BACKLOG

    def __init__(self, path: Path, worker: Worker, bus: Broadcaster, token: str,
                 info: dict[str, Any], *, request_timeout: float = REQUEST_TIMEOUT_S) -> None:
        path = Path(path)
        if path.is_socket():
            path.unlink()  # left by a killed daemon (the state dir's lock is ours)
        old = os.umask(0o177)
        try:
            super().__init__(str(path), UnixHandler)
        finally:
            os.umask(old)
        self.worker, self.bus, self.token, self.info = worker, bus, token, info
        self.request_timeout = request_timeout
        self.host_names = LOOPBACK_NAMES
        self.stopping = threading.Event()


class _DeadlineReader(io.RawIOBase):
    """The socket's reads, each bounded by what is left of one deadline: a client that
    sends its request a byte at a time (slowloris) cannot hold a thread for long."""

    def __init__(self, sock: socket.socket) -> None:
        super().__init__()
        self.sock = sock
        self.deadline = float("inf")

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: Any) -> int:
        left = self.deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError("the request did not arrive in time")
        self.sock.settimeout(min(left, WRITE_TIMEOUT_S))
        try:
            return self.sock.recv_into(buffer)
        finally:
            self.sock.settimeout(WRITE_TIMEOUT_S)


class Handler(BaseHTTPRequestHandler):
    server: DaemonServer
    protocol_version = "HTTP/1.1"
    # headers and body go out as two writes: with Nagle's algorithm on, the second one
    # waits for the client's delayed ACK (40 ms) on every keep-alive request
    disable_nagle_algorithm = True
    _body_left = False  # a body was announced and not read: the answer closes

    def setup(self) -> None:
        super().setup()
        self.rfile.close()  # the plain reader: ours bounds each read by a deadline
        self.connection.settimeout(WRITE_TIMEOUT_S)
        self._reader = _DeadlineReader(self.connection)
        self.rfile = io.BufferedReader(self._reader)

    def handle_one_request(self) -> None:
        # the whole next request (or the end of an idle keep-alive) within the time-out
        self._reader.deadline = time.monotonic() + self.server.request_timeout
        self._body_left = False
        super().handle_one_request()  # a time-out there closes the connection

    def parse_request(self) -> bool:
        try:
            return super().parse_request()
        except TimeoutError:
            self._body_left = True  # and the rest of the headers: close
            self._json(408, {"error": "the request's headers did not arrive within "
                                      f"{self.server.request_timeout:g} s"})
            return False

    def _host_ok(self, name: str | None) -> bool:
        if name is None:
            return False
        local = self.connection.getsockname()[0] if self.client_address else None
        if local and local.startswith("::ffff:"):
            local = local[7:]  # an IPv4 client of a dual-stack socket
        return host_allowed(name, self.server.host_names, local)

    def _check_host(self) -> None:
        values = self.headers.get_all("Host") or []
        name = host_name(values[0]) if len(values) == 1 else None
        if self._host_ok(name) and len(values) <= 1:
            return
        port = self.server.server_address[1] if self.client_address else None
        use = f"http://127.0.0.1:{port}/ or http://localhost:{port}/" if port else \
            "Host: localhost"
        given = ", ".join(repr(v) for v in values) or "no Host header"
        raise ApiError(421, f"this daemon does not answer to {given}: use {use} (a page of "
                            "another site reaching it through DNS rebinding is refused)",
                       use=use)

    def _check_length(self) -> None:
        """411/413 from the headers alone: nothing of a refused body is read."""
        if self.headers.get("Transfer-Encoding"):
            raise ApiError(411, "send the body with a Content-Length (chunked bodies are "
                                "not accepted)")
        values = set(self.headers.get_all("Content-Length") or [])
        if not values:
            return
        raw = values.pop().strip()
        if values or not _CONTENT_LENGTH.fullmatch(raw):
            raise ApiError(400, "bad Content-Length: one decimal number of bytes")
        length = int(raw)
        if length > MAX_BODY:
            raise ApiError(413, f"body of {length} bytes: the daemon takes at most "
                                f"{MAX_BODY} bytes (a protocol is sent as its path)")

    def _drain_refused_body(self) -> None:
        """Read and drop the body of a refused request when it is announced and small
        enough to take (within the request deadline): closing on unread bytes would
        reset a client still sending them, which then sees a broken pipe, not the answer
        (401, 403, 404...)."""
        if not self._body_left or self.headers.get("Transfer-Encoding"):
            return
        raw = (self.headers.get("Content-Length") or "").strip()
        if not _CONTENT_LENGTH.fullmatch(raw) or int(raw) > MAX_BODY:
            return
        try:
            got = self.rfile.read(int(raw))
        except (OSError, ValueError):
            return  # not arriving: the connection is closed after the answer
        self._body_left = len(got) < int(raw)

    def end_headers(self) -> None:
        if self._body_left:
            # what is left of the body would be read as the next request
            self.close_connection = True
            self.send_header("Connection", "close")
        super().end_headers()

    def log_message(self, format: str, *args: Any) -> None:
        log.debug("%s %s", self.address_string(), format % args)

    def address_string(self) -> str:
        return self.client_address[0] if self.client_address else "unix"

    # ---- dispatch ------------------------------------------------------------------
    def do_GET(self) -> None:
        self._dispatch("GET")

    def do_POST(self) -> None:
        self._dispatch("POST")

    def do_DELETE(self) -> None:
        self._dispatch("DELETE")

    def _dispatch(self, method: str) -> None:
        url = urlsplit(self.path)
        self.query = {k: v[-1] for k, v in parse_qs(url.query).items()}
        try:
            length = self.headers.get("Content-Length", "").strip()
            self._body_left = bool(self.headers.get("Transfer-Encoding")) or length not in (
                "", "0")
            self._check_host()
            self._check_length()
            for m, pattern, name, control in ROUTES:
                match = pattern.fullmatch(url.path)
                if match is None:
                    continue
                if m != method:
                    continue
                if control or not is_loopback(self.client_address[0] if
                                              self.client_address else ""):
                    self._authorize()
                getattr(self, name)(*match.groups())
                return
            if any(p.fullmatch(url.path) for _, p, _, _ in ROUTES):
                raise ApiError(405, f"{method} is not allowed on {url.path}")
            raise ApiError(404, f"no such endpoint: {url.path} (see /openapi.json)")
        except ApiError as exc:
            self._drain_refused_body()
            self._json(exc.status, {"error": exc.message, **exc.extra})
        except (BrokenPipeError, ConnectionResetError, TimeoutError):
            self.close_connection = True
        except Exception as exc:
            log.exception("internal error on %s %s", method, self.path)
            self._json(500, {"error": f"internal error: {type(exc).__name__}: {exc}"})

    def _authorize(self) -> None:
        header = self.headers.get("Authorization", "")
        if not header:
            raise ApiError(401, "this request needs the daemon's token: send 'Authorization: "
                                "Bearer <token>' (the token is in the daemon's state dir)")
        scheme, _, value = header.partition(" ")
        if scheme.lower() != "bearer" or not tokens.matches(value.strip(), self.server.token):
            raise ApiError(403, "wrong token")

    # ---- plumbing ------------------------------------------------------------------
    def _body(self) -> dict[str, Any]:
        length = int(self.headers.get("Content-Length") or 0)  # checked by _check_length
        try:
            raw = self.rfile.read(length) if length else b""
        except TimeoutError:
            raise ApiError(408, f"the body did not arrive within "
                                f"{self.server.request_timeout:g} s") from None
        if len(raw) < length:
            raise ApiError(400, f"the body ended after {len(raw)} of {length} bytes")
        self._body_left = False
        if not raw.strip():
            return {}
        try:
            data = json.loads(raw)
        except (ValueError, UnicodeDecodeError) as exc:
            raise ApiError(400, f"malformed JSON body: {exc}") from None
        if not isinstance(data, dict):
            raise ApiError(400, f"the body must be a JSON object, not {type(data).__name__}")
        return data

    def _json(self, status: int, data: Any) -> None:
        body = json.dumps(data, default=str).encode()
        self.send_response(status)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        if status == 401:
            self.send_header("WWW-Authenticate", 'Bearer realm="sonorig"')
        if status == 503:
            self.send_header("Retry-After", "5")
        self.end_headers()
        self.wfile.write(body)

    def _job_id(self, raw: str) -> int:
        return int(raw)

    def _control(self, fn: Any, *args: Any) -> Any:
        try:
            return fn(*args)
        except UnknownJob as exc:
            raise ApiError(404, str(exc)) from None
        except Refused as exc:
            raise ApiError(409, str(exc)) from None

    # ---- reads ---------------------------------------------------------------------
    def get_status(self) -> None:
        out = self.server.worker.status()
        out["daemon"] = {**self.server.info, "version": __version__,
                         "uptime_s": time.time() - self.server.info["started"],
                         "dashboards": self.server.bus.subscribers}
        self._json(200, out)

    def get_jobs(self) -> None:
        db = self.server.worker.db
        active = db.jobs(("running", "queued", "waiting", "interrupted"))
        running, doing = self.server.worker.running_activity()
        for job in active:  # the running job as it is: paused, suspended, waiting ...
            if job["status"] == "running" and job["id"] == running:
                job["activity"] = doing
        limit = _int(self.query.get("limit", "50"), "limit")
        history = [j for j in db.jobs(None, limit=limit) if j["status"] not in
                   ("running", "queued", "waiting", "interrupted")]
        self._json(200, {"active": active, "history": history})

    def get_job(self, raw: str) -> None:
        job = self.server.worker.db.job(self._job_id(raw))
        if job is None:
            raise ApiError(404, f"no job {raw}")
        self._json(200, job)

    def get_logs(self) -> None:
        after = _int(self.query.get("after", "0"), "after")
        limit = min(_int(self.query.get("limit", "200"), "limit"), 5000)
        self._json(200, {"entries": self.server.worker.db.logs(after, limit)})

    def get_openapi(self) -> None:
        self._json(200, openapi.spec())

    def get_index(self) -> None:
        self._static("index.html")

    def get_static(self, name: str) -> None:
        self._static(name)

    def _static(self, name: str) -> None:
        path = (DASHBOARD / name).resolve()
        if path.parent != DASHBOARD or not path.is_file():
            raise ApiError(404, f"no such file: {name}")
        body = path.read_bytes()
        self.send_response(200)
        self.send_header("Content-Type", STATIC_TYPES.get(path.suffix,
                                                          "application/octet-stream"))
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def get_stream(self) -> None:
        """Server-sent events until the client goes away or the daemon stops."""
        bus = self.server.bus
        sub = bus.subscribe()
        self.send_response(200)
        self.send_header("Content-Type", "text/event-stream")
        self.send_header("Cache-Control", "no-store")
        self.send_header("Connection", "close")
        self.end_headers()
        self.close_connection = True
        import queue

        try:
            self.wfile.write(b"retry: 2000\n\n")
            self.wfile.write(_frame_status(self.server.worker.status()))
            self.wfile.flush()
            while not self.server.stopping.is_set():
                try:
                    frame = sub.queue.get(timeout=HEARTBEAT_S)
                except queue.Empty:
                    frame = b": keep-alive\n\n"
                self.wfile.write(frame)
                self.wfile.flush()
        except OSError:
            pass  # the browser went away
        finally:
            bus.unsubscribe(sub)

    # ---- control -------------------------------------------------------------------
    def post_submit(self) -> None:
        body = self._body()
        proto = body.get("protocol")
        if not isinstance(proto, str) or not proto:
            raise ApiError(400, "'protocol' (path of a protocol YAML on the daemon's host) "
                                "is required")
        path = Path(proto).expanduser()
        if not path.is_absolute():
            raise ApiError(400, f"'protocol' must be an absolute path, not {proto!r}")
        options: dict[str, Any] = {}
        if body.get("seed") is not None:
            options["seed"] = _int(body["seed"], "seed")
        unknown = set(body) - {"protocol", "seed"}
        if unknown:
            raise ApiError(400, f"unknown field(s): {', '.join(sorted(unknown))}")
        if not path.is_file():
            raise ApiError(422, f"{path}: no such protocol file on the daemon's host")
        from rig.protocol import ProtocolError

        try:
            job = self.server.worker.submit(path, options)
        except ProtocolError as exc:
            raise ApiError(422, f"invalid protocol {path}", problems=list(exc.problems)
                           ) from None
        except ValidatorUnavailable as exc:
            raise ApiError(503, f"{path} not validated: {exc}") from None
        except RigError as exc:
            raise ApiError(422, f"invalid protocol {path}: {exc}", problems=[str(exc)]
                           ) from None
        self._json(201, job)

    def post_cancel(self, raw: str) -> None:
        self._json(200, self._control(self.server.worker.cancel, self._job_id(raw)))

    def post_resume_job(self, raw: str) -> None:
        self._json(200, self._control(self.server.worker.resume_job, self._job_id(raw)))

    def post_pause(self) -> None:
        self._body()
        self._json(200, {"message": self._control(self.server.worker.pause)})

    def post_resume(self) -> None:
        self._body()
        self._json(200, {"message": self._control(self.server.worker.resume)})

    def post_abort(self) -> None:
        reason = self._body().get("reason") or "aborted by the operator"
        self._json(200, {"message": self._control(self.server.worker.abort, str(reason))})

    def post_confirm(self) -> None:
        prompt = self._body().get("prompt")
        pid = None if prompt is None else _int(prompt, "prompt")
        self._json(200, {"message": self._control(self.server.worker.confirm, pid)})

    def post_clear(self) -> None:
        self._body()
        self._json(200, {"message": self._control(self.server.worker.clear)})


class UnixHandler(Handler):
    disable_nagle_algorithm = False  # no TCP on a Unix socket

    def _host_ok(self, name: str | None) -> bool:
        # curl --unix-socket sends Host: localhost; other clients may send none
        return name is None or name in LOOPBACK_NAMES


def _int(value: Any, name: str) -> int:
    try:
        if isinstance(value, bool):
            raise ValueError
        return int(value)
    except (TypeError, ValueError):
        raise ApiError(400, f"'{name}' must be an integer, not {value!r}") from None


def _frame_status(status: dict[str, Any]) -> bytes:
    from rig.daemon.stream import encode

    return encode("status", status)


# (method, path pattern, handler method, needs the token)
ROUTES: list[tuple[str, re.Pattern[str], str, bool]] = [
    (m, re.compile(p), n, c) for m, p, n, c in [
        ("GET", r"/", "get_index", False),
        ("GET", r"/static/([A-Za-z0-9_.-]+)", "get_static", False),
        ("GET", r"/openapi\.json", "get_openapi", False),
        ("GET", r"/api/status", "get_status", False),
        ("GET", r"/api/jobs", "get_jobs", False),
        ("GET", r"/api/jobs/(\d+)", "get_job", False),
        ("GET", r"/api/logs", "get_logs", False),
        ("GET", r"/api/stream", "get_stream", False),
        ("POST", r"/api/jobs", "post_submit", True),
        ("POST", r"/api/jobs/(\d+)/cancel", "post_cancel", True),
        ("POST", r"/api/jobs/(\d+)/resume", "post_resume_job", True),
        ("POST", r"/api/pause", "post_pause", True),
        ("POST", r"/api/resume", "post_resume", True),
        ("POST", r"/api/abort", "post_abort", True),
        ("POST", r"/api/confirm", "post_confirm", True),
        ("POST", r"/api/clear", "post_clear", True),
    ]
]
