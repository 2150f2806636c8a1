"""`DaqGrpcServer`: the simulated NI gRPC Device Server on a loopback port."""

from __future__ import annotations

from collections.abc import Mapping
from concurrent import futures

import grpc
from nidaqmx._stubs import nidaqmx_pb2_grpc as pb_grpc

from simulators.clock import VirtualClock
from simulators.daq.devices import Chassis
from simulators.daq.servicer import DaqServicer, fast_read_handler
from simulators.daq.source import DefaultSource, SampleSource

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
        self.address = ""

    def start(self) -> DaqGrpcServer:
        server = grpc.server(futures.ThreadPoolExecutor(max_workers=8), options=UNLIMITED)
        server.add_generic_rpc_handlers((fast_read_handler(self.servicer),))  # first wins
        pb_grpc.add_NiDAQmxServicer_to_server(self.servicer, server)
        port = server.add_insecure_port(f"{self._host}:{self._port}")
        if port == 0:
            raise OSError(f"cannot listen on {self._host}:{self._port}")
        server.start()
        self._server, self._port = server, port
        self.address = f"{self._host}:{port}"
        return self

    def stop(self, grace: float | None = None) -> None:
        if self._server is not None:
            self._server.stop(grace).wait()
            self._server = None

    def drop(self) -> None:
        """Fault injection: the device server goes away (clients see UNAVAILABLE)."""
        self.stop()

    def overflow_next_read(self) -> None:
        """Fault injection: the next read of any task fails with -200279."""
        with self.servicer.faults.lock:
            self.servicer.faults.overflow = True

    def timeout_next_read(self, partial: int = 0) -> None:
        """Fault injection: the next read times out (-200284) after `partial` samples."""
        with self.servicer.faults.lock:
            self.servicer.faults.timeout_partial = int(partial)

    @property
    def calls(self) -> list[str]:
        """RPC names in arrival order (the last 100,000)."""
        return list(self.servicer.calls)

    def __enter__(self) -> DaqGrpcServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
