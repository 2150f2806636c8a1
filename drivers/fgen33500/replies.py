"""Strict readers of 33500-series replies: anything unexpected is a garbled reply
(`rig.errors.GarbledReply`)."""

from __future__ import annotations

import math
import re

from drivers.scpilink import identity
from rig.errors import GarbledReply

__all__ = ["GarbledReply", "boolean", "enum", "error", "identity", "number", "split_fields"]

INF_LOAD_READ = 9.9e37
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_ERROR = re.compile(r'([+-]?\d+),"([^"]*)"')
_ENUM = re.compile(r"[A-Z][A-Z0-9]*")


def split_fields(reply: str, expected: int, resource: str) -> list[str]:
    """A compound reply's ';'-joined fields (a ';' inside quotes is text)."""
    fields: list[str] = []
    current: list[str] = []
    quoted = False
    for ch in reply:
        if ch == '"':
            quoted = not quoted
        if ch == ";" and not quoted:
            fields.append("".join(current))
            current = []
        else:
            current.append(ch)
    fields.append("".join(current))
    if len(fields) != expected:
        raise GarbledReply(f"{resource}: expected {expected} answers, got {reply!r}")
    return fields


def number(text: str, resource: str) -> float:
    text = text.strip()
    if not _NUMBER.fullmatch(text):
        raise GarbledReply(f"{resource}: expected a number, got {text!r}")
    value = float(text)
    return math.inf if value >= INF_LOAD_READ else value


def boolean(text: str, resource: str) -> bool:
    text = text.strip()
    if text not in ("0", "1"):
        raise GarbledReply(f"{resource}: expected 0 or 1, got {text!r}")
    return text == "1"


def enum(text: str, resource: str) -> str:
    text = text.strip()
    if not _ENUM.fullmatch(text):
        raise GarbledReply(f"{resource}: expected a keyword, got {text!r}")
    return text


def error(text: str, resource: str) -> tuple[int, str]:
    m = _ERROR.fullmatch(text.strip())
    if m is None:
        raise GarbledReply(f"{resource}: SYST:ERR? answered {text!r}")
    return int(m.group(1)), m.group(2)
