"""ArUco marker detection (windows around known markers, whole-image scans now and then), and marker → pose."""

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
    """Finds ArUco markers, fast: known markers in small windows, the whole image scanned now and then.

    Three kinds of frame:

    - **full scan** (the first frame, every ``full_scan_every``-th frame and after
      :meth:`reset`): the whole grey image at full resolution; finds markers too
      small for the downscaled image.
    - **scan** (every ``scan_every``-th frame, and whenever the caller asks, e.g.
      because the image changed where no robot is, or a tracked marker was lost):
      the whole image shrunk by ``detect_scale`` (a quarter of the pixels at 0.5),
      corners refined with ``cornerSubPix`` at full resolution in a small window
      each; a recently seen marker that the small image misses is looked for at
      full resolution around its last place. ``detect_scale = 1`` scans at full size.
    - **tracking** (the other frames): only the markers seen within the last
      ``full_scan_every`` frames, each in a small full-resolution window around
      its predicted place (last corners + last motion), with detector parameters
      set for that marker's size (one threshold scale, perimeter limits: a tenth
      of a whole-image scan's work per marker). A marker missed there is looked
      for in a wider window; one still missed is lost, and the frame becomes a scan.
      Only the windows are converted to grey.

    ``scan_every`` ≤ 1 scans every frame (no tracking).
    """

    def __init__(self, dictionary: str = 'DICT_4X4_50', detect_scale: float = 0.5, full_scan_every: int = 30,
                 scan_every: int = 1) -> None:
        if not 0.2 <= detect_scale <= 1.0:
            raise ConfigError(f'parameter detect_scale: must be in [0.2, 1], got {detect_scale}')
        if full_scan_every < 0:
            raise ConfigError(f'parameter full_scan_every: must be >= 0, got {full_scan_every}')
        if scan_every < 0:
            raise ConfigError(f'parameter scan_every: must be >= 0, got {scan_every}')
        self._dictionary = aruco_dictionary(dictionary)
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        params.cornerRefinementWinSize = 3
        self._full = cv2.aruco.ArucoDetector(self._dictionary, params)
        # The small image's corners are refined on the full image instead. Its cells are only
        # ~3 px: unwarping each candidate at 8 px per cell (default 4) reads their bits reliably.
        small = cv2.aruco.DetectorParameters()
        small.perspectiveRemovePixelPerCell = 8
        self._small = cv2.aruco.ArucoDetector(aruco_dictionary(dictionary), small)
        # Windows: parameters set per window for the marker expected there (see _window_params).
        # Their corners are refined afterwards with cornerSubPix to 0.01 px, as the small scan's.
        self._window_params = cv2.aruco.DetectorParameters()
        self._window = cv2.aruco.ArucoDetector(self._dictionary, self._window_params)
        self._cells = self._dictionary.markerSize + 2  # cells across a marker, its black border included
        self.detect_scale = detect_scale
        self.full_scan_every = full_scan_every
        self.scan_every = scan_every
        self._criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 20, 0.01)
        self._last: dict[int, _Seen] = {}
        self._frames = 0
        self.last_was_full = False
        self.last_mode = ''  # 'full', 'scan' or 'tracking'
        self.last_recovered: list[int] = []  # ids the last frame found in a full-resolution window

    def reset(self) -> None:
        """Forget the markers seen so far; the next frame is a full scan."""
        self._last = {}
        self._frames = 0

    def detect_full(self, gray: np.ndarray) -> list[MarkerDetection]:
        """Detect every marker at full resolution (no state used or changed)."""
        return self._run(self._full, gray, 1.0)

    def detect(self, image: np.ndarray, skip: frozenset[int] | set[int] = frozenset(),
               scan: bool = False) -> list[MarkerDetection]:
        """Detect the markers of this frame (BGR or grey image).

        ``skip``: ids not to look for in windows on tracking frames (the corner markers
        once calibrated); ``scan``: scan the whole image on this frame.
        """
        self._frames += 1
        k = self._frames - 1
        full = k == 0 or (self.full_scan_every > 0 and k % self.full_scan_every == 0)
        scan = scan or self.scan_every <= 1 or k % self.scan_every == 0
        self.last_recovered = []
        found: list[MarkerDetection] = []
        if not (full or scan):
            found, lost = self._track(image, skip)
            scan = lost  # a marker tracked on the last frame is gone: look everywhere
            self.last_mode = 'tracking'
        if full or scan:
            self.last_recovered = []
            found = self._scan(image, full)
            self.last_mode = 'full' if self.last_was_full else 'scan'
        else:
            self.last_was_full = False
        self._remember(found)
        return found

    # ---------------------------------------------------------------- internals
    def _scan(self, image: np.ndarray, full: bool) -> list[MarkerDetection]:
        """The whole image: at full size, or shrunk with windows for the markers it misses."""
        if full or self.detect_scale >= 1.0:
            self.last_was_full = True
            return self._run(self._full, to_gray(image), 1.0)
        self.last_was_full = False
        found = self._detect_small(image)
        have = {d.marker_id for d in found}
        for marker_id, seen in self._last.items():
            if marker_id not in have:
                again = self._find_in_window(image, seen, wide=True)
                if again is not None:
                    found.append(again)
                    self.last_recovered.append(marker_id)
        return found

    def _track(self, image: np.ndarray, skip: frozenset[int] | set[int]) -> tuple[list[MarkerDetection], bool]:
        """Known markers in their windows; also whether one seen on the last frame was lost."""
        found = []
        lost = False
        for marker_id, seen in self._last.items():
            if marker_id in skip:
                continue
            det = self._find_in_window(image, seen, wide=False)
            if det is None:
                det = self._find_in_window(image, seen, wide=True)
            if det is not None:
                found.append(det)
                self.last_recovered.append(marker_id)
            elif seen.age == 0:
                lost = True
        return found, lost

    def _remember(self, found: list[MarkerDetection]) -> None:
        # Markers not seen are still looked for around their last place for a while.
        memory = self.full_scan_every if self.full_scan_every > 0 else 30
        kept = {}
        for m, seen in self._last.items():
            if seen.age + 1 <= memory:
                seen.age += 1
                kept[m] = seen
        for d in found:
            if d.marker_id in kept and kept[d.marker_id].age == 0:
                continue  # seen twice on this frame: the first one is followed
            kept[d.marker_id] = _Seen.of(d, self._last.get(d.marker_id))
        self._last = kept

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

    def _detect_small(self, image: np.ndarray) -> list[MarkerDetection]:
        """The image shrunk by detect_scale (shrunk first, then grey), corners refined at full size."""
        s = self.detect_scale
        small = to_gray(cv2.resize(image, None, fx=s, fy=s, interpolation=cv2.INTER_AREA))
        found = self._run(self._small, small, s)
        win = max(2, round(1.5 / s))
        h, w = image.shape[:2]
        for d in found:
            # cornerSubPix in a grey window around this marker only (no full-size grey image).
            x0 = max(0, math.floor(d.corners[:, 0].min()) - 2 * win - 2)
            y0 = max(0, math.floor(d.corners[:, 1].min()) - 2 * win - 2)
            x1 = min(w, math.ceil(d.corners[:, 0].max()) + 2 * win + 3)
            y1 = min(h, math.ceil(d.corners[:, 1].max()) + 2 * win + 3)
            pts = (d.corners - np.array([x0, y0])).astype(np.float32).reshape(-1, 1, 2)
            cv2.cornerSubPix(to_gray(image[y0:y1, x0:x1]), pts, (win, win), (-1, -1), self._criteria)
            d.corners = pts.reshape(4, 2).astype(np.float64) + np.array([x0, y0], dtype=np.float64)
        return found

    def _find_in_window(self, image: np.ndarray, seen: _Seen, wide: bool) -> MarkerDetection | None:
        """Look for one marker at full resolution around its predicted place.

        Narrow: the last corners moved by the last motion, plus 3/4 of a side, with the
        detector set for this marker's size (one threshold scale, perimeter limits). Wide
        (a retry, a marker missing for some frames, or a scan's miss): 2-4 sides around the
        last place, OpenCV's default threshold scales.
        """
        h, w = image.shape[:2]
        side = seen.side
        age = seen.age
        if wide:
            dx = dy = 0.0
            margin = side * min(4.0, 2.0 + 0.5 * age) + seen.speed * (age + 1)
        else:
            dx, dy = seen.dx * (age + 1), seen.dy * (age + 1)
            margin = 0.75 * side + 0.25 * seen.speed + 4.0
        x0 = max(0, math.floor(seen.x0 + dx - margin))
        y0 = max(0, math.floor(seen.y0 + dy - margin))
        x1 = min(w, math.ceil(seen.x1 + dx + margin))
        y1 = min(h, math.ceil(seen.y1 + dy + margin))
        if x1 - x0 < 8 or y1 - y0 < 8:
            return None
        crop = to_gray(image[y0:y1, x0:x1])
        p = self._window_params
        longest = float(max(x1 - x0, y1 - y0))
        # Perimeter limits relative to the window's longer side (OpenCV's convention): the
        # marker's inner squares and bits are rejected before they are unwarped and read.
        p.minMarkerPerimeterRate = 0.5 * 4 * side / longest
        p.maxMarkerPerimeterRate = min(4.0, 2.0 * 4 * side / longest)
        if wide:
            p.adaptiveThreshWinSizeMin, p.adaptiveThreshWinSizeMax, p.adaptiveThreshWinSizeStep = 3, 23, 10
        else:
            win = int(min(23, max(3, round(2 * side / self._cells) | 1)))
            p.adaptiveThreshWinSizeMin = p.adaptiveThreshWinSizeMax = win
        self._window.setDetectorParameters(p)
        corners, ids, _ = self._window.detectMarkers(crop)
        if ids is None:
            return None
        ex, ey = seen.cx + dx - x0, seen.cy + dy - y0
        best = None
        for c, i in zip(corners, ids.reshape(-1), strict=True):
            if int(i) != seen.marker_id:
                continue
            pts = c.reshape(4, 2)
            d = math.hypot(float(pts[:, 0].mean()) - ex, float(pts[:, 1].mean()) - ey)
            if best is None or d < best[0]:
                best = (d, pts)
        if best is None:
            return None
        pts = np.ascontiguousarray(best[1], dtype=np.float32).reshape(-1, 1, 2)
        cv2.cornerSubPix(crop, pts, (3, 3), (-1, -1), self._criteria)
        return MarkerDetection(seen.marker_id,
                               pts.reshape(4, 2).astype(np.float64) + np.array([x0, y0], dtype=np.float64))


class _Seen:
    """What the detector keeps of a marker between frames: where, how big, how it moved."""

    __slots__ = ('age', 'cx', 'cy', 'dx', 'dy', 'marker_id', 'side', 'speed', 'x0', 'x1', 'y0', 'y1')

    def __init__(self, det: MarkerDetection, dx: float, dy: float) -> None:
        c = det.corners
        self.marker_id = det.marker_id
        self.age = 0  # frames since it was seen
        self.x0, self.y0 = float(c[:, 0].min()), float(c[:, 1].min())
        self.x1, self.y1 = float(c[:, 0].max()), float(c[:, 1].max())
        self.cx, self.cy = float(c[:, 0].mean()), float(c[:, 1].mean())
        self.side = max(8.0, 0.25 * sum(math.hypot(*(c[k] - c[k - 1])) for k in range(4)))
        self.dx, self.dy = dx, dy  # pixels per frame of its centre
        self.speed = math.hypot(dx, dy)

    @classmethod
    def of(cls, det: MarkerDetection, prev: _Seen | None) -> _Seen:
        """A new sighting; its motion from the previous one when that was at most 2 frames ago."""
        c = det.corners
        if prev is None or prev.age > 3:  # prev.age already counts this frame
            return cls(det, 0.0, 0.0)
        n = prev.age
        return cls(det, (float(c[:, 0].mean()) - prev.cx) / n, (float(c[:, 1].mean()) - prev.cy) / n)


def to_gray(image: np.ndarray) -> np.ndarray:
    """A grey image from a BGR one (a grey one as it is)."""
    return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)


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
