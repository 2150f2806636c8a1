"""The ensemble's output directory: one result file per campaign, written atomically.

``OUT/results/<variant>-<i>.json`` holds one campaign's result (`rig.ensemble.campaign`):
its seeds and the command that re-runs it, status (done, failed, faulted ...) and
message, wall, CPU and rig time, the points and every fit row (`FitRow` fields, SI) with
its truth. A result is written to a temporary file in the same directory and renamed,
so a reader (or a resumed ensemble) sees a whole file or none. A campaign whose result
file exists is not run again (``--retry-failed`` runs the failed ones again).
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

from rig.errors import ConfigError


def results_dir(out: Path) -> Path:
    return out / "results"


def result_path(out: Path, key: str) -> Path:
    return results_dir(out) / f"{key}.json"


def write_result(out: Path, result: dict[str, Any]) -> Path:
    """Write ``result`` as ``results/<key>.json``, atomically (temp file, fsync, rename)."""
    path = result_path(out, result["key"])
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(result, fh, indent=1, allow_nan=False)
            fh.write("\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def read_result(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path}: not a readable ensemble result ({exc}); delete it to "
                          "run its campaign again") from None
    if not isinstance(data, dict) or "key" not in data or "status" not in data:
        raise ConfigError(f"{path}: not an ensemble result (no key or status); delete it "
                          "to run its campaign again")
    return data


def existing(out: Path) -> dict[str, dict[str, Any]]:
    """Every result in ``out``, by campaign key."""
    d = results_dir(out)
    if not d.is_dir():
        return {}
    return {r["key"]: r for r in (read_result(p) for p in sorted(d.glob("*.json")))}
