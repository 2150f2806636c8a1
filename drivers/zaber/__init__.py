"""Zaber translation stage in the ASCII protocol (serial, pty or TCP): model
``zaber-ascii``, the `drivers.roles.TranslationStage` role."""

from .config import StageConfig
from .protocol import Reply, format_command, lrc, parse_reply
from .stage import StageIdentity, ZaberStage

__all__ = [
    "Reply",
    "StageConfig",
    "StageIdentity",
    "ZaberStage",
    "format_command",
    "lrc",
    "parse_reply",
]
