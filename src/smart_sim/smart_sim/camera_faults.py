"""Camera faults for a while: frame drops and latency spikes, applied to the frames snapshots get.

Beside the camera freeze of :class:`~smart_sim.frames.FrameSource` (the same frame
for N s), two faults a real network camera shows, each for a given time:

- **frame drops**: each new frame is skipped with probability ``p``; the client
  gets the previous served frame again (same index, same stamp), as a camera
  that misses frames does;
- **latency spike**: every snapshot is the newest frame at least ``delay`` s
  old (its capture stamps say so), as a camera whose frames arrive late.

:class:`CameraFaults` sits between the frame source and the HTTP snapshot
(``Simulator.snapshot``); the MJPEG stream is not affected. It keeps at most
the frames of the last ``delay`` s, and none once the spike is over.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
import threading
import time

import numpy as np

from .frames import Frame

MAX_DELAY = 2.0  # s: a longer spike would hold 60 frames (160 MB at 720p) for nothing a test needs


class CameraFaults:
    """Frame drops and latency spikes for a time; :meth:`serve` turns the source's frame into the served one."""

    def __init__(self, seed: int = 0, clock: Callable[[], float] = time.monotonic) -> None:
        self._clock = clock
        self._rng = np.random.default_rng(seed)
        self._lock = threading.Lock()
        self._drop_until = 0.0
        self._drop_p = 0.0
        self._delay_until = 0.0
        self._delay = 0.0
        self._history: deque[Frame] = deque()
        self._last: Frame | None = None
        self.dropped = 0
        self.delayed = 0

    # ------------------------------------------------------------ faults
    def drop(self, seconds: float, probability: float) -> None:
        """Skip each new frame with ``probability`` (in (0, 1]) for ``seconds`` (> 0).

        The values are checked once, where a request brings them (``Simulator.fault_frames``).
        """
        with self._lock:
            self._drop_p = float(probability)
            self._drop_until = self._clock() + seconds

    def delay(self, seconds: float, delay: float) -> None:
        """Serve frames ``delay`` s (in (0, :data:`MAX_DELAY`]) late for ``seconds`` (> 0).

        The values are checked once, where a request brings them (``Simulator.fault_latency``).
        """
        with self._lock:
            self._delay = float(delay)
            self._delay_until = self._clock() + seconds

    # ------------------------------------------------------------ serving
    def serve(self, frame: Frame) -> Frame:
        """The frame a snapshot gets, given the frame source's ``frame``."""
        with self._lock:
            now = self._clock()
            served = frame
            if now < self._delay_until:
                if not self._history or frame.index > self._history[-1].index:
                    self._history.append(frame)
                # the newest frame at least delay old; older ones are never served again
                while len(self._history) > 1 and now - self._history[1].mono_time >= self._delay:
                    self._history.popleft()
                served = self._history[0]
                if served is not frame:
                    self.delayed += 1
            else:
                self._history.clear()
            last = self._last
            if (now < self._drop_until and last is not None and served.index > last.index
                    and self._rng.random() < self._drop_p):
                self.dropped += 1
                served = last
            if last is not None and served.index < last.index:  # never back in time
                served = last
            self._last = served
            return served

    def stats(self) -> dict:
        """Counters and the time left of each fault, for ``/state``'s camera entry."""
        with self._lock:
            now = self._clock()
            return {
                'fault_drop_for': max(0.0, self._drop_until - now),
                'fault_drop_probability': self._drop_p if now < self._drop_until else 0.0,
                'fault_delay_for': max(0.0, self._delay_until - now),
                'fault_delay_ms': 1000.0 * self._delay if now < self._delay_until else 0.0,
                'fault_frames_dropped': self.dropped,
                'fault_frames_delayed': self.delayed,
                'fault_frames_held': len(self._history),
            }
