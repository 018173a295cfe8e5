"""Exceptions of smart_camera."""

from __future__ import annotations


class CameraError(Exception):
    """Base class of smart_camera's errors."""


class SourceConfigError(CameraError):
    """The ``source`` value is malformed or names something that cannot exist (fails at start)."""


class SourceReadError(CameraError):
    """A frame could not be read this time (network down, device gone): retried with backoff."""


class HttpError(CameraError):
    """The server's bytes are not an HTTP/1.x response the snapshot client reads (``http_snapshot``)."""


class ClosedBeforeResponse(CameraError, ConnectionError):
    """The server closed the connection before a byte of the response: a kept-alive one it timed out."""
