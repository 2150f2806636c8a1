"""docs/protocols.md's table of the protocol library is what `rig validate` says.

Every protocol of the library has one row, and its units and rig time are the ones
`rig validate NAME` prints (on the rig config the protocol names, rigs/sim.yaml), the
rig time rounded to the digits the table shows.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from rig.cli import main

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "protocols.md"
LIBRARY = sorted(p.name for p in (ROOT / "protocols").glob("*.yaml"))
ROW = re.compile(r"^\| `(?P<file>[\w.-]+\.yaml)` \| (?P<what>[^|]+) \| (?P<units>[\d,]+) \| "
                 r"(?P<time>[\d.]+) (?P<unit>h|min|s) \|$", re.M)
SECONDS = {"h": 3600.0, "min": 60.0, "s": 1.0}


def _table() -> dict[str, re.Match[str]]:
    text = DOC.read_text(encoding="utf-8")
    section = text.split("### The library", 1)[1].split("\n### ", 1)[0]
    rows = {m["file"]: m for m in ROW.finditer(section)}
    assert rows, f"{DOC}: no row of the library table parsed"
    return rows


def _validate(name: str, capsys: pytest.CaptureFixture[str]) -> tuple[int, float, str]:
    assert main(["validate", name.removesuffix(".yaml")]) == 0
    out = capsys.readouterr().out
    units = int(re.search(r"^units\s+(\d+)$", out, re.M).group(1))
    hours = float(re.search(r"^estimated duration\s+([\d.]+) h", out, re.M).group(1))
    rig = re.search(r"^rig\s+(\S+)$", out, re.M).group(1)
    return units, hours * 3600.0, rig


def test_every_library_protocol_has_a_row_and_no_other():
    assert sorted(_table()) == LIBRARY


@pytest.mark.parametrize("name", LIBRARY)
def test_the_row_is_what_rig_validate_prints(name: str, capsys: pytest.CaptureFixture[str]):
    row = _table()[name]
    units, seconds, rig = _validate(name, capsys)
    assert rig.endswith("rigs/sim.yaml")
    where = f"{DOC.name}, row {name}"
    assert int(row["units"].replace(",", "")) == units, f"{where}: validate says {units} units"
    shown = row["time"]
    digits = len(shown.split(".")[1]) if "." in shown else 0
    value = seconds / SECONDS[row["unit"]]
    assert f"{value:.{digits}f}" == shown, (
        f"{where}: validate says {value:.4g} {row['unit']} of rig time, the table {shown}")
