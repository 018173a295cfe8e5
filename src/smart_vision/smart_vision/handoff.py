"""A bounded, newest-only handoff between two threads: the camera's capture thread puts, vision takes.

No ROS here. One slot: a frame put while the previous one was not taken yet replaces it
(and counts as dropped), so a slow reader always gets the newest frame and nothing queues,
as the depth-1 best-effort image topic does between two processes.
"""

from __future__ import annotations

import threading
import time
from typing import Generic, TypeVar

T = TypeVar('T')


class LatestSlot(Generic[T]):
    """One item at most; :meth:`put` never blocks, :meth:`take` waits with a deadline."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._item: T | None = None
        self._closed = False
        self.put_count = 0
        self.dropped = 0  # items replaced before anyone took them

    def put(self, item: T) -> None:
        """Offer ``item``; it replaces one that was not taken yet. Ignored once closed."""
        with self._cond:
            if self._closed:
                return
            if self._item is not None:
                self.dropped += 1
            self._item = item
            self.put_count += 1
            self._cond.notify()

    def take(self, timeout: float) -> T | None:
        """The newest item (removed from the slot), or None after ``timeout`` s or once closed."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while self._item is None and not self._closed:
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cond.wait(left)
            item, self._item = self._item, None
            return item

    def close(self) -> None:
        """Wake the reader for good: :meth:`take` returns None from now on, :meth:`put` is ignored."""
        with self._cond:
            self._closed = True
            self._item = None
            self._cond.notify_all()

    @property
    def closed(self) -> bool:
        return self._closed
