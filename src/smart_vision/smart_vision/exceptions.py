"""Exceptions of smart_vision: every error the vision core raises on bad input."""

from __future__ import annotations


class VisionError(Exception):
    """Base class of the errors raised by smart_vision."""


class ConfigError(VisionError):
    """A configuration file or parameter is missing, malformed or out of range.

    The message names the file (or parameter), the field and the reason.
    """


class CalibrationError(VisionError):
    """The pixel → arena calibration could not be computed or loaded."""
