"""`rig status` (and the daemon client's other verbs) answer at once: building the
command line imports no protocol stack, no simulator, no driver, no numerics; each
verb imports what it needs when it runs (`rig status` took 1.1 s when every verb's
module was imported at start-up, 0.18 s since, on this machine)."""

from __future__ import annotations

import json
import subprocess
import sys

HEAVY = ("rig.protocol", "rig.config", "rig.simulated", "simulators", "drivers", "h5py",
         "numpy", "scipy", "pint", "matplotlib")

PROBE = f"""
import json, sys
from rig.cli import main
code = main(sys.argv[1:])
print(json.dumps({{"code": code, "loaded": [m for m in {HEAVY!r} if m in sys.modules]}}))
"""


def _loaded(*argv: str) -> dict:
    proc = subprocess.run([sys.executable, "-c", PROBE, *argv], capture_output=True,
                          text=True, timeout=60)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_the_daemon_client_verbs_import_nothing_heavy(tmp_path):
    for verb in ("status", "queue"):
        out = _loaded(verb, "--state-dir", str(tmp_path))
        assert out["code"] == 3  # no daemon there: the message, exit 3
        assert out["loaded"] == [], (verb, out)


def test_validate_imports_the_protocol_stack_only_when_it_runs(tmp_path):
    out = _loaded("validate", "demo")
    assert out["code"] == 0
    assert "rig.protocol" in out["loaded"] and "rig.simulated" not in out["loaded"]
