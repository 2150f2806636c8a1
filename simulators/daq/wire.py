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

    def __init__(self, count: int, samps_per_chan_read: int) -> None:
        head = _READ_ARRAY_TAG + varint(8 * count) if count else b""
        tail = _SAMPS_TAG + varint(samps_per_chan_read) if samps_per_chan_read else b""
        n = len(head) + 8 * count
        self._buf = bytearray(n + len(tail))
        self._buf[:len(head)] = head
        self._buf[n:] = tail
        self.values = np.frombuffer(self._buf, dtype="<f8", count=count, offset=len(head))

    def encode(self) -> bytes:
        """The message as bytes (grpc needs bytes: a bytearray reply hangs the call)."""
        return bytes(self._buf)
