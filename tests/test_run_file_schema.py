"""One run-file schema: the writer writes what rig.storage.schema declares, the docs are
generated from it, a file of the first format still opens and reports, and a finished
run passes two NeXus validators (nexusformat, punx), offline."""

from __future__ import annotations

import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from enginekit import SIM_RIG, protocol, run
from nexuscheck import (
    layout_problems,
    nexusformat_findings,
    punx_findings,
    unexplained_nexusformat,
    unexplained_punx,
)

from rig.report.runs import load_campaign
from rig.storage import RunFile, RunMeta, open_run, schema, units_done
from rig.storage.schema import (
    NX_CLASS,
    PULL_FORCE,
    Attempt,
    Channel,
    Data,
    Entry,
    Kind,
    Summary,
    attempt_path,
    channel_name,
    phase_prefix,
    unit_path,
)

ROOT = Path(__file__).resolve().parent.parent
FORMAT1 = ROOT / "tests" / "data" / "format1-tiny.h5"  # written before the schema existed

SHORT = """
protocol: nexus
rig: {rig}
seed: 3
steps:
  - prepare: {{vibration: 100 %, duration: 3 s,
               record: {{lid: {{stats: 1 s}}, accel: 0.02 s every 2 s}}}}
  - tare: {{duration: 0.2 s}}
  - pull: {{intruder: wire, vibration: 50 %, distance: 1 mm, velocity: 3 mm/s,
           return: true, record: {{force: auto, lid: auto, accel: 0.02 s every 1 s}}}}
on_fault: {{default: abort}}
"""


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short finished run on the simulated rig (under a second)."""
    tmp = tmp_path_factory.mktemp("nexus")
    res = run(protocol(tmp, SHORT.format(rig=SIM_RIG)))
    assert res.outcome.status == "done", res.outcome.reason
    return Path(res.paths.run_file)


def test_the_docs_layout_section_is_what_the_schema_generates() -> None:
    doc = (ROOT / "docs" / "run-file.md").read_text(encoding="utf-8")
    assert schema.BEGIN in doc and schema.END in doc
    assert schema.splice(doc) == doc, ("docs/run-file.md is out of date: run python -m "
                                       "rig.storage --write docs/run-file.md")
    assert schema.main(["--check", str(ROOT / "docs" / "run-file.md")]) == 0


def test_every_name_a_run_writes_is_declared_by_the_schema(finished: Path,
                                                           tmp_path: Path) -> None:
    assert layout_problems(finished) == []
    # the check is not blind: a name the schema does not know is reported
    spoiled = tmp_path / "spoiled.h5"
    shutil.copyfile(finished, spoiled)
    with h5py.File(spoiled, "r+") as f:
        f[attempt_path("u0002-pull", 1)].attrs["summary_not_a_key"] = 1.0
        f[attempt_path("u0002-pull", 1)][PULL_FORCE].attrs["colour"] = "red"
        f[Entry.PATH].create_group("extra").attrs[NX_CLASS] = "NXcollection"
        f[unit_path("u0002-pull")].attrs[NX_CLASS] = "NXdata"
    problems = layout_problems(spoiled)
    assert any("summary_not_a_key" in p for p in problems), problems
    assert any("@colour" in p for p in problems), problems
    assert any(p.startswith(Entry.at("extra") + ":") for p in problems), problems
    assert any("NX_class 'NXdata'" in p for p in problems), problems


def test_a_run_file_of_the_first_format_still_opens_and_reports(tmp_path: Path) -> None:
    assert layout_problems(FORMAT1) == []  # the schema covers what it holds
    with open_run(FORMAT1) as f:
        assert units_done(f) == 2
        assert f[Entry.PATH].attrs[Entry.STATUS] == "done"
    campaign = load_campaign([FORMAT1])
    assert [p.unit_id for p in campaign.pulls] == ["u0001-pull"] and campaign.gaps == []
    (pull,) = campaign.pulls
    # what rig report measured on this file before the schema (units.csv, 6 digits)
    assert pull.force_n == pytest.approx(1.07177, rel=1e-5)
    assert pull.velocity_m_s == pytest.approx(0.00299999, rel=1e-5)
    assert len(campaign.prepares) == 1
    # continued by this version: it gets NeXus's NXentry fields when it is closed again
    copy = tmp_path / FORMAT1.name
    shutil.copyfile(FORMAT1, copy)
    assert Entry.TITLE_FIELD not in h5py.File(copy, "r")[Entry.PATH]
    RunFile.reopen(copy).close("done", "reopened", {"done": 0})
    with h5py.File(copy, "r") as f:
        e = f[Entry.PATH]
        assert e[Entry.TITLE_FIELD][()].decode() == e.attrs[Entry.TITLE] == "tiny"
        assert e[Entry.END_TIME_FIELD][()].decode() == e.attrs[Entry.END_TIME]
        assert e[Entry.ENTRY_IDENTIFIER][()].decode() == e.attrs[Entry.RUN_ID]
    assert load_campaign([copy]).pulls[0].force_n == pull.force_n


def test_a_finished_run_passes_nexusformat(finished: Path, tmp_path: Path) -> None:
    findings = nexusformat_findings(finished)
    assert findings, "nexusformat said nothing: was the file validated at all?"
    assert unexplained_nexusformat(finished, findings) == []
    # the validator and the explanation are not blind: a broken default plot is caught
    spoiled = tmp_path / "spoiled.h5"
    shutil.copyfile(finished, spoiled)
    with h5py.File(spoiled, "r+") as f:
        f[Data.PATH].attrs[Data.SIGNAL] = "no_such_channel"
        f[Data.PATH].attrs[Data.AXES] = "time"
    bad = unexplained_nexusformat(spoiled, nexusformat_findings(spoiled))
    assert any("no_such_channel" in x.message for x in bad), bad
    assert any('Axis "time" is not present' in x.message for x in bad), bad


def test_a_finished_run_passes_punx_with_its_default_plot(finished: Path,
                                                          tmp_path: Path) -> None:
    bad, plot = punx_findings(finished)
    assert unexplained_punx(finished, bad) == []
    assert [x.level for x in plot] and all(x.level == "OK" for x in plot), plot
    assert any("NIAC2014" in x.message for x in plot), plot
    spoiled = tmp_path / "spoiled.h5"
    shutil.copyfile(finished, spoiled)
    with h5py.File(spoiled, "r+") as f:
        del f[Entry.PATH].attrs[Entry.DEFAULT]
        del f[Data.PATH].attrs[Data.SIGNAL]
    _, plot = punx_findings(spoiled)
    assert not any(x.level == "OK" for x in plot), plot


def test_the_default_plot_is_the_pulls_force_as_nexusformat_reads_it(finished: Path) -> None:
    from nexusformat.nexus import nxload

    root = nxload(str(finished))
    try:
        plot = root.plottable_data  # /@default -> NXentry@default -> NXdata
        assert plot is not None and plot.nxpath == Data.PATH and plot.nxclass == "NXdata"
        signal = plot.nxsignal
        assert signal.nxname == PULL_FORCE and signal.attrs[Channel.UNITS] == "N"
        target = attempt_path("u0002-pull", 1) + "/" + PULL_FORCE
        assert plot[PULL_FORCE].nxtarget == target
        with h5py.File(finished, "r") as f:
            np.testing.assert_array_equal(signal.nxvalue, f[target][()])
    finally:
        root.nxfile.close()


def _unit(run: RunFile, uid: str, channel: str, status: str = "done") -> None:
    u = run.unit(uid, {})
    u.channel(channel, "N", rate_hz=10.0, t0_s=0.0, kind=Kind.RAW).append(np.arange(5.0))
    u.end(status, {Summary.T_END_S: 1.0})
    run.flush()  # back in SWMR mode: a reader may open the file


def test_the_default_plot_keeps_a_pulls_force_and_follows_the_last_done_pull(
        tmp_path: Path) -> None:
    p = tmp_path / "r.h5"
    run = RunFile.create(p, RunMeta(run_id="r", protocol_name="p", protocol_text="x\n"))
    tare, pull = (channel_name(phase_prefix(ph), "force") for ph in ("tare", "pull"))
    shown: list[tuple[str, str]] = []

    def now() -> tuple[str, str]:
        with h5py.File(p, "r", swmr=True, locking=False) as f:
            d = f[Data.PATH]
            name = d.attrs[Data.SIGNAL]
            return name, d.get(name, getlink=True).path

    _unit(run, "u0-tare", tare)
    shown.append(now())
    _unit(run, "u1-pull", pull)
    shown.append(now())
    _unit(run, "u2-tare", tare)  # a tare does not replace a pull's force
    shown.append(now())
    _unit(run, "u3-pull", pull, status="failed: overload")  # nor a failed pull
    shown.append(now())
    _unit(run, "u4-pull", pull)
    shown.append(now())
    run.close("done", "", {})
    assert shown == [(tare, attempt_path("u0-tare", 1) + "/" + tare),
                     (pull, attempt_path("u1-pull", 1) + "/" + pull),
                     (pull, attempt_path("u1-pull", 1) + "/" + pull),
                     (pull, attempt_path("u1-pull", 1) + "/" + pull),
                     (pull, attempt_path("u4-pull", 1) + "/" + pull)]
    with h5py.File(p, "r") as f:
        assert f[Entry.PATH].attrs[Entry.DEFAULT] == Data.basename()
        assert f[Data.PATH].attrs[Data.AXES] == "."
        assert list(f[Data.PATH]) == [pull]  # one link, the last
        # the link is a soft link: a walk of the file sees every channel once, at home
        seen: list[str] = []
        f.visititems(lambda name, obj: seen.append(name) if name.endswith(pull) else None)
        assert sorted(seen) == [f"{attempt_path(u, 1)}/{pull}".lstrip("/")
                                for u in ("u1-pull", "u3-pull", "u4-pull")]
        assert f[attempt_path("u3-pull", 1)].attrs[Attempt.STATUS] == "failed: overload"
