"""A simulated SCPI instrument: its command table, error queue and common commands.

`ScpiDevice.execute` takes one message (no terminator) and returns the reply line or
None, thread-safe. Each command of a ``;`` message is executed on its own; an error in
one does not skip the others. A header without a leading ``:`` is first tried relative
to the previous command's path, as IEEE 488.2 says (``SOUR2:FREQ 400;VOLT 1`` sets
channel 2), then from the root. An error goes to the queue (`QUEUE_SIZE`; on overflow
the most recent entry gives way to -350, "Queue overflow") for the instrument's own
error query to pop (`pop_error`).

A subclass gives `reset` (the power-on settings), `command_table` (patterns such as
``"[SOURce#]:FREQuency:[CW]"`` with their setter and query) and `channel` (which channel
a header's numeric suffixes address).
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from simulators.scpi.syntax import (
    PatternNode,
    ScpiError,
    compile_pattern,
    match_header,
    parse_header,
    split_outside_quotes,
    split_unit,
)

QUEUE_SIZE = 20
Setter = Callable[[int, list[str]], None]
Query = Callable[[int, list[str]], str]


@dataclass(frozen=True)
class Command:
    pattern: tuple[PatternNode, ...]
    setter: Setter | None
    query: Query | None


class ScpiDevice:
    """The settings and error queue of one instrument; ``execute`` takes one message."""

    def __init__(self, idn: str) -> None:
        self.idn = idn
        self._lock = threading.RLock()
        self._errors: deque[tuple[int, str]] = deque()
        self._path: tuple[tuple[str, int | None], ...] = ()  # SCPI current path in a message
        self.reset()
        self._commands = [Command(compile_pattern(p), s, q) for p, s, q in self.command_table()]

    # ---- what an instrument defines ----------------------------------------------------
    def reset(self) -> None:
        """The settings after power-on and *RST (the error queue is kept)."""
        raise NotImplementedError

    def command_table(self) -> Sequence[tuple[str, Setter | None, Query | None]]:
        """(header pattern, setter, query) of every command but the common ones."""
        raise NotImplementedError

    def channel(self, suffixes: Mapping[str, int | None]) -> int:
        """The channel a command addresses, from its header's numeric suffixes (by
        short mnemonic); ScpiError -114 for one the instrument does not have."""
        return 1

    def _state(self, n: int) -> Any:
        """Channel ``n``'s output now (the caller holds the lock)."""
        raise NotImplementedError

    # ---- public -----------------------------------------------------------------
    def channel_state(self, n: int) -> Any:
        """Channel ``n``'s output, as the rest of the simulated rig reads it."""
        with self._lock:
            return self._state(n)

    def execute(self, message: str) -> str | None:
        """Run one message (no terminator); the reply line, or None when nothing is due."""
        with self._lock:
            try:
                units = split_outside_quotes(message, ";")
            except ScpiError as exc:
                self.push_error(exc.code, exc.text)
                return None
            replies = []
            self._path = ()
            for unit in units:
                if not unit.strip():
                    continue
                try:
                    reply = self._execute_unit(unit)
                except ScpiError as exc:
                    self.push_error(exc.code, exc.text)
                    continue
                if reply is not None:
                    replies.append(reply)
            return ";".join(replies) if replies else None

    @property
    def errors_queued(self) -> int:
        with self._lock:
            return len(self._errors)

    # ---- the error queue ------------------------------------------------------------
    def push_error(self, code: int, text: str) -> None:
        if len(self._errors) >= QUEUE_SIZE:
            # The most recent stored error gives way to the overflow marker.
            self._errors[-1] = (-350, "Queue overflow")
            return
        self._errors.append((code, text))

    def pop_error(self) -> tuple[int, str]:
        """The oldest error, (0, "No error") when there is none."""
        return self._errors.popleft() if self._errors else (0, "No error")

    # ---- machinery -----------------------------------------------------------------
    def _execute_unit(self, unit: str) -> str | None:
        head_text, param_text = split_unit(unit)
        header = parse_header(head_text)
        params = [p.strip() for p in split_outside_quotes(param_text, ",")] if param_text else []
        if header.common:
            return self.common(header.nodes[0][0], header.query, params)
        tries = [header.nodes]
        if self._path and not head_text.startswith(":"):
            tries.insert(0, self._path + header.nodes)
        command, suffixes, nodes = self._lookup(tries)
        self._path = nodes[:-1]
        channel = self.channel(suffixes)
        handler = command.query if header.query else command.setter
        if handler is None:
            raise ScpiError(-113)
        return handler(channel, params)

    def _lookup(self, tries: list) -> tuple[Command, dict[str, int | None], tuple]:
        for nodes in tries:
            for command in self._commands:
                suffixes = match_header(command.pattern, nodes)
                if suffixes is not None:
                    return command, suffixes, nodes
        raise ScpiError(-113)

    def common(self, name: str, query: bool, params: list[str]) -> str | None:
        """The IEEE 488.2 common commands (``*IDN?``, ``*RST``, ``*CLS`` ...)."""
        if params:
            raise ScpiError(-108)
        if name == "*IDN" and query:
            return self.idn
        if name == "*OPC":
            return "1" if query else None
        if name == "*RST" and not query:
            self.reset()
            return None
        if name == "*CLS" and not query:
            self._errors.clear()
            return None
        if name in ("*WAI", "*TRG") and not query:
            return None
        if name in ("*ESR", "*STB", "*TST") and query:
            return "+0"
        raise ScpiError(-113)
