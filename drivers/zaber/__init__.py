"""Zaber translation stage in the ASCII protocol (serial, pty or TCP)."""

from .config import StageConfig
from .protocol import Reply, format_command, lrc, parse_reply
from .stage import StageIdentity, TranslationStage, ZaberStage

__all__ = [
    "Reply",
    "StageConfig",
    "StageIdentity",
    "TranslationStage",
    "ZaberStage",
    "format_command",
    "lrc",
    "parse_reply",
]
