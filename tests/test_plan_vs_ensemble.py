"""`rig plan`'s forecast against what an ensemble of simulated campaigns measures: the
forecast 1-sigma error of V* and of beta is the scatter of the fitted values over
seeded campaigns of the same protocol on the simulated rig, within what 14 campaigns can
tell (the sd of 14 values is itself uncertain by 20 %). The benchmark
(`python -m rig.bench plan`) holds it to 25 % on longer ensembles."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from rig.cli import main
from rig.plan.forecast import forecast
from rig.plan.model import sim_model

N = 14
PROTOCOL = """\
protocol: forecast-check
rig: {rig}
seed: 7
steps:
  - prepare: {{vibration: 100 %, duration: 10 s, record: {{lid: {{stats: 1 s}}}}}}
  - tare: {{duration: 1 s}}
  - sweep:
      over: {{vibration: [0 %, 100 %], velocity: [33 um/s, 100 um/s, 330 um/s, 1 mm/s]}}
      repeats: 2
      order: shuffled
      each:
        - pull: {{intruder: wire, distance: 10 mm, return: true, settle: 1 s,
                 record: {{force: auto, lid: auto}}}}
on_fault: {{link_lost: suspend, overload: skip_unit, default: abort}}
"""


def test_the_forecast_error_is_the_scatter_of_an_ensemble(tmp_path: Path):
    from rig.protocol.rigload import SIM_RIG

    proto = tmp_path / "p.yaml"
    proto.write_text(PROTOCOL.format(rig=SIM_RIG))
    out = tmp_path / "ens"
    assert main(["sim", "ensemble", str(proto), "-n", str(N), "--workers", "2",
                 "--seed0", "40", "--out", str(out)]) == 0
    values: dict[str, list[float]] = {}
    for f in sorted((out / "results").glob("*.json")):
        for row in json.loads(f.read_text())["fits"]:
            if row["parameter"] in ("V*", "beta") and math.isfinite(row["value"] or math.nan):
                key = f"{row['parameter']} [{row['series']} {row['vibration']}]"
                if row["parameter"] == "beta":
                    key = key[:-1] + ", " + row["fit"].split(", ", 1)[-1] + "]"
                values.setdefault(key, []).append(float(row["value"]))
    fc = forecast(proto, sim_model(), draws=200, seed=0)
    checked = 0
    for key in ("V* [wire 100 %]", "beta [wire 0 %, all velocities]"):
        q = fc.get(key)
        assert q is not None, [x.key for x in fc.quantities]
        measured = np.array(values[key])
        assert measured.size >= N - 1, (key, measured.size)
        ratio = q.sd / float(np.std(measured, ddof=1))
        # 3 sigmas of the sd of 14 values (20 % each) and of 200 draws (5 %)
        print(f"{key}: forecast {q.sd:.4g}, ensemble sd {np.std(measured, ddof=1):.4g}, "
              f"ratio {ratio:.2f}")
        assert 0.5 < ratio < 1.75, (key, q.sd, float(np.std(measured, ddof=1)))
        checked += 1
    assert checked == 2
