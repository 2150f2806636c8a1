"""YAML documents that remember where each value came from.

Rig configs and protocols are written by people; an error must name the file, the line
and the key. ``load`` returns plain Python data plus a :class:`Source` that maps a key
path such as ``("stage", "port")`` to its line.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from rig.errors import ConfigError

KeyPath = tuple[Hashable, ...]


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

    def where(self, path: Sequence[Hashable]) -> str:
        """``file:line key.sub[2]`` for messages."""
        line = self.line(path)
        loc = f"{self.name}:{line}" if line is not None else self.name
        return f"{loc} {format_path(path)}" if path else loc

    def error(self, path: Sequence[Hashable], message: str) -> ConfigError:
        return ConfigError(f"{self.where(path)}: {message}")


def format_path(path: Sequence[Hashable]) -> str:
    out = ""
    for key in path:
        out += f"[{key}]" if isinstance(key, int) else (f".{key}" if out else str(key))
    return out


def _construct(node: yaml.Node, path: KeyPath, lines: dict[KeyPath, int],
               loader: yaml.SafeLoader, source: str) -> Any:
    lines[path] = node.start_mark.line + 1
    if isinstance(node, yaml.MappingNode):
        out: dict[Any, Any] = {}
        for key_node, value_node in node.value:
            key = loader.construct_object(key_node, deep=True)
            if not isinstance(key, Hashable):
                raise ConfigError(f"{source}:{key_node.start_mark.line + 1}: "
                                  f"a key must be a plain value, got {key!r}")
            if key in out:
                raise ConfigError(f"{source}:{key_node.start_mark.line + 1}: "
                                  f"key {format_path((*path, key))!r} appears twice")
            out[key] = _construct(value_node, (*path, key), lines, loader, source)
            # A person looks for the key, not for where its block value starts.
            lines[(*path, key)] = key_node.start_mark.line + 1
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_construct(item, (*path, i), lines, loader, source)
                for i, item in enumerate(node.value)]
    return loader.construct_object(node, deep=True)


def loads(text: str, name: str = "<string>") -> tuple[Any, Source]:
    """Parse one YAML document; syntax errors become ConfigError with file and line."""
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        lines: dict[KeyPath, int] = {}
        data = None if node is None else _construct(node, (), lines, loader, name)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = f":{mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{name}{line}: not valid YAML: {exc.problem or exc}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{name}: not valid YAML: {exc}") from None
    finally:
        loader.dispose()
    return data, Source(name, lines)


def load(path: str | Path) -> tuple[Any, Source]:
    """Read and parse a YAML file; a missing or unreadable file is a ConfigError."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror or exc}") from None
    return loads(text, str(path))
