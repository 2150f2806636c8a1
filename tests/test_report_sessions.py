"""A resumed run is counted over all its sessions: the runs table of `rig report` said
"done, 69 units" for 80, the count of the last session's exit record only."""

from __future__ import annotations

import re
from pathlib import Path

import h5py
import numpy as np
from test_report_runs import RIG_TEXT

from rig.cli import report as cmd
from rig.report.runs import load_campaign
from rig.storage import RunFile, RunMeta, units_done
from rig.storage.schema import PULL_FORCE, Exit
from rig.storage.schema import Summary as S

RATE = 20.0


def _pull(run: RunFile, uid: str, i: int, *, status: str = "done") -> None:
    rng = np.random.default_rng(i)
    u = run.unit(uid, {"velocity_m_s": 1e-5, "vibration": "100 %", "repeat": 1},
                 label=f"pull {uid}", index=i)
    x = 1e-5 * np.arange(24_000) / RATE
    force = 2e-4 * (1 - np.exp(-x / 5e-5)) + rng.normal(0, 4e-6, x.size)
    u.channel(PULL_FORCE, "N", rate_hz=RATE, t0_s=0.0).append(force)
    u.end(status, {S.COMMANDED_VELOCITY: 1e-5, S.TRAVEL: 0.012, S.INTRUDER: "wire",
                   S.BEAD_DIAMETER: 0.0, S.DRIVE_FRACTION: 1.0})


def test_units_done_over_every_session_of_a_resumed_run(tmp_path: Path) -> None:
    ids = [f"u{i:04d}-p" for i in range(8)]
    units = [{"id": u, "index": i, "label": f"pull {u}", "params": {}}
             for i, u in enumerate(ids)]
    path = tmp_path / "resumed.h5"
    run = RunFile.create(path, RunMeta(run_id="resumed", protocol_name="hand",
                                       protocol_text="protocol: hand\n",
                                       rig_config_text=RIG_TEXT, units=units))
    for i in range(3):
        _pull(run, ids[i], i)
    _pull(run, ids[3], 3, status="interrupted")  # interrupted, run again next session
    run.close("interrupted", "SIGTERM received", {"done": 3})
    for session in range(2):  # two resumes, each closing with its own counts
        run = RunFile.reopen(path)
        first = 3 + 2 * session
        for i in range(first, first + 2):
            _pull(run, ids[i], i)
        run.close("interrupted" if session == 0 else "done", "", {"done": 2})
    with h5py.File(path, "r") as f:
        assert f[Exit.PATH].attrs[Exit.count("done")] == 2  # the last session's own count
        assert units_done(f) == 7
        assert units_done(f, ids[:4]) == 4  # u0003 counted once, by its done attempt
    c = load_campaign([path])
    assert c.runs[0].n_done == 7 and c.runs[0].n_planned == 8
    out = tmp_path / "rep"
    assert cmd.main([str(path), "--out", str(out)]) == 0
    page = (out / "report.html").read_text()
    assert re.search(r"<td>units done</td><td[^>]*>7</td>", page), page[:3000]
