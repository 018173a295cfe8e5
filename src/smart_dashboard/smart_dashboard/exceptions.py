"""Errors raised by the dashboard core."""

from __future__ import annotations


class DashboardError(Exception):
    """Base class of the dashboard's errors."""


class CommandError(DashboardError):
    """A command from the page is malformed; the message names the field and the reason."""


class DashboardConfigError(DashboardError):
    """A parameter or file the dashboard reads is invalid (the message names it and why)."""


class ImageError(DashboardError):
    """A camera image cannot be converted (unknown encoding, wrong size)."""
