"""Which floor homography maps the arena onto the camera image now, and when to look for the corner markers.

In order of precedence: the ``image_corners`` parameter; the corner markers
found in the camera image (looked for once a second until found, then every
``calibrate_every`` s, on frames that are being encoded anyway); a camera
straight above ``camera.position`` of ``arena.yaml``. No ROS, no I/O.
"""

from __future__ import annotations

from collections.abc import Callable
import json
import logging
import math
import time

from smart_common.floor import Homography

from .calibration import CornerCalibrator
from .geometry import View, corners_homography, overhead_homography

RETRY_UNTIL_FOUND = 1.0  # s between corner-marker detections while none was found


class Viewport:
    """The page's view (image size + homography) and its calibration schedule.

    ``on_change(view_text)`` is called with the ``view`` message whenever the view changes.
    """

    def __init__(
        self,
        arena_length: float,
        arena_width: float,
        width: int,
        height: int,
        *,
        camera_x: float = 1.0,
        camera_y: float = 0.75,
        pixels_per_metre: float = 0.0,
        image_corners: tuple[float, ...] = (),
        calibrator: CornerCalibrator | None = None,
        calibrate_every: float = 10.0,
        on_change: Callable[[str], None] | None = None,
        logger: logging.Logger | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.arena_length, self.arena_width = arena_length, arena_width
        self.camera_x, self.camera_y = camera_x, camera_y
        self.pixels_per_metre = pixels_per_metre
        self.image_corners = image_corners
        self.calibrator = None if image_corners else calibrator  # image_corners, when given, win over markers
        self.calibrate_every = calibrate_every
        self.on_change = on_change
        self.log = logger or logging.getLogger(__name__)
        self._clock = clock
        self._detected: Homography | None = None
        self._detected_ids: list[int] = []
        self._next_detect = 0.0
        self.view = self._make_view(width, height)
        self.view_text = self._message()

    def _make_view(self, width: int, height: int) -> View:
        if self.image_corners:
            h = corners_homography(self.arena_length, self.arena_width, self.image_corners)
            return View(width, height, h, 'image_corners parameter')
        if self._detected is not None:
            ids = ', '.join(str(i) for i in self._detected_ids)
            return View(width, height, self._detected, f'corner markers {ids}')
        h = overhead_homography(self.camera_x, self.camera_y, width, height, self.arena_width, self.pixels_per_metre)
        return View(width, height, h, 'overhead camera (camera.position)')

    def _message(self) -> str:
        return json.dumps({'type': 'view', 'view': self.view.to_json()})

    def detector_due(self) -> CornerCalibrator | None:
        """The calibrator, when a corner-marker detection is due on the next frame (else None)."""
        if self.calibrator is None or self._clock() < self._next_detect:
            return None
        return self.calibrator

    def frame_seen(self, width: int, height: int, found: tuple[Homography | None, list[int]] | None = None) -> None:
        """A frame of this size was encoded; ``found`` is the detector's result on it, when one ran."""
        recalibrated = found is not None and self._apply_detection(found)
        if recalibrated or (width, height) != (self.view.width, self.view.height):
            self._rebuild(width, height)

    def _apply_detection(self, found: tuple[Homography | None, list[int]]) -> bool:
        """Schedule the next detection; True when the detection gives a new view."""
        h, ids = found
        now = self._clock()
        if h is None:
            self._next_detect = now + RETRY_UNTIL_FOUND
            return False
        self._next_detect = now + self.calibrate_every
        L, W = self.arena_length, self.arena_width
        corners = [(0.0, 0.0), (L, 0.0), (L, W), (0.0, W)]
        if self._detected is not None:
            moved = max(math.dist(self._detected.project(*p), h.project(*p)) for p in corners)
            if moved < 1.0 and ids == self._detected_ids:
                return False  # the same calibration: no new view for the pages
        if self._detected is None:
            self.log.info('view from corner markers %s', ', '.join(str(i) for i in ids))
        self._detected, self._detected_ids = h, ids
        return True

    def _rebuild(self, width: int, height: int) -> None:
        self.view = self._make_view(width, height)
        self.view_text = self._message()
        if self.on_change is not None:
            self.on_change(self.view_text)
