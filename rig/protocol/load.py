"""``load_protocol``: a protocol file -> a validated, expanded, estimated Plan."""

from __future__ import annotations

import hashlib
import re
import secrets
from pathlib import Path

from rig.config import RigConfig
from rig.errors import ConfigError
from rig.protocol.check import check_units
from rig.protocol.errors import ProtocolError
from rig.protocol.estimate import steps_estimate
from rig.protocol.expand import expand
from rig.protocol.parse import Document, Sweep, parse_document
from rig.protocol.rigload import load_rig_for_validation
from rig.steps.prepare import Prepare
from rig.vocabulary.bounds import MAX_SEED
from rig.vocabulary.plan import Plan, ResumePolicy, Unit
from rig.vocabulary.rig_limits import RigLimits
from rig.yamlsource import loads, read_text


def load_protocol(path: str | Path, *, rig: RigConfig | None = None,
                  seed: int | None = None) -> Plan:
    """Read, validate and expand the protocol at ``path``; nothing is contacted.

    ``rig`` overrides the protocol's own ``rig:`` file (the engine passes the config it
    runs with). ``seed`` overrides the protocol's seed (a resumed run passes the one
    recorded). Raises ProtocolError listing every problem.
    """
    path = Path(path)
    try:
        text = read_text(path)  # bounded: a regular file of at most 1 MiB of UTF-8
    except ConfigError as exc:
        raise ProtocolError([str(exc)]) from None
    return loads_protocol(text, path, rig=rig, seed=seed)


def loads_protocol(text: str, path: str | Path, *, rig: RigConfig | None = None,
                   seed: int | None = None) -> Plan:
    """As :func:`load_protocol`, from the text of a protocol said to live at ``path``
    (its ``rig:`` is relative to that path's folder)."""
    path = Path(path)
    _check_seed(seed)
    try:
        data, src = loads(text, str(path))
    except ConfigError as exc:
        raise ProtocolError([str(exc)]) from None
    problems: list[str] = []
    rig_problems: list[str] = []  # listed together, after the protocol's 'rig:' line
    warnings: list[str] = []
    rig_path: Path | None = None
    raw_rig = data.get("rig") if isinstance(data, dict) else None
    if rig is None and isinstance(raw_rig, str):
        rig_path = path.parent / raw_rig
        try:
            rig, found = load_rig_for_validation(rig_path)
            warnings += found
        except ConfigError as exc:
            found = str(exc).splitlines()
            if len(found) == 1:
                rig_problems.append(f"{src.where(('rig',))}: the rig config {raw_rig!r} is "
                                    f"not valid: {found[0]}")
            else:
                rig_problems += [f"{src.where(('rig',))}: the rig config {raw_rig!r} is not "
                                 f"valid ({len(found)} problems):", *found]
    elif rig is not None:
        rig_path = rig.path
    limits = RigLimits.from_rig(rig)
    if rig is None and not rig_problems:
        warnings.append(f"{path}: no rig config ('rig: rigs/sim.yaml'): the values were not "
                        "checked against any instrument; estimates assume a 5 mm/s, 100 mm "
                        "stage and 1 kS/s force, 100 S/s lid, 25.6 kS/s accelerometer")
    doc, found = parse_document(data, src, limits)
    problems += found
    sweeps = [i for i in doc.items if isinstance(i, Sweep)]
    if seed is None:
        seed = doc.seed
    if seed is None and any(s.order == "shuffled" and s.seed is None for s in sweeps):
        seed = secrets.randbits(63)  # drawn once and recorded in the plan
    drafts = expand(doc, seed)
    units = []
    for index, d in enumerate(drafts):
        seconds, size = steps_estimate(d.steps, limits)
        units.append(Unit(d.id, index, d.label, d.params, d.steps, seconds, size))
    problems += check_units(tuple(units), limits, doc.attended, doc.interlocks)
    resume = _resume(doc, units, problems)
    if problems or rig_problems:
        listed = rig_problems + sorted(problems, key=_line)
        total = len(listed)
        if total > MAX_LISTED_PROBLEMS:  # a generated list of 50,000 bad values
            listed = [*listed[:MAX_LISTED_PROBLEMS],
                      f"{path}: ... and {total - MAX_LISTED_PROBLEMS} more problems"]
        raise ProtocolError(listed, total)
    return Plan(
        name=doc.name, path=path, text=text,
        sha256=hashlib.sha256(text.encode("utf-8")).hexdigest(),
        rig_path=rig_path, units=tuple(units), seed=seed,
        order=",".join(s.order for s in sweeps) or "sequential",
        on_fault=doc.on_fault, resume=resume, attended=doc.attended,
        interlocks=doc.interlocks,
        estimated_s=sum(u.estimated_s for u in units),
        estimated_bytes=sum(u.estimated_bytes for u in units),
        warnings=tuple(warnings))


MAX_LISTED_PROBLEMS = 100


def _check_seed(seed: object) -> None:
    """A seed given by the caller (``--seed``) must fit the run file's int64."""
    if seed is None:
        return
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        shown = repr(seed) if len(repr(seed)) <= 40 else repr(seed)[:37] + "..."
        raise ProtocolError([f"--seed {shown}: a seed is an integer in 0 .. {MAX_SEED} (the "
                             "run file stores it as a 64-bit integer)"])


_LOCATION = re.compile(r"^.*?:(\d+)(?: |:)")


def _line(problem: str) -> int:
    """Line of a problem, for listing them in file order (0 when it has none)."""
    m = _LOCATION.match(problem)
    return int(m.group(1)) if m else 0


def _resume(doc: Document, units: list[Unit], problems: list[str]) -> ResumePolicy:
    want = doc.resume_prepare
    for unit in units:
        for step in unit.steps:
            if isinstance(step, Prepare) and (want == "first" or step.name == want):
                return ResumePolicy(doc.reprepare_after_idle_s, unit.id, step,
                                    doc.resume_after_crash)
    if want != "first":
        problems.append(f"{doc.resume_where}: no prepare step is named {want!r}")
    elif doc.reprepare_after_idle_s is not None:
        problems.append(f"{doc.resume_where}: reprepare_after_idle is set but the protocol "
                        "has no prepare step to re-run")
    return ResumePolicy(doc.reprepare_after_idle_s, None, None, doc.resume_after_crash)
