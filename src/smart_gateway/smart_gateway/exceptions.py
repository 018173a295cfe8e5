"""Errors raised by the legacy gateway's core (configuration and client input)."""

from __future__ import annotations


class LegacyError(Exception):
    """Base class of every error raised by :mod:`smart_gateway`."""


class LegacyConfigError(LegacyError):
    """A configuration file or parameter is unusable; the message names file, field and reason."""


class LegacyUsageError(LegacyError):
    """Bad arguments to the legacy client (e.g. a command id that is not one digit)."""
