"""Serve a simulated Zaber device on a loopback TCP port or on a pty.

Both share the link faults tests inject: drop/restore the link, delay replies (wall
clock, to exercise client timeouts), garble the next reply's checksum.
"""

from __future__ import annotations

import os
import select
import socket
import threading
import time
import tty
from collections.abc import Callable
from typing import Self

from .axis import ZaberAxisSim

POLL_S = 0.01  # how often a quiet link looks for due alerts, while one may come


def _alert_may_come(axis: ZaberAxisSim) -> bool:
    """A finished move's alert is armed and alerts are on: the link must poll for it.

    Otherwise a quiet link blocks until bytes arrive or the server stops (no wake-ups
    that take the GIL from the rest of the simulated rig).
    """
    return bool(axis.comm_alert) and axis._alert_due is not None


class _LineServer:
    """Line splitting, fault injection and alert polling common to both transports."""

    def __init__(self, axis: ZaberAxisSim) -> None:
        self.axis = axis
        self.link_up = True
        self.reply_delay_s = 0.0
        self._garble = 0
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._wake_r, self._wake_w = os.pipe()  # readable once stop() is called

    def drop_link(self) -> None:
        """The cable is pulled: connections close (TCP) or go silent (pty)."""
        self.link_up = False

    def restore_link(self) -> None:
        self.link_up = True

    def delay_replies(self, seconds: float) -> None:
        self.reply_delay_s = float(seconds)

    def garble_next_reply(self, count: int = 1) -> None:
        """The next ``count`` reply lines carry a wrong checksum (or a stray byte)."""
        self._garble += count

    def _respond(self, line: str) -> bytes:
        out = self.axis.handle_line(line)
        if not out:
            return b""
        if self.reply_delay_s:
            time.sleep(self.reply_delay_s)  # simulator thread only: a slow device
        if self._garble:
            self._garble -= 1
            out[0] = _garble(out[0])
        return "".join(out).encode("ascii")

    def _feed(self, buf: bytearray, data: bytes) -> bytes:
        """Consume complete lines (CR, LF or both) from buf; return the bytes to send."""
        buf += data
        out = b""
        while True:
            cut = next((i for i, b in enumerate(buf) if b in (10, 13)), None)
            if cut is None:
                return out
            line = bytes(buf[:cut]).decode("ascii", errors="replace")
            del buf[: cut + 1]
            if line.strip():
                out += self._respond(line)

    def _spawn(self, target: Callable[..., None], *args: object) -> None:
        t = threading.Thread(target=target, args=args, daemon=True)
        t.start()
        self._threads.append(t)

    def __enter__(self) -> Self:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def start(self) -> None:
        raise NotImplementedError

    def stop(self) -> None:
        self._stop.set()
        try:
            os.write(self._wake_w, b"x")  # wakes every thread blocked in select
        except OSError:
            pass
        for t in self._threads:
            t.join(timeout=2)
        if self._wake_r >= 0:  # once: a second stop() must not close reused fd numbers
            os.close(self._wake_r)
            os.close(self._wake_w)
            self._wake_r = self._wake_w = -1

    def _wait(self, fd: int | socket.socket) -> bool:
        """Block until fd is readable (True) or an alert may be due or stop() (False)."""
        timeout = POLL_S if _alert_may_come(self.axis) else None
        ready, _, _ = select.select([fd, self._wake_r], [], [], timeout)
        return fd in ready


def _garble(line: str) -> str:
    body = line.rstrip("\r\n")
    if ":" in body[-3:]:
        cs = int(body[-2:], 16)
        return body[:-2] + f"{(cs + 1) & 0xFF:02X}" + "\r\n"
    return body[:-1] + ("X" if body[-1] != "X" else "Y") + "\r\n"


class ZaberTcpServer(_LineServer):
    """Loopback TCP server; pyserial reaches it as ``socket://127.0.0.1:<port>``."""

    def __init__(self, axis: ZaberAxisSim, host: str = "127.0.0.1", port: int = 0) -> None:
        super().__init__(axis)
        self._sock = socket.create_server((host, port))
        self.host = host
        self.port: int = self._sock.getsockname()[1]
        self._conns: list[socket.socket] = []

    @property
    def url(self) -> str:
        return f"socket://{self.host}:{self.port}"

    def start(self) -> None:
        self._sock.settimeout(POLL_S * 5)
        self._spawn(self._accept_loop)

    def stop(self) -> None:
        self._stop.set()
        for c in list(self._conns):
            try:
                c.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
        super().stop()
        self._sock.close()

    def drop_link(self) -> None:
        super().drop_link()
        for c in list(self._conns):
            try:
                c.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass

    def _accept_loop(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self._sock.accept()
            except (TimeoutError, OSError):
                continue
            if not self.link_up:
                conn.close()
                continue
            self._conns.append(conn)
            self._spawn(self._serve, conn)

    def _serve(self, conn: socket.socket) -> None:
        buf = bytearray()
        try:
            while not self._stop.is_set() and self.link_up:
                data = conn.recv(4096) if self._wait(conn) else None
                if data == b"":
                    return
                out = self._feed(buf, data) if data else b""
                out += "".join(self.axis.poll_alerts()).encode("ascii")
                if out and self.link_up:
                    conn.sendall(out)
        except OSError:
            return
        finally:
            conn.close()
            if conn in self._conns:
                self._conns.remove(conn)


class ZaberPtyServer(_LineServer):
    """A pseudo-terminal: pyserial opens ``.device_path`` (``/dev/pts/N``) like a port."""

    def __init__(self, axis: ZaberAxisSim) -> None:
        super().__init__(axis)
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no line discipline: bytes pass as on a wire
        self.device_path: str = os.ttyname(self._slave)

    def start(self) -> None:
        self._spawn(self._serve)

    def stop(self) -> None:
        super().stop()
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass

    def _serve(self) -> None:
        buf = bytearray()
        while not self._stop.is_set():
            ready = self._wait(self._master)
            out = b""
            if ready:
                try:
                    data = os.read(self._master, 4096)
                except OSError:
                    return
                if self.link_up:
                    out = self._feed(buf, data)
            if self.link_up:
                out += "".join(self.axis.poll_alerts()).encode("ascii")
            if out:
                os.write(self._master, out)
