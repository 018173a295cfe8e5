"""Errors raised by the supervisor core."""

from __future__ import annotations


class SupervisorError(Exception):
    """Base class of the supervisor's errors."""


class NetLoadError(SupervisorError):
    """A task net could not be loaded: unreadable, not a WF-net, unsound or with unbound transitions."""


class ConfigurationError(SupervisorError):
    """A supervisor parameter or robot description is invalid (names the field and the reason)."""


class WorldDecodeError(SupervisorError):
    """A serialised WorldState the fast reader cannot take (another encoding, or cut short): decode it fully."""
