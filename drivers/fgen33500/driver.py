"""Driver of the Keysight/Agilent 33522B that drives the piezos, over raw SCPI (pyvisa-py).

Every batch of settings is followed by a full read-back and a drain of SYST:ERR?: the
instrument clips out-of-range values silently on the wire, so an error in the queue or a
read-back that differs from what was sent is a refusal, never a quiet change.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from types import TracebackType
from typing import Any, TypeVar

import pyvisa

from drivers.fgen33500 import replies
from drivers.fgen33500.config import GeneratorConfig
from drivers.roles import ChannelSettings, DriveSettings, Identity, SafeReport
from drivers.scpilink import ScpiLink
from rig.errors import (
    ConfigError,
    GarbledReply,
    GeneratorRefused,
    InstrumentError,
    InstrumentRefused,
)

log = logging.getLogger(__name__)
T = TypeVar("T")

ERROR_QUEUE_SIZE = 20
ALL_CHANNELS = (1, 2)
# Each reply of a safe state: a healthy 33522B answers in milliseconds, and a hung one
# must not hold up the rest of the rig's safe state (two tries: about 1 s at most).
SAFE_REPLY_TIMEOUT_S = 0.5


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


class Generator33500:
    """The piezo drive: a 33522B, antiphase square wave on its two channels."""

    def __init__(self, config: GeneratorConfig,
                 resource_manager: pyvisa.ResourceManager | None = None) -> None:
        self.config = config
        self._link = ScpiLink(
            config.resource, config.timeout, resource_manager, what="the function generator",
            advice="Check that it is powered on, its LAN cable, and that the resource "
                   "address (raw SCPI socket, port 5025) matches the instrument's IP.")
        self._intended: dict[int, dict[str, Any]] = {}
        self._readback: dict[int, dict[str, Any]] = {}
        self.last_fault: InstrumentError | None = None

    # ---- life cycle -----------------------------------------------------------------
    def close(self) -> None:
        self._link.close()

    def __enter__(self) -> Generator33500:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.safe_state()
        self.close()

    # ---- role: VibrationSource -----------------------------------------------------------
    def identity(self) -> Identity:
        return self._with_link(lambda: replies.identity(self._query("*IDN?"), self._name))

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

    def safe_state(self) -> SafeReport:
        """Both outputs off, read back. Never raises: a failure is logged, kept in
        ``last_fault`` and reported."""
        commands = [f"OUTP{n} OFF" for n in ALL_CHANNELS]
        try:
            with self._link.reply_timeout(SAFE_REPLY_TIMEOUT_S):
                self._with_link(lambda: self._outputs_off(commands))
        except InstrumentError as exc:
            self.last_fault = exc
            log.error("%s: could not confirm the generator outputs are off: %s",
                      self._name, exc)
            return SafeReport("generator", False, f"outputs off not confirmed ({exc})")
        for wanted in self._intended.values():
            wanted["output_on"] = False
        return SafeReport("generator", True, "outputs off (read back)")

    def settings(self) -> DriveSettings:
        return self._with_link(self._read_settings)

    def outputs(self) -> tuple[tuple[bool, float], ...]:
        """(output on, amplitude Vpp) of each driven channel, in one query: the cheap
        question a run asks often ("does it still drive as set?")."""
        chans = self.config.channels
        query = ";".join(f"OUTP{n}?;SOUR{n}:VOLT?" for n in chans)

        def ask() -> tuple[tuple[bool, float], ...]:
            fields = replies.split_fields(self._query(query), 2 * len(chans), self._name)
            return tuple((replies.boolean(fields[2 * i], self._name),
                          replies.number(fields[2 * i + 1], self._name))
                         for i in range(len(chans)))

        return self._with_link(ask)

    # ---- batches -------------------------------------------------------------------------
    @property
    def _name(self) -> str:
        return self.config.resource

    def _phase_synced(self) -> bool:
        return self.config.antiphase == "phase" and len(self.config.channels) > 1

    def _require_configured(self) -> None:
        if not self._intended:
            raise InstrumentError(f"{self._name}: configure() the generator first")

    def _apply(self, commands: Sequence[str]) -> DriveSettings:
        """Send, drain the error queue, read back; any error or difference is a refusal."""

        def batch() -> tuple[list[tuple[int, str]], DriveSettings]:
            for command in commands:
                self._link.write(command)
            return self._drain_errors(), self._read_settings()

        errors, settings = self._with_link(batch)
        if errors:
            code = errors[0][0]
            listed = "; ".join(f'{c},"{t}"' for c, t in errors)
            raise GeneratorRefused(
                f"{self._name}: the generator refused a setting: {listed} "
                f"(sent: {' / '.join(commands)})", code=code, errors=errors)
        mismatches = self._mismatches(settings)
        if mismatches:
            raise GeneratorRefused(
                f"{self._name}: the generator reads back other values than sent: "
                f"{'; '.join(mismatches)}")
        return settings

    def _drain_errors(self) -> list[tuple[int, str]]:
        errors: list[tuple[int, str]] = []
        for _ in range(ERROR_QUEUE_SIZE + 1):
            code, text = replies.error(self._query("SYST:ERR?"), self._name)
            if code == 0:
                return errors
            errors.append((code, text))
        raise GarbledReply(f"{self._name}: SYST:ERR? never answered +0: {errors}")

    def _read_channel(self, n: int) -> dict[str, Any]:
        reply = self._query(";".join(q.format(n=n) for _, q, _ in READBACK))
        fields = replies.split_fields(reply, len(READBACK), self._name)
        return {key: read(text, self._name) for (key, _, read), text in zip(
            READBACK, fields, strict=True)}

    def _read_settings(self) -> DriveSettings:
        self._readback = {n: self._read_channel(n) for n in self.config.channels}
        return DriveSettings(tuple(
            ChannelSettings(channel=n, **{k: v for k, v in got.items() if k != "unit"})
            for n, got in self._readback.items()))

    def _mismatches(self, settings: DriveSettings) -> list[str]:
        found = []
        for n, wanted in self._intended.items():
            got = self._readback[n]
            for key, value in wanted.items():
                if not _same(value, got[key]):
                    found.append(f"channel {n} {key} sent {value!r}, reads {got[key]!r}")
        return found

    def _outputs_off(self, commands: Sequence[str]) -> None:
        for command in commands:
            self._link.write(command)
        states = replies.split_fields(
            self._query(";".join(f"OUTP{n}?" for n in ALL_CHANNELS)), len(ALL_CHANNELS),
            self._name)
        self._drain_errors()  # leave the queue clean for the next batch
        if any(replies.boolean(s, self._name) for s in states):
            raise InstrumentRefused(f"{self._name}: an output still reads ON after OUTP OFF")

    # ---- link ----------------------------------------------------------------------------
    def _query(self, message: str) -> str:
        return self._link.query(message)

    def _with_link(self, action: Callable[[], T]) -> T:
        """Run ``action``; on a dead link close, reopen once and rerun it (batches are
        idempotent settings), then give up with LinkDown."""
        return self._link.run(action)


def _same(wanted: Any, got: Any) -> bool:
    if isinstance(wanted, float) and isinstance(got, float):
        if math.isinf(wanted) or math.isinf(got):
            return wanted == got
        return math.isclose(wanted, got, rel_tol=1e-9, abs_tol=1e-12)
    return wanted == got
