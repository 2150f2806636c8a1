"""YAML documents that remember where each value came from, read defensively.

Rig configs and protocols are written by people; an error must name the file, the line
and the key. ``load`` returns plain Python data plus a :class:`Source` that maps a key
path such as ``("stage", "port")`` to its line.

They are also input from outside (a protocol submitted to the daemon, a ``rig:`` that
points anywhere), so the loader refuses, as a ConfigError with ``file:line``, before
any of it can cost much: a file over :data:`MAX_BYTES`, bytes that are not UTF-8,
nesting deeper than :data:`MAX_DEPTH`, more than :data:`MAX_NODES` keys and values once
aliases are expanded (an alias bomb), any tag beyond YAML's core types (``!!python/...``,
``!!binary``, ``!custom``), keys longer than :data:`MAX_KEY_CHARS` and integers that do
not fit in 64 bits. Data is built from the parser's event stream by a loop, never by
PyYAML's recursive composer and constructor.
"""

from __future__ import annotations

import os
import stat
from collections.abc import Hashable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from yaml import events as ev

from rig.errors import ConfigError

KeyPath = tuple[Hashable, ...]

MAX_BYTES = 1 << 20  # 1 MiB: the largest protocol of the library is 3 kB
MAX_DEPTH = 32  # nested mappings and lists; a protocol uses about 10
MAX_NODES = 100_000  # keys and values in the document, aliases expanded
MAX_KEY_CHARS = 256
INT64_MIN, INT64_MAX = -(2**63), 2**63 - 1  # what HDF5 and numpy store without loss

_CORE = "tag:yaml.org,2002:"
_STR, _INT, _FLOAT, _BOOL, _NULL = (_CORE + t for t in ("str", "int", "float", "bool", "null"))
_SEQ, _MAP = _CORE + "seq", _CORE + "map"
_SCALAR_TAGS = (_STR, _INT, _FLOAT, _BOOL, _NULL)
_NON_SPECIFIC = (None, "!")
# The SafeLoader's resolver also finds these in plain scalars; they stay text here.
_AS_TEXT = (_CORE + "timestamp", _CORE + "merge", _CORE + "value")
_Parser = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml: 20x faster events


@dataclass(frozen=True)
class Source:
    """Where a document came from, and the line of every key path in it."""

    name: str
    lines: dict[KeyPath, int] = field(default_factory=dict)

    def line(self, path: Sequence[Hashable]) -> int | None:
        """Line (1-based) of ``path``, or of its nearest enclosing entry."""
        path = tuple(path)
        while path:
            if path in self.lines:
                return self.lines[path]
            path = path[:-1]
        return self.lines.get((), None)

    def location(self, path: Sequence[Hashable]) -> str:
        """``file:line`` of ``path``, without the key (for keys not safe to quote)."""
        line = self.line(path)
        return f"{self.name}:{line}" if line is not None else self.name

    def where(self, path: Sequence[Hashable]) -> str:
        """``file:line key.sub[2]`` for messages."""
        loc = self.location(path)
        return f"{loc} {format_path(path)}" if path else loc

    def error(self, path: Sequence[Hashable], message: str) -> ConfigError:
        return ConfigError(f"{self.where(path)}: {message}")


def format_path(path: Sequence[Hashable]) -> str:
    out = ""
    for key in path:
        out += f"[{key}]" if isinstance(key, int) else (f".{key}" if out else str(key))
    return out


def _shown_tag(tag: str) -> str:
    short = "!!" + tag[len(_CORE):] if tag.startswith(_CORE) else tag
    return short if len(short) <= 60 else short[:57] + "..."


class _Frame:
    """A mapping or list being built, with what its next event means."""

    __slots__ = ("anchor", "key", "key_line", "path", "value")

    def __init__(self, value: dict | list, path: KeyPath, anchor: str | None) -> None:
        self.value, self.path, self.anchor = value, path, anchor
        self.key: Any = _NO_KEY
        self.key_line = 0


_NO_KEY = object()


class _Builder:
    """Python data and the line of every key path, from a stream of parser events."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.lines: dict[KeyPath, int] = {}
        self.anchors: dict[str, tuple[Any, KeyPath]] = {}
        self.stack: list[_Frame] = []
        self.nodes = 0
        self.root: Any = None
        self.constructor = yaml.constructor.SafeConstructor()
        self.resolver = yaml.resolver.Resolver()

    def fail(self, line: int, path: KeyPath | None, message: str) -> ConfigError:
        shown = format_path(path or ()) if path is None or len(path) <= 8 else (
            format_path(path[:6]) + "...")
        where = f"{self.name}:{line}" + (f" {shown}" if shown else "")
        return ConfigError(f"{where}: {message}")

    def count(self, line: int, path: KeyPath | None) -> None:
        self.nodes += 1
        if self.nodes > MAX_NODES:
            raise self.fail(line, path, f"more than {MAX_NODES} keys and values (aliases "
                            "expanded): no config is that large; an alias bomb?")

    def run(self, parser: Any) -> Any:
        documents = 0
        while parser.check_event():
            event = parser.get_event()
            line = event.start_mark.line + 1
            if isinstance(event, ev.DocumentStartEvent):
                documents += 1
                if documents > 1:
                    raise self.fail(line, None, "a second YAML document ('---'): a config "
                                    "is one document")
            elif isinstance(event, ev.ScalarEvent):
                self.scalar(event, line)
            elif isinstance(event, ev.AliasEvent):
                self.alias(event, line)
            elif isinstance(event, ev.SequenceStartEvent | ev.MappingStartEvent):
                self.start(event, line)
            elif isinstance(event, ev.SequenceEndEvent | ev.MappingEndEvent):
                frame = self.stack.pop()
                if frame.anchor is not None:
                    self.anchors[frame.anchor] = (frame.value, frame.path)
                self.attach(frame.value)
        return self.root

    # -- where the next node goes ------------------------------------------------------
    def at_key(self) -> bool:
        return bool(self.stack) and isinstance(self.stack[-1].value, dict) \
            and self.stack[-1].key is _NO_KEY

    def child_path(self) -> KeyPath:
        if not self.stack:
            return ()
        top = self.stack[-1]
        if isinstance(top.value, list):
            return (*top.path, len(top.value))
        return (*top.path, top.key)

    def attach(self, value: Any) -> None:
        if not self.stack:
            self.root = value
            return
        top = self.stack[-1]
        if isinstance(top.value, list):
            top.value.append(value)
            return
        top.value[top.key] = value
        # A person looks for the key, not for where its block value starts.
        self.lines[(*top.path, top.key)] = top.key_line
        top.key = _NO_KEY

    def set_key(self, key: Any, line: int) -> None:
        top = self.stack[-1]
        if isinstance(key, dict | list):
            raise self.fail(line, top.path, "a key must be a plain value, not a mapping or "
                            "a list")
        if isinstance(key, str) and len(key) > MAX_KEY_CHARS:
            raise self.fail(line, top.path, f"a key of {len(key)} characters (at most "
                            f"{MAX_KEY_CHARS})")
        if key in top.value:
            raise self.fail(line, None, f"key {format_path((*top.path, key))!r} appears twice")
        top.key, top.key_line = key, line

    # -- events ------------------------------------------------------------------------
    def start(self, event: ev.CollectionStartEvent, line: int) -> None:
        is_map = isinstance(event, ev.MappingStartEvent)
        if self.at_key():
            raise self.fail(line, self.stack[-1].path, "a key must be a plain value, not a "
                            "mapping or a list")
        path = self.child_path()
        if event.tag not in (*_NON_SPECIFIC, _MAP if is_map else _SEQ):
            raise self.fail(line, path, f"the tag {_shown_tag(event.tag)} is not allowed: "
                            "only YAML's core types (str, int, float, bool, null, seq, map)")
        if len(path) + 1 > MAX_DEPTH:
            raise self.fail(line, path, f"nested more than {MAX_DEPTH} levels deep")
        self.count(line, path)
        self.lines[path] = line
        self.stack.append(_Frame({} if is_map else [], path, event.anchor))

    def scalar(self, event: ev.ScalarEvent, line: int) -> None:
        key = self.at_key()
        path = self.stack[-1].path if key else self.child_path()
        self.count(line, path)
        value = self.construct(event, line, path)
        if event.anchor is not None:
            self.anchors[event.anchor] = (value, path)
        if key:
            self.set_key(value, line)
            return
        self.lines[path] = line
        self.attach(value)

    def alias(self, event: ev.AliasEvent, line: int) -> None:
        key = self.at_key()
        path = self.stack[-1].path if key else self.child_path()
        name = str(event.anchor)[:60]
        if event.anchor not in self.anchors:
            inside = any(f.anchor == event.anchor for f in self.stack)
            raise self.fail(line, path, f"alias *{name} " + (
                "refers to a node that contains it" if inside else "has no anchor &" + name +
                " before it"))
        value, origin = self.anchors[event.anchor]
        if key:
            self.count(line, path)
            self.set_key(value, line)
            return
        copy = self.copy(value, origin, path, line)
        self.lines[path] = line
        self.attach(copy)

    def copy(self, value: Any, origin: KeyPath, path: KeyPath, line: int) -> Any:
        """A fresh copy of an anchored node at ``path``; each of its nodes counts, and its
        lines are those where the anchored node is written."""
        self.count(line, path)
        if origin in self.lines:
            self.lines[path] = self.lines[origin]
        if isinstance(value, dict | list):
            if len(path) + 1 > MAX_DEPTH:
                raise self.fail(line, path, f"nested more than {MAX_DEPTH} levels deep once "
                                "aliases are expanded")
            if isinstance(value, dict):
                out = {}
                for k, v in value.items():
                    self.count(line, path)  # the key, as when it was read
                    out[k] = self.copy(v, (*origin, k), (*path, k), line)
                return out
            return [self.copy(v, (*origin, i), (*path, i), line) for i, v in enumerate(value)]
        return value

    def construct(self, event: ev.ScalarEvent, line: int, path: KeyPath) -> Any:
        tag = event.tag
        if tag in _NON_SPECIFIC:
            plain = event.implicit[0] and tag is None
            tag = (self.resolver.resolve(yaml.ScalarNode, event.value, (True, False))
                   if plain else _STR)
            if tag in _AS_TEXT:
                tag = _STR  # a date stays the text written; '<<' merges nothing
        elif tag not in _SCALAR_TAGS:
            raise self.fail(line, path, f"the tag {_shown_tag(tag)} is not allowed: only "
                            "YAML's core types (str, int, float, bool, null, seq, map)")
        if tag == _STR:
            return event.value
        if tag == _INT and len(event.value) > 70:  # longer than any 64-bit integer's text
            raise self.fail(line, path, f"the integer {event.value[:40]!r}... does not fit "
                            f"in 64 bits ({INT64_MIN} .. {INT64_MAX})")
        node = yaml.ScalarNode(tag, event.value, event.start_mark,  # type: ignore[arg-type]
                               event.end_mark, event.style)  # type: ignore[arg-type]
        build = {_INT: self.constructor.construct_yaml_int,
                 _FLOAT: self.constructor.construct_yaml_float,
                 _BOOL: self.constructor.construct_yaml_bool,
                 _NULL: self.constructor.construct_yaml_null}[tag]
        try:
            value = build(node)
        except (ValueError, KeyError, TypeError, OverflowError, yaml.YAMLError):
            text = event.value if len(event.value) <= 40 else event.value[:37] + "..."
            raise self.fail(line, path, f"{text!r} is not a valid {_shown_tag(tag)}") from None
        if isinstance(value, int) and not isinstance(value, bool) and not (
                INT64_MIN <= value <= INT64_MAX):
            raise self.fail(line, path, f"the integer {event.value[:40]!r} does not fit in 64 "
                            f"bits ({INT64_MIN} .. {INT64_MAX})")
        return value


def _line_of_char(text: str, char: str | None) -> int | None:
    if not char:
        return None
    index = text.find(char)
    return None if index < 0 else text.count("\n", 0, index) + 1


def loads(text: str, name: str = "<string>") -> tuple[Any, Source]:
    """Parse one YAML document; every problem becomes a ConfigError with file and line."""
    try:
        size = len(text.encode("utf-8"))
    except UnicodeEncodeError as exc:  # lone surrogates: bytes decoded with an escape
        line = text.count("\n", 0, exc.start) + 1
        raise ConfigError(f"{name}:{line}: not UTF-8 text (an undecodable byte on this "
                          "line): save the file as UTF-8") from None
    if size > MAX_BYTES:
        raise _too_large(name, text.encode("utf-8")[:MAX_BYTES + 1])
    builder = _Builder(name)
    parser = _Parser(text)
    try:
        data = builder.run(parser)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f":{mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{name}{where}: not valid YAML: {exc.problem or exc}") from None
    except yaml.reader.ReaderError as exc:  # a control character (no mark, a position)
        char = chr(exc.character) if isinstance(exc.character, int) else exc.character
        at = _line_of_char(text, char)
        raise ConfigError(f"{name}{'' if at is None else f':{at}'}: not valid YAML: the "
                          f"character #x{ord(char or chr(0)):04x} is not allowed in YAML "
                          "text") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{name}: not valid YAML: {exc}") from None
    finally:
        parser.dispose()
    return data, Source(name, builder.lines)


def _too_large(name: str, head: bytes) -> ConfigError:
    line = head[:MAX_BYTES].count(b"\n") + 1
    return ConfigError(f"{name}:{line}: larger than {MAX_BYTES} bytes (1 MiB), the most a "
                       "protocol or config may be (the limit falls on this line)")


def read_text(path: str | Path) -> str:
    """The text of a config file: a regular file of at most :data:`MAX_BYTES` of UTF-8.

    Anything else (missing, unreadable, a directory, a device or a pipe that would never
    end, too large, not UTF-8) is a ConfigError naming the file, and the line where one
    is meaningful; the file's contents are never quoted.
    """
    path = Path(path)
    try:
        info = os.stat(path)
        if not stat.S_ISREG(info.st_mode):
            raise ConfigError(f"{path}: not a regular file (a directory, a device or a pipe):"
                              " a config is a YAML file")
        # O_NONBLOCK: a file swapped for a FIFO since the stat cannot hang the open.
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        with os.fdopen(fd, "rb") as f:
            if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
                raise ConfigError(f"{path}: not a regular file: a config is a YAML file")
            raw = f.read(MAX_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except ValueError:  # a NUL in the path, from a "\0" escape in a YAML string
        raise ConfigError(f"{str(path)[:200]!r}: cannot read: a path cannot hold a NUL "
                          "character") from None
    if len(raw) > MAX_BYTES:
        raise _too_large(str(path), raw)
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        column = exc.start - (raw.rfind(b"\n", 0, exc.start) + 1) + 1
        raise ConfigError(f"{path}:{line}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at "
                          f"column {column}): save the file as UTF-8") from None


def load(path: str | Path) -> tuple[Any, Source]:
    """Read and parse a YAML file; every problem is a ConfigError naming the file."""
    return loads(read_text(path), str(path))
