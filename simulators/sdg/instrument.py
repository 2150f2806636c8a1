"""State and command set of a Siglent SDG (SDG2042X) as its programming guide describes
them and as a measured unit behaves, on the shared SCPI core (`simulators.scpi`).

Commands: ``C<n>:BSWV <key>,<value>[,...]`` and ``C<n>:BSWV?`` (the basic wave),
``C<n>:OUTP {ON|OFF}[,LOAD,{HZ|<ohm>}][,PLRT,{NOR|INVT}]`` and ``C<n>:OUTP?``, ``MODE
{PHASELOCKED|INDEPENDENT}`` and ``MODE?``, ``SYST:ERR?``, and the common ``*IDN?``,
``*RST``, ``*CLS``, ``*OPC?``. Replies carry their header (the SDG's default ``CHDR
SHORT``) and numbers glued to their units, as C's %g (the frequency %.10g)::

    C1:BSWV WVTP,SQUARE,FRQ,400HZ,PERI,0.0025S,AMP,5V,AMPVRMS,2.5Vrms,OFST,0V,HLEV,2.5V,
            LLEV,-2.5V,PHSE,0,DUTY,50
    C1:OUTP OFF,LOAD,HZ,PLRT,NOR
    MODE PHASE-LOCKED
    +0, No error

What the guide leaves open is read as a measured SDG2042X answered (documented here,
tested in tests/test_sdg_simulator.py):

- A value out of range is clamped to its bound and no error is queued (the reason the
  driver reads every setting back): the frequency to the waveform's top (sine 40 MHz,
  square 25 MHz, ramp 1 MHz), the amplitude to 2 mVpp .. min(20 Vpp, 2 (10 V - |offset|))
  at a high-impedance load, the offset to +-(10 V - Vpp/2), the square's duty to
  100 (16.3 ns x f) % .. 100 - that, a numeric load to 50 .. 100000 ohm (whole ohms).
  Levels scale with the load as R / (R + 50 ohm) (1 for HZ): levels are kept as the
  source's open-circuit volts, so a change of load rescales what is shown.
- A phase beyond +-360 degrees wraps, keeping its sign; 360 stays 360.
- A key a waveform does not have (DUTY of a sine) is ignored without an error.
- ``MODE?`` answers ``PHASE-LOCKED`` with a hyphen; the command takes ``PHASELOCKED``
  (the guide's word) and the hyphenated form.

The simulator's own choices, where nothing was measured: a key the SDG does not know
queues -108 ("Parameter not allowed"), a waveform other than SINE, SQUARE and RAMP -224
(the real one has more; the rig uses the square), an unknown header -113; a frequency of
0 or less becomes 1 uHz.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

from simulators.scpi.device import ScpiDevice
from simulators.scpi.syntax import ScpiError, parse_number

SOURCE_IMPEDANCE = 50.0  # ohm
LEVEL_MAX = 10.0  # V open circuit: +-10 V, 20 Vpp into a high impedance
AMP_MIN = 0.002  # Vpp displayed
LOAD_MIN, LOAD_MAX = 50.0, 100_000.0  # ohm
FREQ_MIN = 1e-6  # Hz
FREQ_MAX = {"SINE": 40e6, "SQUARE": 25e6, "RAMP": 1e6}
DUTY_EDGE_S = 16.3e-9  # the square's shortest high or low time
#: Vrms per Vpp of each waveform, as the SDG computes AMPVRMS.
VRMS_PER_VPP = {"SINE": 0.3535, "SQUARE": 0.5, "RAMP": 1 / 3.464}
WAVES = tuple(FREQ_MAX)


@dataclass(frozen=True)
class ChannelState:
    """What one output drives, as the physics of the rig needs it (SI units)."""

    output_on: bool
    function: str  # "SQUARE", "SINE", "RAMP"
    frequency: float  # Hz
    amplitude_vpp: float  # V peak-to-peak at the configured load
    offset: float  # V at the configured load
    duty_cycle: float  # percent (of the square)
    phase_deg: float
    inverted: bool  # PLRT INVT
    load: float  # ohm, math.inf for HZ


@dataclass(frozen=True)
class SdgSnapshot:
    channels: tuple[ChannelState, ChannelState]
    mode: str  # "PHASE-LOCKED" or "INDEPENDENT"
    errors_queued: int


@dataclass
class _Channel:
    wave: str = "SINE"
    frequency: float = 1e3
    amp: float = 4.0  # open-circuit Vpp (4 Vpp shown at HZ, after *RST)
    offset: float = 0.0  # open-circuit V
    phase: float = 0.0
    duty: float = 50.0  # the square's
    symmetry: float = 50.0  # the ramp's
    output: bool = False
    load: float = math.inf
    inverted: bool = False

    @property
    def k(self) -> float:
        return 1.0 if math.isinf(self.load) else self.load / (self.load + SOURCE_IMPEDANCE)


def _g(value: float, digits: int = 6) -> str:
    """A number as the SDG writes it: C's %g (no "-0")."""
    return format(value + 0.0, f".{digits}g")


class SdgModel(ScpiDevice):
    """The SDG's settings and error queue; ``execute`` takes one message, thread-safe."""

    def __init__(self, *, serial: str = "SDG2XSIM000001", model: str = "SDG2042X",
                 firmware: str = "2.01.01.23R7") -> None:
        super().__init__(f"Siglent Technologies,{model},{serial},{firmware}")

    # ---- the instrument as the rest of the simulated rig reads it --------------------
    def snapshot(self) -> SdgSnapshot:
        with self._lock:
            return SdgSnapshot((self._state(1), self._state(2)), self._mode,
                               len(self._errors))

    def _state(self, n: int) -> ChannelState:
        ch = self._ch[n]
        return ChannelState(ch.output, ch.wave, ch.frequency, ch.amp * ch.k,
                            ch.offset * ch.k, ch.duty, ch.phase, ch.inverted, ch.load)

    # ---- the shared core's hooks --------------------------------------------------------
    def reset(self) -> None:
        self._ch = {1: _Channel(), 2: _Channel()}
        self._mode = "PHASE-LOCKED"

    def channel(self, suffixes: Mapping[str, int | None]) -> int:
        if "C" not in suffixes:
            return 1
        if suffixes["C"] not in (1, 2):
            raise ScpiError(-114)
        return int(suffixes["C"] or 1)

    def command_table(self) -> Sequence[tuple[str, Callable | None, Callable | None]]:
        return [
            ("SYSTem:ERRor:[NEXT]", None, self._q_error),
            ("C#:BaSic_WaVe", self._s_bswv, self._q_bswv),
            ("C#:OUTPut", self._s_outp, self._q_outp),
            ("MODE", self._s_mode, self._q_mode),
        ]

    # ---- SYST:ERR? and MODE ----------------------------------------------------------------
    def _q_error(self, n: int, params: list[str]) -> str:
        if params:
            raise ScpiError(-108)
        code, text = self.pop_error()
        return f"{code:+d}, {text}"

    def _s_mode(self, n: int, params: list[str]) -> None:
        word = _one(params).upper()
        if word in ("PHASELOCKED", "PHASE-LOCKED"):
            self._mode = "PHASE-LOCKED"
        elif word == "INDEPENDENT":
            self._mode = "INDEPENDENT"
        else:
            raise ScpiError(-224, word[:20])

    def _q_mode(self, n: int, params: list[str]) -> str:
        if params:
            raise ScpiError(-108)
        return f"MODE {self._mode}"

    # ---- OUTP -------------------------------------------------------------------------
    def _s_outp(self, n: int, params: list[str]) -> None:
        ch = self._ch[n]
        if not params:
            raise ScpiError(-109)
        i = 0
        while i < len(params):
            word = params[i].upper()
            if word in ("ON", "OFF"):
                ch.output = word == "ON"
                i += 1
                continue
            if word not in ("LOAD", "PLRT"):
                raise ScpiError(-108, word[:20])
            if i + 1 >= len(params):
                raise ScpiError(-109, word)
            value = params[i + 1].upper()
            if word == "LOAD":
                ch.load = self._load(value)
            elif value in ("NOR", "INVT"):
                ch.inverted = value == "INVT"
            else:
                raise ScpiError(-224, value[:20])
            i += 2

    @staticmethod
    def _load(value: str) -> float:
        if value == "HZ":
            return math.inf
        number = parse_number(value, {"OHM": 1.0})
        if isinstance(number, str):
            raise ScpiError(-224, value[:20])
        return float(int(min(max(number, LOAD_MIN), LOAD_MAX)))  # whole ohms, cut

    def _q_outp(self, n: int, params: list[str]) -> str:
        if params:
            raise ScpiError(-108)
        ch = self._ch[n]
        load = "HZ" if math.isinf(ch.load) else str(int(ch.load))
        return (f"C{n}:OUTP {'ON' if ch.output else 'OFF'},LOAD,{load},"
                f"PLRT,{'INVT' if ch.inverted else 'NOR'}")

    # ---- BSWV ---------------------------------------------------------------------------
    def _s_bswv(self, n: int, params: list[str]) -> None:
        if not params:
            raise ScpiError(-109)
        if len(params) % 2:
            raise ScpiError(-109, f"{params[-1][:20]} has no value")
        ch = self._ch[n]
        for key, value in zip(params[::2], params[1::2], strict=True):
            self._set(ch, key.strip().upper(), value.strip())

    def _set(self, ch: _Channel, key: str, value: str) -> None:
        if key == "WVTP":
            wave = value.upper()
            if wave not in WAVES:
                raise ScpiError(-224, wave[:20])
            ch.wave = wave
            ch.frequency = min(ch.frequency, FREQ_MAX[wave])
            if wave == "SQUARE":
                ch.duty = self._duty(ch, ch.duty)
            return
        setters = {"FRQ": ({"HZ": 1.0, "KHZ": 1e3, "MHZ": 1e6}, self._frq),
                   "PERI": ({"S": 1.0}, self._peri), "AMP": ({"V": 1.0}, self._amp),
                   "OFST": ({"V": 1.0}, self._ofst), "HLEV": ({"V": 1.0}, self._hlev),
                   "LLEV": ({"V": 1.0}, self._llev), "PHSE": ({}, self._phse),
                   "DUTY": ({}, self._set_duty), "SYM": ({}, self._sym)}
        if key not in setters:
            raise ScpiError(-108, key[:20])
        suffixes, apply = setters[key]
        number = parse_number(value, suffixes)
        if isinstance(number, str):  # MIN / MAX / DEF: not in the SDG's language
            raise ScpiError(-224, value[:20])
        apply(ch, float(number))

    def _frq(self, ch: _Channel, f: float) -> None:
        ch.frequency = min(max(f, FREQ_MIN), FREQ_MAX[ch.wave])
        if ch.wave == "SQUARE":
            ch.duty = self._duty(ch, ch.duty)

    def _peri(self, ch: _Channel, period: float) -> None:
        self._frq(ch, 1.0 / period if period > 0 else FREQ_MIN)

    def _amp(self, ch: _Channel, vpp: float) -> None:
        k = ch.k
        top = min(2 * LEVEL_MAX * k, 2 * (LEVEL_MAX * k - abs(ch.offset * k)))
        ch.amp = min(max(vpp, AMP_MIN), top) / k

    def _ofst(self, ch: _Channel, volts: float) -> None:
        k = ch.k
        room = LEVEL_MAX * k - ch.amp * k / 2
        ch.offset = min(max(volts, -room), room) / k

    def _hlev(self, ch: _Channel, high: float) -> None:
        k = ch.k
        low = (ch.offset - ch.amp / 2) * k
        high = min(max(high, low + AMP_MIN), LEVEL_MAX * k)
        ch.amp, ch.offset = (high - low) / k, (high + low) / 2 / k

    def _llev(self, ch: _Channel, low: float) -> None:
        k = ch.k
        high = (ch.offset + ch.amp / 2) * k
        low = max(min(low, high - AMP_MIN), -LEVEL_MAX * k)
        ch.amp, ch.offset = (high - low) / k, (high + low) / 2 / k

    def _phse(self, ch: _Channel, degrees: float) -> None:
        ch.phase = math.fmod(degrees, 360.0) if abs(degrees) > 360.0 else degrees

    @staticmethod
    def _duty(ch: _Channel, percent: float) -> float:
        edge = 100 * DUTY_EDGE_S * ch.frequency
        return min(max(percent, edge), 100 - edge)

    def _set_duty(self, ch: _Channel, percent: float) -> None:
        if ch.wave == "SQUARE":  # another waveform ignores it, as the SDG does
            ch.duty = self._duty(ch, percent)

    def _sym(self, ch: _Channel, percent: float) -> None:
        if ch.wave == "RAMP":
            ch.symmetry = min(max(percent, 0.0), 100.0)

    def _q_bswv(self, n: int, params: list[str]) -> str:
        if params:
            raise ScpiError(-108)
        ch = self._ch[n]
        k = ch.k
        amp, off = ch.amp * k, ch.offset * k
        vrms = amp * VRMS_PER_VPP[ch.wave]
        fields = [("WVTP", ch.wave), ("FRQ", _g(ch.frequency, 10) + "HZ"),
                  ("PERI", _g(1.0 / ch.frequency) + "S"), ("AMP", _g(amp) + "V"),
                  ("AMPVRMS", _g(vrms) + "Vrms")]
        if not math.isinf(ch.load):
            fields.append(("AMPDBM", _g(10 * math.log10(vrms**2 / ch.load / 1e-3)) + "dBm"))
        fields += [("OFST", _g(off) + "V"), ("HLEV", _g(off + amp / 2) + "V"),
                   ("LLEV", _g(off - amp / 2) + "V"), ("PHSE", _g(ch.phase))]
        if ch.wave == "SQUARE":
            fields.append(("DUTY", _g(ch.duty)))
        elif ch.wave == "RAMP":
            fields.append(("SYM", _g(ch.symmetry)))
        return f"C{n}:BSWV " + ",".join(f"{key},{value}" for key, value in fields)


def _one(params: list[str]) -> str:
    if not params or not params[0]:
        raise ScpiError(-109)
    if len(params) > 1:
        raise ScpiError(-108)
    return params[0]
