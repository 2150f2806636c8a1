"""The SCPI simulator core shared by the simulated SCPI instruments (the Keysight 33522B
in `simulators.fgen33500`, the Siglent SDG in `simulators.sdg`).

- `syntax`: message syntax (headers, numbers, character data, strings) as pure functions;
- `device.ScpiDevice`: a command table behind one lock, the error queue (20 entries, the
  last replaced by -350 on overflow), ``;``-separated messages with IEEE 488.2's relative
  header paths, and the common ``*`` commands;
- `server.ScpiServer`: the instrument's raw socket on loopback (LF framing, one thread
  per connection), the byte-exact traffic log and the faults tests inject (a dropped
  link, slow replies, a garbled reply).

An instrument is a `ScpiDevice` subclass (its settings, its command table, how it
formats replies) served by a `ScpiServer`.
"""

from simulators.scpi.device import Command, ScpiDevice
from simulators.scpi.server import ScpiServer
from simulators.scpi.syntax import ScpiError

__all__ = ["Command", "ScpiDevice", "ScpiError", "ScpiServer"]
