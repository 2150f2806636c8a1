"""The bearer token that every control request carries: generated at the first start
into ``<state-dir>/token``, readable by the daemon's user only (mode 0600)."""

from __future__ import annotations

import hmac
import logging
import os
import secrets
import stat
from pathlib import Path

log = logging.getLogger("rig.daemon")

TOKEN_FILE = "token"


def token_path(state_dir: Path) -> Path:
    return Path(state_dir) / TOKEN_FILE


def load_or_create(state_dir: Path) -> str:
    """The daemon's token; created (0600, never world- or group-readable) if absent."""
    path = token_path(state_dir)
    try:
        # O_EXCL: two daemons starting at once cannot write two different tokens
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        mode = stat.S_IMODE(path.stat().st_mode)
        if mode & 0o077:
            log.warning("%s was readable by others (mode %o): set to 0600", path, mode)
            path.chmod(0o600)
        token = path.read_text(encoding="ascii").strip()
        if token:
            return token
        path.unlink()
        return load_or_create(state_dir)
    token = secrets.token_urlsafe(32)
    try:
        os.write(fd, (token + "\n").encode("ascii"))
        os.fsync(fd)
    finally:
        os.close(fd)
    log.info("new control token written to %s (mode 0600)", path)
    return token


def read(state_dir: Path) -> str | None:
    """The token for a client, or None when the file is missing or not readable."""
    try:
        return token_path(state_dir).read_text(encoding="ascii").strip() or None
    except OSError:
        return None


def matches(presented: str | None, token: str) -> bool:
    return presented is not None and hmac.compare_digest(presented.encode(), token.encode())
