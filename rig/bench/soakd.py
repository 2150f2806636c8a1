"""The soak benchmark's daemon: ``rig daemon --sim`` with a fault injector inside it.

``python -m rig.bench.soakd FAULT_LOG SEED EVERY_S -- <rig daemon arguments>``

The injector is a thread of the daemon process that, every EVERY_S wall seconds on
average (seeded), breaks one thing on the simulated rig (a link, a reply, the probe,
the amplifier, the lid, the stage, the DAQ) and mends it a little later, as a real
night might; each injection and repair is appended to FAULT_LOG as a JSON line with
its wall time, so the benchmark can tell the status latency during faults apart.
Only for benchmarks: nothing in the daemon knows about it.
"""

from __future__ import annotations

import json
import random
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

#: name -> (break, mend): what the injector may do to a SimulatedRig.
FAULTS: dict[str, tuple[Callable[[Any], None], Callable[[Any], None]]] = {
    "generator link": (lambda s: s.drop_generator_link(), lambda s: s.restore_generator_link()),
    "stage link": (lambda s: s.drop_stage_link(), lambda s: s.restore_stage_link()),
    "DAQ link": (lambda s: s.drop_daq_link(), lambda s: s.restore_daq_link()),
    "generator garble": (lambda s: s.garble_generator_reply(), lambda s: None),
    "stage garble": (lambda s: s.garble_stage_replies(2), lambda s: None),
    "probe overload": (lambda s: s.overload_force(20.0), lambda s: s.clear_overload()),
    "tension overload": (lambda s: s.overload_force(3.5), lambda s: s.clear_overload()),
    "amplifier sag": (lambda s: s.sag_amplifier(0.3), lambda s: s.sag_amplifier(1.0)),
    "lid knock": (lambda s: s.knock_lid(2e-3), lambda s: None),
    "stage driver": (lambda s: s.disable_stage_driver(), lambda s: s.enable_stage_driver()),
    "DAQ overflow": (lambda s: s.daq_overflow_next_read(), lambda s: None),
    "DAQ time-out": (lambda s: s.daq_timeout_next_read(0), lambda s: None),
}


class Injector(threading.Thread):
    def __init__(self, handle: Any, log: Path, seed: int, every_s: float) -> None:
        super().__init__(name="soak-injector", daemon=True)
        self.handle, self.log = handle, log
        self.rng = random.Random(seed)
        self.every_s = every_s
        self.stop = threading.Event()

    def _note(self, **rec: Any) -> None:
        with open(self.log, "a", encoding="utf-8") as fh:
            fh.write(json.dumps({"wall": time.time(), **rec}) + "\n")

    def run(self) -> None:
        names = sorted(FAULTS)
        while not self.stop.wait(self.rng.expovariate(1.0 / self.every_s)):
            sim = self.handle.sim
            if sim is None:
                continue
            name = self.rng.choice(names)
            broke, mend = FAULTS[name]
            try:
                broke(sim)
                self._note(event="inject", fault=name)
                if self.stop.wait(self.rng.uniform(0.2, 2.0)):
                    break
                mend(sim)
                self._note(event="mend", fault=name)
            except Exception as exc:  # an injection must never take the daemon down
                self._note(event="error", fault=name, error=repr(exc))


def main(argv: list[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    log, seed, every = Path(args[0]), int(args[1]), float(args[2])
    rest = args[args.index("--") + 1:]
    import rig.daemon.rigs as rigs
    from rig.daemon import service

    base = rigs.RigHandle

    class SoakRigHandle(base):  # type: ignore[misc, valid-type]
        def __enter__(self) -> Any:
            handle = super().__enter__()
            self.injector = Injector(handle, log, seed, every)
            self.injector.start()
            return handle

        def __exit__(self, *exc: Any) -> None:
            self.injector.stop.set()
            super().__exit__(*exc)

    rigs.RigHandle = SoakRigHandle
    parser = service.argparse.ArgumentParser(prog="soakd")
    service.add_arguments(parser)
    return service.serve(parser.parse_args(rest))


if __name__ == "__main__":
    sys.exit(main())
