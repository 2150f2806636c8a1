"""The error of an invalid protocol."""

from __future__ import annotations

from rig.errors import ConfigError


class ProtocolError(ConfigError):
    """A protocol is invalid. ``problems`` holds every problem found, each
    ``file:line key: message``; the message of the exception is all of them, one a line."""

    def __init__(self, problems: list[str], total: int | None = None) -> None:
        super().__init__("\n".join(problems))
        self.problems = list(problems)
        self.total = len(self.problems) if total is None else total  # beyond those listed
