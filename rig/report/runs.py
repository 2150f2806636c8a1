"""Run files -> per-unit records: what each unit measured, and what is missing.

One `PullRecord` per pull that finished (its steady window, mean force with the blocking
error, lid height, packing fraction, pressure, mu_eff), one `Gap` per planned unit that
gave nothing usable (not run, failed, interrupted, still running, no force recorded, or
no steady window), one `PrepareRecord` per preparation (the compaction curve) and one
`ResponseRecord` per frequency response.

The cell's numbers come from the rig config text stored in the run file (``cell``
section), so the report never falls back on the simulator's values. Two things the rig
config does not hold are taken from elsewhere and named in ``Campaign.notes``:
- the packing fraction phi of P(h) = P0 + phi rho g h: from the lid height when the grain
  mass and the cell's section are known (`Geometry`), else the paper's phi = 0.6;
- the overshoot length of the steady-window rule: the paper's "a few mm" for the wire
  (1 mm, a third of 3 mm) and one grain diameter d for a bead (d / 3).

A damaged run file (cut short, overwritten) is read as far as it can be: the damage is
named in ``Campaign.notes`` and ``RunInfo.damage``, and each unit that cannot be read
whole is a `Gap` saying so; a file whose root cannot be read raises `ReportError`.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import h5py
import numpy as np

from rig.analysis import AnalysisError, Cell, analyse_pull, packing_fraction, wire_mu
from rig.analysis.derived import pressure
from rig.errors import ConfigError, RigError
from rig.storage.schema import (
    FREQUENCY_RESPONSE,
    PREPARE_ACCEL_SNAPSHOTS,
    PREPARE_LID,
    PREPARE_LID_STATS,
    PULL_ACCEL_SNAPSHOTS,
    PULL_FORCE,
    PULL_LID,
    Attempt,
    Channel,
    Entry,
    Events,
    FrequencyResponse,
    Instrument,
    Kind,
    Note,
    Plan,
    Protocol,
    RigConfig,
    SnapshotsTable,
    Software,
    StatsTable,
    Status,
    Summary,
    Units,
    attempt_name,
    attempt_names,
)
from rig.units import to_si
from rig.yamlsource import loads

if TYPE_CHECKING:
    from rig.storage.reader import FileState


class ReportError(RigError):
    """A run file cannot be read as a run (missing, not HDF5, not a sonorig run)."""


PAPER_PHI = 0.6  # physics.md: packing fraction after preparation
WIRE_STEADY_AFTER_M = 3e-3  # physics.md: the wire's force is steady after a few mm


@dataclass(frozen=True)
class Geometry:
    """What the packing fraction needs: phi = mass / (rho L W (h_lid - offset))."""

    grain_mass_kg: float
    cell_length_m: float
    cell_width_m: float
    lid_offset_m: float = 0.0


@dataclass(frozen=True)
class Options:
    """Choices of the analysis a user may override (None: the defaults above)."""

    geometry: Geometry | None = None
    wire_scale_m: float | None = None
    bead_scale_m: float | None = None


@dataclass(frozen=True)
class RunInfo:
    """One run file's metadata, as the page shows it."""

    path: str
    run_id: str
    title: str
    status: str
    reason: str
    start_time: str
    end_time: str
    protocol_file: str
    protocol_sha256: str
    protocol_text: str
    rig_config_file: str
    software_version: str
    host: str
    sim: bool
    sim_config: str
    sim_seed: str
    n_planned: int
    n_done: int  # planned units with a done attempt, over every session of the run
    order: str
    seed: str
    events: tuple[tuple[str, str, float, str], ...]  # kind, message, t_s, unit_id
    damage: str = ""  # what could not be read ("" for a sound file)


@dataclass(frozen=True)
class PullRecord:
    """One finished pull. Lengths in m, velocities in m/s, forces in N, pressure in Pa.

    ``window_*_m`` are travel (distance from the pull's start); ``mu_eff`` is the wire's
    (NaN for a bead: it needs the wire's force at the same point, see tables); ``note``
    is empty when the pull is fine, else what is doubtful (not steady, ...)."""

    run_id: str
    unit_id: str
    attempt: int
    index: int
    label: str
    intruder: str  # "wire" or "bead"
    bead_diameter_m: float  # 0 for the wire
    vibration: str  # the level as written, e.g. "100 %"
    vibration_kind: str
    vibration_value: float
    drive_fraction: float
    velocity_m_s: float  # commanded (after the stage's quantisation)
    repeat: int
    travel_m: float
    window_start_m: float
    window_end_m: float
    steady: bool
    window_rule: str
    force_n: float
    force_stderr: float
    force_n_eff: float
    lid_height_m: float
    phi: float
    pressure_pa: float
    mu_eff: float
    mu_stderr: float
    accel_rms_m_s2: float
    note: str = ""

    @property
    def series(self) -> str:
        """The intruder as a curve label: "wire" or "bead 2 mm"."""
        if self.intruder == "bead":
            return f"bead {self.bead_diameter_m * 1e3:g} mm"
        return "wire"


@dataclass(frozen=True)
class Gap:
    """A planned unit that gave no usable pull: ``what`` says why."""

    run_id: str
    unit_id: str
    label: str
    what: str


@dataclass(frozen=True)
class PrepareRecord:
    """A preparation's lid height (1 row per stats interval) and accelerometer rms."""

    run_id: str
    unit_id: str
    t_s: np.ndarray
    lid_m: np.ndarray
    phi: np.ndarray | None
    accel_t_s: np.ndarray
    accel_rms_m_s2: np.ndarray


@dataclass(frozen=True)
class ResponseRecord:
    """A frequency response: rms acceleration per drive frequency."""

    run_id: str
    unit_id: str
    frequency_hz: np.ndarray
    rms_m_s2: np.ndarray


@dataclass
class Campaign:
    """Everything read from one or more run files."""

    runs: list[RunInfo] = field(default_factory=list)
    pulls: list[PullRecord] = field(default_factory=list)
    gaps: list[Gap] = field(default_factory=list)
    prepares: list[PrepareRecord] = field(default_factory=list)
    responses: list[ResponseRecord] = field(default_factory=list)
    cell: Cell = field(default_factory=Cell)
    notes: list[str] = field(default_factory=list)


# ---- small readers ---------------------------------------------------------------------
def _text(value: Any) -> str:
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if isinstance(value, np.ndarray) and value.shape == ():
        return _text(value[()])
    return "" if value is None else str(value)


def _attr(obj: h5py.HLObject, name: str, default: Any = "") -> Any:
    return obj.attrs[name] if name in obj.attrs else default


def _float(value: Any, default: float = math.nan) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return default


def _dataset_text(group: h5py.Group, name: str) -> str:
    if name not in group:
        return ""
    return _text(group[name][()])


def _times(ds: h5py.Dataset) -> np.ndarray:
    """Sample times (s) of a channel: t0 + i / rate, mid-interval for decimated means."""
    rate = _float(_attr(ds, Channel.RATE_HZ, math.nan))
    t0 = _float(_attr(ds, Channel.T0_S, 0.0), 0.0)
    n = ds.shape[0]
    if math.isfinite(rate) and rate > 0:
        half = 0.5 if _text(_attr(ds, Channel.KIND, Kind.RAW)) == Kind.MEAN else 0.0
        return t0 + (np.arange(n) + half) / rate
    tname = _text(_attr(ds, Channel.TIME, ""))
    parent = ds.parent
    if tname and tname in parent:
        return np.asarray(parent[tname][:n], dtype=float)
    raise ReportError(f"{ds.name}: neither rate_hz nor a time dataset")


def _table(group: h5py.Group, name: str,
           truncated_at: int | None = None) -> dict[str, np.ndarray] | None:
    """A table's columns, cut to the shortest (and, in a file truncated at
    ``truncated_at`` bytes, to the rows whose chunks are whole)."""
    if name not in group or not isinstance(group[name], h5py.Group):
        return None
    g = group[name]
    sets = {k: g[k] for k in g if isinstance(g[k], h5py.Dataset)}
    if truncated_at is not None:
        from rig.storage.reader import readable_length

        keep = min((readable_length(d, truncated_at) for d in sets.values()), default=0)
        cols = {k: np.asarray(d[:keep]) for k, d in sets.items()}
    else:
        cols = {k: np.asarray(d[()]) for k, d in sets.items()}
    n = min((c.shape[0] for c in cols.values()), default=0)  # a torn row: shortest wins
    return {k: v[:n] for k, v in cols.items()}


# ---- the cell ---------------------------------------------------------------------------
_CELL_KEYS = {"wire_surface": ("S_t", "m**2"), "wire_depth": ("h", "m"),
              "grain_diameter": ("d", "m"), "grain_density": ("rho", "kg/m**3")}
_GEOMETRY_KEYS = {"grain_mass": "kg", "cell_length": "m", "cell_width": "m",
                  "lid_offset": "m"}


def cell_from_rig_text(text: str, where: str = "rig config") -> tuple[Cell, Geometry | None,
                                                                      list[str]]:
    """The analysis's `Cell` from a rig config's ``cell`` section (and a `Geometry` if
    the section has grain_mass, cell_length and cell_width), with notes on what was
    missing and taken from the paper instead."""
    cell, geometry, notes = _cell_from_rig_text(text, where)
    return cell, geometry, list(notes)


@functools.lru_cache(maxsize=16)
def _cell_from_rig_text(text: str, where: str) -> tuple[Cell, Geometry | None,
                                                        tuple[str, ...]]:
    """`cell_from_rig_text`, once per stored config: the dashboard judges every pull of a
    run from the same run file's copy (a YAML parse each time otherwise)."""
    notes: list[str] = []
    try:  # the loader with limits: a run file's copy is input like any other
        data = loads(text, where)[0] if text else None
    except ConfigError as exc:
        data = None
        notes.append(f"{where}: the stored rig config cannot be read ({exc})")
    section = data.get("cell") if isinstance(data, Mapping) else None
    if not isinstance(section, Mapping):
        notes.append(f"{where}: no cell section; the paper's cell numbers are used")
        section = {}
    values: dict[str, float] = {}
    for key, (name, unit) in _CELL_KEYS.items():
        if key in section:
            try:
                values[name] = to_si(section[key], unit, where=f"{where} cell.{key}")
            except ConfigError as exc:
                notes.append(f"{exc}; the paper's value is used")
        else:
            notes.append(f"{where}: cell.{key} missing; the paper's value is used")
    geo: dict[str, float] = {}
    for key, unit in _GEOMETRY_KEYS.items():
        if key in section:
            try:
                geo[key] = to_si(section[key], unit, where=f"{where} cell.{key}")
            except ConfigError as exc:
                notes.append(str(exc))
    geometry = None
    if {"grain_mass", "cell_length", "cell_width"} <= geo.keys():
        geometry = Geometry(geo["grain_mass"], geo["cell_length"], geo["cell_width"],
                            geo.get("lid_offset", 0.0))
    return Cell(phi=PAPER_PHI, **values), geometry, tuple(notes)


def _cell_of(f: h5py.File, where: str) -> tuple[Cell, Geometry | None, list[str]]:
    """`cell_from_rig_text` of the rig config stored in run file ``f``."""
    rig_text = ""
    inst = _guarded("the instrument group", [], lambda: f.get(Instrument.PATH), None)
    if inst is not None and RigConfig.basename() in inst:
        rig_text = _guarded("the rig config", [],
                            lambda: _dataset_text(inst[RigConfig.basename()], Note.DATA), "")
    return cell_from_rig_text(rig_text, where=where)


# ---- one run file -----------------------------------------------------------------------
def _guarded(what: str, damage: list[str], read: Any, default: Any) -> Any:
    """``read()``, or ``default`` with the damage noted when the file is damaged there."""
    from rig.storage.reader import damage_of

    try:
        return read()
    except (OSError, RuntimeError, KeyError, ValueError) as exc:
        why = damage_of(exc)
        if why is None:
            raise
        damage.append(f"{what} unreadable ({why})")
        return default


def _events(e: h5py.Group, truncated_at: int | None) -> list[tuple[str, str, float, str]]:
    events: list[tuple[str, str, float, str]] = []
    ev = _table(e, Events.basename(), truncated_at)
    kind = Events.KIND_FIELD
    if ev is not None and kind in ev:
        for i in range(ev[kind].shape[0]):
            events.append((_text(ev[kind][i]), _text(ev.get(Events.MESSAGE, ev[kind])[i]),
                           _float(ev[Events.T_S][i]) if Events.T_S in ev else math.nan,
                           _text(ev[Events.UNIT_ID][i]) if Events.UNIT_ID in ev else ""))
    return events


def _run_info(path: Path, f: h5py.File, damage: list[str],
              truncated_at: int | None) -> RunInfo:
    from rig.storage.reader import units_done

    e = f[Entry.PATH]
    plan = _guarded("the plan", damage, lambda: f.get(Plan.PATH), None)
    n_planned = int(_attr(plan, Plan.N_UNITS, 0)) if plan is not None else 0
    prot = _guarded("the protocol", damage, lambda: f.get(Protocol.PATH), None)
    inst = _guarded("the instrument group", damage, lambda: f.get(Instrument.PATH), None)
    rigc = inst.get(RigConfig.basename()) if inst is not None else None
    soft = _guarded("the software group", damage, lambda: f.get(Software.PATH), None)
    events = _guarded("the events table", damage, lambda: _events(e, truncated_at), [])
    planned = [uid for uid, _, _ in _guarded("the plan", damage, lambda: _planned(f), [])]
    n_done = _guarded("the units", damage, lambda: units_done(f, planned or None), -1)
    return RunInfo(
        path=str(path), run_id=_text(_attr(e, Entry.RUN_ID, path.stem)),
        title=_text(_attr(e, Entry.TITLE, "")),
        status=_live_status(path, _text(_attr(e, Entry.STATUS, "unknown"))),
        reason=_text(_attr(e, Entry.REASON, "")),
        start_time=_text(_attr(e, Entry.START_TIME, "")),
        end_time=_text(_attr(e, Entry.END_TIME, "")),
        protocol_file=_text(_attr(prot, Note.FILE_NAME, "")) if prot is not None else "",
        protocol_sha256=_text(_attr(prot, Protocol.SHA256, "")) if prot is not None else "",
        protocol_text=_dataset_text(prot, Note.DATA) if prot is not None else "",
        rig_config_file=_text(_attr(rigc, Note.FILE_NAME, "")) if rigc is not None else "",
        software_version=_text(_attr(soft, Software.VERSION, "")) if soft is not None else "",
        host=_text(_attr(soft, Software.HOST, "")) if soft is not None else "",
        sim=bool(_attr(e, Entry.SIM, False)), sim_config=_text(_attr(e, Entry.SIM_CONFIG, "")),
        sim_seed=_text(_attr(e, Entry.SIM_SEED, "")), n_planned=n_planned, n_done=n_done,
        order=_text(_attr(plan, Plan.ORDER, "")) if plan is not None else "",
        seed=_text(_attr(plan, Plan.SEED, "")) if plan is not None else "",
        events=tuple(events), damage="; ".join(dict.fromkeys(damage)),
    )


def _planned(f: h5py.File) -> list[tuple[str, str, dict[str, Any]]]:
    plan = f.get(Plan.PATH)
    if plan is None or Plan.UNIT_ID not in plan:
        return []
    ids = [_text(x) for x in plan[Plan.UNIT_ID][()]]
    labels = ([_text(x) for x in plan[Plan.LABEL][()]] if Plan.LABEL in plan
              else [""] * len(ids))
    params: list[dict[str, Any]] = []
    raw = plan[Plan.PARAMS][()] if Plan.PARAMS in plan else [b"{}"] * len(ids)
    for p in raw:
        try:
            params.append(json.loads(_text(p)))
        except json.JSONDecodeError:
            params.append({})
    return list(zip(ids, labels, params, strict=False))


def _attempts(group: h5py.Group) -> list[h5py.Group]:
    return [group[k] for k in attempt_names(group)]


def _lid_mean(att: h5py.Group) -> float:
    for name in (PULL_LID, PREPARE_LID):
        if name in att and att[name].shape[0]:
            return float(np.mean(att[name][()]))
    st = _table(att, PREPARE_LID_STATS)
    mean = StatsTable.MEAN
    if st is not None and st[mean].size:
        return float(np.mean(st[mean][-max(1, st[mean].size // 10):]))
    return math.nan


def _phi(h_lid: float, geometry: Geometry | None, rho: float) -> float:
    if geometry is None or not math.isfinite(h_lid):
        return math.nan
    try:
        return float(packing_fraction(h_lid, mass_kg=geometry.grain_mass_kg, rho_kg_m3=rho,
                                      length_m=geometry.cell_length_m,
                                      width_m=geometry.cell_width_m,
                                      offset_m=geometry.lid_offset_m))
    except AnalysisError:
        return math.nan


def _pull(run_id: str, uid: str, label: str, att: h5py.Group, cell: Cell,
          options: Options) -> PullRecord | str:
    """The pull of one done attempt, or why there is none."""
    if PULL_FORCE not in att:
        return f"no force recorded ({PULL_FORCE} missing)"
    a = att.attrs
    params: dict[str, Any] = {}
    try:
        params = json.loads(_text(_attr(att, Attempt.PARAMS, "{}")))
    except json.JSONDecodeError:
        pass
    ds = att[PULL_FORCE]
    force = np.asarray(ds[()], dtype=float)
    if force.size == 0:
        return "no force samples"
    t = _times(ds)
    t0 = _float(_attr(ds, Channel.T0_S, 0.0), 0.0)
    velocity = Summary.attr(Summary.COMMANDED_VELOCITY)
    v = _float(_attr(att, velocity, params.get("velocity_m_s")))
    if not (math.isfinite(v) and v > 0):
        return f"no commanded velocity ({velocity} missing)"
    travel = _float(_attr(att, Summary.attr(Summary.TRAVEL), math.nan))
    x = v * (t - t0)
    if math.isfinite(travel) and travel > 0:
        x = np.minimum(x, travel)  # the stage stopped: samples after it are at rest
    else:
        travel = float(x[-1])
    intruder = _text(_attr(att, Summary.attr(Summary.INTRUDER),
                           params.get("intruder", "wire"))) or "wire"
    diameter = _float(_attr(att, Summary.attr(Summary.BEAD_DIAMETER),
                            params.get("bead_diameter_m", 0.0)), 0.0)
    wire_scale = options.wire_scale_m or (WIRE_STEADY_AFTER_M / 3.0)
    # a bead pull drags the wire too: its force relaxes from both overshoots, the
    # bead's (about a grain) and the wire's (a few mm), and the window waits for both
    scale = max(options.bead_scale_m or (cell.d / 3.0), wire_scale) if intruder == "bead" \
        else wire_scale
    try:
        res = analyse_pull(x, force, overshoot_scale_m=scale, dt=None)
    except AnalysisError as exc:
        return f"no steady window: {exc}"
    tare_se = _float(_attr(att, Summary.attr(Summary.TARE_STDERR), 0.0), 0.0)
    if tare_se > 0:  # the tare in use is part of the force: its error too
        res = replace(res, force=replace(res.force, stderr=math.hypot(res.force.stderr,
                                                                     tare_se)))
    w = res.window
    notes = [] if w.steady else ["not steady: " + w.rule.split("; ")[-1]]
    if res.force.value < 0:
        # a drag cannot push: the tare caught a force that had not relaxed (creep after
        # the previous move) or the probe drifted
        notes.append("negative mean force: check the tare")
    note = "; ".join(notes)
    h_lid = _lid_mean(att)
    phi = _phi(h_lid, options.geometry, cell.rho)
    phi_used = phi if math.isfinite(phi) else cell.phi
    p = pressure(cell, phi=phi_used)
    mu = wire_mu(res.force, cell, phi=phi_used) if intruder != "bead" else None
    snaps = _table(att, PULL_ACCEL_SNAPSHOTS)
    rms = SnapshotsTable.RMS
    accel = float(np.mean(snaps[rms])) if snaps is not None and snaps[rms].size else math.nan
    return PullRecord(
        run_id=run_id, unit_id=uid, attempt=int(_attr(att, Attempt.ATTEMPT, 1)),
        index=int(_attr(att, Attempt.INDEX, -1)) if Attempt.INDEX in a else -1, label=label,
        intruder=intruder, bead_diameter_m=diameter,
        vibration=_vibration_label(params, att),
        vibration_kind=str(params.get("vibration_kind", "")),
        vibration_value=_float(params.get("vibration_value")),
        drive_fraction=_float(_attr(att, Summary.attr(Summary.DRIVE_FRACTION), math.nan)),
        velocity_m_s=v, repeat=int(params.get("repeat", 1) or 1), travel_m=travel,
        window_start_m=float(x[w.start_index] - x[0]),
        window_end_m=float(x[w.end_index - 1] - x[0]), steady=bool(w.steady),
        window_rule=w.rule, force_n=res.force.value, force_stderr=res.force.stderr,
        force_n_eff=res.force.n_eff, lid_height_m=h_lid, phi=phi, pressure_pa=p,
        mu_eff=mu.value if mu is not None else math.nan,
        mu_stderr=mu.stderr if mu is not None else math.nan, accel_rms_m_s2=accel,
        note=note,
    )


def pull_record(att: h5py.Group, options: Options | None = None) -> PullRecord | str:
    """One recorded attempt's pull as `rig report` judges it (its steady window, mean
    force, mu_eff, with the cell and geometry of the rig config stored in the same file),
    or why there is none: for a display that shows a pull as the report will."""
    cell, geometry, _ = _cell_of(att.file, "rig config")
    opts = options or Options()
    if opts.geometry is None and geometry is not None:
        opts = replace(opts, geometry=geometry)
    return _pull("", _text(_attr(att, Attempt.UNIT_ID, "")),
                 _text(_attr(att, Attempt.LABEL, "")), att, cell, opts)


def _vibration_label(params: Mapping[str, Any], att: h5py.Group) -> str:
    """The level as the protocol wrote it, else from the drive fraction the unit used."""
    if params.get("vibration"):
        return str(params["vibration"])
    frac = _float(_attr(att, Summary.attr(Summary.DRIVE_FRACTION), math.nan))
    return f"{frac * 100:.3g} %" if math.isfinite(frac) else "unknown"


def _prepare(run_id: str, uid: str, att: h5py.Group, cell: Cell,
             geometry: Geometry | None) -> PrepareRecord | None:
    st = _table(att, PREPARE_LID_STATS)
    lid_t = lid = None
    if st is not None and StatsTable.MEAN in st and st[StatsTable.MEAN].size:
        g = att[PREPARE_LID_STATS]
        dt = _float(_attr(g, StatsTable.INTERVAL_S, 0.0), 0.0)
        lid_t = st[StatsTable.T].astype(float) + dt / 2  # rows are stamped at the start
        lid = st[StatsTable.MEAN].astype(float)
    elif PREPARE_LID in att and att[PREPARE_LID].shape[0]:
        lid_t, lid = _times(att[PREPARE_LID]), np.asarray(att[PREPARE_LID][()], float)
    if lid is None or lid_t is None:
        return None
    phi = None
    if geometry is not None:
        try:
            phi = packing_fraction(lid, mass_kg=geometry.grain_mass_kg, rho_kg_m3=cell.rho,
                                   length_m=geometry.cell_length_m,
                                   width_m=geometry.cell_width_m, offset_m=geometry.lid_offset_m)
        except AnalysisError:
            phi = None
    snaps = _table(att, PREPARE_ACCEL_SNAPSHOTS)
    at = snaps[SnapshotsTable.T_S].astype(float) if snaps is not None else np.zeros(0)
    ar = snaps[SnapshotsTable.RMS].astype(float) if snaps is not None else np.zeros(0)
    return PrepareRecord(run_id, uid, lid_t, lid, phi, at, ar)


def read_run(path: str | os.PathLike[str], campaign: Campaign, options: Options) -> None:
    """Add one run file's records, gaps and metadata to ``campaign``."""
    from rig.storage import open_run
    from rig.storage.reader import file_state

    p = Path(path)
    try:
        state = file_state(p)
        ctx = open_run(p)
        f = ctx.__enter__()
    except (OSError, RigError) as exc:
        raise ReportError(f"{p}: cannot be read as a run file: {exc}") from exc
    try:
        _read_open_run(p, f, state, campaign, options)
    except (OSError, RuntimeError, KeyError) as exc:  # damaged where nothing was expected
        from rig.storage.reader import damage_of

        why = damage_of(exc)
        if why is None:
            raise
        raise ReportError(f"{p}: cannot be read as a run file: damaged "
                          f"({'; '.join(filter(None, [state.damage, why]))})") from exc
    finally:
        ctx.__exit__(None, None, None)


def _read_open_run(p: Path, f: h5py.File, state: FileState, campaign: Campaign,
                   options: Options) -> None:
    try:
        sound = Entry.PATH in f and Units.PATH in f
    except (OSError, RuntimeError, KeyError) as exc:
        raise ReportError(f"{p}: cannot be read as a run file: damaged, "
                          f"{state.damage or 'its metadata'}: {Units.PATH} cannot be "
                          f"read ({exc})") from exc
    if not sound:
        raise ReportError(f"{p}: not a sonorig run file (no {Units.PATH})")
    damage = [state.damage] if state.damage else []
    size = state.size if state.missing_bytes else None
    info = _run_info(p, f, damage, size)
    campaign.runs.append(info)
    if info.damage:
        campaign.notes.append(f"{info.run_id}: {p} is damaged: {info.damage}. Units "
                              "that cannot be read whole are listed as gaps")
    cell, geometry, notes = _cell_of(f, f"{info.run_id} rig config")
    if len(campaign.runs) == 1:
        campaign.cell = cell
    elif cell != campaign.cell:
        notes.append(f"{info.run_id}: its cell differs from the first run's; each run's "
                     "own cell is used for its pulls")
    if options.geometry is not None:
        geometry = options.geometry
    if geometry is None:
        notes.append(f"{info.run_id}: the grain mass and cell section are not in the rig "
                     f"config: phi = {PAPER_PHI} (the paper's) in P(h), no packing "
                     "fraction curve (pass --grain-mass, --cell-length, --cell-width)")
    campaign.notes.extend(n for n in notes if n not in campaign.notes)
    opts = Options(geometry, options.wire_scale_m, options.bead_scale_m)
    listing: list[str] = []
    units = _guarded(Units.PATH, listing, lambda: f[Units.PATH], None)
    planned = _guarded("the plan", listing, lambda: _planned(f), [])
    names = (_guarded("the list of units", listing, lambda: list(units), [])
             if units is not None else [])
    if listing:
        campaign.notes.append(f"{info.run_id}: {p} is damaged: {'; '.join(listing)}. "
                              "Units that cannot be read are listed as gaps")
        campaign.runs[-1] = dataclasses.replace(
            info, damage="; ".join([*filter(None, [info.damage]), *listing]))
    if units is None:
        campaign.gaps.extend(Gap(info.run_id, uid, label, f"damaged: {listing[0]}")
                             for uid, label, _ in planned)
        return
    seen: set[str] = set()
    for uid, label, _params in planned or [(k, "", {}) for k in names]:
        seen.add(uid)
        _safe_unit(info.run_id, uid, label, units, cell, opts, campaign, size)
    for uid in names:  # units in the file but not in the plan (should not happen)
        if uid not in seen:
            _safe_unit(info.run_id, uid, "", units, cell, opts, campaign, size)


def _safe_unit(run_id: str, uid: str, label: str, units: h5py.Group, cell: Cell,
               options: Options, campaign: Campaign, truncated_at: int | None) -> None:
    """`_unit`, or a gap naming the damage when the unit cannot be read whole."""
    from rig.storage.reader import cut_datasets, damage_of

    n_pulls, n_gaps, n_prep, n_resp = (len(campaign.pulls), len(campaign.gaps),
                                       len(campaign.prepares), len(campaign.responses))
    try:
        group = units.get(uid)
        if group is not None and truncated_at is not None:
            cut = cut_datasets(group, truncated_at)
            if cut:
                campaign.gaps.append(Gap(run_id, uid, label, "damaged: the file is "
                                         "truncated inside this unit (" + cut + ")"))
                return
        _unit(run_id, uid, label, group, cell, options, campaign)
    except (OSError, RuntimeError, KeyError, ValueError) as exc:
        why = damage_of(exc)
        if why is None:
            raise
        # forget what the unit half-added, then say why it is missing
        del campaign.pulls[n_pulls:], campaign.gaps[n_gaps:]
        del campaign.prepares[n_prep:], campaign.responses[n_resp:]
        campaign.gaps.append(Gap(run_id, uid, label, f"damaged: unreadable ({why})"))


def _unit(run_id: str, uid: str, label: str, group: h5py.Group | None, cell: Cell,
          options: Options, campaign: Campaign) -> None:
    if group is None:
        campaign.gaps.append(Gap(run_id, uid, label, "not run"))
        return
    attempts = _attempts(group)
    if not attempts:
        campaign.gaps.append(Gap(run_id, uid, label, "not run (no attempt recorded)"))
        return
    done = [a for a in attempts if _text(_attr(a, Attempt.STATUS, "")) == Status.DONE]
    att = done[-1] if done else attempts[-1]
    label = (label or _text(_attr(att, Attempt.param("label"), ""))
             or _text(_attr(att, Attempt.LABEL, "")))
    status = _text(_attr(att, Attempt.STATUS, "")) or "running (no status yet)"
    if PREPARE_LID_STATS in att or PREPARE_LID in att:
        rec = _prepare(run_id, uid, att, cell, options.geometry)
        if rec is not None:
            campaign.prepares.append(rec)
    fr = _table(att, FREQUENCY_RESPONSE)
    freq = FrequencyResponse.FREQUENCY
    if fr is not None and freq in fr and fr[freq].size:
        campaign.responses.append(ResponseRecord(run_id, uid, fr[freq].astype(float),
                                                 fr[FrequencyResponse.RMS].astype(float)))
    is_pull = PULL_FORCE in att or Summary.attr(Summary.INTRUDER) in att.attrs
    if status != Status.DONE:
        earlier = f" ({len(attempts)} attempts)" if len(attempts) > 1 else ""
        campaign.gaps.append(Gap(run_id, uid, label, f"{status}{earlier}"))
        return
    if not is_pull:
        return
    rec_or_why = _pull(run_id, uid, label, att, cell, options)
    if isinstance(rec_or_why, str):
        campaign.gaps.append(Gap(run_id, uid, label, rec_or_why))
    else:
        campaign.pulls.append(rec_or_why)


def load_campaign(paths: Iterable[str | os.PathLike[str]],
                  options: Options | None = None) -> Campaign:
    """Read every run file into one `Campaign` (raises `ReportError` on unreadable input)."""
    campaign = Campaign()
    opts = options or Options()
    for p in paths:
        read_run(p, campaign, opts)
    if not campaign.runs:
        raise ReportError("no run file given")
    return campaign


def read_trace(campaign: Campaign, rec: PullRecord) -> tuple[np.ndarray, np.ndarray] | None:
    """(travel m, force N) of one analysed pull, read again from its run file."""
    from rig.storage import open_run

    path = next((r.path for r in campaign.runs if r.run_id == rec.run_id), None)
    if path is None:
        return None
    try:
        with open_run(path) as f:
            att = f[Units.PATH][rec.unit_id][attempt_name(rec.attempt)]
            ds = att[PULL_FORCE]
            force = np.asarray(ds[()], dtype=float)
            t = _times(ds)
            x = np.minimum(rec.velocity_m_s * (t - _float(_attr(ds, Channel.T0_S, 0.0), 0.0)),
                           rec.travel_m)
    except (KeyError, OSError, RuntimeError, RigError):  # gone or damaged since
        return None
    return x, force


def _live_status(path: Path, recorded: str) -> str:
    """A run file that says "running" with no writer left alive (``kill -9``, a power cut)
    is interrupted, and resumable: say so rather than "running"."""
    from rig.storage.lock import writer_alive

    if recorded == Status.RUNNING and writer_alive(path) is False:
        return f"{Status.INTERRUPTED} (no writer left: rig resume)"
    return recorded
