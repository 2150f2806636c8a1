"""`SimulatedRig`: one clock, one packing, the three instrument servers on loopback;
its fault injection, and `SimulatedRig.world()`, the instruments' own truth (`World`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from simulators.clock import VirtualClock
from simulators.daq import DaqGrpcServer
from simulators.packing import PackingModel
from simulators.simrig import models
from simulators.simrig.config import SimRigConfig
from simulators.simrig.models import DEFAULT_GENERATOR, GeneratorServer
from simulators.simrig.physics import DriveState, RigPhysics
from simulators.zaber import AxisParams, ZaberAxisSim, ZaberPtyServer, ZaberTcpServer

#: Where each sensor is wired on the default chassis (`simulators.daq.DEFAULT_MODULES`).
CHANNELS = {"force": "cDAQ1Mod1/ai0", "lid": "cDAQ1Mod2/ai0",
            "accelerometer": "cDAQ1Mod3/ai0"}


# ---- the world's truth, for tests ----------------------------------------------------
# What the simulated instruments themselves hold, read from the simulators' own state
# (the generator's instrument model, the stage's axis model, the DAQ server's tasks),
# never through a driver, so a test can tell what the rig does from what the software
# believes. `World.safe` is the safe state the engine promises: generator outputs off,
# the stage at rest (or braking to rest, nothing more planned), no DAQ task running.

@dataclass(frozen=True)
class OutputTruth:
    """One generator channel as the instrument drives it."""

    channel: int
    on: bool
    function: str  # as the instrument names it: "SQU", "SIN" (33522B), "SQUARE" (SDG) ...
    amplitude_vpp: float  # V peak-to-peak at the configured load
    frequency_hz: float


@dataclass(frozen=True)
class GeneratorTruth:
    link_up: bool  # the SCPI port answers (False after drop_generator_link())
    outputs: tuple[OutputTruth, ...]  # channels 1 and 2

    @property
    def any_on(self) -> bool:
        return any(o.on for o in self.outputs)


@dataclass(frozen=True)
class StageTruth:
    link_up: bool  # the stage's TCP and pty links answer
    moving: bool  # the axis is not at rest now
    stopping: bool  # moving, but only braking to rest: nothing more planned
    rest_in_s: float  # virtual seconds until at rest (0 at rest; inf: never planned)
    position_m: float
    velocity_m_s: float
    flags: frozenset[str]  # every warning flag present (FS, WL, FD, WR, ...)
    driver_enabled: bool

    @property
    def at_rest_or_braking(self) -> bool:
        return not self.moving or self.stopping


@dataclass(frozen=True)
class DaqTaskTruth:
    name: str
    running: bool
    physical_channels: tuple[str, ...]
    rate_hz: float


@dataclass(frozen=True)
class DaqTruth:
    link_up: bool  # the device server answers (False after drop_daq_link())
    tasks: tuple[DaqTaskTruth, ...]  # every task the server holds, running or not

    @property
    def running(self) -> tuple[str, ...]:
        """Names of the tasks acquiring now."""
        return tuple(t.name for t in self.tasks if t.running)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(t.name for t in self.tasks)


@dataclass(frozen=True)
class World:
    """The simulated rig's instruments at virtual time ``t_s``."""

    t_s: float
    generator: GeneratorTruth
    stage: StageTruth
    daq: DaqTruth

    def unsafe(self) -> list[str]:
        """What keeps the rig from its safe state, in words (empty: safe)."""
        out = [f"generator output {o.channel} is on ({o.amplitude_vpp:g} Vpp, "
               f"{o.frequency_hz:g} Hz)" for o in self.generator.outputs if o.on]
        s = self.stage
        if not s.at_rest_or_braking:
            out.append(f"the stage moves at {s.velocity_m_s:.3g} m/s at {s.position_m:.6g} m")
        out += [f"DAQ task {name} is running" for name in self.daq.running]
        return out

    @property
    def safe(self) -> bool:
        return not self.unsafe()


def read_world(now: float, fgen: GeneratorServer, axis: ZaberAxisSim,
               stage_links: list[bool], daq: DaqGrpcServer) -> World:
    """Assemble the truth from the simulators' own objects."""
    snap = fgen.snapshot()
    outputs = tuple(OutputTruth(n, bool(c.output_on), c.function, float(c.amplitude_vpp),
                                float(c.frequency)) for n, c in enumerate(snap.channels, 1))
    plan = axis.segments_after_now()
    rest = [s for s in plan if s[2] == 0.0 and s[3] == 0.0]
    rest_at = rest[0][0] if rest else math.inf
    moving = bool(plan) and (rest_at > now or not rest)
    # Braking: every moving segment ahead slows down (acceleration against velocity).
    braking = moving and all(s[3] * s[2] < 0 for s in plan if not (s[2] == 0 and s[3] == 0))
    stage = StageTruth(
        link_up=all(stage_links), moving=moving, stopping=braking,
        rest_in_s=max(0.0, rest_at - now), position_m=axis.position_m(),
        velocity_m_s=axis.velocity_m(), flags=axis.flags,
        driver_enabled=axis.driver_enabled)
    tasks = tuple(DaqTaskTruth(t.name, t.running, t.physical_channels, t.rate)
                  for t in daq.task_states())
    return World(now, GeneratorTruth(fgen.link_up, outputs), stage,
                 DaqTruth(daq.link_up, tasks))


class SimulatedRig:
    """The whole rig in one process: generator (SCPI), stage (TCP and pty), DAQ (gRPC).

    Virtual time (default) moves only when the DAQ delivers samples; ``realtime``
    follows the wall clock. ``seed`` fixes all noise and run-to-run scatter.
    ``generator`` is the generator model served (`simulators.simrig.models`: the
    33522B, ``keysight-33500b``, or a Siglent SDG, ``siglent-sdg``), as a rig config's
    ``generator: {model: ...}`` names it; SimConfigError for one without a simulator.
    """

    def __init__(self, config: SimRigConfig | None = None, *, realtime: bool = False,
                 seed: int = 0, generator: str = DEFAULT_GENERATOR) -> None:
        self.config = config if config is not None else SimRigConfig()
        c = self.config
        self.generator_model = generator
        self.fgen: GeneratorServer = models.generator(generator).server()
        self.clock = VirtualClock(realtime=realtime)
        self.model = PackingModel(c.packing, seed=seed)
        start = round(c.start_position_m / c.microstep_m)
        limit = round(0.1 / c.microstep_m)
        self.axis = ZaberAxisSim(self.clock, AxisParams(
            microstep_m=c.microstep_m, limit_max=limit, start_position=start))
        # The Zaber servers take their socket and pty when built: built in start().
        self.stage_tcp: ZaberTcpServer | None = None
        self.stage_pty: ZaberPtyServer | None = None
        self.physics = RigPhysics(c, self.model, self._drive_state, self.axis.segments_m,
                                  self.clock.now, CHANNELS)
        self.daq = DaqGrpcServer(self.clock, self.physics)
        self._running: list[Any] = []

    def _drive_state(self) -> DriveState:
        s = self.fgen.channel_state(self.config.drive.channel)
        return DriveState(bool(s.output_on), float(s.amplitude_vpp), float(s.frequency))

    # ---- life cycle ----------------------------------------------------------------
    def start(self) -> SimulatedRig:
        if self._running:
            return self
        try:
            self.fgen.start()
            self._running.append(self.fgen)
            for make in (ZaberTcpServer, ZaberPtyServer):
                server = make(self.axis)
                self._running.append(server)
                server.start()
                if isinstance(server, ZaberTcpServer):
                    self.stage_tcp = server
                else:
                    self.stage_pty = server
            self.daq.start()
            self._running.append(self.daq)
            # The physics stamps a generator change at its previous poll: poll once now,
            # so a drive switched on before the first DAQ read starts at time 0.
            self.physics.poll_drive()
        except BaseException:
            self.stop()
            raise
        return self

    def stop(self) -> None:
        """Stop every server that was started (the last started first)."""
        while self._running:
            self._running.pop().stop()

    def __enter__(self) -> SimulatedRig:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def endpoints(self) -> dict[str, Any]:
        """Where a client finds each instrument (JSON-able)."""
        if not self._running or self.stage_tcp is None or self.stage_pty is None:
            raise RuntimeError("the simulated rig is not running: start() it first")
        return {
            "fgen": self.fgen.resource,
            "stage": self.stage_tcp.url,
            "stage_pty": self.stage_pty.device_path,
            "daq": self.daq.address,
            "daq_channels": dict(CHANNELS),
        }

    def world(self) -> World:
        """What the simulated instruments themselves hold now (`World`): generator
        outputs, stage motion and flags, the DAQ server's tasks. Read from the
        simulators, never from a driver; ``.safe`` / ``.unsafe()`` judge the safe state."""
        links = [s.link_up for s in (self.stage_tcp, self.stage_pty) if s is not None]
        return read_world(self.clock.now(), self.fgen, self.axis, links, self.daq)

    # ---- fault injection -----------------------------------------------------------
    def overload_force(self, extra_n: float) -> None:
        """Push ``extra_n`` newtons more on the probe (beyond range: the output saturates)."""
        self.physics.extra_force_n = float(extra_n)

    def clear_overload(self) -> None:
        self.physics.extra_force_n = 0.0

    def drop_generator_link(self) -> None:
        self.fgen.drop_link()

    def restore_generator_link(self) -> None:
        self.fgen.restore_link()

    def drop_stage_link(self) -> None:
        for server in (self.stage_tcp, self.stage_pty):
            if server is not None:
                server.drop_link()

    def restore_stage_link(self) -> None:
        for server in (self.stage_tcp, self.stage_pty):
            if server is not None:
                server.restore_link()

    def drop_daq_link(self, *, silent: bool = False) -> None:
        """The NI device server becomes unreachable and keeps its tasks (running ones run
        on). Default: its port closes (clients fail at once); ``silent``: nothing answers
        (a pulled cable: clients wait until their own deadline)."""
        self.daq.drop_link(silent=silent)

    def restore_daq_link(self) -> None:
        """The device server answers again on the same address, with the same tasks."""
        self.daq.restore_link()

    def restart_daq_server(self) -> None:
        """The device server process restarted: the same address, no tasks (also from a
        dropped link: it comes back empty)."""
        self.daq.restart()

    def delay_generator_replies(self, seconds: float) -> None:
        """Hold every later SCPI reply this long, on the wall clock (0: no delay)."""
        self.fgen.delay_replies(seconds)

    def garble_generator_reply(self) -> None:
        """The generator's next reply is corrupted (non-ASCII)."""
        self.fgen.garble_next_reply()

    def delay_stage_replies(self, seconds: float) -> None:
        """Hold every later stage reply this long, on the wall clock (0: no delay)."""
        for server in (self.stage_tcp, self.stage_pty):
            if server is not None:
                server.delay_replies(seconds)

    def garble_stage_replies(self, count: int = 1) -> None:
        """The stage's next ``count`` reply lines carry a wrong checksum (on the link the
        driver uses: TCP and pty count separately)."""
        for server in (self.stage_tcp, self.stage_pty):
            if server is not None:
                server.garble_next_reply(count)

    def disable_stage_driver(self) -> None:
        """The motor driver cuts out (FD): moving is refused with DRIVERDISABLED."""
        self.axis.disable_driver()

    def enable_stage_driver(self) -> None:
        self.axis.enable_driver()

    def sag_amplifier(self, factor: float) -> None:
        """The piezo amplifier delivers ``factor`` of its voltage from now on (1: healthy):
        the packing is shaken less, and the accelerometer shows it."""
        if not (math.isfinite(factor) and factor >= 0):
            raise ValueError(f"amplifier factor {factor!r} must be >= 0")
        self.physics.amplifier_factor = float(factor)
        self.physics.poll_drive()

    def knock_lid(self, dz_m: float, *, at: float | None = None) -> None:
        """The lid jumps by ``dz_m`` [m] from now, or from virtual time ``at`` on
        (someone touched the cell)."""
        self.physics.lid_knocks.append((self.clock.now() if at is None else float(at),
                                        float(dz_m)))

    # ---- what an operator does between runs ----------------------------------------
    def mount_intruder(self, bead_diameter_m: float | None) -> None:
        """Mount the wire alone (None) or a bead of this diameter [m] on it; pulls that
        start from now on drag it."""
        if bead_diameter_m is not None and not (math.isfinite(bead_diameter_m)
                                                and bead_diameter_m > 0):
            raise ValueError(f"bead diameter {bead_diameter_m!r} m must be positive")
        self.physics.mount(self.clock.now(), bead_diameter_m, self.physics.intruder[1])

    def set_depth(self, depth_m: float) -> None:
        """Set the intruder's depth below the free surface [m] for pulls from now on."""
        if not (math.isfinite(depth_m) and depth_m > 0):
            raise ValueError(f"intruder depth {depth_m!r} m must be positive")
        self.physics.mount(self.clock.now(), self.physics.intruder[0], depth_m)

    def stall_stage(self, flag: str = "FS") -> None:
        self.axis.stall(flag)

    def hit_stage_limit(self, flag: str = "WL") -> None:
        self.axis.hit_limit(flag)

    def daq_overflow_next_read(self) -> None:
        self.daq.overflow_next_read()

    def daq_timeout_next_read(self, partial: int = 0) -> None:
        self.daq.timeout_next_read(partial)
