"""The 33522B's raw SCPI socket (port 5025 on the instrument) served on loopback: the
shared SCPI server (`simulators.scpi.ScpiServer`: framing, faults, traffic log) around
the 33522B's instrument model."""

from __future__ import annotations

from simulators.fgen33500.instrument import ChannelState, GeneratorSnapshot, InstrumentModel
from simulators.scpi.server import ScpiServer


class Generator33500Server(ScpiServer):
    """A simulated 33522B on ``host:port`` (port 0 picks a free one; see ``.port``)."""

    instrument: InstrumentModel

    def __init__(self, host: str = "127.0.0.1", port: int = 0, *, serial: str = "MY00000001",
                 vendor: str = "Agilent Technologies") -> None:
        super().__init__(InstrumentModel(serial=serial, vendor=vendor), host, port,
                         name="fgen33500")

    # ---- the instrument as the rest of the simulated rig reads it --------------------
    def channel_state(self, n: int) -> ChannelState:
        return self.instrument.channel_state(n)

    def snapshot(self) -> GeneratorSnapshot:
        return self.instrument.snapshot()
