"""SCPI message syntax as an IEEE 488.2 instrument parses it: units, headers, parameters.

Pure functions, no instrument state, so they can be property-tested alone; shared by
every simulated SCPI instrument (the 33522B, the Siglent SDG).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

# Standard SCPI error texts (an instrument may add detail after a ';').
ERROR_TEXT = {
    0: "No error",
    -102: "Syntax error",
    -108: "Parameter not allowed",
    -109: "Missing parameter",
    -113: "Undefined header",
    -114: "Header suffix out of range",
    -131: "Invalid suffix",
    -141: "Invalid character data",
    -221: "Settings conflict",
    -222: "Data out of range",
    -224: "Illegal parameter value",
    -350: "Queue overflow",
}


class ScpiError(Exception):
    """A command error the instrument queues for SYST:ERR?."""

    def __init__(self, code: int, detail: str = "") -> None:
        text = ERROR_TEXT[code] + (f";{detail}" if detail else "")
        super().__init__(f"{code},{text}")
        self.code = code
        self.text = text


def split_outside_quotes(text: str, sep: str) -> list[str]:
    """Split at ``sep`` except inside "..." or '...' strings."""
    parts: list[str] = []
    current: list[str] = []
    quote = ""
    for ch in text:
        if quote:
            current.append(ch)
            if ch == quote:
                quote = ""
        elif ch in "\"'":
            quote = ch
            current.append(ch)
        elif ch == sep:
            parts.append("".join(current))
            current = []
        else:
            current.append(ch)
    if quote:
        raise ScpiError(-102, "unterminated string")
    parts.append("".join(current))
    return parts


_HEADER = re.compile(r":?[A-Za-z_][A-Za-z0-9_]*(?::[A-Za-z_][A-Za-z0-9_]*)*\??")
_COMMON = re.compile(r"\*[A-Za-z]+\??")
_NODE = re.compile(r"([A-Za-z_]+?)(\d*)")


@dataclass(frozen=True)
class Header:
    """A parsed program header: nodes as (upper mnemonic, numeric suffix or None)."""

    nodes: tuple[tuple[str, int | None], ...]
    query: bool
    common: bool = False


def split_unit(unit: str) -> tuple[str, str]:
    """One command of a message -> (header text, parameter text)."""
    unit = unit.strip()
    match = re.match(r"(\S+)(?:\s+(.*))?$", unit, re.DOTALL)
    if match is None:
        raise ScpiError(-102)
    return match.group(1), (match.group(2) or "").strip()


def parse_header(text: str) -> Header:
    if _COMMON.fullmatch(text):
        query = text.endswith("?")
        return Header(((text.rstrip("?").upper(), None),), query, common=True)
    if not _HEADER.fullmatch(text):
        raise ScpiError(-102, f"bad header {text[:20]!r}")
    query = text.endswith("?")
    nodes = []
    for word in text.rstrip("?").lstrip(":").split(":"):
        m = _NODE.fullmatch(word)
        if m is None:  # digits inside a mnemonic
            raise ScpiError(-113)
        nodes.append((m.group(1).upper(), int(m.group(2)) if m.group(2) else None))
    return Header(tuple(nodes), query)


@dataclass(frozen=True)
class PatternNode:
    long: str  # e.g. "SOURce": upper-case letters are the short form
    optional: bool
    takes_suffix: bool

    @property
    def short(self) -> str:
        return "".join(c for c in self.long if c.isupper() or c.isdigit())

    def accepts(self, word: str, suffix: int | None) -> bool:
        if suffix is not None and not self.takes_suffix:
            return False
        return word in (self.short, self.long.upper())


def compile_pattern(text: str) -> tuple[PatternNode, ...]:
    """``"[SOURce#]:FREQuency:[CW]"``: brackets optional, ``#`` a channel suffix."""
    nodes = []
    for token in text.split(":"):
        optional = token.startswith("[")
        token = token.strip("[]")
        suffix = token.endswith("#")
        nodes.append(PatternNode(token.rstrip("#"), optional, suffix))
    return tuple(nodes)


def match_header(
    pattern: Sequence[PatternNode], nodes: Sequence[tuple[str, int | None]]
) -> dict[str, int | None] | None:
    """Suffixes by short mnemonic when ``nodes`` spell ``pattern``, else None."""

    def walk(i: int, j: int, found: dict[str, int | None]) -> dict[str, int | None] | None:
        if i == len(pattern):
            return found if j == len(nodes) else None
        p = pattern[i]
        if j < len(nodes) and p.accepts(*nodes[j]):
            got = walk(i + 1, j + 1, {**found, p.short: nodes[j][1]})
            if got is not None:
                return got
        return walk(i + 1, j, found) if p.optional else None

    return walk(0, 0, {})


_NUMBER = re.compile(r"([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE]\s*[+-]?\d+)?)\s*([A-Za-z]*)")
_CHAR_DATA = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,11}")
SPECIAL_NUMBERS = {"MIN": "MIN", "MINIMUM": "MIN", "MAX": "MAX", "MAXIMUM": "MAX",
                   "DEF": "DEF", "DEFAULT": "DEF"}


def parse_number(token: str, suffixes: Mapping[str, float] | None = None) -> float | str:
    """A decimal numeric parameter in SI units, or "MIN" / "MAX" / "DEF".

    ``suffixes`` maps allowed upper-case unit suffixes to their multiplier.
    """
    token = token.strip()
    if not token:
        raise ScpiError(-109)
    special = SPECIAL_NUMBERS.get(token.upper())
    if special is not None:
        return special
    m = _NUMBER.fullmatch(token)
    if m is None:
        if _CHAR_DATA.fullmatch(token):
            raise ScpiError(-224, f"{token!r} is not a number")
        raise ScpiError(-102, f"bad number {token[:20]!r}")
    value = float(m.group(1).replace(" ", ""))
    if not math.isfinite(value):
        raise ScpiError(-222)
    unit = m.group(2).upper()
    if unit:
        if not suffixes or unit not in suffixes:
            raise ScpiError(-131, unit)
        value *= suffixes[unit]
    return value


def parse_choice(token: str, options: Sequence[str]) -> str:
    """Character data matching one of ``options`` (long forms) -> its short form."""
    token = token.strip()
    if not token:
        raise ScpiError(-109)
    if not _CHAR_DATA.fullmatch(token):
        raise ScpiError(-141)
    word = token.upper()
    for option in options:
        node = PatternNode(option, False, False)
        if word in (node.short, option.upper()):
            return node.short
    raise ScpiError(-224, token)


def parse_bool(token: str) -> bool:
    token = token.strip()
    if not token:
        raise ScpiError(-109)
    word = token.upper()
    if word in ("ON", "OFF"):
        return word == "ON"
    number = _NUMBER.fullmatch(token)
    if number is not None and not number.group(2):
        return round(float(token)) != 0
    if _CHAR_DATA.fullmatch(token):
        raise ScpiError(-224, token)
    raise ScpiError(-141)


def format_nr3(value: float) -> str:
    """NR3 as the 33500 series answers: ``+4.00000000000000E+02``."""
    return f"{value:+.14E}"
