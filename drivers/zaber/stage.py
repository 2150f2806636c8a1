"""Driver of a Zaber stage in the ASCII protocol (model ``zaber-ascii``; it plays the
`drivers.roles.TranslationStage` role).

The driver never sleeps on its own: a command is one write and the read of its reply.
Waiting for a move belongs to the engine (poll ``is_busy()`` or call ``wait_idle`` with
the engine's sleep).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import serial

from drivers.roles import SafeReport
from rig.errors import (
    ConfigError,
    InstrumentError,
    InstrumentRefused,
    LinkDown,
    StageDriverDisabled,
    StageError,
    StageLimit,
    StageNotHomed,
    StageStalled,
)

from .config import StageConfig
from .protocol import Reply, format_command, parse_reply

log = logging.getLogger(__name__)

SPEED_FACTOR = 1.6384  # speed data per microstep/s
ACCEL_FACTOR = 10000 / 1.6384  # microstep/s^2 per accel data unit
STALL = frozenset({"FS", "WS"})
LIMIT = frozenset({"FE", "WL"})
DISABLED = frozenset({"FD", "FO"})
UNHOMED = frozenset({"WR", "WH"})
INTERRUPTED = "NI"
try:  # a serial device that went away (USB adapter unplugged) fails in termios calls
    import termios

    _TTY_ERRORS: tuple[type[Exception], ...] = (termios.error,)
except ImportError:  # not POSIX
    _TTY_ERRORS = ()
_LINK_ERRORS = (OSError, serial.SerialException, TimeoutError, *_TTY_ERRORS)


@dataclass(frozen=True)
class StageIdentity:
    device_id: int
    serial: int
    firmware: str
    axis_count: int
    resolution: int


SerialFactory = Callable[..., Any]


class ZaberStage:
    """One axis of a Zaber device on a serial port, pty or ``socket://`` URL."""

    def __init__(
        self, config: StageConfig, *, serial_factory: SerialFactory = serial.serial_for_url
    ) -> None:
        self.config = config
        self._factory = serial_factory
        self._port: Any = None
        self._next_id = 0
        self.alerts: list[str] = []  # '!' lines seen, oldest first
        self._device_maxspeed: int | None = None  # read before move_by first changed it
        self._maxspeed: int | None = None  # what this driver last set

    # ---- link -------------------------------------------------------------------
    def open(self) -> None:
        """Open the port (done lazily by the first command); applies ``accel_m_s2``."""
        if self._port is not None:
            return
        self._port = self._open_port()
        if self.config.accel_m_s2 is not None:
            data = max(1, round(self.config.accel_m_s2 / self.config.microstep_m / ACCEL_FACTOR))
            self.command(f"set accel {data}")

    def close(self) -> None:
        if self._port is not None:
            try:
                self._port.close()
            except (OSError, serial.SerialException, *_TTY_ERRORS):
                pass
            self._port = None

    def __enter__(self) -> ZaberStage:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _open_port(self) -> Any:
        c = self.config
        try:
            return self._factory(c.port, baudrate=c.baud, timeout=c.reply_timeout_s)
        except (OSError, ValueError, serial.SerialException, *_TTY_ERRORS) as e:
            raise LinkDown(self._link_advice(f"cannot open the port: {e}")) from e

    def _link_advice(self, what: str) -> str:
        return (
            f"Zaber stage on {self.config.port!r}: {what}. Check that the controller is "
            f"powered, the cable (or network) is connected, the port URL and baud "
            f"({self.config.baud}) are right and no other program holds the port."
        )

    def command(self, words: str, *, axis: int | None = None,
                idempotent: bool = True) -> Reply:
        """Send ``words`` to the configured device and axis; the vetted reply.

        A lost link or a missing reply gets one reconnect and one resend; then
        ``LinkDown``. A command that is not ``idempotent`` (a relative move) is never
        resent: the reconnect is made and ``LinkDown`` says the command may have run.
        ``RJ`` raises ``InstrumentRefused``. ``axis`` overrides the configured one (0: the
        device).
        """
        axis = self.config.axis if axis is None else axis
        if self._port is None:
            self.open()
        try:
            reply = self._exchange(words, axis)
        except _LINK_ERRORS as first:
            log.warning("Zaber link trouble on %s (%s): reconnecting", self.config.port, first)
            self.close()
            self._port = self._open_port()
            if not idempotent:
                raise LinkDown(self._link_advice(
                    f"no reply to {words!r} ({first}); reconnected but not resent, since "
                    "it may have run: read the position before moving again")) from first
            try:
                reply = self._exchange(words, axis)
            except _LINK_ERRORS as second:
                self.close()
                raise LinkDown(
                    self._link_advice(f"no reply to {words!r} after reconnecting ({second})")
                ) from second
        if not reply.ok:
            if reply.data == "DRIVERDISABLED":
                raise StageDriverDisabled(
                    f"the stage refused {words!r}: its motor driver is disabled; check the "
                    "controller's power supply and temperature, then re-enable it"
                )
            raise InstrumentRefused(f"the Zaber stage refused {words!r}: RJ {reply.data}")
        return reply

    def _exchange(self, words: str, axis: int) -> Reply:
        c = self.config
        msg_id = self._next_id
        self._next_id = (self._next_id + 1) % 100
        self._port.reset_input_buffer()  # stale replies to commands that timed out
        self._port.write(format_command(c.device, axis, msg_id, words))
        deadline = time.monotonic() + c.reply_timeout_s
        while time.monotonic() < deadline:
            raw = self._port.readline()
            if not raw:
                break
            if not raw.endswith(b"\n"):
                continue  # partial line at a timeout
            text = raw.decode("ascii", errors="replace").strip()
            if text.startswith("!"):
                self.alerts.append(text)
            elif text.startswith("@"):
                reply = parse_reply(text)
                # wrong checksum, id or address: not ours, discarded as vendor clients do
                if reply is not None and reply.id == msg_id and reply.device == c.device:
                    return reply
            # '#' info lines carry nothing this driver needs
        raise TimeoutError(f"no valid reply within {c.reply_timeout_s} s")

    # ---- units ------------------------------------------------------------------
    def speed_data(self, v_m_s: float) -> int:
        """Speed data for ``v_m_s`` (rounded to the nearest unit)."""
        return round(v_m_s / self.config.microstep_m * SPEED_FACTOR)

    def speed_of(self, data: int) -> float:
        """Velocity [m/s] that speed data ``data`` commands."""
        return data * self.config.microstep_m / SPEED_FACTOR

    # ---- role -------------------------------------------------------------------
    def home(self) -> None:
        """Start homing (BUSY until done); the reference is set when it finishes."""
        self._restore_maxspeed()
        self.command("home")

    def move_velocity(self, v_m_s: float) -> float:
        """Move at ``v_m_s`` (signed) until stopped or a limit; the velocity commanded."""
        vmax = self.config.max_velocity_m_s
        if not abs(v_m_s) <= vmax:
            raise ConfigError(f"stage velocity {v_m_s!r} m/s exceeds the configured {vmax} m/s")
        data = self.speed_data(v_m_s)
        if data == 0:
            if v_m_s != 0:
                raise ConfigError(
                    f"stage velocity {v_m_s!r} m/s is below one speed unit "
                    f"({self.speed_of(1):.3g} m/s)"
                )
            self.stop()
            return 0.0
        if self._maxspeed is not None and abs(data) > self._maxspeed:
            self._restore_maxspeed()  # a distance pull left maxspeed below this speed
        self.command(f"move vel {data}")
        return self.speed_of(data)

    def move_to(self, position_m: float) -> float:
        """Move to an absolute position (needs a reference); the position commanded."""
        lo, hi = self.limits()
        if not lo <= position_m <= hi:
            raise ConfigError(
                f"stage target {position_m!r} m is outside the travel {lo:.6g}..{hi:.6g} m"
            )
        flags = self.warnings()
        if flags & UNHOMED:
            raise StageNotHomed(
                f"the stage has no reference position ({' '.join(sorted(flags & UNHOMED))}): "
                "home it before an absolute move"
            )
        steps = round(position_m / self.config.microstep_m)
        self._restore_maxspeed()
        self.command(f"move abs {steps}")
        return steps * self.config.microstep_m

    def move_by(self, distance_m: float, v_m_s: float) -> float:
        """Move ``distance_m`` (signed) at speed ``|v_m_s|``, then stop: a pull of known
        length. Sets the device's ``maxspeed`` to V's speed data and sends ``move rel``;
        the next ``home``/``move_to`` sets it back. Returns the speed commanded [m/s]."""
        speed = abs(v_m_s)
        vmax = self.config.max_velocity_m_s
        if not 0 < speed <= vmax:
            raise ConfigError(f"stage velocity {v_m_s!r} m/s must be in (0, {vmax}] m/s")
        data = self.speed_data(speed)
        if data == 0:
            raise ConfigError(f"stage velocity {v_m_s!r} m/s is below one speed unit "
                              f"({self.speed_of(1):.3g} m/s)")
        steps = round(distance_m / self.config.microstep_m)
        if steps == 0:
            raise ConfigError(f"stage distance {distance_m!r} m is below one microstep "
                              f"({self.config.microstep_m:.3g} m)")
        here = self.position()
        lo, hi = self.limits()
        target = here + steps * self.config.microstep_m
        if not lo <= target <= hi:
            raise ConfigError(f"a move of {distance_m!r} m from {here:.6g} m ends at "
                              f"{target:.6g} m, outside the travel {lo:.6g}..{hi:.6g} m")
        if self._device_maxspeed is None and self.config.positioning_velocity_m_s is None:
            self._device_maxspeed = int(self.command("get maxspeed").data)
        self._set_maxspeed(data)
        self.command(f"move rel {steps}", idempotent=False)
        return self.speed_of(data)

    def _set_maxspeed(self, data: int) -> None:
        self.command(f"set maxspeed {data}")
        self._maxspeed = data

    def _restore_maxspeed(self) -> None:
        """Positioning moves run at the configured speed, or the device's own."""
        v = self.config.positioning_velocity_m_s
        default = self.speed_data(v) if v is not None else self._device_maxspeed
        if default is not None and default != self._maxspeed:
            self._set_maxspeed(default)

    def stop(self) -> None:
        """Decelerate to rest at the device's acceleration."""
        self.command("stop")

    def estop(self) -> None:
        """Stop at once."""
        self.command("estop")

    def position(self) -> float:
        return int(self.command("get pos").data) * self.config.microstep_m

    def is_busy(self) -> bool:
        """True while the axis moves; raises the typed error if a fault shows."""
        reply = self.command("")
        if reply.flag[0] == "F" or reply.flag in STALL | LIMIT:
            self.check()
        return reply.busy

    def wait_idle(
        self,
        timeout: float,
        poll: float = 0.05,
        *,
        sleep: Callable[[float], object] = time.sleep,
        now: Callable[[], float] = time.monotonic,
    ) -> frozenset[str]:
        """Poll until idle, then ``check()``: its flags (NI if the move was interrupted).

        ``sleep`` and ``now`` are injectable: a virtual clock's ``advance`` and ``now``.
        """
        end = now() + timeout
        while self.is_busy():
            if now() >= end:
                raise StageError(f"the stage was still moving after {timeout} s")
            sleep(poll)
        return self.check()

    def limits(self) -> tuple[float, float]:
        """Travel [m]: the device's soft limits within the configured travel."""
        m = self.config.microstep_m
        lo = int(self.command("get limit.min").data) * m
        hi = int(self.command("get limit.max").data) * m
        return max(lo, self.config.travel_min_m), min(hi, self.config.travel_max_m)

    def warnings(self) -> frozenset[str]:
        """All warning flags now (read, not cleared)."""
        return frozenset(self.command("warnings").data.split()[1:])

    def clear_warnings(self) -> frozenset[str]:
        """Read then clear the clearable flags; the flags that were present."""
        return frozenset(self.command("warnings clear").data.split()[1:])

    def check(self) -> frozenset[str]:
        """Raise the typed error of a fault; else the flags present (NI: interrupted).

        Clearable flags are cleared after being read, as vendor clients do after a
        failed or interrupted move. WR/WH (not homed) are returned, not raised: they
        matter only to absolute moves.
        """
        flags = self.warnings()
        faults = {f for f in flags if f[0] == "F"} | (flags & (STALL | LIMIT))
        if faults or INTERRUPTED in flags:
            self.clear_warnings()
        named = " ".join(sorted(faults))
        if flags & STALL:
            raise StageStalled(
                f"the stage stalled ({named}): the drag force exceeded the motor's, or the "
                "axis is blocked; check the wire and the packing, then home"
            )
        if flags & LIMIT:
            raise StageLimit(f"the stage hit a limit ({named}); move it back into its travel")
        if flags & DISABLED:
            raise StageDriverDisabled(
                f"the stage's motor driver is disabled ({named}); check the controller's "
                "power supply and temperature"
            )
        if faults:
            raise StageError(f"the stage reports a fault ({named}); see the Zaber manual")
        return flags

    def safe_state(self) -> SafeReport:
        """Stop the stage; tolerate a dead link. Confirmed when the stage acknowledged
        the stop, else why not."""
        try:
            self.stop()
        except InstrumentError as e:
            log.error("stage safe state not confirmed: %s", e)
            return SafeReport("stage", False, f"stage stop not confirmed: {e}")
        return SafeReport("stage", True, "stop acknowledged")

    def identity(self) -> StageIdentity:
        def device_get(name: str) -> str:
            return self.command(f"get {name}", axis=0).data  # device-scope settings

        return StageIdentity(
            device_id=int(device_get("deviceid")),
            serial=int(device_get("system.serial")),
            firmware=device_get("version"),
            axis_count=int(device_get("system.axiscount")),
            resolution=int(self.command("get resolution").data),
        )
