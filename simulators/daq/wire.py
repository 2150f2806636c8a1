"""ReadAnalogF64Response encoded by hand, so a large read costs one copy, not a per-double
protobuf serialisation (which was the server's largest cost, about 70 ns a sample).

The message is field 2 `read_array` (packed doubles) then field 3 `samps_per_chan_read`
(varint); `status` is 0 and proto3 omits it. Doubles are little-endian on the wire.
"""

from __future__ import annotations

import numpy as np

_READ_ARRAY_TAG = bytes([(2 << 3) | 2])  # field 2, length-delimited
_SAMPS_TAG = bytes([(3 << 3) | 0])  # field 3, varint


def varint(value: int) -> bytes:
    out = bytearray()
    while True:
        low = value & 0x7F
        value >>= 7
        if value:
            out.append(low | 0x80)
        else:
            out.append(low)
            return bytes(out)


class ReadReply:
    """A reply's bytes with the doubles exposed as a writable float64 array."""

    def __init__(self, count: int) -> None:
        head = _READ_ARRAY_TAG + varint(8 * count) if count else b""
        self._head = len(head)
        self._buf = bytearray(self._head + 8 * count)
        self._buf[:self._head] = head
        self.values = np.frombuffer(self._buf, dtype="<f8", count=count, offset=self._head)

    def encode(self, samps_per_chan_read: int) -> bytes:
        tail = _SAMPS_TAG + varint(samps_per_chan_read) if samps_per_chan_read else b""
        return bytes(self._buf) + tail
