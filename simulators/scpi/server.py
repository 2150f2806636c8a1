"""A SCPI instrument's raw socket (port 5025 on the instrument) served on loopback.

One thread accepts, one thread per connection reads LF-terminated messages and hands
each to the instrument (`simulators.scpi.ScpiDevice.execute`); a reply goes back
LF-terminated. Faults for tests: ``drop_link`` (connections closed, new ones refused),
``delay_replies``, ``garble_next_reply``. ``traffic()`` is the byte-exact log of what
crossed the wire.
"""

from __future__ import annotations

import socket
import threading
from types import TracebackType
from typing import Protocol, Self

_POLL = 0.05  # s: how often the accept thread looks at the stop flags
_QUICKACK = getattr(socket, "TCP_QUICKACK", None)  # Linux only


class Instrument(Protocol):
    def execute(self, message: str) -> str | None:
        """One message in (no terminator), the reply line out (None: no reply due)."""
        ...


class ScpiServer:
    """``instrument`` served on ``host:port`` (port 0 picks a free one; see ``.port``).

    ``name`` names the server's threads (``<name>-accept``, ``<name>-conn``).
    """

    def __init__(self, instrument: Instrument, host: str = "127.0.0.1", port: int = 0, *,
                 name: str = "scpi") -> None:
        if host not in ("127.0.0.1", "localhost", "::1"):
            raise ValueError("the simulator serves loopback only")
        self.host = host
        self.instrument = instrument
        self.name = name
        self._requested_port = port
        self.port = 0
        self._lock = threading.Lock()
        self._listener: socket.socket | None = None
        self._accept_thread: threading.Thread | None = None
        self._connections: list[socket.socket] = []
        self._threads: list[threading.Thread] = []
        self._stopping = threading.Event()
        self._link_up = threading.Event()
        self._wake = threading.Event()  # cuts reply delays short on drop or stop
        self._delay = 0.0
        self._garble = False
        self._log: list[tuple[str, bytes]] = []

    # ---- life cycle ----------------------------------------------------------------
    def start(self) -> Self:
        self._stopping.clear()
        self._listen(self._requested_port)
        return self

    def stop(self) -> None:
        self._stopping.set()
        self._link_up.clear()
        self._wake.set()
        self._close_listener()
        self._close_connections()
        for thread in [self._accept_thread, *self._threads]:
            if thread is not None:
                thread.join(timeout=2.0)
        self._threads.clear()

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()

    @property
    def resource(self) -> str:
        """The VISA resource string a client opens (a raw socket)."""
        return f"TCPIP::{self.host}::{self.port}::SOCKET"

    # ---- state ---------------------------------------------------------------------
    @property
    def link_up(self) -> bool:
        """Serving and reachable (False after drop_link() or stop())."""
        return self._link_up.is_set()

    # ---- faults ----------------------------------------------------------------------
    def drop_link(self) -> None:
        """Cable pulled: close every connection and refuse new ones until restore_link()."""
        self._link_up.clear()
        self._wake.set()
        self._close_listener()
        self._close_connections()
        if self._accept_thread is not None:
            self._accept_thread.join(timeout=2.0)

    def restore_link(self) -> None:
        if not self._link_up.is_set():
            self._listen(self.port)

    def delay_replies(self, seconds: float) -> None:
        """Hold every later reply this long (0 to stop)."""
        self._delay = max(0.0, float(seconds))

    def garble_next_reply(self) -> None:
        self._garble = True

    def traffic(self) -> list[tuple[str, bytes]]:
        """("rx", message bytes as received, terminator included) and ("tx", reply bytes)."""
        with self._lock:
            return list(self._log)

    def clear_traffic(self) -> None:
        with self._lock:
            self._log.clear()

    # ---- sockets -----------------------------------------------------------------------
    def _listen(self, port: int) -> None:
        listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        listener.bind((self.host, port))
        listener.listen()
        listener.settimeout(_POLL)
        self.port = listener.getsockname()[1]
        self._listener = listener
        self._wake.clear()
        self._link_up.set()
        self._accept_thread = threading.Thread(target=self._accept_loop, args=(listener,),
                                               name=f"{self.name}-accept", daemon=True)
        self._accept_thread.start()

    def _close_listener(self) -> None:
        listener, self._listener = self._listener, None
        if listener is not None:
            listener.close()

    def _close_connections(self) -> None:
        with self._lock:
            connections, self._connections = self._connections, []
        for conn in connections:
            try:
                conn.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            conn.close()

    def _accept_loop(self, listener: socket.socket) -> None:
        while self._link_up.is_set() and not self._stopping.is_set():
            try:
                conn, _ = listener.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            # Blocking reads: a connection thread sleeps until bytes come, and stop() or
            # drop_link() wakes it by shutting the socket down (no polling for the GIL).
            conn.settimeout(None)
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)  # no 40 ms ACK stalls
            with self._lock:  # the flags are set before _close_connections takes the lock
                if not self._link_up.is_set() or self._stopping.is_set():
                    conn.close()
                    return
                self._connections.append(conn)
            thread = threading.Thread(target=self._serve, args=(conn,),
                                      name=f"{self.name}-conn", daemon=True)
            self._threads = [t for t in self._threads if t.is_alive()] + [thread]
            thread.start()

    def _serve(self, conn: socket.socket) -> None:
        buffer = b""
        while self._link_up.is_set():
            try:
                chunk = conn.recv(4096)
            except TimeoutError:
                continue
            except OSError:
                break
            if not chunk:
                break
            if _QUICKACK is not None:  # ack at once: Nagle on the client waits for it
                conn.setsockopt(socket.IPPROTO_TCP, _QUICKACK, 1)
            buffer += chunk
            while b"\n" in buffer:
                raw, buffer = buffer.split(b"\n", 1)
                if not self._handle(conn, raw + b"\n"):
                    return
        try:
            conn.close()
        except OSError:
            pass

    def _handle(self, conn: socket.socket, raw: bytes) -> bool:
        with self._lock:
            self._log.append(("rx", raw))
        message = raw[:-1].rstrip(b"\r").decode("ascii", errors="replace")
        reply = self.instrument.execute(message)
        if reply is None:
            return True
        data = reply.encode("ascii", errors="replace")
        if self._garble:
            self._garble = False
            # Line noise: every byte corrupted, but the line still ends so reads return.
            data = bytes(b ^ 0x20 for b in data).replace(b"\n", b"?").replace(b"\r", b"?")
            data += b"\x7f"
        data += b"\n"
        if self._delay and not self._wait_delay():
            return False
        with self._lock:  # logged first, so a client that has the reply sees it logged
            self._log.append(("tx", data))
        try:
            conn.sendall(data)
        except OSError:
            return False
        return True

    def _wait_delay(self) -> bool:
        """Hold the reply; False when the link went down or the server stopped meanwhile."""
        self._wake.wait(self._delay)
        return self._link_up.is_set() and not self._stopping.is_set()
