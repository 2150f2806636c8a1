"""The simulated rig's one clock.

In virtual mode time moves only when someone advances it (the simulated DAQ does, by
N / rate for every N samples it delivers), so hours of experiment pass in seconds and
nothing waits on the wall clock. In real-time mode it follows the wall clock from its
start, for a person trying the software by hand.
"""

from __future__ import annotations

import threading
import time


class VirtualClock:
    """Seconds since the simulated rig started; thread-safe."""

    def __init__(self, *, realtime: bool = False, start: float = 0.0) -> None:
        self._lock = threading.Condition()
        self._now = float(start)
        self.realtime = realtime
        self._wall0 = time.monotonic() - float(start)

    def now(self) -> float:
        if self.realtime:
            return time.monotonic() - self._wall0
        with self._lock:
            return self._now

    def advance(self, seconds: float) -> float:
        """Move virtual time forward (a no-op in real-time mode); returns the new time."""
        if seconds < 0:
            raise ValueError(f"the clock cannot go back ({seconds!r} s)")
        if self.realtime:
            return self.now()
        with self._lock:
            self._now += seconds
            self._lock.notify_all()
            return self._now

    def skip(self, seconds: float) -> float:
        """Jump ``seconds`` ahead in either mode; returns the new time. Virtual: as
        `advance`. Real time: the clock runs on from ``seconds`` later, as if that much
        wall time had passed unobserved (a reader that fell behind, in tests)."""
        if seconds < 0:
            raise ValueError(f"the clock cannot go back ({seconds!r} s)")
        with self._lock:
            if self.realtime:
                self._wall0 -= float(seconds)
            else:
                self._now += float(seconds)
            self._lock.notify_all()
        return self.now()

    def advance_to(self, t: float) -> float:
        """Move virtual time forward to ``t`` if it is later than now."""
        with self._lock:
            if not self.realtime and t > self._now:
                self._now = float(t)
                self._lock.notify_all()
        return self.now()

    def wait_until(self, t: float, timeout: float | None = None) -> bool:
        """Block until the clock reaches ``t`` (virtual: until someone advances it)."""
        if self.realtime:
            delay = t - self.now()
            if delay > 0:
                time.sleep(delay if timeout is None else min(delay, timeout))
            return self.now() >= t
        with self._lock:
            return self._lock.wait_for(lambda: self._now >= t, timeout=timeout)
