"""The newest message of a busy topic, taken from the middleware only when someone reads it.

The planner needs ``/smart/world`` only when it plans (a few times a minute),
the supervisor while idle only when a request comes, and the world arrives
30 times a second. A subscription with a callback
wakes the executor for every world even when the callback only keeps the
bytes (``smart_ros.latest``): measured 0.78 ms of the planner's CPU per world,
2.3 % of a core with nothing moving. Here the subscription sits in a callback
group the executor never waits on, so the middleware keeps the newest sample
in the reader's history (KEEP_LAST, depth 1: a newer one replaces it) and
nothing in this process runs per message; :meth:`OnDemandMessage.get` takes
it (as ``rclpy.wait_for_message`` does) and decodes it once.
"""

from __future__ import annotations

from collections.abc import Callable
import time
from typing import Any, Generic, TypeVar

from rclpy.callback_groups import CallbackGroup
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile
from rclpy.serialization import deserialize_message

T = TypeVar('T')


class NeverWaited(CallbackGroup):
    """A callback group whose entities the executor never waits on nor runs (their data stays in the reader)."""

    def can_execute(self, entity: Any) -> bool:
        return False

    def beginning_execution(self, entity: Any) -> bool:
        return False

    def ending_execution(self, entity: Any) -> None:
        """Nothing runs, so nothing ends."""


class OnDemandMessage(Generic[T]):
    """The newest ``msg_type`` message of ``topic``; :meth:`get` gives ``convert(message)`` or None before one.

    Call :meth:`get` from one thread at a time (the node's executor thread).
    ``qos`` must keep the last message (KEEP_LAST; depth 1 keeps only the newest).
    With ``raw=True`` ``convert`` gets the serialised bytes (a reader that decodes them itself).
    """

    def __init__(self, node: Node, msg_type: type, topic: str, qos: QoSProfile,
                 convert: Callable[[Any], T] = lambda msg: msg, *, raw: bool = False) -> None:
        if qos.history != HistoryPolicy.KEEP_LAST:
            raise ValueError(f'{topic}: an on-demand subscription needs KEEP_LAST history, not {qos.history.name}')
        self._msg_type = msg_type
        self._convert = convert
        self._raw = raw
        self.received_ns: int | None = None  # system-clock time the newest message came into the reader
        self._value: T | None = None
        self.subscription = node.create_subscription(msg_type, topic, self._never_called, qos,
                                                     callback_group=NeverWaited(), raw=True)

    @staticmethod
    def _never_called(_data: bytes) -> None:
        """The executor never runs this subscription (its group is :class:`NeverWaited`)."""

    def age(self) -> float | None:
        """Seconds since the newest message came into the reader (after :meth:`get`), None before one."""
        return None if self.received_ns is None else (time.time_ns() - self.received_ns) * 1e-9

    def get(self) -> T | None:
        """``convert`` of the newest message received so far, or None before the first one."""
        raw = None
        sub = self.subscription
        with sub.handle:
            while True:  # depth 1 leaves one at most; a deeper history is drained to its newest
                taken = sub.handle.take_message(self._msg_type, True)
                if taken is None:
                    break
                raw = taken[0]
                info = taken[1] if len(taken) > 1 and isinstance(taken[1], dict) else {}
                self.received_ns = info.get('received_timestamp') or time.time_ns()
        if raw is not None:
            self._value = self._convert(raw if self._raw else deserialize_message(raw, self._msg_type))
        return self._value
