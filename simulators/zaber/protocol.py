"""Zaber ASCII framing on the device side: parse a command line, format replies.

Pure functions, no I/O. Checksum policy: a command whose checksum does not match is
ignored (no reply), as a device does with a corrupted frame; the client times out and
resends.
"""

from __future__ import annotations

from dataclasses import dataclass


def lrc(text: str) -> str:
    """Zaber LRC of the bytes between the start character and ``:``, two hex digits."""
    return f"{(-sum(text.encode('ascii'))) & 0xFF:02X}"


@dataclass(frozen=True)
class Command:
    """One parsed command line; ``id`` is None when the client sent no message id."""

    device: int
    axis: int
    id: int | None
    words: tuple[str, ...]
    checksummed: bool


class BadFrame(ValueError):
    """The line is not a command addressed in the ASCII protocol (or fails its checksum)."""


class BadMessageId(ValueError):
    """The message id is present but not 0..99; carries what parsed so far."""

    def __init__(self, device: int, axis: int, checksummed: bool) -> None:
        super().__init__("message id out of range 0..99")
        self.device = device
        self.axis = axis
        self.checksummed = checksummed


def parse_command(line: str) -> Command:
    """Parse ``/[device] [axis] [id] [words][:cs]`` (line end already stripped)."""
    line = line.strip()
    if not line.startswith("/"):
        raise BadFrame(f"no start character in {line!r}")
    body = line[1:]
    checksummed = False
    if ":" in body:
        body, cs = body.rsplit(":", 1)
        if cs.strip().upper() != lrc(body):
            raise BadFrame(f"checksum {cs!r} does not match {lrc(body)}")
        checksummed = True
    tokens = body.split()
    numbers: list[str] = []
    while tokens and tokens[0].isdigit() and len(numbers) < 3:
        numbers.append(tokens.pop(0))
    device = int(numbers[0]) if numbers else 0
    axis = int(numbers[1]) if len(numbers) > 1 else 0
    msg_id = int(numbers[2]) if len(numbers) > 2 else None
    if msg_id is not None and msg_id > 99:
        raise BadMessageId(device, axis, checksummed)
    return Command(device, axis, msg_id, tuple(tokens), checksummed)


def _finish(kind: str, fields: list[str], checksummed: bool) -> str:
    text = " ".join(fields)
    if checksummed:
        text += ":" + lrc(text)
    return kind + text + "\r\n"


def format_reply(
    device: int,
    axis: int,
    msg_id: int | None,
    ok: bool,
    busy: bool,
    flag: str,
    data: str,
    *,
    checksummed: bool,
) -> str:
    """``@dd a [id] OK|RJ BUSY|IDLE flag data`` with CR LF."""
    fields = [f"{device:02d}", str(axis)]
    if msg_id is not None:
        fields.append(f"{msg_id:02d}")
    fields += ["OK" if ok else "RJ", "BUSY" if busy else "IDLE", flag or "--", data]
    return _finish("@", fields, checksummed)


def format_info(device: int, axis: int, msg_id: int | None, text: str, *, checksummed: bool) -> str:
    fields = [f"{device:02d}", str(axis)]
    if msg_id is not None:
        fields.append(f"{msg_id:02d}")
    fields.append(text)
    return _finish("#", fields, checksummed)


def format_alert(device: int, axis: int, busy: bool, flag: str) -> str:
    fields = [f"{device:02d}", str(axis), "BUSY" if busy else "IDLE", flag or "--"]
    return _finish("!", fields, False)
