"""Run files through two NeXus validators of the ecosystem, offline, and the layout
check of rig.storage.schema.

- nexusformat 2.1.0 (`nexusformat.nexus.validate`, the NeXus definitions v2026.01 it
  ships): every group against its base class (a known NX_class, allowed in its parent,
  attributes and fields the class defines, field types, NXdata's signal and axes).
  Its validators are cached per class and share their message list, so a group nested
  in a group of the same class (NXcollection in NXcollection: /entry/units/<unit id>)
  loses its messages: here every group gets a validator of its own.
- punx 0.3.5 (`punx.validate`, the definitions v2018.5 it ships): item names, NX_class
  values, attribute values, and the NeXus default plot (NIAC2014: /@default ->
  NXentry@default -> NXdata@signal).
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass
from pathlib import Path

import h5py

from rig.storage.schema import (
    NX_CLASS,
    UNITS,
    Attempt,
    Channel,
    Data,
    Field,
    Root,
    Table,
    Unit,
    node_of,
)


@dataclass(frozen=True)
class Finding:
    tool: str
    level: str  # "warning" / "error" (nexusformat), "WARN" / "ERROR" / "NOTE" (punx)
    where: str  # the HDF5 path it is about
    message: str


class _Capture(logging.Handler):
    """nexusformat's messages, each with the path of the group or field it follows."""

    _CONTEXT = re.compile(r"^\s*(?:NX\w+|Field|Link): (/\S*)\s*$")

    def __init__(self) -> None:
        super().__init__(logging.DEBUG)
        self.where = "/"
        self.findings: list[Finding] = []

    def emit(self, record: logging.LogRecord) -> None:
        text = record.getMessage()
        m = self._CONTEXT.match(text)
        if m:
            self.where = m.group(1)
        elif record.levelno in (logging.WARNING, logging.ERROR):
            level = "warning" if record.levelno == logging.WARNING else "error"
            self.findings.append(Finding("nexusformat", level, self.where, text.strip()))


def nexusformat_findings(path: Path) -> list[Finding]:
    """nexusformat's warnings and errors over the whole file."""
    from nexusformat.nexus import validate

    logger = validate.logger
    handlers, level = list(logger.handlers), logger.level
    cached = validate.get_validator
    capture = _Capture()
    for h in handlers:
        logger.removeHandler(h)
    logger.addHandler(capture)
    logger.setLevel(logging.WARNING)
    # One validator per group, not one per class: nexusformat's cached validators share
    # their message list, which loses the messages of a group nested in a group of the
    # same class (NXcollection in NXcollection: /entry/units/<unit id>).
    validate.get_validator = lambda nxclass, definitions=None: validate.GroupValidator(
        nxclass, definitions=definitions)
    try:
        total = validate.validate_file(str(path))
    finally:
        validate.get_validator = cached
        logger.removeHandler(capture)
        for h in handlers:
            logger.addHandler(h)
        logger.setLevel(level)
    assert total is not None, "nexusformat could not validate the file"
    got = capture.findings
    # what it counted is what was captured
    assert total == (sum(f.level == "warning" for f in got),
                     sum(f.level == "error" for f in got)), total
    return got


def punx_findings(path: Path) -> tuple[list[Finding], list[Finding]]:
    """punx's ERROR, WARN and NOTE findings, and its default-plot findings."""
    from punx import validate

    v = validate.Data_File_Validator("v2018.5")  # the definitions punx ships: no network
    try:
        v.validate(str(path))
        bad = [Finding("punx", f.status.key, f.h5_address, f"{f.test_name}: {f.comment}")
               for f in v.validations if f.status.key in ("ERROR", "WARN", "NOTE")]
        plot = [Finding("punx", f.status.key, f.h5_address, f"{f.test_name}: {f.comment}")
                for f in v.validations if "default plot" in f.test_name]
    finally:
        v.close()
    return bad, plot


_ATTR = re.compile(r'^"@(?P<attr>[^"]+)" is not defined as an attribute in (?P<cls>NX\w+)$')
_FIELD = re.compile(r"^This field is not defined in (?P<cls>NX\w+)$")
_NAME = re.compile(r'^"(?P<name>[^"]+)" is an invalid name$')


def unexplained_nexusformat(path: Path, findings: list[Finding]) -> list[Finding]:
    """The findings the schema does not explain. Expected, because the run file extends
    NeXus's base classes with names of its own (which the schema declares):
    - an attribute a base class does not define, on a group whose node declares it;
    - a channel (a field NXsubentry does not define) in an attempt (NXsubentry);
    - a unit's group named by its unit id, whose '-' NeXus names do not allow.
    Anything else (an unknown or misplaced class, a field of the wrong type, a missing
    signal or axis, an attribute the schema does not declare) is unexplained."""
    out = []
    with h5py.File(path, "r") as f:
        for x in findings:
            obj = f.get(x.where)
            group = isinstance(obj, h5py.Group)
            node = node_of(x.where, group=group) if obj is not None else None
            if node is not None and x.level == "warning":
                m = _ATTR.match(x.message)
                if m and group and node.NX_CLASS == m["cls"]:
                    decl = node.declared(m["attr"])
                    if decl is not None and not decl.nexus:
                        continue
                m = _FIELD.match(x.message)
                parent = node_of(x.where.rsplit("/", 1)[0], group=True)
                if m and node is Channel and parent is Attempt and m["cls"] == "NXsubentry":
                    continue
            m = _NAME.match(x.message)
            if (m and x.level == "error" and node is Unit
                    and obj.attrs.get(Unit.UNIT_ID) == m["name"]):
                continue
            out.append(x)
    return out


def unexplained_punx(path: Path, findings: list[Finding]) -> list[Finding]:
    """punx's findings but those expected: it flags everything in an NXcollection as
    non-NeXus content (NXcollection is NeXus's place for it), and it reads every entry
    of NXdata@axes as a field name, where NeXus (and punx's own definitions) allow '.'
    for a dimension without an axis."""
    out = []
    with h5py.File(path, "r") as f:
        for x in findings:
            where = x.where.split("@", 1)[0]
            chain = [where.rsplit("/", k)[0] or "/" for k in range(where.count("/") + 1)]
            in_collection = any(isinstance(f.get(p), h5py.Group)
                                and f[p].attrs.get(NX_CLASS) == "NXcollection"
                                for p in chain if p in f)
            if x.level == "WARN" and "NXcollection contains non-NeXus content" in x.message \
                    and in_collection:
                continue
            if (x.level == "ERROR" and x.where == f"{Data.PATH}@{Data.AXES}"
                    and x.message.startswith("valid name @axes['.']")
                    and f[Data.PATH].attrs.get(Data.AXES) == "."):
                continue
            out.append(x)
    return out


def layout_problems(path: Path) -> list[str]:
    """Every group, dataset and attribute of the file that the schema does not declare
    (with its NeXus class and units attribute), or declares otherwise."""
    problems: list[str] = []
    with h5py.File(path, "r") as f:
        def check(name: str, obj: h5py.HLObject) -> None:
            where = "/" + name
            group = isinstance(obj, h5py.Group)
            node = node_of(where, group=group)
            parent = node_of(where.rsplit("/", 1)[0] or "/", group=True)
            if not group and node is None:
                if parent is None or (parent is not Table
                                      and parent.declared(where.rsplit("/", 1)[1],
                                                          Field) is None):
                    problems.append(f"{where}: a dataset the schema does not declare")
                    return
                node = parent
            if node is None:
                problems.append(f"{where}: a group the schema does not declare")
                return
            if group and node is not Root and obj.attrs.get(NX_CLASS) != node.NX_CLASS:
                problems.append(f"{where}: NX_class {obj.attrs.get(NX_CLASS)!r}, the schema "
                                f"says {node.NX_CLASS!r} ({node.__name__})")
            if not group and UNITS not in obj.attrs:
                problems.append(f"{where}: no units attribute")
            if not group and node is not Channel:
                return  # a field's attributes: units only (checked above)
            for attr in obj.attrs:
                if node.declared(attr) is None and attr != UNITS:
                    problems.append(f"{where}@{attr}: an attribute {node.__name__} does "
                                    "not declare")

        f.visititems(check)
        check("", f)  # the root's own attributes
    return problems
