"""A raw SCPI session through pyvisa(-py), shared by the function-generator drivers.

LF-terminated messages, opened lazily, every reply waited for at most the session's
time-out; on a dead link (a socket error or a VISA time-out) the session is closed,
reopened once and the action run again (the drivers' batches are idempotent settings),
then `LinkDown` names the resource and what to check. A reply that is not ASCII, or
does not parse, is a `GarbledReply`: the session is closed, since the stream may be out
of step with the queries, and the next action starts a fresh one.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Callable, Iterator
from typing import Any, TypeVar

import pyvisa
import pyvisa.errors

from drivers.roles import Identity
from rig.errors import GarbledReply, LinkDown

log = logging.getLogger(__name__)
T = TypeVar("T")

# pyvisa-py reports a dead socket as either of these; both mean "close and reopen".
LINK_ERRORS = (OSError, pyvisa.errors.VisaIOError)


class ScpiLink:
    """The session to one instrument at VISA ``resource``.

    ``what`` names the instrument in errors ("the function generator"); ``advice`` is
    what to check when it does not answer.
    """

    def __init__(self, resource: str, timeout_s: float,
                 resource_manager: pyvisa.ResourceManager | None = None, *,
                 what: str = "the instrument", advice: str = "") -> None:
        self.resource = resource
        self.what = what
        self.advice = advice
        self._rm = resource_manager
        self._res: Any = None
        self._timeout_s = timeout_s  # of every reply; shorter in a safe state

    # ---- messages (inside `run`) -------------------------------------------------------
    def write(self, message: str) -> None:
        self._res.write(message)

    def query(self, message: str) -> str:
        try:
            return str(self._res.query(message))
        except UnicodeDecodeError as exc:
            raise GarbledReply(f"{self.resource}: non-ASCII reply to {message!r}") from exc

    # ---- life cycle ---------------------------------------------------------------------
    def close(self) -> None:
        res, self._res = self._res, None
        if res is not None:
            try:
                res.close()
            except Exception as exc:  # closing a dead session must not mask the cause
                log.debug("closing %s: %s", self.resource, exc)

    def _open(self) -> None:
        if self._res is not None:
            return
        if self._rm is None:
            self._rm = pyvisa.ResourceManager("@py")
        self._res = self._rm.open_resource(
            self.resource, read_termination="\n", write_termination="\n",
            timeout=round(self._timeout_s * 1000))

    @contextlib.contextmanager
    def reply_timeout(self, seconds: float) -> Iterator[None]:
        """Wait at most ``seconds`` for each reply inside the block (a reopen too)."""
        before = self._timeout_s
        self._timeout_s = min(before, seconds)
        try:
            self._apply_timeout()
            yield
        finally:
            self._timeout_s = before
            self._apply_timeout()

    def _apply_timeout(self) -> None:
        if self._res is not None:
            try:
                self._res.timeout = round(self._timeout_s * 1000)
            except Exception as exc:  # a dead session: the next use reopens it anyway
                log.debug("setting the timeout of %s: %s", self.resource, exc)

    def run(self, action: Callable[[], T]) -> T:
        """Run ``action``; on a dead link close, reopen once and rerun it, then give up
        with LinkDown."""
        for attempt in (1, 2):
            try:
                self._open()
                return action()
            except GarbledReply:
                self.close()  # the stream may be out of step with our queries
                raise
            except LINK_ERRORS as exc:
                self.close()
                if attempt == 2:
                    raise LinkDown(
                        f"{self.resource}: {self.what} does not answer after a reconnect "
                        f"({type(exc).__name__}: {exc}). {self.advice}") from exc
                log.warning("%s: link lost (%s); reconnecting once", self.resource, exc)
        raise AssertionError("unreachable")


def identity(text: str, resource: str) -> Identity:
    """The IEEE 488.2 ``*IDN?`` reply: vendor, model, serial, firmware."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 4 or not all(parts) or not all(p.isprintable() for p in parts):
        raise GarbledReply(f"{resource}: *IDN? answered {text!r}")
    return Identity(*parts)
