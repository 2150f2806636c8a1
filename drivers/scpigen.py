"""What every SCPI function generator driver of the rig does alike, whatever its dialect.

A model's driver (drivers/fgen33500, drivers/sdg) says how to speak to its instrument:
the commands of a setting, how to read a channel back, how to turn the outputs off and
read them, how its error queue answers. This base holds the rest, which is the rig's
rule for a vibration source: every batch of settings is followed by a drain of the
error queue and a full read-back, and an error or a read-back other than what was sent
is a refusal (`GeneratorRefused`), never a quiet change; the safe state (outputs off,
read back) never raises; one link (`drivers.scpilink.ScpiLink`) that reconnects once.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from types import TracebackType
from typing import Any, ClassVar, Self

import pyvisa

from drivers.roles import DriveSettings, Identity, SafeReport
from drivers.scpilink import ScpiLink
from rig.errors import GarbledReply, GeneratorRefused, InstrumentError

log = logging.getLogger(__name__)

ERROR_QUEUE_SIZE = 20
# Each reply of a safe state: a healthy generator answers in milliseconds, and a hung one
# must not hold up the rest of the rig's safe state (two tries: about 1 s at most).
SAFE_REPLY_TIMEOUT_S = 0.5


class ScpiGenerator:
    """Base of the generator drivers: life cycle, safe state, batches, error queue."""

    #: How the error queue's "no error" answer reads (for the message of a queue that
    #: never empties).
    NO_ERROR: ClassVar[str] = "0"
    #: Said after "reads back other values than sent" (why this model may differ).
    READBACK_NOTE: ClassVar[str] = ""

    def __init__(self, config: Any, resource_manager: pyvisa.ResourceManager | None,
                 *, advice: str) -> None:
        self.config = config
        self._link = ScpiLink(config.resource, config.timeout, resource_manager,
                              what="the function generator", advice=advice)
        self._intended: dict[int, dict[str, Any]] = {}  # what was sent, per channel
        self._readback: dict[int, dict[str, Any]] = {}  # what it read back last
        self.last_fault: InstrumentError | None = None

    # ---- what a model says ------------------------------------------------------------
    def _parse_identity(self, reply: str) -> Identity:
        raise NotImplementedError

    def _parse_error(self, reply: str) -> tuple[int, str]:
        raise NotImplementedError

    def _error_text(self, code: int, text: str) -> str:
        return f"{code}, {text}"

    def _read_settings(self) -> DriveSettings:
        raise NotImplementedError

    def _mismatches(self) -> list[str]:
        """What the last read-back says other than was sent (empty: confirmed)."""
        raise NotImplementedError

    def _outputs_off(self) -> None:
        """Turn every output off and read them back; raise if one still reads on."""
        raise NotImplementedError

    # ---- life cycle -----------------------------------------------------------------
    def close(self) -> None:
        self._link.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.safe_state()
        self.close()

    # ---- role: VibrationSource (the shared part) -------------------------------------
    def identity(self) -> Identity:
        return self._link.run(lambda: self._parse_identity(self._link.query("*IDN?")))

    def safe_state(self) -> SafeReport:
        """Every output off, read back. Never raises: a failure is logged, kept in
        ``last_fault`` and reported."""
        try:
            with self._link.reply_timeout(SAFE_REPLY_TIMEOUT_S):
                self._link.run(self._outputs_off)
        except InstrumentError as exc:
            self.last_fault = exc
            log.error("%s: could not confirm the generator outputs are off: %s",
                      self._name, exc)
            return SafeReport("generator", False, f"outputs off not confirmed ({exc})")
        for wanted in self._intended.values():
            wanted["output_on"] = False
        return SafeReport("generator", True, "outputs off (read back)")

    def settings(self) -> DriveSettings:
        return self._link.run(self._read_settings)

    # ---- batches ----------------------------------------------------------------------
    @property
    def _name(self) -> str:
        return str(self.config.resource)

    def _require_configured(self) -> None:
        if not self._intended:
            raise InstrumentError(f"{self._name}: configure() the generator first")

    def _apply(self, commands: Sequence[str]) -> DriveSettings:
        """Send, drain the error queue, read back; any error or difference is a refusal."""

        def batch() -> tuple[list[tuple[int, str]], DriveSettings]:
            for command in commands:
                self._link.write(command)
            return self._drain_errors(), self._read_settings()

        errors, settings = self._link.run(batch)
        if errors:
            listed = "; ".join(self._error_text(c, t) for c, t in errors)
            raise GeneratorRefused(
                f"{self._name}: the generator refused a setting: {listed} "
                f"(sent: {' / '.join(commands)})", code=errors[0][0], errors=errors)
        mismatches = self._mismatches()
        if mismatches:
            raise GeneratorRefused(
                f"{self._name}: the generator reads back other values than sent"
                f"{self.READBACK_NOTE}: {'; '.join(mismatches)}")
        return settings

    def _drain_errors(self) -> list[tuple[int, str]]:
        errors: list[tuple[int, str]] = []
        for _ in range(ERROR_QUEUE_SIZE + 1):
            code, text = self._parse_error(self._link.query("SYST:ERR?"))
            if code == 0:
                return errors
            errors.append((code, text))
        raise GarbledReply(f"{self._name}: SYST:ERR? never answered {self.NO_ERROR}: "
                           f"{errors}")
