"""State and command set of a 33522B as its manual describes them, behind one lock.

Voltages are kept as the source EMF (open-circuit volts) so changing OUTP:LOAD rescales
only what is displayed and queried, as on the instrument: the display factor is
R / (R + 50 ohm), 1 for INF.

Reading of the manual where it is terse (documented here, tested in the tests):
- Out-of-range numbers are clipped to the nearest bound and -222 is queued.
- Coupled conflicts adjust the value just set and queue -221: amplitude vs offset
  (|offset| + Vpp/2 <= 5 V into 50 ohm), frequency vs function, and the voltage-limit
  guard: with VOLT:LIM:STAT ON an amplitude, offset, high or low level that would cross
  VOLT:LIM:HIGH/LOW is clipped to fit inside the limits (-221 "...limited by
  VOLT:LIM"). A limit set on the wrong side of the other one is refused (-221, nothing
  changes). Enabling limits clips the present levels the same way.
- Each command of a ';' message is executed on its own; an error in one does not skip
  the others. A header without a leading ':' is first tried relative to the previous
  command's path, as IEEE 488.2 says (``SOUR2:FREQ 400;VOLT 1`` sets channel 2,
  ``VOLT:LIM:HIGH 1;LOW -1`` the low limit), then from the root, as the 33500 accepts.
  (Message handling, the error queue and the common commands are the shared SCPI core,
  `simulators.scpi.ScpiDevice`.)
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

from simulators.scpi.device import ScpiDevice
from simulators.scpi.syntax import (
    ScpiError,
    format_nr3,
    parse_bool,
    parse_choice,
    parse_number,
)

SOURCE_IMPEDANCE = 50.0  # ohm
EMF_MAX = 10.0  # V: 5 V peak into 50 ohm
AMP_EMF_MIN, AMP_EMF_MAX = 2e-3, 20.0  # 1 mVpp .. 10 Vpp into 50 ohm
INF_LOAD_READ = 9.9e37
FUNCTIONS = ("SINusoid", "SQUare", "RAMP", "PULSe", "TRIangle", "NOISe", "PRBS", "ARB", "DC")
FREQ_MAX = {"SIN": 30e6, "SQU": 30e6, "RAMP": 200e3, "TRI": 200e3, "PULS": 30e6,
            "NOIS": 30e6, "PRBS": 30e6, "ARB": 30e6, "DC": 30e6}
# Vpp / Vrms of each waveform, for VOLT:UNIT VRMS and DBM.
CREST_PP_RMS = {"SIN": 2 * math.sqrt(2), "SQU": 2.0, "RAMP": 2 * math.sqrt(3),
                "TRI": 2 * math.sqrt(3), "PULS": 2.0, "NOIS": 6.6, "PRBS": 2.0,
                "ARB": 2.0, "DC": 2.0}
HZ = {"HZ": 1.0, "KHZ": 1e3, "MHZ": 1e6}
VOLTS = {"V": 1.0, "MV": 1e-3, "VPP": 1.0, "MVPP": 1e-3}
EPS = 1e-12


@dataclass(frozen=True)
class ChannelState:
    """What one output drives, as the physics of the rig needs it (SI units)."""

    output_on: bool
    function: str
    frequency: float  # Hz
    amplitude_vpp: float  # V peak-to-peak at the configured load
    offset: float  # V at the configured load
    duty_cycle: float  # percent
    phase_deg: float
    inverted: bool  # OUTP:POL INV, or channel 2 tracking channel 1 inverted
    load: float  # ohm, math.inf for INF


@dataclass(frozen=True)
class GeneratorSnapshot:
    channels: tuple[ChannelState, ChannelState]
    tracking: str  # "OFF", "ON", "INV"
    phases_synced: bool  # PHAS:SYNC sent since the last frequency or phase change
    errors_queued: int


@dataclass
class _Channel:
    function: str = "SIN"
    frequency: float = 1e3
    amp: float = 0.2  # EMF Vpp (100 mVpp into 50 ohm)
    offset: float = 0.0  # EMF V
    duty: float = 50.0
    phase: float = 0.0
    output: bool = False
    load: float = 50.0
    inverted: bool = False
    lim_high: float = 10.0  # EMF V
    lim_low: float = -10.0
    lim_on: bool = False
    unit: str = "VPP"

    @property
    def k(self) -> float:
        return 1.0 if math.isinf(self.load) else self.load / (self.load + SOURCE_IMPEDANCE)


class InstrumentModel(ScpiDevice):
    """The 33522B's settings and error queue; ``execute`` takes one message, thread-safe."""

    def __init__(self, *, serial: str = "MY00000001", vendor: str = "Agilent Technologies",
                 firmware: str = "4.00-1.19-2.00-58-00") -> None:
        super().__init__(f"{vendor},33522B,{serial},{firmware}")

    # ---- public -----------------------------------------------------------------
    def snapshot(self) -> GeneratorSnapshot:
        with self._lock:
            return GeneratorSnapshot((self._state(1), self._state(2)), self._track,
                                     self._synced, len(self._errors))

    # ---- machinery -----------------------------------------------------------------
    def reset(self) -> None:
        self._ch = {1: _Channel(), 2: _Channel()}
        self._track = "OFF"
        self._synced = True

    def channel(self, suffixes: Mapping[str, int | None]) -> int:
        given = [n for n in (suffixes.get("SOUR"), suffixes.get("OUTP")) if n is not None]
        channel = given[0] if given else 1
        if channel not in (1, 2):
            raise ScpiError(-114)
        return channel

    def _state(self, n: int) -> ChannelState:
        ch = self._ch[n]
        inverted = ch.inverted
        if n == 2 and self._track != "OFF":
            src = self._ch[1]
            inverted = ch.inverted != (self._track == "INV")
            ch = dataclasses.replace(src, output=ch.output, load=ch.load)
        return ChannelState(ch.output, ch.function, ch.frequency, ch.amp * ch.k,
                            ch.offset * ch.k, ch.duty, ch.phase, inverted, ch.load)

    def _channel(self, n: int) -> _Channel:
        # With TRAC ON/INV the settings of channel 2 are those of channel 1.
        return self._ch[1] if (n == 2 and self._track != "OFF") else self._ch[n]

    def _number(self, params: list[str], lo: float, hi: float, default: float,
                suffixes: dict[str, float], scale: float = 1.0) -> float:
        """One numeric parameter clipped to [lo, hi] with -222; ``scale`` divides units."""
        value = parse_number(_one(params), suffixes)
        if value == "MIN":
            return lo
        if value == "MAX":
            return hi
        if value == "DEF":
            return default
        value = float(value) * scale
        if value > hi * (1 + EPS) + EPS:
            self.push_error(-222, "Data out of range;value clipped to upper limit")
            return hi
        if value < lo * (1 - EPS * math.copysign(1, lo)) - EPS:
            self.push_error(-222, "Data out of range;value clipped to lower limit")
            return lo
        return value

    def _limit_levels(self, ch: _Channel, moved: str) -> None:
        """The VOLT:LIM guard: bring the levels inside the limits, keeping ``moved``."""
        if not ch.lim_on:
            return
        hi, lo, amp, off = ch.lim_high, ch.lim_low, ch.amp, ch.offset
        if off + amp / 2 <= hi + EPS and off - amp / 2 >= lo - EPS:
            return
        if moved == "amplitude":
            off = min(max(off, lo), hi)
            amp = 2 * min(hi - off, off - lo)
        else:
            amp = min(amp, hi - lo)
            off = min(max(off, lo + amp / 2), hi - amp / 2)
        ch.amp, ch.offset = max(amp, AMP_EMF_MIN), off
        self.push_error(-221, f"Settings conflict;{moved} limited by VOLT:LIM")

    # ---- command table -----------------------------------------------------------------
    def command_table(self) -> Sequence[tuple[str, Callable | None, Callable | None]]:
        return [
            ("SYSTem:ERRor:[NEXT]", None, self._q_error),
            ("[SOURce#]:FUNCtion:SQUare:DCYCle", self._s_dcyc,
             self._q("duty", False, _duty_bounds)),
            ("[SOURce#]:FUNCtion:[SHAPe]", self._s_func, self._q_func),
            ("[SOURce#]:FREQuency:[CW]", self._s_freq, self._q("frequency", False, _freq_bounds)),
            ("[SOURce#]:VOLTage:UNIT", self._s_unit, self._q_unit),
            ("[SOURce#]:VOLTage:OFFSet", self._s_offset, self._q("offset", True, _offset_bounds)),
            ("[SOURce#]:VOLTage:HIGH", self._s_level("high"), self._q_level("high")),
            ("[SOURce#]:VOLTage:LOW", self._s_level("low"), self._q_level("low")),
            ("[SOURce#]:VOLTage:LIMit:HIGH", self._s_limit("high"),
             self._q("lim_high", True, _limit_bounds)),
            ("[SOURce#]:VOLTage:LIMit:LOW", self._s_limit("low"),
             self._q("lim_low", True, _limit_bounds)),
            ("[SOURce#]:VOLTage:LIMit:STATe", self._s_lim_state, self._q_bool("lim_on")),
            ("[SOURce#]:VOLTage:[LEVel]:[IMMediate]:[AMPLitude]", self._s_volt, self._q_volt),
            ("[SOURce#]:PHASe:SYNChronize", self._s_sync, None),
            ("[SOURce#]:PHASe:[ADJust]", self._s_phase, self._q("phase", False, _phase_bounds)),
            ("[SOURce#]:TRACk", self._s_track, self._q_track),
            ("OUTPut#:LOAD", self._s_load, self._q_load),
            ("OUTPut#:POLarity", self._s_pol, self._q_pol),
            ("OUTPut#:[STATe]", self._s_output, self._q_output),
        ]

    def _q(self, attr: str, volts: bool = False,
           bounds: Callable[[_Channel], tuple[float, float, float]] | None = None
           ) -> Callable[[int, list[str]], str]:
        def query(n: int, params: list[str]) -> str:
            ch = self._channel(n)
            if params:  # FREQ? MAX and the like: the bound, in displayed units
                return format_nr3(_bound(params, ch, bounds))
            value = getattr(ch, attr)
            return format_nr3(value * ch.k if volts else value)
        return query

    def _q_bool(self, attr: str) -> Callable[[int, list[str]], str]:
        def query(n: int, params: list[str]) -> str:
            _none(params)
            return "1" if getattr(self._channel(n), attr) else "0"
        return query

    def _q_error(self, n: int, params: list[str]) -> str:
        _none(params)
        code, text = self.pop_error()
        return f'{code:+d},"{text}"'

    def _s_func(self, n: int, params: list[str]) -> None:
        ch = self._channel(n)
        ch.function = parse_choice(_one(params), FUNCTIONS)
        top = FREQ_MAX[ch.function]
        if ch.frequency > top:
            ch.frequency = top
            self.push_error(-221, "Settings conflict;frequency changed due to function")

    def _q_func(self, n: int, params: list[str]) -> str:
        _none(params)
        return self._channel(n).function

    def _s_freq(self, n: int, params: list[str]) -> None:
        ch = self._channel(n)
        ch.frequency = self._number(params, 1e-6, FREQ_MAX[ch.function], 1e3, HZ)
        self._synced = False

    def _s_dcyc(self, n: int, params: list[str]) -> None:
        self._channel(n).duty = self._number(params, 0.01, 99.99, 50.0, {"PCT": 1.0})

    def _s_phase(self, n: int, params: list[str]) -> None:
        self._channel(n).phase = self._number(params, -360.0, 360.0, 0.0, {"DEG": 1.0})
        self._synced = False

    def _s_sync(self, n: int, params: list[str]) -> None:
        _none(params)
        self._synced = True

    def _s_unit(self, n: int, params: list[str]) -> None:
        ch = self._channel(n)
        unit = parse_choice(_one(params), ("VPP", "VRMS", "DBM"))
        if unit == "DBM" and math.isinf(ch.load):
            raise ScpiError(-221, "Settings conflict;dBm not allowed with high-Z load")
        ch.unit = unit

    def _q_unit(self, n: int, params: list[str]) -> str:
        _none(params)
        return self._channel(n).unit

    def _to_unit(self, ch: _Channel, vpp: float) -> float:
        if ch.unit == "VPP":
            return vpp
        vrms = vpp / CREST_PP_RMS[ch.function]
        if ch.unit == "VRMS":
            return vrms
        return 10 * math.log10(vrms**2 / ch.load / 1e-3)

    def _from_unit(self, ch: _Channel, value: float) -> float:
        if ch.unit == "VPP":
            return value
        if ch.unit == "VRMS":
            return value * CREST_PP_RMS[ch.function]
        return math.sqrt(10 ** (value / 10) * 1e-3 * ch.load) * CREST_PP_RMS[ch.function]

    def _s_volt(self, n: int, params: list[str]) -> None:
        ch = self._channel(n)
        token = _one(params)
        value = parse_number(token, VOLTS if ch.unit == "VPP" else None)
        lo, hi = AMP_EMF_MIN * ch.k, AMP_EMF_MAX * ch.k
        if isinstance(value, str):
            vpp = {"MIN": lo, "MAX": hi, "DEF": 0.1}[value]
        else:
            vpp = self._number([repr(self._from_unit(ch, value))], lo, hi, 0.1, {})
        amp = vpp / ch.k
        room = 2 * (EMF_MAX - abs(ch.offset))
        if amp > room + EPS:
            amp = room
            self.push_error(-221, "Settings conflict;amplitude changed due to offset")
        ch.amp = amp
        self._limit_levels(ch, "amplitude")

    def _q_volt(self, n: int, params: list[str]) -> str:
        ch = self._channel(n)
        if params:
            return format_nr3(self._to_unit(ch, _bound(params, ch, _amp_bounds)))
        return format_nr3(self._to_unit(ch, ch.amp * ch.k))

    def _s_offset(self, n: int, params: list[str]) -> None:
        ch = self._channel(n)
        top = EMF_MAX * ch.k
        off = self._number(params, -top, top, 0.0, {"V": 1.0, "MV": 1e-3}) / ch.k
        room = EMF_MAX - ch.amp / 2
        if abs(off) > room + EPS:
            off = math.copysign(room, off)
            self.push_error(-221, "Settings conflict;offset changed due to amplitude")
        ch.offset = off
        self._limit_levels(ch, "offset")

    def _s_level(self, which: str) -> Callable[[int, list[str]], None]:
        def setter(n: int, params: list[str]) -> None:
            ch = self._channel(n)
            top = EMF_MAX * ch.k
            level = self._number(params, -top, top, 0.0, {"V": 1.0, "MV": 1e-3}) / ch.k
            high, low = ch.offset + ch.amp / 2, ch.offset - ch.amp / 2
            if which == "high":
                high = level
                if high - low < AMP_EMF_MIN:
                    low = high - AMP_EMF_MIN
                    self.push_error(-221, "Settings conflict;low level changed due to high level")
            else:
                low = level
                if high - low < AMP_EMF_MIN:
                    high = low + AMP_EMF_MIN
                    self.push_error(-221, "Settings conflict;high level changed due to low level")
            ch.amp, ch.offset = min(high - low, AMP_EMF_MAX), (high + low) / 2
            self._limit_levels(ch, "offset")
        return setter

    def _q_level(self, which: str) -> Callable[[int, list[str]], str]:
        def query(n: int, params: list[str]) -> str:
            _none(params)
            ch = self._channel(n)
            sign = 1 if which == "high" else -1
            return format_nr3((ch.offset + sign * ch.amp / 2) * ch.k)
        return query

    def _s_limit(self, which: str) -> Callable[[int, list[str]], None]:
        def setter(n: int, params: list[str]) -> None:
            ch = self._channel(n)
            top = EMF_MAX * ch.k
            value = self._number(params, -top, top, top if which == "high" else -top,
                                 {"V": 1.0, "MV": 1e-3}) / ch.k
            if (which == "high" and value <= ch.lim_low) or (
                which == "low" and value >= ch.lim_high
            ):
                raise ScpiError(-221, "high limit must be above low limit")
            setattr(ch, "lim_" + which, value)
            self._limit_levels(ch, "amplitude")
        return setter

    def _s_lim_state(self, n: int, params: list[str]) -> None:
        ch = self._channel(n)
        ch.lim_on = parse_bool(_one(params))
        self._limit_levels(ch, "amplitude")

    def _s_track(self, n: int, params: list[str]) -> None:
        self._track = parse_choice(_one(params), ("ON", "OFF", "INVerted"))

    def _q_track(self, n: int, params: list[str]) -> str:
        _none(params)
        return self._track

    # Output settings belong to each connector, even while channel 2 tracks channel 1.
    def _s_load(self, n: int, params: list[str]) -> None:
        ch = self._ch[n]
        token = _one(params)
        if token.upper() in ("INF", "INFINITY"):
            load = math.inf
        else:
            load = self._number([token], 1.0, 10e3, 50.0, {"OHM": 1.0, "KOHM": 1e3})
            if load >= INF_LOAD_READ:
                load = math.inf
        if math.isinf(load) and ch.unit == "DBM":
            ch.unit = "VPP"
        ch.load = load

    def _q_load(self, n: int, params: list[str]) -> str:
        _none(params)
        load = self._ch[n].load
        return format_nr3(INF_LOAD_READ if math.isinf(load) else load)

    def _s_pol(self, n: int, params: list[str]) -> None:
        self._ch[n].inverted = parse_choice(_one(params), ("NORMal", "INVerted")) == "INV"

    def _q_pol(self, n: int, params: list[str]) -> str:
        _none(params)
        return "INV" if self._ch[n].inverted else "NORM"

    def _s_output(self, n: int, params: list[str]) -> None:
        self._ch[n].output = parse_bool(_one(params))

    def _q_output(self, n: int, params: list[str]) -> str:
        _none(params)
        return "1" if self._ch[n].output else "0"


def _one(params: list[str]) -> str:
    if not params or not params[0]:
        raise ScpiError(-109)
    if len(params) > 1:
        raise ScpiError(-108)
    return params[0]


def _none(params: list[str]) -> None:
    if params:
        raise ScpiError(-108)


def _bound(params: list[str], ch: _Channel,
           bounds: Callable[[_Channel], tuple[float, float, float]] | None) -> float:
    which = parse_number(_one(params))
    if bounds is None or not isinstance(which, str):
        raise ScpiError(-108)
    lo, hi, default = bounds(ch)
    return {"MIN": lo, "MAX": hi, "DEF": default}[which]


def _offset_bounds(ch: _Channel) -> tuple[float, float, float]:
    room = (EMF_MAX - ch.amp / 2) * ch.k
    return -room, room, 0.0


def _limit_bounds(ch: _Channel) -> tuple[float, float, float]:
    top = EMF_MAX * ch.k
    return -top, top, top


def _amp_bounds(ch: _Channel) -> tuple[float, float, float]:
    return AMP_EMF_MIN * ch.k, AMP_EMF_MAX * ch.k, 0.2 * ch.k


def _freq_bounds(ch: _Channel) -> tuple[float, float, float]:
    return 1e-6, FREQ_MAX[ch.function], 1e3


def _duty_bounds(ch: _Channel) -> tuple[float, float, float]:
    return 0.01, 99.99, 50.0


def _phase_bounds(ch: _Channel) -> tuple[float, float, float]:
    return -360.0, 360.0, 0.0
