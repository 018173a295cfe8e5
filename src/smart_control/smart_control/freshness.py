"""The supervisor's own staleness watchdog: wall-clock time since the last fresh world, not vision's word.

Vision publishes ``stale = true`` once it has had no frame for its
``stale_after``; under CPU contention that verdict comes late (vision's
timer waits behind image work, and the message behind everything else). The
supervisor therefore also keeps its own clock: a world counts as fresh when it
is not stale and carries a new frame number; when none came for ``timeout``
seconds, :meth:`FreshnessWatchdog.due` says so once (the node arms one timer for
:meth:`FreshnessWatchdog.remaining` after each fresh world instead of polling), and the node hands the
core the latest world marked stale, which pauses every walking case (STOP)
exactly as vision's stale world would. No rclpy here.

A world that arrives late (its capture ``latency`` already spent on the way
through camera and vision) leaves less of the timeout: the deadline is
``arrival + timeout - min(latency, timeout - floor)``, so a stop comes about
``timeout`` after the last fresh *capture*, not after its late arrival. The
latency is trusted only between ``-0.05`` and ``1.0`` s (a camera on a host
whose clock is off gives values outside; then the arrival alone counts), and
at least ``floor`` s are always left for the next world to come.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class FreshnessWatchdog:
    """Says once per outage when no fresh world came in time (``timeout <= 0`` = off)."""

    timeout: float
    floor: float = 0.15  # s always left after a fresh world's arrival, however late it came
    fresh_at: float | None = None  # monotonic time of the last fresh world
    deadline: float | None = None  # monotonic time after which the world counts as stale
    frame: int | None = None
    fired: bool = False
    outages: int = 0

    def on_world(self, stale: bool, frame_number: int, now: float, latency: float | None = None) -> bool:
        """A world arrived at ``now`` (monotonic), ``latency`` s after its capture (wall clocks; None = unknown).

        Whether it was fresh (a new frame, not stale): then the deadline moved.
        """
        if stale or frame_number == self.frame:
            return False
        self.frame = frame_number
        self.fresh_at = now
        credit = 0.0
        if latency is not None and -0.05 <= latency <= 1.0:
            credit = min(max(latency, 0.0), max(0.0, self.timeout - self.floor))
        self.deadline = now + self.timeout - credit
        self.fired = False
        return True

    def expect(self, now: float) -> None:
        """A fresh world is due from ``now`` on (the node starts following the world): without one within
        ``timeout``, :meth:`due` says so, as after a fresh world."""
        self.deadline = now + self.timeout
        self.fired = False

    def remaining(self, now: float) -> float | None:
        """Seconds until :meth:`due` can say so (0: now); None when it has nothing to say (off, no fresh world
        yet, or said already for this outage). A shell arms a one-shot timer with it instead of polling."""
        if self.timeout <= 0 or self.deadline is None or self.fired:
            return None
        return max(0.0, self.deadline - now)

    def due(self, now: float) -> bool:
        """True (once) when the last fresh world's deadline passed; never before a first one."""
        if self.timeout <= 0 or self.deadline is None or self.fired:
            return False
        if now <= self.deadline:
            return False
        self.fired = True
        self.outages += 1
        return True
