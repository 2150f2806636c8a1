"""The lab rig template filled in as a lab would: each ``"REPLACE: ... e.g. X"`` -> X.

protocols/rigs/lab.yaml refuses to load until it is filled in; the tests that check
protocols against the real rig's limits use this copy, written once per process.
"""

from __future__ import annotations

import atexit
import re
import shutil
import tempfile
from functools import lru_cache
from pathlib import Path

TEMPLATE = Path(__file__).resolve().parents[1] / "protocols" / "rigs" / "lab.yaml"
_PLACEHOLDER = re.compile(r'"REPLACE:[^"]*e\.g\. ([^"]+)"')


def filled_lab_text() -> str:
    text = TEMPLATE.read_text(encoding="utf-8")
    filled = _PLACEHOLDER.sub(lambda m: m.group(1), text)
    assert "REPLACE" not in filled.split("\n", 3)[-1], "a placeholder without an e.g."
    return filled


@lru_cache(maxsize=1)
def filled_lab_path() -> Path:
    folder = Path(tempfile.mkdtemp(prefix="sonorig-lab-"))
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    path = folder / "lab.yaml"
    path.write_text(filled_lab_text(), encoding="utf-8")
    return path
