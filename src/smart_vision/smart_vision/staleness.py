"""The camera's one staleness verdict: no frame for ``stale_after`` seconds (no ROS here).

The ``stale`` flag of ``/smart/world`` is the product's staleness of the camera; this is
the one place that decides it. The vision node asks it when a world goes out, when its
diagnostics are written and how long to wait before looking again; nothing else reads
``stale_after`` or keeps the time of the last frame.
"""

from __future__ import annotations

from smart_vision.config import VisionNodeConfig

STALE_PERIOD = 0.05  # s between stale worlds while no frame comes (20 Hz)


class Staleness:
    """Stale once no frame came for ``config.stale_after`` s (before the first frame: since the start).

    ``config`` is read on every question, so a ``stale_after`` changed at run time counts at once.
    Times are monotonic seconds given by the caller.
    """

    def __init__(self, config: VisionNodeConfig, now: float) -> None:
        self._config = config
        self._started = now
        self._last: float | None = None

    @property
    def stale_after(self) -> float:
        return self._config.stale_after

    @property
    def has_frame(self) -> bool:
        """Whether any frame came since the start."""
        return self._last is not None

    def frame(self, now: float) -> None:
        """A frame was processed at ``now``."""
        self._last = now

    def left(self, now: float) -> float:
        """Seconds until the world becomes stale (≤ 0: it is)."""
        since = self._last if self._last is not None else self._started
        return since + self._config.stale_after - now

    def stale(self, now: float) -> bool:
        return self.left(now) < 0.0

    def longest_gap(self) -> float:
        """The longest time between frames that leaves two of them to be late before the verdict: stale_after / 3."""
        return self._config.stale_after / 3.0

    def wait(self, now: float) -> float:
        """How long to wait for a frame before asking again: until stale, then the stale worlds' period."""
        left = self.left(now)
        return left if left > 0.0 else STALE_PERIOD
