"""What the engine tells of itself as it runs: one call per event."""

from __future__ import annotations

from typing import Protocol


class Events(Protocol):
    """``events(kind, message, t_s=..., **data)``: one event of the run (recorded in the
    run file's events, logged, and told to the listener) at DAQ time ``t_s`` (None: now),
    of the unit ``unit_id`` (None: the unit running); ``data`` is JSON-able."""

    def __call__(self, kind: str, message: str, /, *, t_s: float | None = None,
                 unit_id: str | None = None, **data: object) -> None: ...
