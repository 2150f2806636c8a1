"""What the simulated rig is made of: sensors, piezo amplifier, stage, packing, intruder.

`SimRigConfig()` is a plausible rig; `SimRigConfig.from_dict(data, source)` builds one
from a parsed YAML mapping and raises `SimConfigError` naming the source and the key.
Every section and key is optional:

    force:  {mode: bridge, full_scale_n: 10.0, mv_per_v_at_full_scale: 2.0,
             volts_per_newton: 0.5, overload_fraction: 1.5, preload_n: 1.0}
    lid:    {mount_height_m: 0.082, gap_min_m: 0.0005, gap_max_m: 0.012,
             gap_scale_m: 0.005, volts_at_gap_max: 9.0, table_points: 201}
    accelerometer: {sensitivity_mv_per_g: 100.0}
    drive:  {channel: 1, amplifier_gain: 20.0, piezo_vpp_at_max_drive: 100.0}
    stage:  {microstep_m: 4.7625e-8, start_position_m: 0.01}
    packing: {preparation: prepared, params: {force_noise: 2.0e-5, ...}}
    intruder: {bead_diameter_m: null, depth_m: 0.013}
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from simulators.packing import PackingModelError, PackingParams


class SimConfigError(ValueError):
    """A simulated-rig configuration value is malformed; the message names the key, and
    ``key`` holds it dotted ("force.mode", None for the whole document), so a reader that
    knows the lines of the document can point at the line."""

    def __init__(self, message: str, key: str | None = None) -> None:
        super().__init__(message)
        self.key = key


MAX_TABLE_POINTS = 10_001  # the lid table: 201 points err by < 1e-7 m already


@dataclass(frozen=True)
class ForceProbe:
    """The load cell under M2. Bridge mode: mV/V proportional to force up to full scale.

    mode: "bridge" (NI 9237, returns mV/V) or "voltage" (an amplified probe, volts).
    overload_fraction: beyond this fraction of full scale the cell's output saturates
        (mechanical overload stop), so the reading is a flat line at the clip.
    preload_n: what the probe reads at rest (M2's weight less the wire's tension);
        the driver tares it away.
    """

    mode: str = "bridge"
    full_scale_n: float = 10.0
    mv_per_v_at_full_scale: float = 2.0
    volts_per_newton: float = 0.5
    overload_fraction: float = 1.5
    preload_n: float = 1.0

    @property
    def saturation_n(self) -> float:
        """The force beyond which the output no longer grows [N]."""
        return self.full_scale_n * self.overload_fraction

    def output(self, force_n: np.ndarray) -> np.ndarray:
        """Bridge ratio [mV/V] or volts for forces [N], saturated; in place."""
        np.clip(force_n, -self.saturation_n, self.saturation_n, out=force_n)
        gain = (self.mv_per_v_at_full_scale / self.full_scale_n if self.mode == "bridge"
                else self.volts_per_newton)
        force_n *= gain
        return force_n


@dataclass(frozen=True)
class LidSensor:
    """Eddy-current sensor looking down at the lid from ``mount_height_m`` above the floor.

    Its output grows with the gap g = mount - lid height and flattens as the field
    weakens: V(g) = volts_at_gap_max * (1 - exp(-g / s)) / (1 - exp(-g_max / s)),
    valid for gap_min <= g <= gap_max; outside it the output holds at the ends.
    """

    mount_height_m: float = 0.082
    gap_min_m: float = 0.5e-3
    gap_max_m: float = 12e-3
    gap_scale_m: float = 5e-3
    volts_at_gap_max: float = 9.0
    table_points: int = 201

    def volts(self, height_m: np.ndarray) -> np.ndarray:
        """Sensor output [V] for lid heights [m] (new array)."""
        gap = np.clip(self.mount_height_m - np.asarray(height_m, dtype=float),
                      self.gap_min_m, self.gap_max_m)
        s = self.gap_scale_m
        return self.volts_at_gap_max * -np.expm1(-gap / s) / -math.expm1(-self.gap_max_m / s)


@dataclass(frozen=True)
class PiezoDrive:
    """Generator channel -> amplifier -> piezos -> the packing model's drive voltage.

    The model's drive_voltage_max corresponds to ``piezo_vpp_at_max_drive`` at the
    piezos; piezo Vpp = generator Vpp x amplifier_gain. Only ``channel`` is read: the
    antiphase channel drives the neighbours at the same amplitude.
    """

    channel: int = 1
    amplifier_gain: float = 20.0
    piezo_vpp_at_max_drive: float = 100.0

    def model_voltage(self, generator_vpp: float, params: PackingParams) -> float:
        return (generator_vpp * self.amplifier_gain / self.piezo_vpp_at_max_drive
                * params.drive_voltage_max)


@dataclass(frozen=True)
class SimRigConfig:
    """The simulated rig. preparation: "prepared" (after the 4 h protocol) or "fresh"."""

    force: ForceProbe = field(default_factory=ForceProbe)
    lid: LidSensor = field(default_factory=LidSensor)
    accel_sensitivity_mv_per_g: float = 100.0
    drive: PiezoDrive = field(default_factory=PiezoDrive)
    microstep_m: float = 0.047625e-6
    start_position_m: float = 0.01
    preparation: str = "prepared"
    packing: PackingParams = field(default_factory=PackingParams)
    bead_diameter_m: float | None = None  # None: the wire alone
    depth_m: float = 0.013

    def __post_init__(self) -> None:
        _validate(self)

    @classmethod
    def from_dict(cls, data: Any, source: str = "<simrig config>") -> SimRigConfig:
        if data is None:
            return cls()
        sections = _mapping(data, source, "the simulated rig config")
        _known(sections, source, "", ("force", "lid", "accelerometer", "drive", "stage",
                                      "packing", "intruder"))
        force = _section(ForceProbe, sections.get("force"), source, "force")
        lid = _section(LidSensor, sections.get("lid"), source, "lid")
        drive = _section(PiezoDrive, sections.get("drive"), source, "drive")
        acc = _flat(sections.get("accelerometer"), source, "accelerometer",
                    {"sensitivity_mv_per_g": float})
        stage = _flat(sections.get("stage"), source, "stage",
                      {"microstep_m": float, "start_position_m": float})
        intr = _flat(sections.get("intruder"), source, "intruder",
                     {"bead_diameter_m": (float, None), "depth_m": float})
        pack = _mapping(sections.get("packing") or {}, source, "packing", "packing")
        _known(pack, source, "packing", ("preparation", "params"))
        params = PackingParams()
        raw_params = _mapping(pack.get("params") or {}, source, "packing.params",
                              "packing.params")
        _known(raw_params, source, "packing.params", tuple(f.name for f in fields(params)))
        for name, value in raw_params.items():
            if isinstance(value, int) and not _fits(value):
                key = f"packing.params.{name}"
                raise SimConfigError(f"{source}: {_fail(key, value, 'too large a number')}", key)
        try:
            params = replace(params, **raw_params)
        except PackingModelError as exc:
            raise SimConfigError(f"{source}: packing.params: {exc}",
                                 _param_key(str(exc), raw_params)) from None
        kwargs: dict[str, Any] = dict(force=force, lid=lid, drive=drive, packing=params)
        if "sensitivity_mv_per_g" in acc:
            kwargs["accel_sensitivity_mv_per_g"] = acc["sensitivity_mv_per_g"]
        kwargs.update(stage)
        if "bead_diameter_m" in intr:
            kwargs["bead_diameter_m"] = intr["bead_diameter_m"]
        if "depth_m" in intr:
            kwargs["depth_m"] = intr["depth_m"]
        if "preparation" in pack:
            kwargs["preparation"] = pack["preparation"]
        try:
            return cls(**kwargs)
        except SimConfigError as exc:
            raise SimConfigError(f"{source}: {exc}", exc.key) from None


def lid_table(lid: LidSensor) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The lid sensor's curve as a calibration table: (volts increasing, metres).

    Heights fall as volts rise (a larger gap). Give both lists to the DAQ driver's lid
    calibration; piecewise-linear interpolation of 201 points errs by < 1e-7 m
    (41 points: 2e-6 m, twice the lid noise).
    """
    gaps = np.linspace(lid.gap_min_m, lid.gap_max_m, lid.table_points)
    heights = lid.mount_height_m - gaps
    volts = lid.volts(heights)
    return tuple(float(v) for v in volts), tuple(float(h) for h in heights)


# ---- validation ----------------------------------------------------------------------
def _fail(key: str, value: Any, why: str) -> SimConfigError:
    shown = repr(value) if len(repr(value)) <= 80 else repr(value)[:77] + "..."
    return SimConfigError(f"{key} = {shown}: {why}", key)


def _validate(c: SimRigConfig) -> None:
    f = c.force
    if f.mode not in ("bridge", "voltage"):
        raise _fail("force.mode", f.mode, "must be 'bridge' or 'voltage'")
    for name in ("full_scale_n", "mv_per_v_at_full_scale", "volts_per_newton"):
        _positive(getattr(f, name), f"force.{name}")
    _finite(f.overload_fraction, "force.overload_fraction")
    if not f.overload_fraction >= 1.0:
        raise _fail("force.overload_fraction", f.overload_fraction, "must be >= 1")
    _finite(f.preload_n, "force.preload_n")
    lid = c.lid
    for name in ("mount_height_m", "gap_scale_m", "volts_at_gap_max"):
        _positive(getattr(lid, name), f"lid.{name}")
    _finite(lid.gap_min_m, "lid.gap_min_m")
    _finite(lid.gap_max_m, "lid.gap_max_m")
    if not 0 <= lid.gap_min_m < lid.gap_max_m < lid.mount_height_m:
        raise SimConfigError(f"lid.gap_min_m, gap_max_m = {lid.gap_min_m!r}, "
                             f"{lid.gap_max_m!r}: need 0 <= min < max < mount_height_m",
                             "lid")
    if not (isinstance(lid.table_points, int) and 2 <= lid.table_points <= MAX_TABLE_POINTS):
        raise _fail("lid.table_points", lid.table_points,
                    f"an integer in 2 .. {MAX_TABLE_POINTS}")
    if lid.volts_at_gap_max > 10.0:
        raise _fail("lid.volts_at_gap_max", lid.volts_at_gap_max, "the NI 9215 reads +/-10 V")
    _positive(c.accel_sensitivity_mv_per_g, "accelerometer.sensitivity_mv_per_g")
    if c.drive.channel not in (1, 2):
        raise _fail("drive.channel", c.drive.channel, "the 33522B has 1 and 2")
    _positive(c.drive.amplifier_gain, "drive.amplifier_gain")
    _positive(c.drive.piezo_vpp_at_max_drive, "drive.piezo_vpp_at_max_drive")
    _positive(c.microstep_m, "stage.microstep_m")
    _finite(c.start_position_m, "stage.start_position_m")
    if not 0 <= c.start_position_m <= 0.1:
        raise _fail("stage.start_position_m", c.start_position_m,
                    "must be within the 0..0.1 m travel")
    if c.preparation not in ("prepared", "fresh"):
        raise _fail("packing.preparation", c.preparation, "must be 'prepared' or 'fresh'")
    if c.bead_diameter_m is not None:
        _positive(c.bead_diameter_m, "intruder.bead_diameter_m")
    _positive(c.depth_m, "intruder.depth_m")


def _finite(value: Any, key: str) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not _fits(value) \
            or not math.isfinite(value):
        raise _fail(key, value, "must be a finite number")


def _fits(value: int | float) -> bool:
    """An int a float can hold (math.isfinite(10**400) raises instead of answering)."""
    return not isinstance(value, int) or abs(value) < 2**1000


def _positive(value: Any, key: str) -> None:
    _finite(value, key)
    if value <= 0:
        raise _fail(key, value, "must be positive")


def _mapping(data: Any, source: str, what: str, key: str | None = None) -> Mapping[str, Any]:
    if not isinstance(data, Mapping):
        # The whole document is not quoted: the file may be anything but a config.
        shown = repr(data) if len(repr(data)) <= 80 else repr(data)[:77] + "..."
        got = f"a {type(data).__name__}" if key is None else shown
        raise SimConfigError(f"{source}: {what} must be a mapping, got {got}", key)
    return data


def _known(data: Mapping[str, Any], source: str, path: str, known: tuple[str, ...]) -> None:
    for key in data:
        if key not in known:
            where = f"{path}.{key}" if path else str(key)
            raise SimConfigError(f"{source}: unknown key {where[:80]!r}; known: "
                                 f"{', '.join(known)}", where)


def _number(source: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not _fits(value):
        raise SimConfigError(f"{source}: {_fail(key, value, 'must be a number')}", key)
    return float(value)


def _param_key(message: str, params: Mapping[str, Any]) -> str:
    """The packing parameter a PackingModelError names first, else the section."""
    named = [name for name in params if str(name) in message]
    return f"packing.params.{named[0]}" if named else "packing.params"


def _flat(data: Any, source: str, path: str, types: dict[str, Any]) -> dict[str, Any]:
    """Numbers (or None where allowed) of one section, type-checked by key."""
    if data is None:
        return {}
    m = _mapping(data, source, path, path)
    _known(m, source, path, tuple(types))
    out: dict[str, Any] = {}
    for key, value in m.items():
        allowed = types[key]
        if value is None and isinstance(allowed, tuple) and None in allowed:
            out[key] = None
            continue
        out[key] = _number(source, f"{path}.{key}", value)
    return out


def _section(cls: type, data: Any, source: str, path: str) -> Any:
    """One dataclass section from a mapping; numbers as floats, ints and strings as typed."""
    if data is None:
        return cls()
    m = _mapping(data, source, path, path)
    defaults = {f.name: f.default for f in fields(cls)}
    _known(m, source, path, tuple(defaults))
    kwargs: dict[str, Any] = {}
    for key, value in m.items():
        default, dotted = defaults[key], f"{path}.{key}"
        if isinstance(default, str):
            if not isinstance(value, str):
                raise SimConfigError(f"{source}: {_fail(dotted, value, 'must be a string')}",
                                     dotted)
        elif isinstance(default, int):
            if isinstance(value, bool) or not isinstance(value, int):
                raise SimConfigError(f"{source}: {_fail(dotted, value, 'must be an integer')}",
                                     dotted)
        else:
            value = _number(source, dotted, value)
        kwargs[key] = value
    return cls(**kwargs)
