"""The SDG's raw SCPI socket (port 5025 on the instrument) served on loopback: the shared
SCPI server (`simulators.scpi.ScpiServer`: framing, faults, traffic log) around the
SDG's instrument model."""

from __future__ import annotations

from simulators.scpi.server import ScpiServer
from simulators.sdg.instrument import ChannelState, SdgModel, SdgSnapshot


class SdgServer(ScpiServer):
    """A simulated Siglent SDG on ``host:port`` (port 0 picks a free one; see ``.port``)."""

    instrument: SdgModel

    def __init__(self, host: str = "127.0.0.1", port: int = 0, *,
                 serial: str = "SDG2XSIM000001") -> None:
        super().__init__(SdgModel(serial=serial), host, port, name="sdg")

    # ---- the instrument as the rest of the simulated rig reads it --------------------
    def channel_state(self, n: int) -> ChannelState:
        return self.instrument.channel_state(n)

    def snapshot(self) -> SdgSnapshot:
        return self.instrument.snapshot()
