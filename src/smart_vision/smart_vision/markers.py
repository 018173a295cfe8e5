"""ArUco marker detection with region-of-interest tracking, and marker → pose on the floor."""

from __future__ import annotations

from dataclasses import dataclass
import math

import cv2
import numpy as np

from smart_vision.calibration import Calibration, parallax_correct
from smart_vision.exceptions import ConfigError


@dataclass
class MarkerDetection:
    """One marker found in an image: its id and its four corners (pixels, OpenCV order TL, TR, BR, BL)."""

    marker_id: int
    corners: np.ndarray  # (4, 2) float64

    @property
    def centre(self) -> np.ndarray:
        return self.corners.mean(axis=0)

    @property
    def side(self) -> float:
        """Mean side length in pixels."""
        return float(np.mean(np.linalg.norm(self.corners - np.roll(self.corners, -1, axis=0), axis=1)))


def aruco_dictionary(name: str) -> cv2.aruco.Dictionary:
    """The predefined ArUco dictionary called ``name`` (e.g. ``DICT_4X4_50``)."""
    value = getattr(cv2.aruco, name, None) if name.startswith('DICT_') else None
    if not isinstance(value, int):
        raise ConfigError(f'parameter dictionary: {name!r} is not an OpenCV ArUco dictionary such as DICT_4X4_50')
    return cv2.aruco.getPredefinedDictionary(value)


class MarkerDetector:
    """Finds ArUco markers; between full scans only looks around the markers it saw last.

    A full-image scan runs every ``full_scan_every`` frames, whenever nothing is
    tracked, and on the frame after a tracked marker was lost; the other frames
    run the detector on small crops around the last corners (a fraction of the
    full-scan cost). ``full_scan_every = 1`` scans every frame.
    """

    def __init__(self, dictionary: str = 'DICT_4X4_50', full_scan_every: int = 10, roi_margin: float = 1.0) -> None:
        if full_scan_every < 1:
            raise ConfigError(f'parameter full_scan_every: must be >= 1, got {full_scan_every}')
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        params.cornerRefinementWinSize = 3
        self._detector = cv2.aruco.ArucoDetector(aruco_dictionary(dictionary), params)
        self.full_scan_every = full_scan_every
        self.roi_margin = roi_margin
        self._last: list[MarkerDetection] = []
        self._frames = 0
        self._force_full = True
        self.last_was_full = False

    def reset(self) -> None:
        """Forget tracked markers: the next frame is a full scan."""
        self._last = []
        self._force_full = True

    def detect_full(self, gray: np.ndarray) -> list[MarkerDetection]:
        """Detect every marker in the whole image (no tracking state used or changed)."""
        return self._run(gray, 0, 0)

    def detect(self, gray: np.ndarray, track: set[int] | None = None) -> list[MarkerDetection]:
        """Detect markers in this frame, tracking those in ``track`` (all when None) between full scans."""
        self._frames += 1
        full = self._force_full or not self._last or (self._frames % self.full_scan_every == 0)
        if full:
            found = self._run(gray, 0, 0)
        else:
            found = self._detect_rois(gray)
            lost = {d.marker_id for d in self._last} - {d.marker_id for d in found}
            if lost:
                self._force_full = True
        if full:
            self._force_full = False
        self.last_was_full = full
        self._last = [d for d in found if track is None or d.marker_id in track]
        return found

    def _run(self, gray: np.ndarray, x0: int, y0: int) -> list[MarkerDetection]:
        corners, ids, _ = self._detector.detectMarkers(gray)
        if ids is None:
            return []
        offset = np.array([x0, y0], dtype=np.float64)
        return [
            MarkerDetection(int(i), np.asarray(c, dtype=np.float64).reshape(4, 2) + offset)
            for c, i in zip(corners, ids.reshape(-1), strict=True)
        ]

    def _detect_rois(self, gray: np.ndarray) -> list[MarkerDetection]:
        h, w = gray.shape[:2]
        found: list[MarkerDetection] = []
        for det in self._last:
            margin = max(12.0, self.roi_margin * det.side)
            x0 = int(max(0, math.floor(det.corners[:, 0].min() - margin)))
            y0 = int(max(0, math.floor(det.corners[:, 1].min() - margin)))
            x1 = int(min(w, math.ceil(det.corners[:, 0].max() + margin)))
            y1 = int(min(h, math.ceil(det.corners[:, 1].max() + margin)))
            if x1 - x0 < 8 or y1 - y0 < 8:
                continue
            for new in self._run(gray[y0:y1, x0:x1], x0, y0):
                if not any(
                    f.marker_id == new.marker_id and np.linalg.norm(f.centre - new.centre) < 3.0 for f in found
                ):
                    found.append(new)
        return found


def marker_floor_corners(
    corners_px: np.ndarray, calibration: Calibration, height: float, camera_position: tuple[float, float, float]
) -> np.ndarray:
    """The marker's four corners in the arena frame (x, y), corrected for the marker's height."""
    floor = calibration.pixels_to_floor(corners_px)
    return parallax_correct(floor, height, camera_position)


def marker_pose(
    corners_px: np.ndarray, calibration: Calibration, height: float, camera_position: tuple[float, float, float]
) -> tuple[float, float, float]:
    """Robot (x, y, theta) from its marker's pixel corners.

    The marker is centred on the robot's top with its +x (corner 0 → 1) along
    the heading; after mapping onto the marker's own plane the four corners
    form a square, so the centre is their mean and the heading the mean
    direction of its two x-parallel sides.
    """
    c = marker_floor_corners(corners_px, calibration, height, camera_position)
    x, y = c.mean(axis=0)
    v = (c[1] - c[0]) + (c[2] - c[3])
    # The y-parallel sides, turned by -90°, give two more estimates of +x.
    u = (c[0] - c[3]) + (c[1] - c[2])
    v = v + np.array([u[1], -u[0]])
    theta = math.atan2(v[1], v[0])
    return float(x), float(y), float(theta)
