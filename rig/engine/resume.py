"""What ``rig resume RUN`` needs, found from anywhere: the run's journal record, the
protocol and rig config it ran with (the originals when they are unchanged, else the
copies the run file recorded at its start, sha256 checked).

Every failure is a ConfigError or DamagedFile naming the file (and the journal's line),
so ``rig resume`` answers with a message and exit code 2, never a traceback.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rig.errors import ConfigError, DamagedFile, RigError

if TYPE_CHECKING:
    from rig.engine.session import RunPaths


@dataclass(frozen=True)
class ResumeSources:
    """The protocol (text and the path its ``rig:`` is relative to) and the rig config
    (a file) to resume with, and notes for the operator about where they came from."""

    started: dict[str, Any]  # the journal's run_started record (JSON)
    protocol_text: str
    protocol_path: Path
    rig_path: Path | None  # None: the simulated rig's own config
    notes: list[str] = field(default_factory=list)


def _sha(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def run_started(paths: RunPaths) -> dict[str, Any]:
    """The journal's run_started record; ConfigError / DamagedFile when there is no
    usable journal, the run file is missing, or the run is complete."""
    from rig.storage import Journal

    if not paths.journal.exists():
        if paths.run_file.exists():
            raise ConfigError(f"{paths.journal}: no journal beside {paths.run_file}: "
                              "only a run of `rig run` can be resumed, with its journal")
        raise ConfigError(f"{paths.run_file}: no such run file (nor its journal "
                          f"{paths.journal.name}): check the path")
    if not paths.run_file.exists():
        raise ConfigError(f"{paths.run_file}: the run file is missing beside its journal "
                          f"{paths.journal}: it was moved or deleted; put it back (the "
                          "journal alone cannot resume a run)")
    try:
        records = Journal(paths.journal).records()
    except RigError:
        raise
    except (OSError, ValueError) as exc:
        raise DamagedFile(f"{paths.journal}: cannot be read: {exc}") from None
    first = next((r for r in records if r.get("event") == "run_started"), None)
    if first is None:
        raise DamagedFile(f"{paths.journal}: the journal has no run_started record: it is "
                          "not the journal of a run")
    ends = [r for r in records if r.get("event") == "run_end"]
    if ends and ends[-1].get("status") == "done":
        raise ConfigError(f"{paths.run_file}: the run is already complete; nothing to resume")
    run_id = first.get("run_id")
    if run_id is not None and run_id != paths.run_file.stem:
        raise DamagedFile(f"{paths.journal}: this journal is of run {run_id!r}, not of "
                          f"{paths.run_file.name}: it was renamed or copied from another run")
    return first


def _recorded(run_file: Path, group: str) -> tuple[str, str]:
    """(text, sha256 recorded) of a text copy in the run file (protocol, rig config)."""
    from rig.storage import open_run
    from rig.storage.schema import Note, Protocol

    try:
        with open_run(run_file) as f:
            node = f[group]
            text = node[Note.DATA][()]
            text = text.decode("utf-8") if isinstance(text, bytes) else str(text)
            sha = str(node.attrs.get(Protocol.SHA256, "")) or _sha(text)
    except RigError:
        raise
    except (OSError, KeyError, ValueError) as exc:
        raise DamagedFile(f"{run_file}: its copy of {group} cannot be read ({exc})") from None
    return text, sha


def resume_sources(paths: RunPaths, *, recorded: bool = False) -> ResumeSources:
    """Find what to resume ``paths`` with. ``recorded``: use the run file's copies even
    when the originals exist (and were changed)."""
    from rig.storage.schema import Protocol, RigConfig

    started = run_started(paths)
    want = str(started.get("sha256", ""))
    notes: list[str] = []
    proto = Path(str(started.get("protocol", "")))
    if not proto.is_absolute():  # a journal of an older sonorig: relative to the run
        proto = (paths.run_file.parent / proto).resolve()
    text: str | None = None
    if not recorded and proto.is_file():
        try:
            original = proto.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"{proto}: cannot read the protocol: {exc}") from None
        if _sha(original) == want:
            text = original
        else:
            raise ConfigError(
                f"{proto} changed since the run started (sha256 {want[:12]} then, "
                f"{_sha(original)[:12]} now): restore it, or resume with the copy the run "
                f"file recorded: rig resume {paths.run_file} --recorded")
    if text is None:
        copy, sha = _recorded(paths.run_file, Protocol.PATH)
        if _sha(copy) != want or (sha and sha != want):
            raise DamagedFile(f"{paths.run_file}: its copy of the protocol does not match "
                              f"the journal's sha256 {want[:12]}: the run file or journal "
                              "was altered")
        text = copy
        why = "asked for" if recorded else f"{proto} is gone"
        notes.append(f"the protocol is the copy recorded in the run file ({why})")
    rig_path: Path | None = None
    if not started.get("sim"):
        rig_path = Path(str(started.get("rig", "")))
        rig_sha = str(started.get("rig_sha256", ""))
        ok = rig_path.is_file() and (not rig_sha or
                                     hashlib.sha256(rig_path.read_bytes()).hexdigest()
                                     == rig_sha)
        if not ok or recorded:
            copy, _ = _recorded(paths.run_file, RigConfig.PATH)
            if rig_sha and _sha(copy) != rig_sha:
                raise DamagedFile(f"{paths.run_file}: its copy of the rig config does not "
                                  f"match the journal's sha256 {rig_sha[:12]}")
            spare = paths.run_file.with_name(paths.run_file.stem + ".rig.yaml")
            spare.write_text(copy, encoding="utf-8")
            why = "asked for" if recorded else f"{rig_path} moved or changed"
            notes.append(f"the rig config is the copy recorded in the run file, written "
                         f"to {spare} ({why})")
            rig_path = spare
    return ResumeSources(started, text, proto, rig_path, notes)
