"""What an ensemble runs: physics variants x campaigns, each with its two seeds.

A variant is one simulated rig: the built-in one, a ``--sim-config`` file, or either with
``--vary KEY=V1,V2`` values set (a grid over every ``--vary``). A variant with values set
is written out as a YAML file (``variants/<name>.yaml`` in the output), so that each
campaign is re-run by hand with ``rig run PROTOCOL --sim --sim-seed A --seed B
--sim-config FILE``.

Seeds: campaign i of every variant has the simulated rig's noise seed ``seed0 + i`` and
the protocol's order seed ``ORDER_SEED_OFFSET + seed0 + i``: the same i gets the same
seeds in every variant (paired campaigns: a difference between variants is not noise
of the seeds).
"""

from __future__ import annotations

import itertools
import re
import shlex
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from rig.errors import ConfigError

ORDER_SEED_OFFSET = 1_000_000  # the order seed of campaign i: 1e6 + seed0 + i
MAX_CAMPAIGNS = 100_000


@dataclass(frozen=True)
class Variant:
    """One simulated rig: ``base`` (a sim config file or None: the built-in one) with
    ``overrides`` (dotted keys -> values) set; ``path`` the file the campaigns run with
    (None: the built-in rig)."""

    name: str
    base: Path | None = None
    overrides: tuple[tuple[str, Any], ...] = ()
    path: Path | None = None


@dataclass(frozen=True)
class CampaignSpec:
    """Campaign ``index`` of ``variant``: its key (the result file's name), its seeds."""

    variant: Variant
    index: int
    sim_seed: int
    order_seed: int

    @property
    def key(self) -> str:
        return f"{self.variant.name}-{self.index}"

    def command(self, protocol: Path, out: str = "runs") -> str:
        """The `rig run` that runs this campaign by hand (then `rig report` on it)."""
        parts = ["rig", "run", str(protocol), "--sim", "--sim-seed", str(self.sim_seed),
                 "--seed", str(self.order_seed)]
        if self.variant.path is not None:
            parts += ["--sim-config", str(self.variant.path)]
        parts += ["--out", out]
        return shlex.join(parts)


@dataclass
class Ensemble:
    """The whole ensemble: the protocol, its variants and campaigns."""

    protocol: Path
    variants: list[Variant]
    n: int
    seed0: int = 0
    campaigns: list[CampaignSpec] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.campaigns = [CampaignSpec(v, i, self.seed0 + i, ORDER_SEED_OFFSET + self.seed0 + i)
                          for v in self.variants for i in range(self.n)]


def parse_vary(texts: list[str]) -> list[tuple[str, list[Any]]]:
    """``KEY=V1,V2,...`` -> (KEY, [values]); each value read as a YAML scalar (numbers
    stay numbers). Raises ConfigError naming the argument."""
    out: list[tuple[str, list[Any]]] = []
    for text in texts:
        key, sep, values = text.partition("=")
        key = key.strip()
        if not sep or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)+",
                                       key) or not values.strip():
            raise ConfigError(f"--vary {text!r}: write KEY=V1,V2,... with a dotted key of "
                              "the simulated rig's config, e.g. "
                              "packing.params.linear_velocity=6e-4,8.5e-4")
        parsed = []
        for v in values.split(","):
            parsed.append(_value(text, v.strip()))
        out.append((key, parsed))
    return out


def _value(text: str, v: str) -> Any:
    """A number as a number (``6e-4`` too, which YAML 1.1 reads as text), else the YAML
    scalar (true, null, a name)."""
    try:
        return int(v)
    except ValueError:
        pass
    try:
        return float(v)
    except ValueError:
        pass
    try:
        return yaml.safe_load(v)
    except yaml.YAMLError:
        raise ConfigError(f"--vary {text!r}: {v!r} is not a value") from None


def _short(value: Any) -> str:
    return re.sub(r"[^A-Za-z0-9.+-]", "_", f"{value:g}" if isinstance(value, float)
                  else str(value))


def _set(data: dict[str, Any], dotted: str, value: Any) -> None:
    node = data
    *head, last = dotted.split(".")
    for part in head:
        nxt = node.setdefault(part, {})
        if not isinstance(nxt, dict):
            raise ConfigError(f"--vary {dotted}: {part} is not a section of the simulated "
                              "rig's config")
        node = nxt
    node[last] = value


def variants(sim_configs: list[Path], vary: list[tuple[str, list[Any]]],
             variant_dir: Path) -> list[Variant]:
    """Every (sim config, ``--vary`` grid point); those with values set written as YAML
    in ``variant_dir`` (the base file's mapping with the values set). Names: the sim
    config's stem (``default`` for the built-in rig), then ``<last key part>-<value>`` per
    varied key; they are unique (a number is appended otherwise)."""
    from rig.yamlsource import load

    bases: list[Path | None] = list(sim_configs) or [None]
    grid = list(itertools.product(*[[(k, v) for v in vals] for k, vals in vary])) or [()]
    out: list[Variant] = []
    seen: dict[str, int] = {}
    for base in bases:
        for point in grid:
            stem = base.stem if base is not None else "default"
            parts = [stem] + [f"{k.rsplit('.', 1)[-1]}-{_short(v)}" for k, v in point]
            name = "_".join(parts) if point else stem
            name = re.sub(r"[^A-Za-z0-9_.+-]", "_", name)
            if name in seen:
                seen[name] += 1
                name = f"{name}.{seen[name]}"
            else:
                seen[name] = 0
            path = base.resolve() if base is not None else None
            if point:
                data: dict[str, Any] = {}
                if base is not None:
                    loaded, _ = load(base)
                    if loaded is not None and not isinstance(loaded, dict):
                        raise ConfigError(f"{base}: not a mapping: not a simulated rig's "
                                          "config")
                    data = dict(loaded or {})
                for key, value in point:
                    _set(data, key, value)
                variant_dir.mkdir(parents=True, exist_ok=True)
                path = (variant_dir / f"{name}.yaml").resolve()
                header = (f"# ensemble variant {name}: "
                          + (f"{base} with " if base is not None else "the built-in "
                             "simulated rig with ")
                          + ", ".join(f"{k} = {v!r}" for k, v in point) + "\n")
                text = header + yaml.safe_dump(data, sort_keys=False)
                if not path.exists() or path.read_text(encoding="utf-8") != text:
                    tmp = path.with_suffix(".yaml.tmp")
                    tmp.write_text(text, encoding="utf-8")
                    tmp.replace(path)
            out.append(Variant(name, base, tuple(point), path))
    return out


def check_n(n: int) -> None:
    if not 1 <= n <= MAX_CAMPAIGNS:
        raise ConfigError(f"-n {n}: the number of campaigns per variant must be 1 .. "
                          f"{MAX_CAMPAIGNS}")
