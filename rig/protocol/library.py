"""The protocol library shipped with sonorig: ``rig run demo --sim`` finds
``demo.yaml`` there when no such file is in the current directory."""

from __future__ import annotations

from pathlib import Path

from rig.protocol.rigload import LIBRARY


def names() -> list[str]:
    """The library's protocols, by name."""
    return sorted(p.stem for p in LIBRARY.glob("*.yaml"))


def resolve(given: Path) -> Path:
    """``given`` when it is a file (or names a path), else the library's protocol of
    that name (``demo`` or ``demo.yaml``), else ``given`` unchanged (its loader then
    says it is missing)."""
    if given.exists() or len(given.parts) != 1:
        return given
    stem = given.name.removesuffix(".yaml").removesuffix(".yml")
    candidate = LIBRARY / f"{stem}.yaml"
    return candidate if candidate.is_file() else given
