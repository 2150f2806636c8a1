"""Zaber ASCII framing on the client side: build commands, parse and vet replies."""

from __future__ import annotations

from dataclasses import dataclass


def lrc(text: str) -> str:
    """Zaber LRC of ``text`` (the bytes after the start character, before ``:``)."""
    return f"{(-sum(text.encode('ascii'))) & 0xFF:02X}"


def format_command(device: int, axis: int, msg_id: int, words: str) -> bytes:
    """``/d a id words:cs`` and LF, the framing vendor clients use."""
    body = f"{device} {axis} {msg_id:02d}" + (f" {words}" if words else "")
    return f"/{body}:{lrc(body)}\n".encode("ascii")


@dataclass(frozen=True)
class Reply:
    """One ``@`` reply line."""

    device: int
    axis: int
    id: int | None
    ok: bool
    busy: bool
    flag: str  # highest-priority warning, "--" when none
    data: str


def parse_reply(line: bytes | str) -> Reply | None:
    """The reply in ``line``, or None if it is not a well-formed ``@`` line with a good checksum.

    A checksum is required: this driver always sends one, so a device answers with one.
    """
    text = line.decode("ascii", errors="replace") if isinstance(line, bytes) else line
    text = text.strip()
    if not text.startswith("@") or ":" not in text:
        return None
    body, cs = text[1:].rsplit(":", 1)
    if cs.upper() != lrc(body):
        return None
    tokens = body.split()
    try:
        device, axis = int(tokens[0]), int(tokens[1])
        rest = tokens[2:]
        msg_id = None
        if rest and rest[0].isdigit():
            msg_id = int(rest.pop(0))
        kind, status, flag = rest[0], rest[1], rest[2]
    except (IndexError, ValueError):
        return None
    if kind not in ("OK", "RJ") or status not in ("BUSY", "IDLE"):
        return None
    return Reply(device, axis, msg_id, kind == "OK", status == "BUSY", flag, " ".join(rest[3:]))
