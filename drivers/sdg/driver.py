"""Driver of a Siglent SDG1000X / SDG2000X as the piezo drive, over raw SCPI (pyvisa-py).

Siglent's command set is its own dialect of SCPI: a channel prefix and one command per
subsystem taking key/value pairs (SDG Series Programming Guide):

    C1:OUTP OFF,LOAD,HZ,PLRT,NOR                           output, load, polarity
    C1:BSWV WVTP,SQUARE,FRQ,400,AMP,5,OFST,0,DUTY,50,PHSE,0   the basic wave
    C1:BSWV?  C1:OUTP?  MODE PHASELOCKED  MODE?  *IDN?  *RST  SYST:ERR?

Neighbouring piezos are driven in antiphase, as with the 33522B: the two channels are
phase-locked (``MODE PHASELOCKED``: one DDS clock, both restarted together on every
frequency change, so their phase difference holds) and channel 2 runs at ``PHSE,180``
(``antiphase: phase``, the default), or channel 2's output is inverted (``PLRT,INVT``,
``antiphase: polarity``). For a 50 % square wave at zero offset the two are the same
wave; the phase is the default because the SDG reads it back in every ``BSWV?`` and the
33522B's default is the same, so a rig that swaps generators drives the same way.

Refusals. An SDG clamps an out-of-range value to its bound without an error, so every
batch of settings is followed by a full read-back (``OUTP?``, ``BSWV?`` of each channel,
``MODE?``), and a value that differs from the one sent raises `GeneratorRefused`; the
error queue (``SYST:ERR?``) is drained after each batch too, for what the instrument
did not understand. The SDG echoes 6 significant digits (the frequency 10): a read-back
that agrees with the value sent within that resolution confirms it, and the value sent
is what is reported.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import pyvisa

from drivers.roles import ChannelSettings, DriveSettings, Identity
from drivers.scpigen import ScpiGenerator
from drivers.sdg import replies
from drivers.sdg.config import FREQUENCY_MAX, FREQUENCY_MIN, SdgConfig, level_max
from rig.errors import (
    ConfigError,
    GarbledReply,
    InstrumentRefused,
)

log = logging.getLogger(__name__)

ALL_CHANNELS = (1, 2)
PHASE_LOCKED = "PHASE-LOCKED"  # as MODE? answers; the command's own word is PHASELOCKED
#: Significant digits of the SDG's echo of each setting (its replies are C's %g, the
#: frequency %.10g).
DIGITS = {"frequency": 10, "amplitude_vpp": 6, "offset": 6, "duty_cycle": 6, "phase_deg": 6}
# (field, BSWV key, unit): what a square wave's BSWV? reply holds that the rig sets.
BSWV_FIELDS = (("frequency", "FRQ", "HZ"), ("amplitude_vpp", "AMP", "V"),
               ("offset", "OFST", "V"), ("duty_cycle", "DUTY", ""), ("phase_deg", "PHSE", ""))


def sdg_number(value: float) -> str:
    """A number as sent: the shortest exact-enough decimal."""
    return format(value, ".15g")


def agrees(key: str, wanted: Any, got: Any) -> bool:
    """The read-back ``got`` confirms ``wanted``: equal, or for a number equal within
    the SDG's echo of it (half a unit of its last digit)."""
    if isinstance(wanted, float) and isinstance(got, float):
        if math.isinf(wanted) or math.isinf(got):
            return wanted == got
        if wanted == got:
            return True
        digits = DIGITS.get(key)
        if digits is None or wanted == 0.0:
            return math.isclose(wanted, got, rel_tol=1e-9, abs_tol=1e-12)
        step = 10.0 ** (math.floor(math.log10(abs(wanted))) - digits + 1)
        return abs(wanted - got) <= 0.5 * step * (1 + 1e-9)
    return bool(wanted == got)


class SiglentSdg(ScpiGenerator):
    """The piezo drive: an SDG, antiphase square wave on its two channels."""

    READBACK_NOTE = " (an SDG clamps a value it cannot give without an error)"

    def __init__(self, config: SdgConfig,
                 resource_manager: pyvisa.ResourceManager | None = None) -> None:
        super().__init__(
            config, resource_manager,
            advice="Check that it is powered on, its LAN cable, and that the resource "
                   "address (raw SCPI socket 'TCPIP::<ip>::5025::SOCKET', or VXI-11 "
                   "'TCPIP::<ip>::INSTR' where the socket is refused) matches the "
                   "instrument's IP.")
        self.config: SdgConfig = config
        self._mode: str | None = None

    # ---- role: VibrationSource -----------------------------------------------------------
    def configure(self) -> DriveSettings:
        c = self.config
        load = "HZ" if math.isinf(c.output_load) else str(int(c.output_load))
        commands = ["*RST", "*CLS"]  # a known start; errors from before us are not ours
        if self._locked():
            commands.append("MODE PHASELOCKED")
        intended: dict[int, dict[str, Any]] = {}
        for i, n in enumerate(c.channels):
            second = i == 1
            inverted = second and c.antiphase == "polarity"
            phase = 180.0 if second and c.antiphase == "phase" else 0.0
            # The load first: a change of load rescales the levels already set.
            commands += [
                f"C{n}:OUTP OFF,LOAD,{load},PLRT,{'INVT' if inverted else 'NOR'}",
                f"C{n}:BSWV WVTP,SQUARE,FRQ,{sdg_number(c.frequency)},"
                f"AMP,{sdg_number(c.amplitude_vpp)},OFST,0,DUTY,50,PHSE,{sdg_number(phase)}",
            ]
            intended[n] = dict(
                function="SQUARE", frequency=c.frequency, amplitude_vpp=c.amplitude_vpp,
                offset=0.0, duty_cycle=50.0, phase_deg=phase, polarity_inverted=inverted,
                output_on=False, load=c.output_load)
        self._intended = intended
        return self._apply(commands)

    def set_drive(self, amplitude_vpp: float, frequency: float | None = None) -> DriveSettings:
        c = self.config
        if isinstance(amplitude_vpp, bool) or not (
                isinstance(amplitude_vpp, int | float) and 0 < amplitude_vpp <= c.max_drive_vpp):
            raise ConfigError(f"drive amplitude {amplitude_vpp!r} Vpp is outside "
                              f"(0, {c.max_drive_vpp:g}] Vpp (max_drive_vpp of the rig config)")
        if frequency is not None and (isinstance(frequency, bool) or not (
                isinstance(frequency, int | float)
                and FREQUENCY_MIN <= frequency <= FREQUENCY_MAX)):
            raise ConfigError(f"drive frequency {frequency!r} Hz is outside 1 uHz .. 25 MHz "
                              "(a square wave of the SDG)")
        self._require_configured()
        commands = []
        for n in c.channels:
            pairs = [f"AMP,{sdg_number(amplitude_vpp)}"]
            self._intended[n]["amplitude_vpp"] = float(amplitude_vpp)
            if frequency is not None:
                pairs.insert(0, f"FRQ,{sdg_number(frequency)}")
                self._intended[n]["frequency"] = float(frequency)
            commands.append(f"C{n}:BSWV {','.join(pairs)}")
        return self._apply(commands)

    def output(self, on: bool) -> DriveSettings:
        self._require_configured()
        commands = []
        for n in self.config.channels:
            commands.append(f"C{n}:OUTP {'ON' if on else 'OFF'}")
            self._intended[n]["output_on"] = bool(on)
        return self._apply(commands)

    def outputs(self) -> tuple[tuple[bool, float], ...]:
        """(output on, amplitude Vpp) of each driven channel: ``OUTP?`` and ``BSWV?`` of
        each (the SDG's guide documents no compound queries: four short queries, not the
        33522B's one)."""
        def ask() -> tuple[tuple[bool, float], ...]:
            out: list[tuple[bool, float]] = []
            for n in self.config.channels:
                on = replies.outp(self._link.query(f"C{n}:OUTP?"), n, self._name)[0]
                wave = replies.bswv(self._link.query(f"C{n}:BSWV?"), n, self._name)
                vpp = self._number(wave, "AMP", "V", n)
                wanted = self._intended.get(n, {}).get("amplitude_vpp")
                if isinstance(wanted, float) and agrees("amplitude_vpp", wanted, vpp):
                    vpp = wanted  # what was sent, confirmed to the echo's 6 digits
                out.append((on, vpp))
            return tuple(out)

        return self._link.run(ask)

    # ---- batches -------------------------------------------------------------------------
    def _locked(self) -> bool:
        return len(self.config.channels) > 1

    def _parse_identity(self, reply: str) -> Identity:
        return replies.identity(reply, self._name)

    def _parse_error(self, reply: str) -> tuple[int, str]:
        return replies.error(reply, self._name)

    def _number(self, wave: dict[str, str], key: str, unit: str, n: int) -> float:
        if key not in wave:
            raise GarbledReply(f"{self._name}: C{n}:BSWV? has no {key}: {wave}")
        return replies.quantity(wave[key], unit, self._name, f"C{n} {key}")

    def _read_channel(self, n: int) -> dict[str, Any]:
        on, load, inverted = replies.outp(self._link.query(f"C{n}:OUTP?"), n, self._name)
        wave = replies.bswv(self._link.query(f"C{n}:BSWV?"), n, self._name)
        got: dict[str, Any] = {"function": wave.get("WVTP", "?"), "output_on": on,
                               "load": load, "polarity_inverted": inverted}
        for field, key, unit in BSWV_FIELDS:
            if key == "DUTY" and got["function"] != "SQUARE":
                got[field] = math.nan  # only a square wave (or a pulse) has a duty cycle
                continue
            got[field] = self._number(wave, key, unit, n)
        return got

    def _read_settings(self) -> DriveSettings:
        self._readback = {n: self._read_channel(n) for n in self.config.channels}
        self._mode = (replies.mode(self._link.query("MODE?"), self._name)
                      if self._locked() else None)
        channels = []
        for n, got in self._readback.items():
            wanted = self._intended.get(n, {})
            shown = {k: (wanted[k] if k in wanted and agrees(k, wanted[k], v) else v)
                     for k, v in got.items()}
            top = level_max(shown["load"])
            channels.append(ChannelSettings(channel=n, limit_low=-top, limit_high=top,
                                            limit_on=False, **shown))
        return DriveSettings(tuple(channels))

    def _mismatches(self) -> list[str]:
        found = []
        for n, wanted in self._intended.items():
            got = self._readback[n]
            for key, value in wanted.items():
                if not agrees(key, value, got[key]):
                    found.append(f"channel {n} {key} sent {value!r}, reads {got[key]!r}")
        if self._locked() and self._mode != PHASE_LOCKED:
            found.append(f"the channels are not phase-locked (MODE? reads {self._mode}): "
                         "their phase difference would drift")
        return found

    def _outputs_off(self) -> None:
        for n in ALL_CHANNELS:
            self._link.write(f"C{n}:OUTP OFF")
        states = [replies.outp(self._link.query(f"C{n}:OUTP?"), n, self._name)[0]
                  for n in ALL_CHANNELS]
        self._drain_errors()  # leave the queue clean for the next batch
        if any(states):
            raise InstrumentRefused(f"{self._name}: an output still reads ON after OUTP OFF")
