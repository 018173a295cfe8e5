"""ArUco marker detection (fast downscaled scan, full-resolution corners), and marker → pose on the floor."""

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
    """Finds ArUco markers, fast: a scan of a downscaled image, corners refined at full resolution.

    With ``detect_scale`` < 1 the detector runs on the image shrunk by that
    factor (a quarter of the pixels at 0.5) and the corners it finds are
    refined with ``cornerSubPix`` on the full-resolution image. A marker seen
    recently (within ``full_scan_every`` frames) that the fast scan misses is
    looked for at full resolution in a window around its last corners (so it
    is not lost for a frame). A full-resolution scan of the whole image runs on the first
    frame and every ``full_scan_every`` frames (to find markers too small for
    the downscaled image; 0 = only the first frame). ``detect_scale = 1``
    always scans the whole image at full resolution.
    """

    def __init__(self, dictionary: str = 'DICT_4X4_50', detect_scale: float = 0.5, full_scan_every: int = 30) -> None:
        if not 0.2 <= detect_scale <= 1.0:
            raise ConfigError(f'parameter detect_scale: must be in [0.2, 1], got {detect_scale}')
        if full_scan_every < 0:
            raise ConfigError(f'parameter full_scan_every: must be >= 0, got {full_scan_every}')
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        params.cornerRefinementWinSize = 3
        self._full = cv2.aruco.ArucoDetector(aruco_dictionary(dictionary), params)
        # The small image's corners are refined on the full image instead. Its cells are only
        # ~3 px: unwarping each candidate at 8 px per cell (default 4) reads their bits reliably.
        small = cv2.aruco.DetectorParameters()
        small.perspectiveRemovePixelPerCell = 8
        self._small = cv2.aruco.ArucoDetector(aruco_dictionary(dictionary), small)
        self.detect_scale = detect_scale
        self.full_scan_every = full_scan_every
        self._criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 20, 0.01)
        self._last: dict[int, tuple[MarkerDetection, int]] = {}  # id -> (last detection, frames since)
        self._frames = 0
        self.last_was_full = False
        self.last_recovered: list[int] = []  # ids the last frame found only in their full-resolution window

    def reset(self) -> None:
        """Forget the markers of the previous frame."""
        self._last = {}

    def detect_full(self, gray: np.ndarray) -> list[MarkerDetection]:
        """Detect every marker at full resolution (no state used or changed)."""
        return self._run(self._full, gray, 1.0)

    def detect(self, gray: np.ndarray) -> list[MarkerDetection]:
        """Detect the markers of this frame (fast scan, full-resolution windows or scan when needed)."""
        self._frames += 1
        periodic = self._frames == 1 or (self.full_scan_every > 0 and (self._frames - 1) % self.full_scan_every == 0)
        self.last_recovered = []
        if self.detect_scale >= 1.0 or periodic:
            found = self._run(self._full, gray, 1.0)
            self.last_was_full = True
        else:
            found = self._detect_small(gray)
            self.last_was_full = False
            have = {d.marker_id for d in found}
            for marker_id, (last, age) in self._last.items():
                if marker_id not in have:
                    again = self._detect_window(gray, last, age)
                    if again is not None:
                        found.append(again)
                        self.last_recovered.append(marker_id)
        # Markers not seen are still looked for around their last place for a while.
        memory = self.full_scan_every if self.full_scan_every > 0 else 30
        kept = {m: (d, age + 1) for m, (d, age) in self._last.items() if age + 1 <= memory}
        for d in found:
            if d.marker_id not in kept or kept[d.marker_id][1] > 0:
                kept[d.marker_id] = (d, 0)
        self._last = kept
        return found

    def _run(self, detector: cv2.aruco.ArucoDetector, gray: np.ndarray, scale: float,
             x0: int = 0, y0: int = 0) -> list[MarkerDetection]:
        corners, ids, _ = detector.detectMarkers(gray)
        if ids is None:
            return []
        out = []
        for c, i in zip(corners, ids.reshape(-1), strict=True):
            pts = np.asarray(c, dtype=np.float64).reshape(4, 2)
            if scale != 1.0:
                # Pixel centres: full = (small + 0.5) / scale - 0.5.
                pts = (pts + 0.5) / scale - 0.5
            out.append(MarkerDetection(int(i), pts + np.array([x0, y0], dtype=np.float64)))
        return out

    def _detect_small(self, gray: np.ndarray) -> list[MarkerDetection]:
        s = self.detect_scale
        small = cv2.resize(gray, None, fx=s, fy=s, interpolation=cv2.INTER_AREA)
        found = self._run(self._small, small, s)
        if found:
            pts = np.concatenate([d.corners for d in found]).astype(np.float32).reshape(-1, 1, 2)
            win = max(2, round(1.5 / s))
            cv2.cornerSubPix(gray, pts, (win, win), (-1, -1), self._criteria)
            pts = pts.reshape(-1, 4, 2).astype(np.float64)
            for d, p in zip(found, pts, strict=True):
                d.corners = p
        return found

    def _detect_window(self, gray: np.ndarray, last: MarkerDetection, age: int = 0) -> MarkerDetection | None:
        """Look for one marker at full resolution around where it was ``age + 1`` frames ago."""
        h, w = gray.shape[:2]
        margin = max(12.0, last.side) * min(4.0, 2.0 + 0.5 * age)
        x0 = max(0, math.floor(last.corners[:, 0].min() - margin))
        y0 = max(0, math.floor(last.corners[:, 1].min() - margin))
        x1 = min(w, math.ceil(last.corners[:, 0].max() + margin))
        y1 = min(h, math.ceil(last.corners[:, 1].max() + margin))
        if x1 - x0 < 8 or y1 - y0 < 8:
            return None
        hits = [d for d in self._run(self._full, gray[y0:y1, x0:x1], 1.0, x0, y0) if d.marker_id == last.marker_id]
        if not hits:
            return None
        return min(hits, key=lambda d: float(np.linalg.norm(d.centre - last.centre)))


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
