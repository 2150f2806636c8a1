"""Strict readers of Siglent SDG replies; anything unexpected is a `GarbledReply`.

An SDG answers a query with its header (the instrument's default ``CHDR SHORT``) and a
comma-separated list, numbers glued to their units::

    C1:BSWV WVTP,SQUARE,FRQ,400HZ,PERI,0.0025S,AMP,5V,AMPVRMS,2.5Vrms,OFST,0V,HLEV,2.5V,
            LLEV,-2.5V,PHSE,0,DUTY,50
    C1:OUTP ON,LOAD,HZ,PLRT,NOR
    MODE PHASE-LOCKED

A reply whose header is not the query's own (replies out of step with the queries) is
garbled, like line noise.
"""

from __future__ import annotations

import math
import re

from drivers.scpilink import identity
from rig.errors import GarbledReply

__all__ = ["bswv", "error", "identity", "mode", "outp", "quantity"]

_QUANTITY = re.compile(r"([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)([A-Za-z]*)")
_ERROR = re.compile(r'\s*([+-]?\d+)\s*,\s*"?([^"]*?)"?\s*')
_WORD = re.compile(r"[A-Z][A-Z0-9_-]*")


def _body(text: str, header: str, resource: str) -> list[str]:
    head, sep, body = text.strip().partition(" ")
    if head.upper() != header.upper() or not sep or not body:
        raise GarbledReply(f"{resource}: {header}? answered {text!r}")
    tokens = [t.strip() for t in body.split(",")]
    if not all(tokens):
        raise GarbledReply(f"{resource}: {header}? answered {text!r} (an empty field)")
    return tokens


def _pairs(tokens: list[str], text: str, header: str, resource: str) -> dict[str, str]:
    if len(tokens) % 2:
        raise GarbledReply(f"{resource}: {header}? answered {text!r} (a key without value)")
    out: dict[str, str] = {}
    for key, value in zip(tokens[::2], tokens[1::2], strict=True):
        if not _WORD.fullmatch(key) or key in out:
            raise GarbledReply(f"{resource}: {header}? answered {text!r} (key {key!r})")
        out[key] = value
    return out


def bswv(text: str, channel: int, resource: str) -> dict[str, str]:
    """``C<n>:BSWV?``: its parameters by key, values as written (units attached)."""
    header = f"C{channel}:BSWV"
    return _pairs(_body(text, header, resource), text, header, resource)


def outp(text: str, channel: int, resource: str) -> tuple[bool, float, bool]:
    """``C<n>:OUTP?``: (output on, load in ohm, math.inf for HZ; polarity inverted)."""
    header = f"C{channel}:OUTP"
    tokens = _body(text, header, resource)
    state, rest = tokens[0].upper(), _pairs(tokens[1:], text, header, resource)
    if state not in ("ON", "OFF") or set(rest) != {"LOAD", "PLRT"}:
        raise GarbledReply(f"{resource}: {header}? answered {text!r}")
    load_text, plrt = rest["LOAD"].upper(), rest["PLRT"].upper()
    if plrt not in ("NOR", "INVT"):
        raise GarbledReply(f"{resource}: {header}? answered polarity {plrt!r}")
    if load_text == "HZ":
        load = math.inf
    elif load_text.isdigit():
        load = float(load_text)
    else:
        raise GarbledReply(f"{resource}: {header}? answered load {load_text!r}")
    return state == "ON", load, plrt == "INVT"


def quantity(text: str, unit: str, resource: str, what: str) -> float:
    """A number with its unit as the SDG writes it (``400HZ``, ``-2.5V``, ``50``);
    ``unit`` "" for none. Another unit, or none where one is due, is garbled."""
    m = _QUANTITY.fullmatch(text.strip())
    if m is None or m.group(2).upper() != unit.upper():
        raise GarbledReply(f"{resource}: expected {what} in {unit or 'no unit'}, got {text!r}")
    value = float(m.group(1))
    if not math.isfinite(value):
        raise GarbledReply(f"{resource}: {what} {text!r} is not finite")
    return value


def mode(text: str, resource: str) -> str:
    """``MODE?``: ``PHASE-LOCKED`` or ``INDEPENDENT``."""
    tokens = _body(text, "MODE", resource)
    word = tokens[0].upper()
    if len(tokens) != 1 or word not in ("PHASE-LOCKED", "INDEPENDENT"):
        raise GarbledReply(f"{resource}: MODE? answered {text!r}")
    return word


def error(text: str, resource: str) -> tuple[int, str]:
    """``SYST:ERR?``: (code, text), 0 when the queue is empty (``+0, No error``; a
    quoted text, SCPI's own form, is read too)."""
    m = _ERROR.fullmatch(text)
    if m is None:
        raise GarbledReply(f"{resource}: SYST:ERR? answered {text!r}")
    return int(m.group(1)), m.group(2)
