"""The registry of step kinds: the one list the parser, the expander, the estimator,
the checks across steps and the engine read.

Every module of this package that defines ``KIND`` (a `StepKind` instance) is
registered when this module is imported: the language's first seven in the order its
messages have always listed them, then any other in the order of its module's name. So
a new kind is one new file, ``rig/steps/<kind>.py`` (see docs/steps.md); `register` adds
one from elsewhere (a test, a lab's own package).
"""

from __future__ import annotations

import dataclasses
import importlib
import pkgutil
from collections.abc import Iterable
from typing import Any

from rig.errors import ConfigError
from rig.steps import frequency_response, home, operator, prepare, pull, tare, wait
from rig.steps.base import SWEEP_VARIABLES, StepKind, StepRun
from rig.vocabulary.plan import Step
from rig.vocabulary.values import CHANNELS

#: Words of the protocol language that are not step kinds.
RESERVED = ("sweep",)

_BY_NAME: dict[str, StepKind[Any]] = {}
_BY_TYPE: dict[type, StepKind[Any]] = {}


def register(kind: StepKind[Any]) -> StepKind[Any]:
    """Add ``kind``; ConfigError when it is not a whole kind or clashes with one."""
    name = getattr(kind, "name", None)
    step_type = getattr(kind, "step_type", None)
    if not isinstance(name, str) or not name.isidentifier() or name in RESERVED:
        raise ConfigError(f"a step kind's name must be a word other than "
                          f"{', '.join(RESERVED)}; got {name!r}")
    if name in _BY_NAME:
        raise ConfigError(f"a step kind {name!r} is already registered")
    if not (isinstance(step_type, type) and dataclasses.is_dataclass(step_type)):
        raise ConfigError(f"step kind {name!r}: step_type must be a dataclass, got "
                          f"{step_type!r}")
    if step_type in _BY_TYPE:
        raise ConfigError(f"step kind {name!r}: {step_type.__name__} is already the step "
                          f"of {_BY_TYPE[step_type].name!r}")
    fields = {f.name for f in dataclasses.fields(step_type)}
    missing = {"where", "name"} - fields
    if missing:
        raise ConfigError(f"step kind {name!r}: {step_type.__name__} needs the fields "
                          f"{', '.join(sorted(missing))}")
    if "name" not in kind.keys:
        raise ConfigError(f"step kind {name!r}: its keys must include 'name'")
    if kind.default_record is not None:
        if "record" not in kind.keys or "record" not in fields:
            raise ConfigError(f"step kind {name!r} records: it needs a 'record' key and "
                              "field")
        if set(kind.default_record) != set(CHANNELS):
            raise ConfigError(f"step kind {name!r}: default_record must name each of "
                              f"{', '.join(CHANNELS)}")
    for var, field in kind.sweep_fields.items():
        if var not in SWEEP_VARIABLES or field not in fields or var not in kind.keys:
            raise ConfigError(f"step kind {name!r}: sweep_fields {var!r} -> {field!r}: "
                              f"a sweep variable ({', '.join(SWEEP_VARIABLES)}) that is "
                              "one of its keys, filling one of its fields")
    if kind.text_key is not None and kind.text_key not in kind.keys:
        raise ConfigError(f"step kind {name!r}: text_key {kind.text_key!r} is not a key")
    _BY_NAME[name] = kind
    _BY_TYPE[step_type] = kind
    return kind


def unregister(name: str) -> None:
    """Remove the kind ``name`` (a test's own kind, once the test is done)."""
    kind = _BY_NAME.pop(name, None)
    if kind is not None:
        _BY_TYPE.pop(kind.step_type, None)


def kinds() -> tuple[StepKind[Any], ...]:
    """Every kind, in the order registered (the built-in ones first)."""
    return tuple(_BY_NAME.values())


def kind_named(name: str) -> StepKind[Any] | None:
    """The kind of the protocol word ``name``, or None."""
    return _BY_NAME.get(name)


def kind_of(step: Step) -> StepKind[Any]:
    """The kind of ``step``; TypeError when its type is no registered kind's."""
    try:
        return _BY_TYPE[type(step)]
    except KeyError:
        raise TypeError(f"no step kind is registered for {type(step).__name__}") from None


def commands_of(step: Step) -> StepRun:
    """The engine commands of one run of ``step``."""
    return kind_of(step).commands(step)


#: The package's modules that are not kinds.
NOT_KINDS = ("base", "registry")


def discover(paths: Iterable[str], package: str = "rig.steps") -> list[StepKind[Any]]:
    """Register the ``KIND`` of every module of ``package`` found in ``paths`` (by name
    order) that is not registered yet; the kinds registered."""
    found = []
    for info in sorted(pkgutil.iter_modules(list(paths)), key=lambda m: m.name):
        if info.name in NOT_KINDS or info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{package}.{info.name}")
        kind = getattr(module, "KIND", None)
        if isinstance(kind, StepKind) and kind_named(kind.name) is not kind:
            found.append(register(kind))
    return found


for _kind in (prepare.KIND, tare.KIND, pull.KIND, frequency_response.KIND, wait.KIND,
              home.KIND, operator.KIND):
    register(_kind)
discover(importlib.import_module("rig.steps").__path__)
