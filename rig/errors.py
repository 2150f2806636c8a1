"""The project's one exception hierarchy: every error a user can meet derives from RigError."""


class RigError(Exception):
    """Base of every error raised by sonorig."""


class ConfigError(RigError):
    """A configuration or protocol value is malformed or out of range."""
