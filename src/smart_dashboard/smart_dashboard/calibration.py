"""The floor homography from the arena's corner markers seen in a camera image.

The corner markers (ArUco, ids and centres in ``arena.yaml``) lie flat on the
floor with the arena's orientation: a marker's corner 0 → corner 1 runs along
arena +x and corner 3 → corner 0 along +y. So each detected marker gives four
floor points whose arena coordinates are known; two or more markers (eight or
more points) fix the homography, fitted by least squares and accepted only
when every point reprojects within ``max_error_px``.
"""

from __future__ import annotations

from collections.abc import Mapping

import cv2
import numpy as np

from .exceptions import DashboardConfigError
from .geometry import Homography

# Corner k of a marker, in the marker's own frame (x along arena +x, y along +y), in units of its side.
_CORNERS = np.array([[-0.5, 0.5], [0.5, 0.5], [0.5, -0.5], [-0.5, -0.5]])


class CornerCalibrator:
    """Finds the arena's corner markers in images and fits the floor homography."""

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

    def arena_corners(self, marker_id: int) -> np.ndarray:
        """The four floor points (arena metres) of a corner marker, in OpenCV's corner order."""
        cx, cy = self.positions[marker_id]
        return np.array([cx, cy]) + _CORNERS * self.size

    def detect(self, image: np.ndarray) -> tuple[Homography | None, list[int]]:
        """(homography, ids of the corner markers used); None when fewer than two were found or the fit is poor."""
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        corners, ids, _ = self._detector.detectMarkers(gray)
        if ids is None:
            return None, []
        src, dst, used = [], [], []
        for quad, mid in zip(corners, ids.ravel(), strict=True):
            mid = int(mid)
            if mid in self.positions and mid not in used:
                used.append(mid)
                src.append(self.arena_corners(mid))
                dst.append(quad.reshape(4, 2))
        if len(used) < 2:
            return None, used
        src_pts = np.concatenate(src).astype(np.float64)
        dst_pts = np.concatenate(dst).astype(np.float64)
        matrix, _ = cv2.findHomography(src_pts, dst_pts, 0)
        if matrix is None:
            return None, used
        try:
            h = Homography(matrix)
        except DashboardConfigError:  # singular
            return None, used
        err = max(np.hypot(*(np.array(h.project(x, y)) - p)) for (x, y), p in zip(src_pts, dst_pts, strict=True))
        if err > self.max_error_px:
            return None, used
        return h, sorted(used)
