"""Whether the arena is idle: nothing moved in the image for a second (no ROS here).

An idle arena needs fewer frames: the camera of ``camera_vision`` slows to its
``idle_rate`` while vision says so (docs/vision.md, "Idle"), and the first frame
where something moves brings the full rate back.
"""

from __future__ import annotations

import math
from typing import Protocol

STILL_FRAMES = 30  # frames in a row with nothing moving before the image is idle (1 s at 30 fps)
STILL_MOVE = 0.002  # m a standing robot's pose may wander (marker noise, a re-detection) and count as still
STILL_TURN = 0.02  # rad, the same for its heading


class _Robot(Protocol):
    visible: bool
    x: float
    y: float
    theta: float


class Stillness:
    """Whether nothing has moved for ``STILL_FRAMES`` frames in a row.

    A frame is still when it is quiet (the caller's word: calibrated, the image did not change
    where no robot is, no change being confirmed) and every robot is as it was when the run
    began: seen or not alike, and a seen one within ``STILL_MOVE`` and ``STILL_TURN`` of its
    pose then (a walking robot leaves that in a frame or two; a standing one's pose wanders by
    a fraction of it).
    """

    def __init__(self) -> None:
        self._run = 0
        self._anchor: list[tuple[bool, float, float, float]] | None = None

    def update(self, robots: list[_Robot], quiet: bool) -> bool:
        """This frame's robots and quietness; whether the image is idle now."""
        if not quiet:
            self._anchor, self._run = None, 0
            return False
        now = [(o.visible, o.x, o.y, o.theta) for o in robots]
        if self._anchor is None or any(_moved(a, b) for a, b in zip(self._anchor, now, strict=True)):
            self._anchor, self._run = now, 0
            return False
        self._run += 1
        return self._run >= STILL_FRAMES


def _moved(a: tuple[bool, float, float, float], b: tuple[bool, float, float, float]) -> bool:
    if a[0] != b[0]:
        return True
    return a[0] and (math.hypot(b[1] - a[1], b[2] - a[2]) > STILL_MOVE
                     or abs(math.remainder(b[3] - a[3], math.tau)) > STILL_TURN)

