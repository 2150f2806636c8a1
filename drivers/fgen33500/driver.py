"""Driver of the Keysight/Agilent 33522B that drives the piezos, over raw SCPI (pyvisa-py).

Every batch of settings is followed by a full read-back and a drain of SYST:ERR?: the
instrument clips out-of-range values silently on the wire, so an error in the queue or a
read-back that differs from what was sent is a refusal, never a quiet change.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Any, TypeVar

import pyvisa

from drivers.fgen33500 import replies
from drivers.fgen33500.config import GeneratorConfig
from drivers.roles import ChannelSettings, DriveSettings, Identity
from drivers.scpigen import ScpiGenerator
from rig.errors import (
    ConfigError,
    GarbledReply,
    InstrumentRefused,
)

log = logging.getLogger(__name__)
T = TypeVar("T")

ALL_CHANNELS = (1, 2)


def _pol(text: str, resource: str) -> bool:
    word = replies.enum(text, resource)
    if word not in ("NORM", "INV"):
        raise GarbledReply(f"{resource}: OUTP:POL? answered {text!r}")
    return word == "INV"


# (field, query, reader): one compound query per channel reads all of them.
READBACK: tuple[tuple[str, str, Callable[[str, str], Any]], ...] = (
    ("function", "SOUR{n}:FUNC?", replies.enum),
    ("frequency", "SOUR{n}:FREQ?", replies.number),
    ("amplitude_vpp", "SOUR{n}:VOLT?", replies.number),
    ("offset", "SOUR{n}:VOLT:OFFS?", replies.number),
    ("duty_cycle", "SOUR{n}:FUNC:SQU:DCYC?", replies.number),
    ("phase_deg", "SOUR{n}:PHAS?", replies.number),
    ("polarity_inverted", "OUTP{n}:POL?", _pol),
    ("output_on", "OUTP{n}?", replies.boolean),
    ("load", "OUTP{n}:LOAD?", replies.number),
    ("limit_low", "SOUR{n}:VOLT:LIM:LOW?", replies.number),
    ("limit_high", "SOUR{n}:VOLT:LIM:HIGH?", replies.number),
    ("limit_on", "SOUR{n}:VOLT:LIM:STAT?", replies.boolean),
    ("unit", "SOUR{n}:VOLT:UNIT?", replies.enum),
)


def scpi_number(value: float) -> str:
    """A number as sent: shortest exact-enough decimal, INF for an open load."""
    return "INF" if math.isinf(value) else format(value, ".15g")


class Generator33500(ScpiGenerator):
    """The piezo drive: a 33522B, antiphase square wave on its two channels."""

    NO_ERROR = "+0"

    def __init__(self, config: GeneratorConfig,
                 resource_manager: pyvisa.ResourceManager | None = None) -> None:
        super().__init__(
            config, resource_manager,
            advice="Check that it is powered on, its LAN cable, and that the resource "
                   "address (raw SCPI socket, port 5025) matches the instrument's IP.")
        self.config: GeneratorConfig = config

    # ---- role: VibrationSource -----------------------------------------------------------
    def configure(self) -> DriveSettings:
        c = self.config
        commands = ["*RST", "*CLS"]  # a known start; errors from before us are not ours
        intended: dict[int, dict[str, Any]] = {}
        for i, n in enumerate(c.channels):
            second = i == 1
            inverted = second and c.antiphase == "polarity"
            phase = 180.0 if second and c.antiphase == "phase" else 0.0
            commands += [
                f"OUTP{n} OFF",
                f"OUTP{n}:LOAD {scpi_number(c.output_load)}",
                f"SOUR{n}:FUNC SQU",
                f"SOUR{n}:VOLT:UNIT VPP",
                f"SOUR{n}:FUNC:SQU:DCYC 50",
                f"SOUR{n}:VOLT:OFFS 0",
                f"SOUR{n}:VOLT {scpi_number(c.amplitude_vpp)}",
                f"SOUR{n}:FREQ {scpi_number(c.frequency)}",
                f"SOUR{n}:VOLT:LIM:HIGH {scpi_number(c.voltage_limit_high)}",
                f"SOUR{n}:VOLT:LIM:LOW {scpi_number(c.voltage_limit_low)}",
                f"SOUR{n}:VOLT:LIM:STAT ON",
                f"OUTP{n}:POL {'INV' if inverted else 'NORM'}",
                f"SOUR{n}:PHAS {scpi_number(phase)}",
            ]
            intended[n] = dict(
                function="SQU", frequency=c.frequency, amplitude_vpp=c.amplitude_vpp,
                offset=0.0, duty_cycle=50.0, phase_deg=phase, polarity_inverted=inverted,
                output_on=False, load=c.output_load, limit_low=c.voltage_limit_low,
                limit_high=c.voltage_limit_high, limit_on=True, unit="VPP",
            )
        if self._phase_synced():
            commands.append("PHAS:SYNC")  # common phase zero, after frequency and phase
        self._intended = intended
        return self._apply(commands)

    def set_drive(self, amplitude_vpp: float, frequency: float | None = None) -> DriveSettings:
        c = self.config
        if isinstance(amplitude_vpp, bool) or not (
            isinstance(amplitude_vpp, int | float) and 0 < amplitude_vpp <= c.max_drive_vpp
        ):
            raise ConfigError(f"drive amplitude {amplitude_vpp!r} Vpp is outside "
                              f"(0, {c.max_drive_vpp:g}] Vpp (max_drive_vpp of the rig config)")
        if frequency is not None and not (
            isinstance(frequency, int | float) and 1e-6 <= frequency <= 30e6
        ):
            raise ConfigError(f"drive frequency {frequency!r} Hz is outside 1 uHz .. 30 MHz")
        self._require_configured()
        commands = []
        for n in c.channels:
            commands.append(f"SOUR{n}:VOLT {scpi_number(amplitude_vpp)}")
            self._intended[n]["amplitude_vpp"] = float(amplitude_vpp)
            if frequency is not None:
                commands.append(f"SOUR{n}:FREQ {scpi_number(frequency)}")
                self._intended[n]["frequency"] = float(frequency)
        if frequency is not None and self._phase_synced():
            commands.append("PHAS:SYNC")
        return self._apply(commands)

    def output(self, on: bool) -> DriveSettings:
        self._require_configured()
        commands = []
        for n in self.config.channels:
            commands.append(f"OUTP{n} {'ON' if on else 'OFF'}")
            self._intended[n]["output_on"] = bool(on)
        return self._apply(commands)

    def outputs(self) -> tuple[tuple[bool, float], ...]:
        """(output on, amplitude Vpp) of each driven channel, in one query: the cheap
        question a run asks often ("does it still drive as set?")."""
        chans = self.config.channels
        query = ";".join(f"OUTP{n}?;SOUR{n}:VOLT?" for n in chans)

        def ask() -> tuple[tuple[bool, float], ...]:
            fields = replies.split_fields(self._link.query(query), 2 * len(chans), self._name)
            return tuple((replies.boolean(fields[2 * i], self._name),
                          replies.number(fields[2 * i + 1], self._name))
                         for i in range(len(chans)))

        return self._link.run(ask)

    # ---- batches -------------------------------------------------------------------------
    def _phase_synced(self) -> bool:
        return self.config.antiphase == "phase" and len(self.config.channels) > 1

    def _parse_identity(self, reply: str) -> Identity:
        return replies.identity(reply, self._name)

    def _parse_error(self, reply: str) -> tuple[int, str]:
        return replies.error(reply, self._name)

    def _error_text(self, code: int, text: str) -> str:
        return f'{code},"{text}"'

    def _read_channel(self, n: int) -> dict[str, Any]:
        reply = self._link.query(";".join(q.format(n=n) for _, q, _ in READBACK))
        fields = replies.split_fields(reply, len(READBACK), self._name)
        return {key: read(text, self._name) for (key, _, read), text in zip(
            READBACK, fields, strict=True)}

    def _read_settings(self) -> DriveSettings:
        self._readback = {n: self._read_channel(n) for n in self.config.channels}
        return DriveSettings(tuple(
            ChannelSettings(channel=n, **{k: v for k, v in got.items() if k != "unit"})
            for n, got in self._readback.items()))

    def _mismatches(self) -> list[str]:
        found = []
        for n, wanted in self._intended.items():
            got = self._readback[n]
            for key, value in wanted.items():
                if not _same(value, got[key]):
                    found.append(f"channel {n} {key} sent {value!r}, reads {got[key]!r}")
        return found

    def _outputs_off(self) -> None:
        for n in ALL_CHANNELS:
            self._link.write(f"OUTP{n} OFF")
        states = replies.split_fields(
            self._link.query(";".join(f"OUTP{n}?" for n in ALL_CHANNELS)), len(ALL_CHANNELS),
            self._name)
        self._drain_errors()  # leave the queue clean for the next batch
        if any(replies.boolean(s, self._name) for s in states):
            raise InstrumentRefused(f"{self._name}: an output still reads ON after OUTP OFF")


def _same(wanted: Any, got: Any) -> bool:
    if isinstance(wanted, float) and isinstance(got, float):
        if math.isinf(wanted) or math.isinf(got):
            return wanted == got
        return math.isclose(wanted, got, rel_tol=1e-9, abs_tol=1e-12)
    return wanted == got
