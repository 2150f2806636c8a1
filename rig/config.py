"""The rig config: which instruments, where they are, their calibrations and limits.

One YAML file per rig (``protocols/rigs/lab.yaml`` for the real one, ``sim.yaml`` for the
simulated one). Each instrument section names its model (``model: keysight-33500b``;
without it, the rig's original instrument) and is validated by that model's config
class, found in the driver registry (`drivers.registry`); the ``cell`` section holds
the apparatus numbers the protocol checks need. Every error names the file, the line
and the key.

Addresses that are only known at run time (the simulated rig's ports) are written
``${name}`` and filled from an endpoints JSON file, the one ``rig sim serve
--ports-file`` writes; its path is the top-level ``endpoints`` key (relative to the
YAML file) or the ``endpoints`` argument of :func:`load_rig_config`.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from scipy.constants import g as scipy_g

from drivers.registry import DEFAULTS, read_section
from rig.errors import ConfigError
from rig.units import to_si
from rig.yamlsource import Source, load, read_text

STANDARD_GRAVITY = scipy_g  # m/s^2 (scipy.constants: one value everywhere)
_PLACEHOLDER = re.compile(r"\$\{([A-Za-z_][A-Za-z0-9_.]*)\}")
#: A value still to be entered in a rig template: ``"REPLACE: what to put here"``.
_REPLACE = re.compile(r"\s*REPLACE\b\s*:?(.*)\Z", re.S)
_SECTION_LIKE = re.compile(r"[A-Za-z_][A-Za-z0-9_-]{0,31}")  # safe to quote back
SECTIONS = ("rig", "endpoints", "generator", "stage", "daq", "cell", "notify")


@dataclass(frozen=True)
class CellConfig:
    """Apparatus numbers (SI) that limits and derived quantities need."""

    wire_surface: float = 6e-5  # m^2, outer surface of the wire in the packing
    wire_depth: float = 0.013  # m
    grain_diameter: float = 1.2e-3  # m
    grain_density: float = 2600.0  # kg/m^3
    mass_light: float = 0.2  # kg, M1
    mass_heavy: float = 0.5  # kg, M2, rests on the force probe
    probe_stiffness: float = 1e5  # N/m
    cell_length: float = 0.19  # m, inner horizontal section L x W
    cell_width: float = 0.023  # m
    grain_mass: float | None = None  # kg of beads: with L, W gives phi from the lid height
    lid_offset: float = 0.0  # m, lid height reading minus the bed's height

    @property
    def force_limit(self) -> float:
        """(M2 - M1) g: a drag above it lifts M2 off the probe and the reading is lost."""
        return (self.mass_heavy - self.mass_light) * STANDARD_GRAVITY


_CELL_UNITS = {"wire_surface": "m**2", "wire_depth": "m", "grain_diameter": "m",
               "grain_density": "kg/m**3", "mass_light": "kg", "mass_heavy": "kg",
               "probe_stiffness": "N/m", "cell_length": "m", "cell_width": "m",
               "grain_mass": "kg", "lid_offset": "m"}


@dataclass(frozen=True)
class RigConfig:
    """A validated rig config. Each instrument section is its model's config (e.g.
    `drivers.fgen33500.GeneratorConfig` for ``keysight-33500b``), None when absent;
    ``models`` says which model each section is (`model`)."""

    name: str
    path: Path
    generator: Any  # the generator's config (max_drive_vpp, frequency, ...) or None
    stage: Any  # the stage's config (max_velocity_m_s, travel_min_m, ...) or None
    daq: Any  # the DAQ's config (roles(): the sensors and their rates) or None
    cell: CellConfig
    models: dict[str, str] = field(default_factory=dict)  # section -> model name
    #: where messages go when a run faults, waits or ends (`rig.notify`); None: nowhere
    notify: Any = None

    def model(self, section: str) -> str:
        """The model of the instrument of ``section`` (generator, stage, daq)."""
        return self.models.get(section, DEFAULTS[section])


def load_rig_config(path: str | Path, *, endpoints: str | Path | None = None) -> RigConfig:
    """Read and validate a rig config; nothing is contacted."""
    path = Path(path)
    data, src = load(path)
    _check_shape(data, src)
    return rig_config_from(data, src, path, _endpoints(data, src, path, endpoints))


def rig_config_from(data: Any, src: Source, path: Path,
                    ports: Mapping[str, Any] | None = None) -> RigConfig:
    """Validate a parsed rig config, its ``${...}`` filled from ``ports``.

    A document that is not shaped like a rig config is refused without quoting any of
    it (a ``rig:`` can point at any file); every ``REPLACE: ...`` value still in it is
    reported, all at once, one per line of the ConfigError.
    """
    _check_shape(data, src)
    unfilled = list(_unfilled(data, (), src))
    if unfilled:
        raise ConfigError("\n".join(unfilled))
    data = _fill(data, (), src, ports or {})
    models: dict[str, str] = {}
    sections: dict[str, Any] = {}
    for key in ("generator", "stage", "daq"):
        if data.get(key) is not None:  # the drivers name each key's own line
            models[key], sections[key] = read_section(key, data[key], src, (key,))
    cell = _cell(data.get("cell", {}), src)
    force = getattr(sections.get("daq"), "force", None)
    if force is not None and force.range_n < cell.force_limit:
        raise src.error(("daq", "force", "range_n"),
                        f"the force channel's range {force.range_n:g} N is below the "
                        f"tension limit (M2 - M1) g = {cell.force_limit:g} N")
    notify = None
    if data.get("notify") is not None:
        from rig.notify import read_notify

        notify = read_notify(data["notify"], src, path.parent)
    return RigConfig(data["rig"], path, sections.get("generator"), sections.get("stage"),
                     sections.get("daq"), cell, models, notify)


def _check_shape(data: Any, src: Source) -> None:
    """A mapping of known sections with a ``rig:`` name; else say so, quoting nothing."""
    known = ", ".join(SECTIONS)
    top = src.location(()) if src.lines else f"{src.name}:1"
    if not isinstance(data, Mapping):
        what = {type(None): "is empty", str: "holds a text", list: "holds a list"}.get(
            type(data), "holds a single value")
        raise ConfigError(f"{top}: not a rig config: the file {what}, not a mapping of the "
                          f"sections {known}")
    if "rig" not in data:
        looks = (" (it looks like a protocol: give it to 'rig validate', and a rig config "
                 "to --rig)") if "protocol" in data and "steps" in data else ""
        raise ConfigError(f"{top}: not a rig config: it has no 'rig:' key naming the rig (a "
                          f"rig config is a mapping of the sections {known}){looks}")
    for key in data:
        if key not in SECTIONS:
            if isinstance(key, str) and _SECTION_LIKE.fullmatch(key):
                raise src.error((key,), f"unknown section {key!r}; known: {known}")
            raise ConfigError(f"{src.location((key,))}: not a rig config: a key that is no "
                              f"section name (known: {known})")
    name = data.get("rig")
    if not isinstance(name, str) or not name:
        raise src.error(("rig",), "the rig needs a name, e.g. 'rig: lab-1'")


def _unfilled(value: Any, path: tuple, src: Source) -> Iterator[str]:
    """``file:line key: not filled in (hint)`` for every ``REPLACE: hint`` value."""
    if isinstance(value, Mapping):
        for k, v in value.items():
            yield from _unfilled(v, (*path, k), src)
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from _unfilled(v, (*path, i), src)
    elif isinstance(value, str):
        m = _REPLACE.match(value)
        if m:
            hint = m.group(1).strip() or "the lab's own value"
            hint = hint if len(hint) <= 200 else hint[:197] + "..."
            yield f"{src.where(path)}: not filled in ({hint})"


def _cell(raw: Any, src: Source) -> CellConfig:
    if not isinstance(raw, Mapping):
        raise src.error(("cell",), f"the cell section must be a mapping, got {raw!r}")
    values = {}
    for key, value in raw.items():
        if key not in _CELL_UNITS:
            raise src.error(("cell", key), f"unknown key; known: {', '.join(_CELL_UNITS)}")
        number = to_si(value, _CELL_UNITS[key], where=src.where(("cell", key)))
        if key != "lid_offset" and not number > 0:
            raise src.error(("cell", key), f"must be > 0, got {value!r}")
        values[key] = number
    cell = CellConfig(**values)
    if not cell.force_limit > 0:
        raise src.error(("cell", "mass_heavy"),
                        f"M2 ({cell.mass_heavy:g} kg) must exceed M1 ({cell.mass_light:g} kg):"
                        " the heavier mass must rest on the force probe")
    return cell


def _endpoints(data: Mapping[str, Any], src: Source, path: Path,
               override: str | Path | None) -> dict[str, Any]:
    where = src.where(("endpoints",))
    file = Path(override) if override is not None else None
    if file is None and data.get("endpoints") is not None:
        raw = data["endpoints"]
        if not isinstance(raw, str):
            raise src.error(("endpoints",), f"must be a path to a JSON file, got {raw!r}")
        file = (path.parent / raw) if not Path(raw).is_absolute() else Path(raw)
    if file is None:
        return {}
    try:
        text = read_text(file)
    except ConfigError as exc:
        reason = str(exc).removeprefix(f"{file}: ").removeprefix("cannot read: ")
        raise ConfigError(f"{where}: cannot read the endpoints file {file}: {reason} (is "
                          f"'rig sim serve --ports-file {file}' running?)") from None
    try:
        ports = json.loads(text)
    except (ValueError, RecursionError) as exc:  # RecursionError: nested too deep
        reason = exc if isinstance(exc, json.JSONDecodeError) else "nested too deep"
        raise ConfigError(f"{where}: {file} is not valid JSON: {reason}") from None
    if not isinstance(ports, Mapping):
        raise ConfigError(f"{where}: {file} must hold a JSON object")
    return dict(ports)


def _lookup(ports: Mapping[str, Any], dotted: str) -> Any:
    value: Any = ports
    for part in dotted.split("."):
        if not isinstance(value, Mapping) or part not in value:
            raise KeyError(dotted)
        value = value[part]
    return value


def _fill(value: Any, path: tuple, src: Source, ports: Mapping[str, Any]) -> Any:
    """Replace ``${name}`` placeholders from the endpoints, recursively."""
    if isinstance(value, Mapping):
        return {k: _fill(v, (*path, k), src, ports) for k, v in value.items()}
    if isinstance(value, list):
        return [_fill(v, (*path, i), src, ports) for i, v in enumerate(value)]
    if isinstance(value, str) and "${" in value:
        def sub(match: re.Match[str]) -> str:
            try:
                return str(_lookup(ports, match.group(1)))
            except KeyError:
                names = [k for k in ports if isinstance(k, str) and _SECTION_LIKE.fullmatch(k)]
                known = ", ".join(sorted(names)[:20]) or "none: no endpoints file given"
                raise src.error(path, f"placeholder ${{{match.group(1)}}} is not in the "
                                      f"endpoints ({known})") from None
        whole = _PLACEHOLDER.fullmatch(value)
        if whole:  # keep the endpoint's own type (a port number stays a number)
            try:
                return _lookup(ports, whole.group(1))
            except KeyError:
                return sub(whole)
        return _PLACEHOLDER.sub(sub, value)
    return value
