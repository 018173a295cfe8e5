"""Errors of smart_ros's plumbing."""

from __future__ import annotations


class SmartRosError(Exception):
    """Base of every smart_ros error."""


class ServiceCallError(SmartRosError):
    """A service call did not give a response (the call failed, or the bridge was closed)."""


class ServiceUnavailableError(ServiceCallError):
    """No server offers the service (nothing was sent)."""


class ServiceTimeoutError(ServiceCallError, TimeoutError):
    """The server did not answer within the call's timeout (its late answer is dropped)."""


class ParamsFileError(SmartRosError):
    """A node's ``--params-file`` cannot be used (unreadable, not YAML, a duplicate key, not a mapping)."""
