"""The newest message of a topic, kept serialised and deserialised only when someone reads it.

A node that only ever needs the latest value of a busy topic (the gateway's WHERE
reads /smart/world a few times a minute, the world arrives 30 times a second)
subscribes with ``raw=True`` and hands the bytes to :meth:`LatestMessage.callback`:
the executor then only copies the bytes, and the message is built (and converted)
once per read of a new message, in the reader's thread.
"""

from __future__ import annotations

from collections.abc import Callable
import time
from typing import Any, Generic, TypeVar

from rclpy.serialization import deserialize_message

T = TypeVar('T')


class LatestMessage(Generic[T]):
    """The newest serialised message of type ``msg_type``; :meth:`get` gives ``convert(message)``.

    Any thread may call :meth:`get`; the conversion of one message runs at most once
    unless two threads read a new message at the same moment (both get the same value).
    """

    def __init__(self, msg_type: type, convert: Callable[[Any], T]) -> None:
        self._msg_type = msg_type
        self._convert = convert
        self._raw: bytes | None = None
        self._decoded: tuple[bytes, T] | None = None  # (the bytes it came from, the value)
        self.received_at = 0.0  # time.monotonic() of the newest message

    def callback(self, data: bytes) -> None:
        """The subscription callback (``raw=True``): keep the bytes, decode nothing."""
        self.received_at = time.monotonic()
        self._raw = data

    @property
    def received(self) -> bool:
        return self._raw is not None

    def age(self) -> float | None:
        """Seconds since the newest message arrived, or None before the first one."""
        return None if self._raw is None else time.monotonic() - self.received_at

    def clear(self) -> None:
        """Forget the newest message (e.g. the subscription was dropped: it would only grow old)."""
        self._raw = None
        self._decoded = None

    def get(self) -> T | None:
        """``convert`` of the newest message, or None before the first one."""
        raw, decoded = self._raw, self._decoded  # one read each: the executor may replace them
        if raw is None:
            return None
        if decoded is not None and decoded[0] is raw:
            return decoded[1]
        value = self._convert(deserialize_message(raw, self._msg_type))
        self._decoded = (raw, value)
        return value
