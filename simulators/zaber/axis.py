"""One simulated Zaber axis (an integrated single-axis device such as an X-LSM stage).

The device answers ASCII command lines with reply lines. Motion is planned in closed
form from ``clock.now()`` (see :mod:`.motion`); nothing here reads the wall clock.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

from simulators.clock import VirtualClock

from . import motion
from .protocol import (
    BadFrame,
    BadMessageId,
    Command,
    format_alert,
    format_info,
    format_reply,
    parse_command,
)

SPEED_FACTOR = 1.6384  # speed data per microstep/s
ACCEL_FACTOR = 10000 / 1.6384  # microstep/s^2 per accel data unit

# Highest priority first; the reply's flag field shows the first one present.
PRIORITY = (
    "FF FH FD FO FS FE FQ FV FM FT WL WS WH WR WM WT WV NC NI NR NT".split()
)
CLEARABLE = frozenset("FS FE FQ WL WS WM NI NR NT NC".split())
DEVICE_SETTINGS = ("system.serial", "deviceid", "version", "system.axiscount", "comm.alert")


@dataclass
class AxisParams:
    """Static description of the simulated device."""

    microstep_m: float = 0.047625e-6
    limit_min: int = 0
    limit_max: int = 2_099_738  # 100 mm of travel
    maxspeed: int = 230_000  # speed data, about 6.7 mm/s
    accel: int = 205  # accel data, about 0.06 m/s^2
    resolution: int = 64
    serial: int = 12345
    device_id: int = 50081
    version: str = "7.38"
    device: int = 1
    start_position: int = 0


class Reject(Exception):
    """Reply RJ with this reason."""


class ZaberAxisSim:
    """Device model: parse, act, reply. Thread-safe; every method takes the lock."""

    def __init__(self, clock: VirtualClock, params: AxisParams | None = None) -> None:
        self.clock = clock
        self.p = params or AxisParams()
        self.maxspeed = self.p.maxspeed
        self.accel = self.p.accel
        self.limit_min = self.p.limit_min
        self.limit_max = self.p.limit_max
        self.comm_alert = 0
        self._flags: set[str] = {"WR"}  # no reference position until homed
        self.driver_enabled = True
        t0 = clock.now()
        self.segments: list[motion.Segment] = [
            (t0, float(self.p.start_position), 0.0, 0.0, motion.INF)
        ]
        self._events: list[tuple[float, str]] = []  # (time, flag or "homed")
        self._move_end = t0
        self._alert_due: float | None = None
        self._obstacle: tuple[float, float, str] | None = None  # position, side, flag
        self._reject_next: str | None = None
        self.log: list[str] = []  # every command line received, for tests
        self._lock = threading.RLock()

    @property
    def flags(self) -> frozenset[str]:
        """Warning flags present now."""
        with self._lock:
            self._sync()
            return frozenset(self._flags)

    # ---- kinematics -------------------------------------------------------------
    def position_at(self, t: float | None = None) -> float:
        """Position [microsteps] at time t (default now)."""
        with self._lock:
            return motion.state_at(self.segments, self.clock.now() if t is None else t)[0]

    def velocity_at(self, t: float | None = None) -> float:
        """Velocity [microsteps/s] at time t (default now)."""
        with self._lock:
            return motion.state_at(self.segments, self.clock.now() if t is None else t)[1]

    def position_m(self, t: float | None = None) -> float:
        return self.position_at(t) * self.p.microstep_m

    def velocity_m(self, t: float | None = None) -> float:
        return self.velocity_at(t) * self.p.microstep_m

    def segments_m(self) -> list[motion.Segment]:
        """The motion history and plan in metres and seconds, for coupling to physics."""
        m = self.p.microstep_m
        with self._lock:
            return [(t0, x * m, v * m, a * m, t1) for t0, x, v, a, t1 in self.segments]

    def is_busy(self, t: float | None = None) -> bool:
        with self._lock:
            return (self.clock.now() if t is None else t) < self._move_end

    @property
    def vmax_ustep(self) -> float:
        return self.maxspeed / SPEED_FACTOR

    @property
    def accel_ustep(self) -> float:
        return self.accel * ACCEL_FACTOR

    # ---- fault injection --------------------------------------------------------
    def stall(self, flag: str = "FS") -> None:
        """The motor stalls now: motion stops at once and ``flag`` (FS or WS) is raised."""
        self._halt(flag)

    def hit_limit(self, flag: str = "WL") -> None:
        """A limit switch triggers now (WL) or a limit error occurs (FE)."""
        self._halt(flag)

    def disable_driver(self) -> None:
        """The motor driver cuts out (FD): motion stops, moves are refused until enabled."""
        with self._lock:
            self.driver_enabled = False
        self._halt("FD")

    def enable_driver(self) -> None:
        with self._lock:
            self.driver_enabled = True
            self._flags.discard("FD")

    def set_obstacle(self, position: float, flag: str = "FE") -> None:
        """Block the axis at ``position`` [microsteps] from its current side."""
        with self._lock:
            side = 1.0 if position >= self.position_at() else -1.0
            self._obstacle = (float(position), side, flag)
            homing = any(what == "homed" for _, what in self._events)
            self._install(self.segments_after_now(), on_end="homed" if homing else None)

    def clear_obstacle(self) -> None:
        with self._lock:
            self._obstacle = None

    def reject_next(self, reason: str) -> None:
        """The next command gets ``RJ <reason>`` (e.g. AGAIN)."""
        with self._lock:
            self._reject_next = reason

    # ---- protocol ---------------------------------------------------------------
    def handle_line(self, line: str) -> list[str]:
        """Reply lines (CR LF terminated) to one command line; [] when none is due."""
        with self._lock:
            self.log.append(line)
            try:
                cmd = parse_command(line)
            except BadMessageId as e:
                if e.device not in (0, self.p.device):
                    return []
                return [self._reply(e.axis, None, e.checksummed,
                                    ok=False, data="BADMESSAGEID")]
            except BadFrame:
                return []  # corrupted or foreign frame: ignored, the client resends
            if cmd.device not in (0, self.p.device):
                return []
            return self._dispatch(cmd)

    def poll_alerts(self) -> list[str]:
        """Alert lines due now (a move that finished, with comm.alert 1)."""
        with self._lock:
            self._sync()
            due = self._alert_due
            if due is None or self.clock.now() < due:
                return []
            self._alert_due = None
            if not self.comm_alert:
                return []
            return [format_alert(self.p.device, 1, False, self._top_flag())]

    def _reply(self, axis: int, msg_id: int | None, cs: bool, *, ok: bool = True,
               data: str = "0") -> str:
        return format_reply(self.p.device, axis, msg_id, ok, self.is_busy(), self._top_flag(),
                            data, checksummed=cs)

    def _dispatch(self, cmd: Command) -> list[str]:
        self._sync()
        extra: list[str] = []
        try:
            if cmd.axis > 1:
                raise Reject("BADAXIS")
            if self._reject_next:
                reason, self._reject_next = self._reject_next, None
                raise Reject(reason)
            data, extra = self._execute(cmd)
        except Reject as r:
            return [self._reply(cmd.axis, cmd.id, cmd.checksummed, ok=False,
                                data=str(r))]
        head = self._reply(cmd.axis, cmd.id, cmd.checksummed, data=data)
        info = [format_info(self.p.device, cmd.axis, cmd.id, t, checksummed=cmd.checksummed)
                for t in extra]
        return [head, *info]

    def _execute(self, cmd: Command) -> tuple[str, list[str]]:
        w = cmd.words
        if not w:
            return "0", []
        verb = w[0]
        if verb == "get" and len(w) == 2:
            return self._get(w[1], cmd.axis), []
        if verb == "set" and len(w) == 3:
            self._set(w[1], w[2], cmd.axis)
            return "0", []
        if verb == "warnings" and len(w) <= 2:
            if len(w) == 2 and w[1] != "clear":
                raise Reject("BADCOMMAND")
            present = [f for f in PRIORITY if f in self._flags]
            if len(w) == 2:
                self._flags -= CLEARABLE
            return " ".join([f"{len(present):02d}", *present]), []
        if verb == "help" and len(w) == 1:
            return "0", ["commands: home move stop estop get set warnings help"]
        if verb in ("home", "move", "stop", "estop"):
            self._motion(w)
            return "0", []
        raise Reject("BADCOMMAND")

    def _get(self, name: str, axis: int) -> str:
        if name in DEVICE_SETTINGS and axis != 0:
            raise Reject("DEVICEONLY")
        values: dict[str, object] = {
            "pos": round(self.position_at()),
            "maxspeed": self.maxspeed,
            "accel": self.accel,
            "limit.min": self.limit_min,
            "limit.max": self.limit_max,
            "resolution": self.p.resolution,
            "system.serial": self.p.serial,
            "deviceid": self.p.device_id,
            "version": self.p.version,
            "system.axiscount": 1,
            "comm.alert": self.comm_alert,
        }
        if name not in values:
            raise Reject("BADCOMMAND")
        return str(values[name])

    def _set(self, name: str, raw: str, axis: int) -> None:
        if name == "comm.alert" and axis != 0:
            raise Reject("DEVICEONLY")
        bounds = {"maxspeed": (1, 12_000_000), "accel": (1, 32_767), "comm.alert": (0, 1),
                  "pos": (-(2**31), 2**31 - 1)}
        if name not in bounds:
            raise Reject("BADCOMMAND")
        value = _int(raw)
        lo, hi = bounds[name]
        if not lo <= value <= hi:
            raise Reject("BADDATA")
        if name == "pos":
            if self.is_busy():
                raise Reject("STATUSBUSY")
            now = self.clock.now()
            self._install([(now, float(value), 0.0, 0.0, motion.INF)])
        elif name == "maxspeed":
            self.maxspeed = value
        elif name == "accel":
            self.accel = value
        else:
            self.comm_alert = value

    # ---- motion -----------------------------------------------------------------
    def _motion(self, w: tuple[str, ...]) -> None:
        now = self.clock.now()
        x, v = motion.state_at(self.segments, now)
        verb = w[0]
        if verb == "estop":
            self._interrupt()
            self._install([(now, x, 0.0, 0.0, motion.INF)])
            return
        if verb == "stop":
            self._interrupt()
            self._install(motion.stop_plan(now, x, v, self.accel_ustep))
            return
        if not self.driver_enabled:
            raise Reject("DRIVERDISABLED")
        if verb == "home":
            if len(w) != 1:
                raise Reject("BADCOMMAND")
            self._interrupt()
            plan = motion.plan_to(now, x, v, 0.0, self.vmax_ustep, self.accel_ustep)
            self._install(plan, on_end="homed")
            return
        if len(w) < 2 or w[1] not in ("abs", "rel", "vel", "min", "max"):
            raise Reject("BADCOMMAND")
        kind = w[1]
        vmax = self.vmax_ustep
        if kind in ("min", "max"):
            target = float(self.limit_min if kind == "min" else self.limit_max)
        else:
            if len(w) != 3:
                raise Reject("BADDATA")
            value = _int(w[2])
            if kind == "vel":
                if abs(value) > self.maxspeed:
                    raise Reject("BADDATA")
                if value == 0:
                    self._interrupt()
                    self._install(motion.stop_plan(now, x, v, self.accel_ustep))
                    return
                vmax = abs(value) / SPEED_FACTOR
                target = float(self.limit_max if value > 0 else self.limit_min)
            else:
                target = float(value) if kind == "abs" else round(x) + value
                if not self.limit_min <= target <= self.limit_max:
                    raise Reject("BADDATA")
        self._interrupt()
        self._install(motion.plan_to(now, x, v, target, vmax, self.accel_ustep))

    def _interrupt(self) -> None:
        if self.is_busy():
            self._flags.add("NI")

    def _halt(self, flag: str) -> None:
        with self._lock:
            self._sync()
            now = self.clock.now()
            x, _ = motion.state_at(self.segments, now)
            self._install([(now, x, 0.0, 0.0, motion.INF)])
            self._flags.add(flag)

    def segments_after_now(self) -> list[motion.Segment]:
        """The part of the plan from now on (the current segment re-based at now)."""
        now = self.clock.now()
        out: list[motion.Segment] = []
        for seg in self.segments:
            if seg[4] <= now:
                continue
            if seg[0] <= now:
                x, v = motion.state_in(seg, now)
                out.append((now, x, v, seg[3], seg[4]))
            else:
                out.append(seg)
        return out

    def _install(self, plan: list[motion.Segment], on_end: str | None = None) -> None:
        """Replace the future with ``plan`` (which starts now), applying the obstacle."""
        now = self.clock.now()
        kept = [s for s in self.segments if s[0] < now]
        if kept:
            t0, x0, v0, a, t1 = kept[-1]
            kept[-1] = (t0, x0, v0, a, min(t1, now))
        was_busy = now < self._move_end
        self._events = [e for e in self._events if e[0] <= now]
        plan, hit = self._clip_to_obstacle(plan)
        end = plan[-1][0]  # the plan ends with a rest segment starting when motion ends
        self.segments = kept + plan
        self._move_end = end
        if hit is not None:
            self._events.append(hit)
        elif on_end is not None:
            self._events.append((end, on_end))
        if end > now or was_busy:
            self._alert_due = end
        self._sync()

    def _clip_to_obstacle(
        self, plan: list[motion.Segment]
    ) -> tuple[list[motion.Segment], tuple[float, str] | None]:
        if self._obstacle is None:
            return plan, None
        p, side, flag = self._obstacle
        for i, seg in enumerate(plan):
            if seg[4] == motion.INF and seg[2] == 0 and seg[3] == 0:
                break
            tc = motion.first_crossing(seg, p, side)
            if tc is not None:
                head = plan[:i]
                if tc > seg[0]:
                    head.append((seg[0], seg[1], seg[2], seg[3], tc))
                return [*head, (tc, p, 0.0, 0.0, motion.INF)], (tc, flag)
        return plan, None

    def _sync(self) -> None:
        """Apply the events whose time has come (flags raised, homing finished)."""
        now = self.clock.now()
        due = [e for e in self._events if e[0] <= now]
        self._events = [e for e in self._events if e[0] > now]
        for _, what in due:
            if what == "homed":
                self._flags -= {"WR", "WH"}
            else:
                self._flags.add(what)

    def _top_flag(self) -> str:
        self._sync()
        return next((f for f in PRIORITY if f in self._flags), "--")


def _int(raw: str) -> int:
    try:
        value = float(raw)
    except ValueError:
        raise Reject("BADDATA") from None
    if not math.isfinite(value) or value != int(value):
        raise Reject("BADDATA")
    return int(value)
