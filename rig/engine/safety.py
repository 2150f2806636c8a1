"""The safe state: every instrument told to be safe at once, each answer recorded as the
instrument gave it, within a bounded wall time.

"Safe" is what an instrument confirmed (the generator read its outputs back OFF, the
stage acknowledged its stop, the DAQ released its tasks), never what the engine meant
to do. An instrument that does not answer in time, or answers with an error, is named
with what it last reported, so the operator knows which one to check before touching
the cell.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable
from typing import Any

from drivers.roles import SafeReport

#: Wall seconds the whole safe state may take: the instruments are asked in parallel,
#: and one that has not answered by then is reported as not confirmed.
SAFE_DEADLINE_S = 1.5


#: One instrument's answer to "be safe", as the instrument gave it (`SafeReport`, the
#: result of every role's ``safe_state()``), named by the part it plays in this rig.
SafeCheck = SafeReport


def _ask(name: str, inst: Any) -> SafeCheck:
    try:
        result = inst.safe_state()
    except Exception as exc:  # a safe state must go on to the next instrument
        return SafeCheck(name, False, f"{type(exc).__name__}: {exc}")
    if not isinstance(result, SafeReport):
        return SafeCheck(name, False, f"its driver answered {result!r}, not a SafeReport")
    return dataclasses.replace(result, instrument=name)


def safe_state(instruments: list[tuple[str, Any]], *,
               last_reported: Callable[[str], str | None] = lambda name: None,
               deadline_s: float = SAFE_DEADLINE_S) -> list[SafeCheck]:
    """Ask every instrument for its safe state, in parallel; one `SafeCheck` each, in
    the order given. Never raises, returns within about ``deadline_s``."""
    results: dict[str, SafeCheck] = {}

    def worker(name: str, inst: Any) -> None:
        results[name] = _ask(name, inst)

    threads = []
    for name, inst in instruments:
        t = threading.Thread(target=worker, args=(name, inst), name=f"safe-{name}",
                             daemon=True)
        t.start()
        threads.append((name, t))
    end = time.monotonic() + deadline_s
    for _, t in threads:
        t.join(max(0.0, end - time.monotonic()))
    out = []
    for name, _ in threads:
        check = results.get(name)
        if check is None:
            check = SafeCheck(name, False, f"no answer within {deadline_s:g} s")
        if not check.confirmed:
            last = last_reported(name)
            if last:
                check = SafeCheck(name, False, f"{check.detail}; last reported: {last}")
        out.append(check)
    return out
