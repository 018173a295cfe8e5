"""One legacy client connection, independent of any transport.

:class:`LegacySession` takes the bytes the client sent (:meth:`~LegacySession.incoming`)
and writes replies through an injected ``send``. Every frame (and every
garbage run) takes a reply slot in arrival order; slots are sent strictly in
that order, so a slow supervisor call holds back the replies of later frames
of the same client but never those of other clients. A MOVE_TO notification
takes the next free slot when it arrives, so it never overtakes the reply to
its own request.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
import time

from smart_ros.access import TokenBucket

from .codec import MALFORMED_REPLY, Frame, FrameDecoder
from .dispatch import Dispatcher

__all__ = ['LegacySession', 'TokenBucket']


class LegacySession:
    """The protocol state of one client: decoder, ordered reply slots, rate limit.

    Not thread-safe: call every method from the connection's I/O thread (the
    server hands backend callbacks back to that thread).
    """

    def __init__(
        self,
        dispatcher: Dispatcher,
        send: Callable[[bytes], None],
        *,
        rate_limit: float = 0.0,
        rate_burst: float = 1.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._dispatcher = dispatcher
        self._send = send
        self._decoder = FrameDecoder()
        self._bucket = TokenBucket(rate_limit, rate_burst, clock)
        self._slots: deque[list[bytes | None]] = deque()
        self._out: list[bytes] | None = None  # collects replies while incoming() runs, sent in one write
        self.closed = False
        self.frames = 0
        self.framing_errors = 0
        self.rate_limited = 0

    @property
    def pending(self) -> int:
        """Replies not yet sent (waiting for the supervisor, or behind one that is)."""
        return len(self._slots)

    @property
    def mid_frame(self) -> bool:
        """True when a partial frame or an unfinished garbage run is buffered."""
        return self._decoder.in_frame

    def incoming(self, data: bytes) -> None:
        """Bytes received from the client, in any chunking."""
        if self.closed:
            return
        self._out = out = []
        try:
            for event in self._decoder.feed(data):
                if isinstance(event, Frame):
                    self.frames += 1
                    if not self._bucket.take():
                        self.rate_limited += 1
                        self._put(self._dispatcher.limited_reply(event))
                        continue
                    slot: list[bytes | None] = [None]
                    self._slots.append(slot)
                    self._dispatcher.dispatch(event, self._filler(slot), self.notify)
                else:
                    self.framing_errors += 1
                    self._put(MALFORMED_REPLY)
        finally:
            self._out = None
        if out and not self.closed:
            self._send(b''.join(out))

    def notify(self, data: bytes) -> None:
        """Send an unsolicited frame (a MOVE_TO's end) after every reply already due."""
        if not self.closed:
            self._put(data)

    def close(self) -> None:
        """The connection is gone: late replies and notifications are dropped."""
        self.closed = True
        self._slots.clear()

    # ------------------------------------------------------------------ slots
    def _put(self, data: bytes) -> None:
        if self._slots:
            self._slots.append([data])
            self._flush()
        else:
            self._emit(data)

    def _filler(self, slot: list[bytes | None]) -> Callable[[bytes], None]:
        def fill(data: bytes) -> None:
            if slot[0] is None and not self.closed:
                slot[0] = data
                self._flush()

        return fill

    def _flush(self) -> None:
        slots = self._slots
        while slots and slots[0][0] is not None:
            self._emit(slots.popleft()[0])  # type: ignore[arg-type]

    def _emit(self, data: bytes) -> None:
        if self._out is not None:
            self._out.append(data)
        elif not self.closed:
            self._send(data)
