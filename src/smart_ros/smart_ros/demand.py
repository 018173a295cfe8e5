"""A subscription that exists only while someone wants its messages.

Taking a message costs a node its executor's wake-up even when the callback
does nothing: about 2 % of a core for ``/smart/world`` at 30 Hz on the
development machine (bench/idle_probe.py). The dashboard needs the world only
while a page is open, the gateway only while a legacy client is connected; so
they subscribe then, and an idle graph does not wake them 30 times a second.

- :meth:`DemandSubscription.want` (any thread; one flag per reason, e.g. ``'pages'``
  and ``'api'``): while any reason wants it, the subscription exists.
- When the last reason lets go, the subscription lingers ``linger`` s (a page that
  reloads, a client that reconnects, a script that polls do not re-subscribe every
  time), then it is destroyed and ``on_drop()`` is called.
- ``on_subscribe()`` is called when it is created (a new subscription gets the
  publisher's next message; latched topics their last one).

The subscription is created and destroyed in the executor thread (a guard
condition carries the request there); nothing polls.
"""

from __future__ import annotations

from collections.abc import Callable
import threading
from typing import Any

from rclpy.node import Node
from rclpy.qos import QoSProfile


class DemandSubscription:
    """``node.create_subscription(msg_type, topic, callback, qos, **options)`` while wanted."""

    def __init__(self, node: Node, msg_type: Any, topic: str, callback: Callable[[Any], None],
                 qos: QoSProfile | int, *, linger: float = 0.0, on_subscribe: Callable[[], None] | None = None,
                 on_drop: Callable[[], None] | None = None, **options: Any) -> None:
        if linger < 0:
            raise ValueError(f'linger must be 0 or more, not {linger}')
        self._node = node
        self._args = (msg_type, topic, callback, qos)
        self._options = options
        self._on_subscribe = on_subscribe
        self._on_drop = on_drop
        self.topic = topic
        self._lock = threading.Lock()
        self._reasons: set[str] = set()
        self._sub: Any = None
        self._guard = node.create_guard_condition(self._update_callback)
        self._linger = None
        if linger > 0:
            self._linger = node.create_timer(linger, self._linger_callback)
            self._linger.cancel()

    @property
    def active(self) -> bool:
        """True while the subscription exists (it may still linger with nobody wanting it)."""
        return self._sub is not None

    @property
    def wanted(self) -> bool:
        with self._lock:
            return bool(self._reasons)

    def want(self, reason: str, wanted: bool = True) -> None:
        """``reason`` wants the messages (or no longer does); any thread, returns at once."""
        with self._lock:
            before = bool(self._reasons)
            if wanted:
                self._reasons.add(reason)
            else:
                self._reasons.discard(reason)
            changed = before != bool(self._reasons)
        if changed:
            self._guard.trigger()

    def destroy(self) -> None:
        """Drop the subscription now (before the node is destroyed)."""
        if self._linger is not None:
            self._linger.cancel()
        self._drop()

    # ------------------------------------------------------------------ executor thread
    def _update_callback(self) -> None:
        if self.wanted:
            if self._linger is not None:
                self._linger.cancel()
            if self._sub is None:
                self._sub = self._node.create_subscription(*self._args, **self._options)
                if self._on_subscribe is not None:
                    self._on_subscribe()
        elif self._sub is not None:
            if self._linger is None:
                self._drop()
            elif self._linger.is_canceled():
                self._linger.reset()

    def _linger_callback(self) -> None:
        if self._linger is not None:
            self._linger.cancel()
        if not self.wanted:
            self._drop()

    def _drop(self) -> None:
        sub, self._sub = self._sub, None
        if sub is not None:
            self._node.destroy_subscription(sub)
            if self._on_drop is not None:
                self._on_drop()
