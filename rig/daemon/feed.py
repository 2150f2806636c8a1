"""What the daemon's readers are told while a job runs, all of it read from the engine
(its events and its `rig.engine.runner.Progress`), nothing recomputed from the blocks:

- every engine event to the daemon's log (but ``state`` and ``drive``) and the stream,
  and the recent faults and suspensions that ``rig status`` lists;
- one mu_eff(V) point per finished wire pull, judged by the report's own rule
  (`rig.report.runs.pull_record` on the attempt just written: its steady window, mean
  force and mu_eff, ``steady`` False when it reached no steady state, which the
  dashboard draws hollow and grey); when the record cannot be read back, the engine's
  mean force over the second half of the pull (``last_pull_force_n``) over S_t P(h),
  marked ``judged`` False;
- one decimated ``sample`` per display tick (`rig.daemon.stream.SAMPLE_HZ`), whatever
  the DAQ's rate.
"""

from __future__ import annotations

import collections
import logging
import threading
import time
from collections.abc import Callable
from typing import Any

from rig.daemon.current import Current
from rig.daemon.stream import SAMPLE_HZ, Broadcaster

log = logging.getLogger(__name__)

#: engine events that `rig status` lists as the run's recent faults and suspensions
FAULT_KINDS = frozenset({"fault", "suspended", "recovered", "skip", "retry"})


class Feed:
    def __init__(self, current: Current, bus: Broadcaster,
                 status: Callable[[], dict[str, Any]]) -> None:
        self.current = current
        self.db = current.db
        self.bus = bus
        self.status = status
        self.faults: collections.deque[dict[str, Any]] = collections.deque(maxlen=5)
        self.cell: Any = None  # rig.analysis.derived.Cell, for the mu_eff points

    def new_run(self) -> None:
        """A run starts: its traces, points and faults replace the last run's."""
        self.bus.clear_run()
        self.faults.clear()

    def on_event(self, kind: str, message: str, data: dict[str, Any]) -> None:
        """The engine's listener (in its thread)."""
        job_id = self.current.job_id
        if kind == "unit_end" and str(data.get("status")) == "done":
            self._point(data)
        unconfirmed = kind in ("safe_state", "contain") and data.get("confirmed") == 0
        if kind in FAULT_KINDS or unconfirmed:
            self.faults.append({"kind": kind, "message": message, "wall": time.time()})
        if kind not in ("state", "drive"):
            self.db.log(kind, message, job_id)
        self.bus.publish("event", {"kind": kind, "message": message, "wall": time.time(),
                                   "job": job_id, "data": data})
        if kind in ("state", "unit_end", "unit_start", "suspended", "recovered"):
            self.bus.publish("status", self.status())

    def _point(self, data: dict[str, Any]) -> None:
        eng = self.current.engine
        if eng is None:
            return
        p = eng.progress
        uid = data.get("unit_id")
        if p.last_pull_force_n is None or p.last_pull_unit_id != uid:
            return  # this unit ended no pull
        unit = next((u for u in eng.plan.units if u.id == uid), None)
        if unit is None:
            return
        v = unit.params.get("velocity_m_s")
        if not isinstance(v, int | float):
            return
        f = float(p.last_pull_force_n)
        point: dict[str, Any] = {"unit_id": unit.id, "velocity_m_s": float(v), "force_n": f,
                                 "vibration": str(unit.params.get("vibration", "")),
                                 "intruder": str(unit.params.get("intruder", "wire"))}
        cell = self.cell
        if cell is not None and point["intruder"] == "wire":
            from rig.analysis.derived import pressure

            point["mu_eff"] = f / (cell.S_t * pressure(cell))
            point.update(self._judged(eng, unit.id))
        self.bus.publish("point", point)

    def _judged(self, eng: Any, unit_id: str) -> dict[str, Any]:
        """The pull as `rig report` will judge it, read back from the run file."""
        from rig.report.runs import pull_record

        try:
            rec = eng.run_file.read_attempt(unit_id, pull_record)
        except Exception as exc:  # a display must never stop the run
            log.warning("could not judge the pull of %s for the dashboard: %s", unit_id, exc)
            return {"judged": False}
        if rec is None:
            return {"judged": False}
        if isinstance(rec, str):  # no steady window could be found at all
            return {"judged": True, "steady": False, "note": rec}
        out: dict[str, Any] = {"judged": True, "steady": bool(rec.steady), "note": rec.note}
        if rec.mu_eff == rec.mu_eff:
            out["mu_eff"] = float(rec.mu_eff)
        return out

    def sample_loop(self) -> None:
        """The sampler thread: one sample per tick while the rig time moves."""
        period = 1.0 / SAMPLE_HZ
        last_t: float | None = None
        while self.current.stopping is None:
            time.sleep(period)
            eng = self.current.engine
            if eng is None:
                continue
            p = eng.progress
            if p.rig_time_s == last_t:
                continue
            last_t = p.rig_time_s
            self.bus.publish("sample", {"t_s": p.rig_time_s, "force_n": p.last_force_n,
                                        "lid_m": p.last_lid_m,
                                        "accel_rms_m_s2": p.last_accel_rms_m_s2,
                                        "state": p.state, "units_done": p.units_done,
                                        "units_total": p.units_total,
                                        "eta_wall_s": p.eta_wall_s,
                                        "unit_label": p.unit_label})

    def load_cell(self, rig_config: Any) -> None:
        """The analysis' cell from the rig config (rig.analysis takes seconds to import:
        done off the start-up path, before the first finished pull needs it)."""
        cfg = getattr(rig_config, "cell", None)
        if cfg is None:
            return
        from rig.analysis.derived import Cell

        self.cell = Cell(S_t=cfg.wire_surface, h=cfg.wire_depth, d=cfg.grain_diameter,
                         rho=cfg.grain_density)

    def start_threads(self, rig_config: Any) -> threading.Thread:
        threading.Thread(target=self.load_cell, args=(rig_config,),
                         name="rig-analysis-import", daemon=True).start()
        sampler = threading.Thread(target=self.sample_loop, name="rig-sampler", daemon=True)
        sampler.start()
        return sampler
