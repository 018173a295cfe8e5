"""The view's floor homography from the arena's corner markers seen in one camera image.

The markers (ArUco, ids and centres in ``arena.yaml``) are found here with
OpenCV; the homography is the one every part fits on them,
:func:`smart_common.floor.fit_corner_markers` (two or more markers, four floor
points each, least squares). The page needs arena → image, the inverse of
that fit, and it is accepted only when every marker corner reprojects within
``max_error_px`` in the image.
"""

from __future__ import annotations

from collections.abc import Mapping

import cv2
import numpy as np

from smart_common.exceptions import HomographyError
from smart_common.floor import Homography, fit_corner_markers, marker_floor_corners


class CornerCalibrator:
    """Finds the arena's corner markers in images and fits the floor homography (arena → image)."""

    def __init__(
        self,
        positions: Mapping[int, tuple[float, float]],
        size: float,
        dictionary: str = 'DICT_4X4_50',
        max_error_px: float = 3.0,
    ) -> None:
        self.positions = {int(k): (float(v[0]), float(v[1])) for k, v in positions.items()}
        self.size = float(size)
        self.max_error_px = max_error_px
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary))
        self._detector = cv2.aruco.ArucoDetector(d, cv2.aruco.DetectorParameters())

    def detect(self, image: np.ndarray) -> tuple[Homography | None, list[int]]:
        """(homography, ids of the corner markers used); None when fewer than two were found or the fit is poor."""
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        corners, ids, _ = self._detector.detectMarkers(gray)
        if ids is None:
            return None, []
        found: dict[int, np.ndarray] = {}
        for quad, mid in zip(corners, ids.ravel(), strict=True):
            if int(mid) in self.positions:
                found.setdefault(int(mid), quad.reshape(4, 2).astype(np.float64))
        try:
            fit = fit_corner_markers(found, self.positions, self.size, min_markers=2)
            to_image = fit.homography.inverse()
        except HomographyError:  # fewer than two markers, or degenerate
            return None, sorted(found)
        used = list(fit.markers)
        floor = np.concatenate([marker_floor_corners(self.positions[m], self.size) for m in used])
        pixels = np.concatenate([found[m] for m in used])
        if np.hypot(*(to_image.apply(floor) - pixels).T).max() > self.max_error_px:
            return None, used
        return to_image, used
