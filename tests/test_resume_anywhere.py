"""`rig resume RUN.h5` works from any directory, from the run file's own copies when the
protocol moved, and answers a broken run with a message and exit 2."""

from __future__ import annotations

import shutil
from pathlib import Path

from enginekit import FAST, SIM_RIG, run

from rig.cli import main
from rig.storage import Journal
from rig.storage.schema import Attempt, Units, attempt_name


def _interrupted(tmp_path: Path, monkeypatch) -> tuple[Path, Path]:
    """An interrupted run of a protocol given by a relative path; (protocol, run file)."""
    here = tmp_path / "lab"
    here.mkdir()
    (here / "p.yaml").write_text(FAST.format(rig=SIM_RIG, policy="default: abort"))
    monkeypatch.chdir(here)

    def stop(sim, engine, kind, message, data):
        if kind == "unit_start" and message.startswith("u0003"):
            engine.request_abort("SIGTERM received")

    first = run(Path("p.yaml"), on_event=stop, out=Path("runs"))
    assert first.outcome.status == "interrupted"
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    return here / "p.yaml", (here / first.paths.run_file).resolve()


def test_resume_from_another_directory(tmp_path, monkeypatch, capsys):
    _, run_file = _interrupted(tmp_path, monkeypatch)
    assert main(["resume", str(run_file)]) == 0, capsys.readouterr().err
    journal = Journal(run_file.with_name(run_file.stem + ".journal.jsonl"))
    assert len(journal.done()) == 6


def test_resume_with_the_recorded_copy_when_the_protocol_moved(tmp_path, monkeypatch,
                                                               capsys):
    proto, run_file = _interrupted(tmp_path, monkeypatch)
    shutil.move(proto, tmp_path / "moved.yaml")
    assert main(["resume", str(run_file)]) == 0, capsys.readouterr().err
    assert "the copy recorded in the run file" in capsys.readouterr().out


def test_a_changed_protocol_is_refused_and_the_copy_offered(tmp_path, monkeypatch, capsys):
    proto, run_file = _interrupted(tmp_path, monkeypatch)
    proto.write_text(proto.read_text().replace("duration: 30 s", "duration: 40 s"))
    assert main(["resume", str(run_file)]) == 2
    err = capsys.readouterr().err
    assert "changed since the run started" in err and "--recorded" in err
    assert main(["resume", str(run_file), "--recorded"]) == 0


def test_a_missing_run_file_or_a_foreign_journal_is_exit_2(tmp_path, monkeypatch, capsys):
    _, run_file = _interrupted(tmp_path, monkeypatch)
    journal = run_file.with_name(run_file.stem + ".journal.jsonl")
    other = run_file.with_name("other-20260101-000000.h5")
    shutil.copy(run_file, other)
    shutil.copy(journal, other.with_name(other.stem + ".journal.jsonl"))
    assert main(["resume", str(other)]) == 2
    assert "journal is of run" in capsys.readouterr().err
    run_file.unlink()
    assert main(["resume", str(run_file)]) == 2
    err = capsys.readouterr().err
    assert "missing beside its journal" in err and "Traceback" not in err


def test_a_unit_done_in_the_file_but_not_in_the_journal_ends_with_one_done(tmp_path,
                                                                          monkeypatch):
    import h5py
    from enginekit import protocol

    from rig.storage import journal as journal_module

    path = protocol(tmp_path)
    real_append = journal_module.Journal.append

    def dies_before_journalling(self, record):
        # the process stops between the unit's end in the file and in the journal
        if record.get("event") == "unit_done" and str(record.get("unit")).startswith("u0002"):
            raise KeyboardInterrupt("killed")
        real_append(self, record)

    monkeypatch.setattr(journal_module.Journal, "append", dies_before_journalling)
    first = run(path)
    assert first.outcome.status == "interrupted"
    monkeypatch.setattr(journal_module.Journal, "append", real_append)
    second = run(path, resume_paths=first.paths)
    assert second.outcome.status == "done", second.outcome.reason
    with h5py.File(first.paths.run_file, "r") as f:
        for uid, group in f[Units.PATH].items():
            statuses = [a.attrs[Attempt.STATUS] for a in group.values()]
            assert statuses.count("done") == 1, (uid, statuses)
        cut = f[Units.PATH][next(u for u in f[Units.PATH] if u.startswith("u0002"))]
        assert cut[attempt_name(1)].attrs[Attempt.STATUS] == "interrupted"
        assert "not journalled" in cut[attempt_name(1)].attrs[Attempt.SUPERSEDED]
