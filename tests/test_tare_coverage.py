"""The tare's stated error is honest: over 40 tares, each after a pull has come back,
the tare (the probe's zero) against the simulated probe's true reading at rest
(``force.preload_n``), with the default force noise and with 10x that noise and another
preload. A tare's error enters every pull's force error (`rig.report.runs`), so a too
small one would make each pull look better than it is; a too large one would hide the
run scatter. Before the settle rule was tied to the tare's own error, a drift floor of
5 uN let each tare after a pull take in ~9 uN of the held force still creeping away:
coverage 2 % (default noise) and 10 % (10x), 17 and 3 times the stated error rms."""

from __future__ import annotations

import math
from pathlib import Path

import h5py
import numpy as np
import pytest

from rig.cli import main
from rig.engine.tare import TARE_WINDOW_S
from rig.protocol.rigload import SIM_RIG
from rig.storage.schema import Summary, Units

TARES = 40
PROTOCOL = f"""\
protocol: tare-coverage
rig: {{rig}}
steps:
  - prepare: {{{{vibration: 100 %, duration: 2 min, record: {{{{lid: {{{{stats: 1 s}}}}}}}}}}}}
  - sweep:
      over: {{{{velocity: [1 mm/s]}}}}
      repeats: {TARES}
      each:
        - tare: {{{{duration: 1 s}}}}
        - pull: {{{{intruder: wire, distance: 3 mm, vibration: 100 %, return: true,
                 settle: 2 s, record: {{{{force: auto}}}}}}}}
on_fault: {{{{default: abort}}}}
"""


def _tares(run: Path) -> tuple[np.ndarray, np.ndarray, list[float]]:
    values, errors, settled = [], [], []
    with h5py.File(run, "r") as h5:
        for unit in h5[Units.PATH].values():
            for attempt in unit.values():
                a = attempt.attrs
                if Summary.attr(Summary.TARE_N) in a:
                    values.append(float(a[Summary.attr(Summary.TARE_N)]))
                    errors.append(float(a[Summary.attr(Summary.TARE_STDERR)]))
                    settled.append(float(a[Summary.attr(Summary.TARE_SETTLE)]))
    return np.array(values), np.array(errors), settled


@pytest.mark.parametrize(("noise", "preload"), [(None, 1.0), (2.0e-4, 0.4)],
                         ids=["default-noise", "10x-noise"])
def test_the_tare_error_covers_the_probe_s_true_zero(tmp_path: Path, noise, preload):
    sim = tmp_path / "sim.yaml"
    params = f"packing: {{params: {{force_noise: {noise}}}}}\n" if noise else ""
    sim.write_text(params + f"force: {{preload_n: {preload}}}\n")
    proto = tmp_path / "p.yaml"
    proto.write_text(PROTOCOL.format(rig=SIM_RIG))
    assert main(["run", str(proto), "--sim", "--sim-config", str(sim), "--sim-seed", "5",
                 "--out", str(tmp_path / "runs")]) == 0
    (run,) = (tmp_path / "runs").glob("*.h5")
    tare, err, settled = _tares(run)
    assert tare.size == TARES and np.all(err > 0)
    # after the preparation nothing creeps: two windows; after a pull, minutes
    assert settled[0] == pytest.approx(2 * TARE_WINDOW_S, abs=0.1), settled
    assert min(settled[1:]) > 4 * TARE_WINDOW_S, settled
    z = (tare - preload) / err
    coverage = float(np.mean(np.abs(z) <= 1.0))
    rms = float(np.sqrt(np.mean(z**2)))
    # 40 tares: the coverage's own sd is 7 %, the rms's 11 %; 3 sigma either way
    band = 3 * math.sqrt(0.68 * 0.32 / TARES)
    assert abs(coverage - 0.683) <= band, (coverage, rms, z)
    assert 0.67 <= rms <= 1.33, (coverage, rms, z)
