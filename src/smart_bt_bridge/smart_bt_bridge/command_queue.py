"""The commands waiting for one robot's writer thread, and every wait of that thread (no ROS).

:class:`CommandQueue` is a bounded queue of :class:`~smart_bt_bridge.player.Motion`
(the newest wins) under one condition variable. The writer thread waits on
that condition variable for everything — the line's pacing, a keyframe's
hold, the reconnect backoff, the next command — so a new command ends a wait
at once (preemption) and :meth:`CommandQueue.close` ends the thread's waits
at once (:class:`~smart_bt_bridge.port.LinkDown`).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
import threading

from smart_common.motion import Verdict

from .player import Motion, Preempted
from .port import LinkDown


class CommandQueue:
    """Commands waiting to be played (at most ``size``; the newest wins) and the writer's waits."""

    def __init__(self, size: int, clock: Callable[[], float]) -> None:
        self.size = size
        self._clock = clock
        self._cv = threading.Condition()
        self._pending: deque[Motion] = deque()
        self._closing = False

    @property
    def closing(self) -> bool:
        return self._closing

    def __len__(self) -> int:
        return len(self._pending)

    def offer(self, motion: Motion, classify: Callable[[int | None], Verdict]) -> tuple[Verdict, bool]:
        """Queue ``motion`` unless ``classify(sequence of the newest waiting command)`` finds a keep-alive.

        Returns the verdict and whether the oldest waiting command was pushed out
        (superseded) to make room. Classifying and queueing are one step: the
        writer cannot take the waiting command in between.
        """
        with self._cv:
            verdict = classify(self._pending[-1].sequence if self._pending else None)
            if verdict is not Verdict.COMMAND:
                return verdict, False
            superseded = len(self._pending) >= self.size
            if superseded:
                self._pending.popleft()
            self._pending.append(motion)
            self._cv.notify_all()
        return verdict, superseded

    def take(self, timeout: float) -> tuple[Motion | None, int]:
        """The newest command (waiting up to ``timeout`` s for one) and how many older ones it superseded."""
        with self._cv:
            if not self._pending and not self._closing:
                self._cv.wait(timeout)
            if not self._pending:
                return None, 0
            motion = self._pending.pop()
            older = len(self._pending)
            self._pending.clear()
        return motion, older

    def drop_all(self) -> int:
        """Forget every waiting command (the link dropped); how many there were."""
        with self._cv:
            dropped = len(self._pending)
            self._pending.clear()
        return dropped

    def close(self) -> None:
        """End every wait of the writer thread, now and later (they raise LinkDown)."""
        with self._cv:
            self._closing = True
            self._cv.notify_all()

    # ------------------------------------------------------------ the writer thread's waits
    def check(self, preempt: bool = True) -> None:
        """LinkDown when closing; with ``preempt``, :class:`Preempted` when a command waits."""
        if self._closing:
            raise LinkDown('closing')
        if preempt and self._pending:
            raise Preempted

    def pause(self, seconds: float) -> None:
        """The line's pacing wait: ends early when a command arrives; LinkDown when closing."""
        with self._cv:
            if self._closing:
                raise LinkDown('closing')
            self._cv.wait(seconds)

    def wait_until(self, deadline: float, poll: float, on_poll: Callable[[], None], preempt: bool = True) -> None:
        """Wait until ``deadline`` (the link's clock), calling ``on_poll`` at least every ``poll`` s.

        LinkDown when closing; with ``preempt``, :class:`Preempted` as soon as a command waits.
        """
        while True:
            with self._cv:
                self.check(preempt)
                left = deadline - self._clock()
                if left <= 0:
                    return
                self._cv.wait(min(left, poll))
            on_poll()

    def rest(self, seconds: float) -> None:
        """The reconnect backoff: ``seconds``, or less when the link closes."""
        with self._cv:
            if not self._closing:
                self._cv.wait_for(lambda: self._closing, seconds)
