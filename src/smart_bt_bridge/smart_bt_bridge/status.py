"""The state and counters of one robot's link, as :class:`smart_common.records.LinkState` snapshots (no ROS).

:class:`LinkStatus` keeps the latest snapshot and hands every published change
to ``on_change`` (the node queues it for its executor). Two values change on
every keyframe and are kept as plain numbers instead, folded into the
snapshot only when one is read or published: the bytes written (the port
counts them) and the keyframes left to send (``queue_depth``). A frozen
dataclass copied on every write was a quarter of the bridge's CPU at 40 robots.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
import threading
from typing import Any

from smart_common.records import LinkState


class LinkStatus:
    """One link's state snapshot, its counters and the ``on_change`` hook (thread safe)."""

    def __init__(self, robot_id: int, *, bytes_sent: Callable[[], int], clamped: int = 0,
                 on_change: Callable[[LinkState], None] | None = None) -> None:
        self._lock = threading.Lock()
        self._state = LinkState(robot_id, clamped=clamped)
        self._bytes_sent = bytes_sent
        self._left = 0  # keyframes of the move still to send: the writer thread's, read whole by the others
        self._on_change = on_change or (lambda _s: None)

    @property
    def connected(self) -> bool:
        return self._state.connected

    def snapshot(self) -> LinkState:
        """The current state, with the bytes written and keyframes left up to date."""
        with self._lock:
            return self._fold({})

    def change(self, *, publish: bool = True, count: str = '', **changes: Any) -> LinkState:
        """Apply ``changes`` (``count`` names a counter to add 1 to); hand the state to ``on_change`` if ``publish``."""
        with self._lock:
            if count:
                changes[count] = getattr(self._state, count) + 1
            state = self._fold(changes)
        if publish:
            self._on_change(state)
        return state

    def add(self, counter: str, n: int = 1) -> None:
        """Add ``n`` to ``counter`` without publishing (keep-alives, superseded commands)."""
        with self._lock:
            self._state = replace(self._state, **{counter: getattr(self._state, counter) + n})

    def keyframes_left(self, n: int) -> None:
        """The writer thread's count of keyframes still to send (``queue_depth``); nothing is published."""
        self._left = n

    def _fold(self, changes: dict[str, Any]) -> LinkState:
        """The state with ``changes`` and the plain counters (the caller holds the lock)."""
        if 'queue_depth' in changes:
            self._left = changes['queue_depth']
        sent = self._bytes_sent()
        if changes or self._state.bytes_sent != sent or self._state.queue_depth != self._left:
            self._state = replace(self._state, **{'bytes_sent': sent, 'queue_depth': self._left, **changes})
        return self._state
