"""The supervisor's own staleness watchdog: wall-clock time since the last fresh world, not vision's word.

Vision publishes ``stale = true`` once it has had no frame for its
``stale_after``; under CPU contention that verdict comes late (vision's
timer waits behind image work, and the message behind everything else). The
supervisor therefore also keeps its own clock: a world counts as fresh when it
is not stale and carries a new frame number; when none came for ``timeout``
seconds, :meth:`FreshnessWatchdog.due` says so once, and the node hands the
core the latest world marked stale, which pauses every walking case (STOP)
exactly as vision's stale world would. No rclpy here.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class FreshnessWatchdog:
    """Says once per outage when no fresh world arrived for ``timeout`` s (``timeout <= 0`` = off)."""

    timeout: float
    fresh_at: float | None = None  # monotonic time of the last fresh world
    frame: int | None = None
    fired: bool = False
    outages: int = 0

    def on_world(self, stale: bool, frame_number: int, now: float) -> None:
        """A world arrived at ``now`` (monotonic)."""
        if stale or frame_number == self.frame:
            return
        self.frame = frame_number
        self.fresh_at = now
        self.fired = False

    def due(self, now: float) -> bool:
        """True (once) when the last fresh world is more than ``timeout`` s old; never before a first one."""
        if self.timeout <= 0 or self.fresh_at is None or self.fired:
            return False
        if now - self.fresh_at <= self.timeout:
            return False
        self.fired = True
        self.outages += 1
        return True
