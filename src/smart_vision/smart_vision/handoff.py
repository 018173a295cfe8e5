"""A bounded, newest-only handoff between two threads: the camera's capture thread puts, vision takes.

No ROS here. One slot: a frame put while the previous one was not taken yet replaces it
(and counts as dropped), so a slow reader always gets the newest frame and nothing queues,
as the depth-1 best-effort image topic does between two processes. :class:`FrameThread`
is the taking side: a thread that processes each newest frame, and does something else
when none comes for a while (vision: the stale worlds).
"""

from __future__ import annotations

from collections.abc import Callable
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


class FrameThread(Generic[T]):
    """A thread that takes each newest item from a :class:`LatestSlot` and hands it on.

    ``on_item(item)`` for each item taken; ``on_quiet()`` when none came within ``wait()``
    seconds (asked before each wait); ``on_end(reason)`` once if the thread ends without
    :meth:`close` asking it to (an exception in a callback: a bug, the reason says which).
    ``on_start()`` runs first, in the thread (e.g. to name it for ``top -H``).
    """

    def __init__(self, what: str, on_item: Callable[[T], None], on_quiet: Callable[[], None],
                 wait: Callable[[], float], on_end: Callable[[str], None] | None = None,
                 on_start: Callable[[], None] | None = None) -> None:
        self.what = what
        self.slot: LatestSlot[T] = LatestSlot()
        self._on_item, self._on_quiet, self._wait = on_item, on_quiet, wait
        self._on_end, self._on_start = on_end, on_start
        self._thread = threading.Thread(target=self._main, name=what, daemon=True)

    def start(self) -> None:
        self._thread.start()

    def put(self, item: T) -> None:
        """Offer an item (never blocks; replaces one not taken yet)."""
        self.slot.put(item)

    def close(self, timeout: float = 5.0) -> None:
        """Stop the thread and wait for it (at most ``timeout`` s)."""
        self.slot.close()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=timeout)

    def _main(self) -> None:
        reason = f'{self.what} ended'
        try:
            if self._on_start is not None:
                self._on_start()
            while not self.slot.closed:
                item = self.slot.take(self._wait())
                if item is not None:
                    self._on_item(item)
                elif not self.slot.closed:
                    self._on_quiet()
        except Exception as err:  # a bug: say so, and let the owner end the process rather than go quiet
            reason = f'{self.what} failed: {type(err).__name__}: {err}'
        if not self.slot.closed and self._on_end is not None:
            self._on_end(reason)
