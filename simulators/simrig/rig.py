"""`SimulatedRig`: one clock, one packing, the three instrument servers on loopback."""

from __future__ import annotations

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

    def stall_stage(self, flag: str = "FS") -> None:
        self.axis.stall(flag)

    def hit_stage_limit(self, flag: str = "WL") -> None:
        self.axis.hit_limit(flag)

    def daq_overflow_next_read(self) -> None:
        self.daq.overflow_next_read()

    def daq_timeout_next_read(self, partial: int = 0) -> None:
        self.daq.timeout_next_read(partial)
