"""Notifications for unattended runs: a message when a run faults, stays suspended,
waits for the operator, cannot confirm the safe state, or ends, through Apprise URLs
(mail, Matrix, Slack, ntfy, json:// ...).

`Notifier` is an engine listener (``notifier(kind, message, data)``, see
`rig.engine.runner.Listener`) plus ``finish(...)``, told by `rig run` and the daemon when
a run or a job ends. It decides in the engine's thread (a few dictionary look-ups and
one formatted string) and hands each message to one `Channel` per URL without waiting:

- each channel has a bounded buffer; a message that does not fit is dropped and
  counted, never waited for;
- each channel sends from its own thread, with a time-out per send (Apprise's connect
  and read time-outs), so a dead mail server delays only its own messages;
- each channel is rate limited (at most ``rate_messages`` per ``rate_per_s``): messages
  over the limit are held, and sent as one summary when the window allows (and, when
  the notifier closes with messages held, as one last summary);
- a failed send is logged as a warning (its URL masked) and counted; nothing a
  notifier does raises into the run.

The URLs come from the rig config's ``notify:`` section (`read_notify`), ``rig run
--notify URL`` and ``rig daemon --notify URL``. A URL may hold a token: the rig config
is copied into every run file, so a secret is written ``env:NAME`` (an environment
variable) or ``file:PATH`` (a file of URLs, one a line) and only resolved when the
notifier starts. Logs show a URL only masked (`mask`).
"""

from __future__ import annotations

import collections
import hashlib
import logging
import os
import socket
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol
from urllib.parse import urlsplit

from rig.errors import ConfigError
from rig.units import to_si

log = logging.getLogger("rig.notify")

#: What can be notified (the ``events:`` list): a fault (a unit skipped on a fault, or the
#: run stopped on one), a suspension longer than ``suspend_after`` (and its end), the
#: operator asked to act, an instrument not confirmed safe, the end of the run, the
#: daemon started again with interrupted jobs (after a crash, a power cut or a stop).
KINDS = ("fault", "suspended", "operator", "unsafe", "end", "restart")
DEFAULT_SUSPEND_AFTER_S = 600.0
DEFAULT_RATE_MESSAGES = 5
DEFAULT_RATE_PER_S = 600.0
DEFAULT_TIMEOUT_S = 10.0
QUEUE_SIZE = 32  # messages waiting per channel before new ones are dropped
HELD_MAX = 20  # messages listed in the summary (beyond: counted only)
CLOSE_TIMEOUT_S = 15.0  # how long the end of `rig run` waits for the last messages
KEYS = ("urls", "suspend_after", "rate", "timeout", "events")


@dataclass(frozen=True)
class NotifyConfig:
    """The ``notify:`` section of a rig config, in SI. ``urls`` as written: an Apprise
    URL, ``env:NAME`` or ``file:PATH`` (see `resolve_urls`)."""

    urls: tuple[str, ...] = ()
    suspend_after_s: float = DEFAULT_SUSPEND_AFTER_S
    rate_messages: int = DEFAULT_RATE_MESSAGES
    rate_per_s: float = DEFAULT_RATE_PER_S
    timeout_s: float = DEFAULT_TIMEOUT_S
    on: frozenset[str] = field(default_factory=lambda: frozenset(KINDS))
    #: where each URL was written (file:line, or "--notify"), for the warnings
    origins: tuple[str, ...] = ()

    def with_urls(self, urls: Iterable[str], origin: str = "--notify") -> NotifyConfig:
        """This config with ``urls`` added (the command line's ``--notify``)."""
        extra = tuple(urls)
        return replace(self, urls=self.urls + extra,
                       origins=self.origins + (origin,) * len(extra))


def read_notify(raw: Any, src: Any, base: Path | None = None) -> NotifyConfig:
    """The ``notify:`` section of a rig config (``src``: its `rig.yamlsource.Source`),
    every error ``file:line notify.key: ...``. A ``file:`` path is relative to ``base``
    (the rig config's folder). Apprise URLs are checked for their form here; nothing is
    contacted."""
    if raw is None:
        return NotifyConfig()
    if not isinstance(raw, Mapping):
        raise src.error(("notify",), "must be a mapping (urls, suspend_after, rate, "
                                     "timeout, events)")
    for key in raw:
        if key not in KEYS:
            raise src.error(("notify", key), f"unknown key; known: {', '.join(KEYS)}")
    urls = raw.get("urls", [])
    if isinstance(urls, str):
        urls = [urls]
    if not isinstance(urls, list):
        raise src.error(("notify", "urls"), "must be a list of Apprise URLs (or env:NAME, "
                                            "file:PATH)")
    written: list[str] = []
    origins: list[str] = []
    for i, url in enumerate(urls):
        where = ("notify", "urls", i)
        if not isinstance(url, str) or not url.strip():
            raise src.error(where, "must be an Apprise URL (e.g. mailtos://..., "
                                   "ntfy://..., json://...), env:NAME or file:PATH")
        url = url.strip()
        if url.startswith("file:") and base is not None:
            p = Path(url[5:]).expanduser()
            url = f"file:{p if p.is_absolute() else base / p}"
        elif not url.startswith(("env:", "file:")):
            problem = url_problem(url)
            if problem:
                raise src.error(where, f"{problem}: {mask(url)}")
        written.append(url)
        origins.append(src.where(where))
    suspend = _seconds(raw, "suspend_after", DEFAULT_SUSPEND_AFTER_S, src)
    timeout = _seconds(raw, "timeout", DEFAULT_TIMEOUT_S, src)
    messages, per = DEFAULT_RATE_MESSAGES, DEFAULT_RATE_PER_S
    rate = raw.get("rate")
    if rate is not None:
        if not isinstance(rate, Mapping) or set(rate) - {"messages", "per"}:
            raise src.error(("notify", "rate"), "must be {messages: N, per: DURATION}, e.g. "
                                                "{messages: 5, per: 10 min}")
        messages = rate.get("messages", messages)
        if isinstance(messages, bool) or not isinstance(messages, int) or messages < 1:
            raise src.error(("notify", "rate", "messages"),
                            f"must be a whole number >= 1, got {messages!r}")
        per = _seconds(rate, "per", per, src, ("notify", "rate", "per"))
    on = raw.get("events", list(KINDS))
    if isinstance(on, str):
        on = [on]
    if not isinstance(on, list) or any(k not in KINDS for k in on):
        raise src.error(("notify", "events"), f"must be a list of {', '.join(KINDS)}, got "
                                              f"{on!r}")
    return NotifyConfig(tuple(written), suspend, messages, per, timeout, frozenset(on),
                        tuple(origins))


def _seconds(raw: Mapping[str, Any], key: str, default: float, src: Any,
             path: tuple[str, ...] | None = None) -> float:
    path = path or ("notify", key)
    if key not in raw:
        return default
    value = raw[key]
    if isinstance(value, int | float) and not isinstance(value, bool):
        raise src.error(path, f"a duration needs its unit: write '{value:g} min' or "
                              f"'{value:g} s', not {value!r}")
    seconds = to_si(value, "s", where=src.where(path))
    if not seconds > 0:
        raise src.error(path, f"must be > 0, got {value!r}")
    return seconds


def url_problem(url: str) -> str | None:
    """Why Apprise cannot use ``url`` (None when it can). Nothing is contacted."""
    import apprise

    if "://" not in url:
        return "not an Apprise URL (scheme://...)"
    try:
        plugin = apprise.Apprise.instantiate(url, suppress_exceptions=True)
    except Exception:  # Apprise's own parsing, of hostile text
        plugin = None
    if not plugin:
        scheme = url.split("://", 1)[0]
        return f"Apprise does not understand this URL (scheme {scheme!r}: see Apprise's list)"
    return None


def resolve_urls(config: NotifyConfig) -> tuple[list[str], list[str]]:
    """The URLs to send to (``env:NAME`` and ``file:PATH`` read now) and the problems
    found, one sentence each (an unset variable, an unreadable file, a bad URL): the
    notifier goes on with the URLs it has, a problem is a warning, never fatal."""
    urls: list[str] = []
    problems: list[str] = []
    origins = config.origins or ("notify",) * len(config.urls)
    for written, origin in zip(config.urls, origins, strict=False):
        found: list[str]
        if written.startswith("env:"):
            name = written[4:]
            value = os.environ.get(name, "").strip()
            if not value:
                problems.append(f"{origin}: the environment variable {name} is not set: "
                                "no notification through it")
                continue
            found = [u for u in value.split() if u]
        elif written.startswith("file:"):
            path = Path(written[5:]).expanduser()
            try:
                text = path.read_text(encoding="utf-8")
            except (OSError, UnicodeDecodeError) as exc:
                problems.append(f"{origin}: cannot read the notify URLs file {path}: "
                                f"{getattr(exc, 'strerror', None) or exc}")
                continue
            found = [line.strip() for line in text.splitlines()
                     if line.strip() and not line.lstrip().startswith("#")]
        else:
            found = [written]
        for url in found:
            problem = url_problem(url)
            if problem:
                problems.append(f"{origin}: {problem}: {mask(url)}")
            elif url not in urls:
                urls.append(url)
    return urls, problems


def mask(url: str) -> str:
    """``url`` fit for a log: its scheme, its host when that looks like a host name
    (never a user, password, path or query: tokens live there, and in the host of
    some services: ``slack://TOKEN/...``), and a short fingerprint to tell URLs apart."""
    tag = hashlib.sha256(url.encode("utf-8", "replace")).hexdigest()[:6]
    try:
        parts = urlsplit(url)
        host = parts.hostname or ""
        port = parts.port
    except ValueError:
        return f"<url {tag}>"
    scheme = parts.scheme or "?"
    shown = host if ("." in host or ":" in host or host == "localhost") else "***"
    if port and shown != "***":
        shown += f":{port}"
    rest = "/..." if (parts.path.strip("/") or parts.query or parts.username) else ""
    return f"{scheme}://{shown}{rest} [{tag}]"


# ---- messages ----------------------------------------------------------------------
@dataclass
class Message:
    kind: str  # one of KINDS
    title: str
    body: str
    severity: str = "warning"  # info | success | warning | failure (Apprise's types)
    wall: float = field(default_factory=time.time)


class Sender(Protocol):
    """Sends one message to one URL within its time-out; False (or an exception) when it
    was not delivered."""

    def __call__(self, title: str, body: str, severity: str) -> bool: ...


def apprise_sender(url: str, timeout_s: float) -> Sender:
    """A `Sender` through Apprise for ``url``, its connect and read time-outs set to
    ``timeout_s`` (retries off: the channel's thread is the only one waiting)."""
    import apprise

    box = apprise.Apprise()
    if not box.add(url):
        raise ConfigError(f"Apprise does not understand the notify URL {mask(url)}")
    for plugin in box:
        for attr in ("socket_connect_timeout", "socket_read_timeout"):
            if hasattr(plugin, attr):
                setattr(plugin, attr, timeout_s)
        if hasattr(plugin, "timeout"):  # e.g. the mail plugins' SMTP time-out
            plugin.timeout = timeout_s

    def send(title: str, body: str, severity: str) -> bool:
        kind = {"info": apprise.NotifyType.INFO, "success": apprise.NotifyType.SUCCESS,
                "failure": apprise.NotifyType.FAILURE}.get(severity,
                                                           apprise.NotifyType.WARNING)
        return bool(box.notify(body=body, title=title, notify_type=kind))

    return send


class Channel:
    """One URL: a bounded buffer, a thread that sends, a rate limit, counts."""

    def __init__(self, label: str, sender: Sender, *, rate_messages: int, rate_per_s: float,
                 queue_size: int = QUEUE_SIZE,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.label = label  # the masked URL
        self.sender = sender
        self.rate_messages, self.rate_per_s = rate_messages, rate_per_s
        self.queue_size = queue_size
        self.clock = clock
        self.counts = {"sent": 0, "failed": 0, "dropped": 0, "held": 0}
        self._buf: collections.deque[Message] = collections.deque()
        self._held: list[Message] = []
        self._held_extra = 0  # held beyond HELD_MAX: counted only
        self._times: collections.deque[float] = collections.deque()
        self._cond = threading.Condition()
        self._closing = False
        self._thread = threading.Thread(target=self._run, name="rig-notify", daemon=True)
        self._thread.start()

    def offer(self, msg: Message) -> bool:
        """Queue ``msg`` without waiting (over the rate limit: hold it for the summary);
        False (and counted) when the buffer is full: the endpoint is slow or down."""
        with self._cond:
            now = self.clock()
            full = self._closing or len(self._buf) >= self.queue_size
            if not full and self._free_at(now) is not None:
                self._hold(msg)  # over the rate limit: for the summary, not the queue
                return True
            if full:
                self.counts["dropped"] += 1
                dropped = self.counts["dropped"]
            else:
                self._times.append(now)  # its place in the rate window, taken now
                if self._held:  # what was held goes with it
                    msg = _merge(msg, self._held, self._held_extra, self)
                    self._held, self._held_extra = [], 0
                self._buf.append(msg)
                self._cond.notify()
        if full and (dropped == 1 or dropped % 100 == 0):
            log.warning("notify %s: %d message(s) dropped: the queue of %d is full (the "
                        "endpoint is slow or down)", self.label, dropped, self.queue_size)
        return not full

    def close(self, timeout: float = CLOSE_TIMEOUT_S) -> bool:
        """Send what is queued (and one last summary of what was held), waiting at most
        ``timeout`` s; True when everything was handed over."""
        with self._cond:
            self._closing = True
            self._cond.notify()
        self._thread.join(timeout)
        if self._thread.is_alive():
            with self._cond:
                left = len(self._buf) + len(self._held)
            log.warning("notify %s: gave up after %.0f s with %d message(s) not sent",
                        self.label, timeout, left)
            return False
        return True

    # ---- the channel's thread -------------------------------------------------------
    def _free_at(self, now: float) -> float | None:
        """When the next message may go (None: now)."""
        while self._times and now - self._times[0] >= self.rate_per_s:
            self._times.popleft()
        if len(self._times) < self.rate_messages:
            return None
        return self._times[0] + self.rate_per_s

    def _run(self) -> None:
        while True:
            with self._cond:
                while True:
                    if self._buf:  # admitted by offer() within the rate limit
                        msg: Message | None = self._buf.popleft()
                        held: list[Message] = []
                        extra = 0
                        break
                    if self._held:  # the summary, once the window allows (or at the end)
                        now = self.clock()
                        free = self._free_at(now)
                        if free is None or self._closing:
                            msg = None
                            self._times.append(now)
                            held, self._held = self._held, []
                            extra, self._held_extra = self._held_extra, 0
                            break
                        self._cond.wait(free - now)
                        continue
                    if self._closing:
                        return
                    self._cond.wait()
            self._send(_merge(msg, held, extra, self))

    def _hold(self, msg: Message) -> None:
        self.counts["held"] += 1
        if len(self._held) < HELD_MAX:
            self._held.append(msg)
        else:  # the first ones and the latest are kept, those between counted
            self._held[-1] = msg
            self._held_extra += 1

    def _send(self, msg: Message) -> None:
        try:
            ok = bool(self.sender(msg.title, msg.body, msg.severity))
            error = "" if ok else "the service did not accept it (see Apprise's warning)"
        except Exception as exc:  # a notifier never fails the run
            ok, error = False, f"{type(exc).__name__}: {exc}"
        if ok:
            self.counts["sent"] += 1
            return
        self.counts["failed"] += 1
        log.warning("notify %s: not delivered: %s (%r; %d failed so far)", self.label, error,
                    msg.title, self.counts["failed"])


def _merge(msg: Message | None, held: Sequence[Message], extra: int, ch: Channel) -> Message:
    """``msg`` with a summary of the ``held`` messages, or the summary alone."""
    if not held:
        assert msg is not None
        return msg
    order = ("failure", "warning", "info", "success")
    worst = min((m.severity for m in [*held, *([msg] if msg else [])]), key=order.index)
    n = len(held) + extra
    lines = [f"{n} message(s) held back by the rate limit ({ch.rate_messages} per "
             f"{_duration(ch.rate_per_s)}):"]
    def line(m: Message) -> str:
        return f"- {time.strftime('%H:%M:%S', time.localtime(m.wall))} {m.title}"

    lines += [line(m) for m in held[:-1]]
    if extra:
        lines.append(f"- ... and {extra} more")
    lines.append(line(held[-1]))
    if msg is None:
        last = held[-1]
        return Message(last.kind, f"{last.title} (+{n - 1} more)" if n > 1 else last.title,
                       last.body + "\n\n" + "\n".join(lines), worst, last.wall)
    return Message(msg.kind, f"{msg.title} (+{n} held back)",
                   msg.body + "\n\n" + "\n".join(lines), worst, msg.wall)


def _duration(s: float) -> str:
    if s < 10:
        return f"{s:.1f} s"
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    return f"{s / 3600:.1f} h"


# ---- the notifier ------------------------------------------------------------------
class Notifier:
    """Decides which engine events are worth a message, formats them, hands them to
    its channels. ``where``: who sends (e.g. "rig run on lab-pc", "daemon on lab-pc");
    ``daemon``: the hints name the daemon's verbs rather than ``rig resume RUN``.
    ``sender_factory(url, timeout_s)`` makes each channel's `Sender` (Apprise's by
    default)."""

    def __init__(self, config: NotifyConfig, *, where: str | None = None,
                 daemon: bool = False,
                 sender_factory: Callable[[str, float], Sender] = apprise_sender,
                 queue_size: int = QUEUE_SIZE,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.config = config
        self.on = config.on
        self.daemon = daemon
        self.where = where or f"{'daemon' if daemon else 'rig run'} on {socket.gethostname()}"
        self.channels: list[Channel] = []
        self.problems: list[str] = []
        self.errors = 0  # events the notifier itself failed on (logged, never raised)
        urls, self.problems = resolve_urls(config)
        for problem in self.problems:
            log.warning("notify: %s", problem)
        for url in urls:
            try:
                sender = sender_factory(url, config.timeout_s)
            except Exception as exc:
                log.warning("notify %s: cannot be used: %s", mask(url), exc)
                self.problems.append(f"{mask(url)}: {exc}")
                continue
            self.channels.append(Channel(mask(url), sender, rate_messages=config.rate_messages,
                                         rate_per_s=config.rate_per_s,
                                         queue_size=queue_size, clock=clock))
        self._lock = threading.Lock()
        self._engine: Any = None
        self._run: dict[str, Any] = {}
        self._labels: dict[str, str] = {}
        self._last_fault: str | None = None
        self._unsafe_told: set[str] = set()
        self._suspension: dict[str, Any] | None = None
        self._timer: threading.Timer | None = None

    def __bool__(self) -> bool:
        return bool(self.channels)

    @property
    def labels(self) -> list[str]:
        """The channels' masked URLs."""
        return [c.label for c in self.channels]

    @property
    def counts(self) -> dict[str, int]:
        """sent, failed, dropped, held: over every channel."""
        total = {"sent": 0, "failed": 0, "dropped": 0, "held": 0}
        for ch in self.channels:
            for k, v in ch.counts.items():
                total[k] += v
        return total

    # ---- the run's context --------------------------------------------------------
    def start_run(self, name: str, run_file: str | Path | None = None,
                  job: int | None = None) -> None:
        """A run (or a daemon's job) starts: what its messages name."""
        with self._lock:
            self._cancel_timer()
            self._run = {"name": name, "run_file": str(run_file) if run_file else None,
                         "job": job}
            self._labels.clear()
            self._last_fault = None
            self._unsafe_told.clear()
            self._suspension = None
            self._engine = None

    def attach(self, engine: Any) -> None:
        """The run's engine (its progress: units done / total)."""
        self._engine = engine

    # ---- the engine's listener (in its thread: never blocks, never raises) ---------
    def __call__(self, kind: str, message: str, data: dict[str, Any]) -> None:
        if not self.channels:
            return
        try:
            self._on_event(kind, message, data)
        except Exception as exc:
            self.errors += 1
            if self.errors == 1:
                log.warning("notify: an event could not be handled (%s: %s); the run goes "
                            "on", type(exc).__name__, exc)

    def _on_event(self, kind: str, message: str, data: dict[str, Any]) -> None:
        uid = data.get("unit_id")
        if kind == "unit_start" and uid:
            self._labels[str(uid)] = message.split(": ", 1)[-1]
        elif kind == "fault":
            self._last_fault = message
        elif kind == "skip":
            self._post("fault", f"unit skipped: {uid}", [
                f"What: {message}.", f"Fault: {self._last_fault or '?'}",
                self._where_line(uid),
                "The run goes on with the next unit; the skipped unit has no data.",
                "To do: look at the fault in the log; nothing is needed for the run to go "
                "on."], "warning")
        elif kind == "suspended":
            self._suspended(message, data)
        elif kind == "recovered":
            self._recovered(message)
        elif kind == "operator":
            self._post("operator", "waiting for the operator", [
                f"What: {message}.", self._where_line(uid),
                "The run waits until someone confirms; nothing moves meanwhile.",
                "To do: do what is asked at the cell, then "
                + ("`rig confirm` (or the dashboard)." if self.daemon else
                   "press Enter at the terminal of `rig run`.")], "warning")
        elif kind in ("contain", "safe_state") and data.get("confirmed") == 0:
            inst = str(data.get("instrument", "?"))
            if kind == "contain" and inst not in self._unsafe_told:
                self._unsafe_told.add(inst)
                self._post("unsafe", f"{inst} NOT confirmed safe", [
                    f"What: {message}.", self._where_line(uid),
                    f"To do: check the {inst} before anyone touches the cell (outputs "
                    "off, stage at rest)."], "failure")

    def _suspended(self, message: str, data: dict[str, Any]) -> None:
        if "suspended" not in self.on:
            return
        with self._lock:
            self._cancel_timer()
            sid = object()
            self._suspension = {"id": sid, "since": time.monotonic(), "message": message,
                                "unit": data.get("unit_id"), "told": False}
            timer = threading.Timer(self.config.suspend_after_s, self._suspension_due, (sid,))
            timer.daemon = True
            timer.name = "rig-notify-timer"
            self._timer = timer
        timer.start()

    def _suspension_due(self, sid: object) -> None:
        try:
            with self._lock:
                s = self._suspension
                if s is None or s["id"] is not sid:
                    return  # recovered (or a new run) meanwhile
                s["told"] = True
            waited = time.monotonic() - s["since"]
            self._post("suspended", f"suspended for {_duration(waited)}", [
                f"What: {s['message']}.", self._where_line(s["unit"]),
                f"Suspended for {_duration(waited)} (notified after "
                f"{_duration(self.config.suspend_after_s)}); the stage is stopped and the "
                "run checks the condition again and again, going on by itself once it "
                "clears (it stops after an hour).",
                "To do: look at the instrument the message names (cable, power, its front "
                "panel); "
                + ("`rig abort` to give up." if self.daemon else
                   "Ctrl-C (or SIGTERM) to stop: the run can be resumed.")], "warning")
        except Exception as exc:
            self.errors += 1
            log.warning("notify: the suspension message failed: %s", exc)

    def _recovered(self, message: str) -> None:
        with self._lock:
            self._cancel_timer()
            s, self._suspension = self._suspension, None
        if s is not None and s["told"]:
            self._post("suspended", "recovered, the run goes on", [
                f"What: {message}.", self._where_line(s["unit"]),
                "Nothing to do."], "info")

    def _cancel_timer(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None

    # ---- the end --------------------------------------------------------------------
    def finish(self, status: str, reason: str, *, unsafe: Sequence[str] = (),
               safety: Sequence[str] = (), counts: Mapping[str, int] | None = None,
               hint: str | None = None) -> None:
        """The run (or the daemon's job) ended with ``status`` (done, faulted, aborted,
        interrupted, waiting): one message, which says what the instruments confirmed
        (``safety``: every instrument's line; ``unsafe``: those not confirmed)."""
        if not self.channels:
            return
        try:
            with self._lock:
                self._cancel_timer()
                self._suspension = None
            kind = "unsafe" if unsafe else "fault" if status == "faulted" else "end"
            wanted = {"fault" if status == "faulted" else "end"} | ({kind} if unsafe else set())
            if not wanted & self.on:
                return
            lines = [f"What: the run ended {status}: {reason}."]
            p = getattr(self._engine, "progress", None)
            if p is not None:
                lines.append(f"Units: {p.units_done} of {p.units_total} done.")
            if counts:
                lines.append("Counts: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
            if unsafe:
                lines.append("NOT confirmed safe: " + "; ".join(unsafe))
            elif safety:
                lines.append("Safe state confirmed: " + "; ".join(safety))
            lines.append(self._where_line(None))
            lines.append("To do: " + (hint or self._end_hint(status, bool(unsafe))))
            title = (f"{status}, rig NOT confirmed safe" if unsafe else f"run {status}"
                     if status != "faulted" else f"run faulted: {reason.split(':')[0]}")
            severity = ("failure" if unsafe or status == "faulted" else
                        "success" if status == "done" else "warning")
            self._post(kind, title, lines, severity, force=True)
        except Exception as exc:
            self.errors += 1
            log.warning("notify: the end message failed: %s", exc)

    def restarted(self, notes: Sequence[str]) -> None:
        """The daemon started: ``notes`` (`rig.daemon.recovery.recover`), the safe state
        at start first, then one decision per interrupted job. Told when a job was
        interrupted or the safe state could not be confirmed."""
        if not self.channels or not notes:
            return
        unsafe = "NOT confirmed" in notes[0]
        if len(notes) < 2 and not unsafe:
            return
        lines = [f"What: the daemon started with {len(notes) - 1} interrupted job(s) "
                 "(a crash, a power cut or a stop).", f"Safe state at start: {notes[0]}."]
        lines += [f"- {n}" for n in notes[1:]]
        lines.append(f"Sent by {self.where}.")
        lines.append("To do: " + ("check the instruments named above before anyone touches "
                                  "the cell; " if unsafe else "")
                     + "`rig status` and `rig queue` say what runs now.")
        self._post("unsafe" if unsafe else "restart",
                   "daemon restarted" + (", rig NOT confirmed safe" if unsafe else ""),
                   lines, "failure" if unsafe else "warning", force=unsafe)

    def _end_hint(self, status: str, unsafe: bool) -> str:
        first = ("check the instruments named above before anyone touches the cell; "
                 if unsafe else "")
        run_file = self._run.get("run_file")
        if status == "done":
            return first + ("nothing; the report: `rig report "
                            f"{run_file or 'RUN.h5'}`.")
        if self.daemon:
            if status == "faulted":
                return first + ("`rig status` and `rig logs` say what failed; fix it, then "
                                "`rig clear` to let the queue go on.")
            return first + "`rig status`; `rig continue` lets the queue go on."
        return first + (f"fix the cause, then `rig resume {run_file or 'RUN.h5'}` goes on "
                        "with the first unit not done.")

    # ---- formatting and fan-out ----------------------------------------------------
    def _where_line(self, unit_id: Any) -> str:
        run = self._run
        parts = []
        if run.get("job") is not None:
            parts.append(f"job {run['job']}")
        if run.get("name"):
            parts.append(f"protocol {run['name']}")
        if unit_id:
            label = self._labels.get(str(unit_id))
            parts.append(f"unit {unit_id}" + (f" ({label})" if label else ""))
        p = getattr(self._engine, "progress", None)
        if p is not None and unit_id:
            parts.append(f"{p.units_done}/{p.units_total} units done")
        if run.get("run_file"):
            parts.append(f"run file {run['run_file']}")
        return "Where: " + (", ".join(parts) or "?") + f"; sent by {self.where}."

    def _post(self, kind: str, title: str, lines: Sequence[str], severity: str, *,
              force: bool = False) -> None:
        if kind not in self.on and not force:
            return
        name = self._run.get("name")
        head = f"sonorig: {title}" + (f" [{name}]" if name else "")
        stamp = time.strftime("%Y-%m-%d %H:%M:%S %Z")
        msg = Message(kind, head, "\n".join([*lines, f"At: {stamp}."]), severity)
        for ch in self.channels:
            ch.offer(msg)

    def close(self, timeout: float = CLOSE_TIMEOUT_S) -> None:
        """Send what is left (bounded by ``timeout`` over every channel); log the counts."""
        with self._lock:
            self._cancel_timer()
        end = time.monotonic() + timeout
        for ch in self.channels:
            ch.close(max(0.1, end - time.monotonic()))
        if self.channels:
            c = self.counts
            log.info("notify: %d sent, %d failed, %d dropped, %d held back (%s)", c["sent"],
                     c["failed"], c["dropped"], c["held"], ", ".join(self.labels))


def from_options(config: NotifyConfig | None, urls: Sequence[str], **kwargs: Any
                 ) -> Notifier | None:
    """A notifier from a rig config's section and command-line URLs; None when there is
    no URL at all."""
    config = (config or NotifyConfig()).with_urls(urls)
    if not config.urls:
        return None
    return Notifier(config, **kwargs)
