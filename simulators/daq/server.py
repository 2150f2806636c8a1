"""`DaqGrpcServer`: the simulated NI gRPC Device Server on a loopback port.

Link faults for tests: `drop_link()` (the port closes) or `drop_link(silent=True)` (no
answers), then `restore_link()`: the same address, the same tasks. `restart()`: the
server process restarted, the same address and no tasks.
"""

from __future__ import annotations

from collections.abc import Mapping
from concurrent import futures

import grpc
from nidaqmx._stubs import nidaqmx_pb2_grpc as pb_grpc

from simulators.clock import VirtualClock
from simulators.daq.devices import Chassis
from simulators.daq.servicer import DaqServicer, fast_read_handler
from simulators.daq.source import DefaultSource, SampleSource
from simulators.daq.task import TaskState

# Large blocks (millions of samples) must pass in one message.
UNLIMITED = [("grpc.max_send_message_length", -1), ("grpc.max_receive_message_length", -1)]


class DaqGrpcServer:
    """A chassis of simulated C-series modules behind the NiDAQmx gRPC service.

    `devices` maps device names to module types (default: `devices.DEFAULT_MODULES`).
    """

    def __init__(self, clock: VirtualClock, source: SampleSource | None = None,
                 devices: Mapping[str, str] | None = None, host: str = "127.0.0.1",
                 port: int = 0) -> None:
        self.clock = clock
        self.servicer = DaqServicer(clock, source or DefaultSource(), Chassis(devices))
        self._host, self._port = host, port
        self._server: grpc.Server | None = None
        self._serving = False  # started and not stopped (a dropped link still counts)
        self.address = ""

    def start(self) -> DaqGrpcServer:
        self._listen()
        self._serving = True
        return self

    def stop(self, grace: float | None = None) -> None:
        self._serving = False
        self.servicer.gate.release_all()  # calls held by a silent link end now
        self._close(grace)

    def _listen(self) -> None:
        """Serve on the port (the same one again after the first start)."""
        server = grpc.server(futures.ThreadPoolExecutor(max_workers=8), options=UNLIMITED)
        server.add_generic_rpc_handlers((fast_read_handler(self.servicer),))  # first wins
        pb_grpc.add_NiDAQmxServicer_to_server(self.servicer, server)
        port = server.add_insecure_port(f"{self._host}:{self._port}")
        if port == 0:
            raise OSError(f"the simulated DAQ cannot listen on {self._host}:{self._port}"
                          + (" again: another program took the port while its link was down"
                             if self._port else ""))
        self.servicer.gate.open()
        server.start()
        self._server, self._port = server, port
        self.address = f"{self._host}:{port}"

    def _close(self, grace: float | None = None) -> None:
        server, self._server = self._server, None
        if server is not None:
            server.stop(grace).wait()

    # ---- the link, for fault injection -----------------------------------------------
    @property
    def link_up(self) -> bool:
        """The server answers: serving, its port open and the link not silent."""
        return self._server is not None and self.servicer.gate.is_open

    def drop_link(self, *, silent: bool = False) -> None:
        """The device server becomes unreachable, keeping every task it holds (running
        ones keep running, as behind a dropped network).

        Default: the port closes, so clients fail at once (UNAVAILABLE) and their channels
        back off. ``silent``: connections stay up but nothing answers (a pulled cable, a
        hung host): a client waits until its own deadline.
        """
        if silent:
            self.servicer.gate.close()
        else:
            self._close()

    def restore_link(self) -> None:
        """The server answers again on the same address, with the state it kept."""
        if not self._serving:
            raise RuntimeError("the simulated DAQ was stopped (or never started): start() it")
        if self._server is None:
            self._listen()
        self.servicer.gate.open()

    def restart(self) -> None:
        """The server process restarted: the same address, no tasks (and no faults armed).
        Works from a dropped link too: the server comes back empty."""
        if not self._serving:
            raise RuntimeError("the simulated DAQ was stopped (or never started): start() it")
        self.servicer.gate.release_all()
        self._close()
        self.servicer.reset()
        self._listen()

    def drop(self) -> None:
        """Fault injection: the device server goes away (clients see UNAVAILABLE); same as
        ``drop_link()``, so ``restore_link()`` brings it back."""
        self.drop_link()

    def overflow_next_read(self) -> None:
        """Fault injection: the next read of any task fails with -200279."""
        with self.servicer.faults.lock:
            self.servicer.faults.overflow = True

    def timeout_next_read(self, partial: int = 0) -> None:
        """Fault injection: the next read times out (-200284) after `partial` samples."""
        with self.servicer.faults.lock:
            self.servicer.faults.timeout_partial = int(partial)

    def task_states(self) -> list[TaskState]:
        """The tasks the server holds, with their names and whether each runs."""
        return self.servicer.task_states()

    @property
    def calls(self) -> list[str]:
        """RPC names in arrival order (the last 100,000)."""
        return list(self.servicer.calls)

    def __enter__(self) -> DaqGrpcServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
