"""`SimulatedRig`: one clock, one packing, the three instrument servers on loopback."""

from __future__ import annotations

import math
from typing import Any

from simulators.clock import VirtualClock
from simulators.daq import DaqGrpcServer
from simulators.fgen33500 import Generator33500Server
from simulators.packing import PackingModel
from simulators.simrig.config import SimRigConfig
from simulators.simrig.physics import DriveState, RigPhysics
from simulators.zaber import AxisParams, ZaberAxisSim, ZaberPtyServer, ZaberTcpServer

#: Where each sensor is wired on the default chassis (`simulators.daq.DEFAULT_MODULES`).
CHANNELS = {"force": "cDAQ1Mod1/ai0", "lid": "cDAQ1Mod2/ai0",
            "accelerometer": "cDAQ1Mod3/ai0"}


class SimulatedRig:
    """The whole rig in one process: generator (SCPI), stage (TCP and pty), DAQ (gRPC).

    Virtual time (default) moves only when the DAQ delivers samples; ``realtime``
    follows the wall clock. ``seed`` fixes all noise and run-to-run scatter.
    """

    def __init__(self, config: SimRigConfig | None = None, *, realtime: bool = False,
                 seed: int = 0) -> None:
        self.config = config if config is not None else SimRigConfig()
        c = self.config
        self.clock = VirtualClock(realtime=realtime)
        self.model = PackingModel(c.packing, seed=seed)
        self.fgen = Generator33500Server()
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
