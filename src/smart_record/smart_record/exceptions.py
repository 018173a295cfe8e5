"""Exceptions of smart_record: every error for a bad recording or path derives from :class:`RecordError`."""

from __future__ import annotations


class RecordError(Exception):
    """Base class of the errors raised by :mod:`smart_record`."""


class BagError(RecordError):
    """A recording cannot be written or read; the message names the path and why."""


class DiskFullError(BagError):
    """The disk holding a recording is full: the recording was closed up to what fitted."""
