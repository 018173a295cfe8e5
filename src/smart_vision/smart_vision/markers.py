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

    - **full scan** (the first frame, after :meth:`reset`, and every
      ``full_scan_every``-th frame while a wanted marker is missing): the whole grey
      image at full resolution; finds markers too small for the downscaled image.
    - **scan** (every ``scan_every``-th frame while a wanted marker is missing, every
      ``full_scan_every``-th frame otherwise, and whenever the caller asks, e.g.
      because the image changed where no robot is, or when a tracked marker was lost):
      the whole image shrunk by ``detect_scale`` (a quarter of the pixels at 0.5),
      corners refined with ``cornerSubPix`` at full resolution in a small window each;
      a recently seen marker that the small image misses is looked for at full
      resolution around its last place. ``detect_scale = 1`` scans at full size.
    - **tracking** (the other frames): only the markers seen within the last
      ``full_scan_every`` frames. One seen on the last frame is *followed* without the
      detector (:meth:`_follow`): a marker whose box has not changed since its corners
      were measured keeps them; otherwise its predicted corners (last corners + last
      motion) are refined with ``cornerSubPix`` and kept when they moved less than
      ``FOLLOW_PX``, the sides kept their length and the square reads as its id. The
      others (and a followed one that fails a check) are looked for in a small
      full-resolution window around the predicted place, with detector parameters set
      for that marker's size (one threshold scale, perimeter limits: a tenth of a
      whole-image scan's work per marker). A marker missed in its window is looked for
      in a wider one; one still missed is lost, and the frame becomes a scan. Only the
      boxes and windows are converted to grey.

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
        self.last_recovered: list[int] = []  # ids the last frame found in (or unchanged in) a full-resolution window
        self.last_unchanged: list[int] = []  # ids whose window had not changed: corners kept
        self._crops: dict[int, tuple[int, int, np.ndarray]] = {}  # this frame's measured boxes, by id
        self._bits: dict[int, bytes] = {}  # each id's cells (border included), 255 = white, row by row
        # Where a marker's corners go when it is read (_reads_as): 2 x 2 samples per cell, corners in
        # pixel-centre coordinates, so the square's edge lies half a pixel before sample 0.
        size = 2 * self._cells
        self._square_dst = np.array([[0, 0], [size, 0], [size, size], [0, size]], dtype=np.float32) - 0.5

    def reset(self) -> None:
        """Forget the markers seen so far; the next frame is a full scan."""
        self._last = {}
        self._frames = 0

    def detect_full(self, gray: np.ndarray) -> list[MarkerDetection]:
        """Detect every marker at full resolution (no state used or changed)."""
        return self._run(self._full, gray, 1.0)

    def detect(self, image: np.ndarray, skip: frozenset[int] | set[int] = frozenset(),
               scan: bool = False, wanted: frozenset[int] | set[int] | None = None) -> list[MarkerDetection]:
        """Detect the markers of this frame (BGR or grey image).

        ``skip``: ids not to look for in windows on tracking frames (the corner markers
        once calibrated); ``scan``: scan the whole image on this frame; ``wanted``: the ids
        that can be found (the robots' markers): while every one of them is tracked, the
        ``scan_every`` scans are skipped, there is nothing new to find (the full scans still
        run). None: scan every ``scan_every`` frames regardless.
        """
        self._frames += 1
        k = self._frames - 1
        missing = wanted is None or any(m not in self._last or self._last[m].age > 0 for m in wanted)
        periodic = self.full_scan_every > 0 and k % self.full_scan_every == 0
        # While a wanted marker is missing: a whole-image scan every scan_every frames, at full size
        # every full_scan_every frames (markers too small for the shrunk image). While all are
        # tracked, nothing new can appear: only a shrunk scan every full_scan_every frames, which
        # still reports markers seen twice and unknown ids.
        full = k == 0 or (periodic and missing)
        scan = scan or self.scan_every <= 1 or (missing and k % self.scan_every == 0) or periodic
        self.last_recovered = []
        self.last_unchanged = []
        self._crops = {}
        found: list[MarkerDetection] = []
        if not (full or scan):
            found, lost = self._track(image, skip)
            scan = lost  # a marker tracked on the last frame is gone: look everywhere
            self.last_mode = 'tracking'
        if full or scan:
            self.last_recovered = []
            self.last_unchanged = []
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
            if seen.age == 0:
                det, unchanged = self._follow(image, seen)
                if det is not None:
                    found.append(det)
                    self.last_recovered.append(marker_id)
                    if unchanged:
                        self.last_unchanged.append(marker_id)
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
            kept[d.marker_id] = _Seen(d, self._last.get(d.marker_id), self._crops.get(d.marker_id))
        self._last = kept

    def _follow(self, image: np.ndarray, seen: _Seen) -> tuple[MarkerDetection | None, bool]:
        """A marker seen on the last frame, without the detector: its corners followed (~0.04 ms).

        One grey crop around its box and its predicted corners. Unchanged box (fewer than
        ``STILL_PIXELS`` pixels moved by more than ``STILL_LEVEL`` grey levels; a 0.1 px shift
        moves hundreds along the edges, noise of a few levels almost none): the same corners.
        Otherwise the predicted corners (last corners moved by the last motion) are refined with
        ``cornerSubPix`` as the detector's would be, and kept only if each moved less than
        ``FOLLOW_PX`` from its prediction, the sides are within ``FOLLOW_SIDE`` of the last ones
        and the square read through them carries this marker's id with every bit and its black
        border right. (None, False) when not followed: the caller looks in a window.
        """
        h, w = image.shape[:2]
        # Plain floats: numpy's per-call cost dominates on four points.
        sx, sy = seen.dx, seen.dy
        pred = [(px + sx, py + sy) for px, py in seen.pts]
        m = math.ceil(FOLLOW_PX) + 4  # cornerSubPix's window (3) and one pixel more around each corner
        x0, y0 = math.floor(seen.x0 + sx) - m, math.floor(seen.y0 + sy) - m
        x1, y1 = math.ceil(seen.x1 + sx) + m + 1, math.ceil(seen.y1 + sy) + m + 1
        ref = seen.ref
        if ref is not None:
            rx, ry, box = ref
            x0, y0 = min(x0, rx), min(y0, ry)
            x1, y1 = max(x1, rx + box.shape[1]), max(y1, ry + box.shape[0])
        if x0 < 0 or y0 < 0 or x1 > w or y1 > h:
            return None, False
        crop = to_gray(image[y0:y1, x0:x1])
        if ref is not None:
            rh, rw = box.shape
            now = crop[ry - y0:ry - y0 + rh, rx - x0:rx - x0 + rw]
            if cv2.countNonZero(cv2.compare(cv2.absdiff(now, box), STILL_LEVEL, cv2.CMP_GT)) <= STILL_PIXELS:
                self._crops[seen.marker_id] = ref
                return seen.det, True
        pts = np.array([(px - x0, py - y0) for px, py in pred], dtype=np.float32).reshape(-1, 1, 2)
        cv2.cornerSubPix(crop, pts, (3, 3), (-1, -1), self._criteria)
        local = pts.reshape(4, 2)
        got = local.tolist()
        for (gx, gy), (px, py) in zip(got, pred, strict=True):
            if abs(gx + x0 - px) > FOLLOW_PX or abs(gy + y0 - py) > FOLLOW_PX:
                return None, False
        limit = FOLLOW_SIDE * seen.side
        for k in range(4):
            (ux, uy), (vx, vy) = got[k], got[k - 3]
            if abs(math.hypot(vx - ux, vy - uy) - seen.side) > limit:
                return None, False
        if not self._reads_as(crop, local, seen.marker_id):
            return None, False
        corners = local.astype(np.float64) + np.array([x0, y0], dtype=np.float64)
        self._crops[seen.marker_id] = self._box(crop, x0, y0, x1, y1, corners)
        return MarkerDetection(seen.marker_id, corners), False

    def _reads_as(self, gray: np.ndarray, corners: np.ndarray, marker_id: int) -> bool:
        """Whether the square with these corners (float32, in ``gray``) shows marker ``marker_id``, unrotated.

        Each cell is read as the mean of four samples at a quarter and three quarters of it
        (its edges blur into the neighbours), thresholded halfway between the darkest and the
        lightest cell; every cell, the black border included, must match.
        """
        n = self._cells
        warp = cv2.getPerspectiveTransform(corners, self._square_dst)
        samples = cv2.warpPerspective(gray, warp, (2 * n, 2 * n), flags=cv2.INTER_LINEAR)
        cells = cv2.resize(samples, (n, n), interpolation=cv2.INTER_AREA)
        lo, hi, _, _ = cv2.minMaxLoc(cells)
        if hi - lo < FOLLOW_CONTRAST:
            return False
        _, bits = cv2.threshold(cells, 0.5 * (lo + hi), 255, cv2.THRESH_BINARY)
        expected = self._bits.get(marker_id)
        if expected is None:
            expected = cv2.aruco.generateImageMarker(self._dictionary, marker_id, n, 1).tobytes()
            self._bits[marker_id] = expected
        return bits.tobytes() == expected

    @staticmethod
    def _box(crop: np.ndarray, x0: int, y0: int, x1: int, y1: int,
             corners: np.ndarray) -> tuple[int, int, np.ndarray]:
        """The marker's box (+3 px) in ``crop`` (whose top left is x0, y0): what later frames compare with."""
        xs, ys = corners.T.tolist()
        bx0, by0 = max(x0, math.floor(min(xs)) - 3), max(y0, math.floor(min(ys)) - 3)
        bx1, by1 = min(x1, math.ceil(max(xs)) + 4), min(y1, math.ceil(max(ys)) + 4)
        return bx0, by0, crop[by0 - y0:by1 - y0, bx0 - x0:bx1 - x0].copy()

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
            margin = 0.5 * side + 0.25 * seen.speed + 4.0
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
        for c, i in zip(corners, ids.reshape(-1).tolist(), strict=True):
            if i != seen.marker_id:
                continue
            (ax, ay), (bx, by), (cx, cy), (dx_, dy_) = c.reshape(4, 2).tolist()
            d = math.hypot(0.25 * (ax + bx + cx + dx_) - ex, 0.25 * (ay + by + cy + dy_) - ey)
            if best is None or d < best[0]:
                best = (d, c)
        if best is None:
            return None
        pts = np.ascontiguousarray(best[1], dtype=np.float32).reshape(-1, 1, 2)
        cv2.cornerSubPix(crop, pts, (3, 3), (-1, -1), self._criteria)
        corners = pts.reshape(4, 2).astype(np.float64) + np.array([x0, y0], dtype=np.float64)
        # The marker's box (+3 px) as measured: the next frames compare with it (_follow).
        self._crops[seen.marker_id] = self._box(crop, x0, y0, x1, y1, corners)
        return MarkerDetection(seen.marker_id, corners)


class _Seen:
    """What the detector keeps of a marker between frames: where, how big, how it moved."""

    __slots__ = ('age', 'cx', 'cy', 'det', 'dx', 'dy', 'marker_id', 'pts', 'ref', 'side', 'speed', 'x0', 'x1', 'y0',
                 'y1')

    def __init__(self, det: MarkerDetection, prev: _Seen | None = None,
                 ref: tuple[int, int, np.ndarray] | None = None) -> None:
        self.det = det
        self.ref = ref  # (x0, y0, grey box) of the frame its corners were measured in, or None
        # Plain floats: numpy's per-call cost dominates on four points.
        self.pts = det.corners.tolist()
        (ax, ay), (bx, by), (cx, cy), (dx, dy) = self.pts
        self.marker_id = det.marker_id
        self.age = 0  # frames since it was seen
        self.x0, self.x1 = min(ax, bx, cx, dx), max(ax, bx, cx, dx)
        self.y0, self.y1 = min(ay, by, cy, dy), max(ay, by, cy, dy)
        self.cx, self.cy = 0.25 * (ax + bx + cx + dx), 0.25 * (ay + by + cy + dy)
        self.side = max(8.0, 0.25 * (math.hypot(bx - ax, by - ay) + math.hypot(cx - bx, cy - by)
                                     + math.hypot(dx - cx, dy - cy) + math.hypot(ax - dx, ay - dy)))
        # Pixels per frame of its centre, from the previous sighting when that was at most 3 frames ago
        # (prev.age already counts this frame).
        self.dx = self.dy = 0.0
        if prev is not None and 1 <= prev.age <= 3:
            self.dx, self.dy = (self.cx - prev.cx) / prev.age, (self.cy - prev.cy) / prev.age
        self.speed = math.hypot(self.dx, self.dy)


STILL_LEVEL = 15  # grey levels: a pixel of a marker's box that changed by more has moved
STILL_PIXELS = 8  # a box with more moved pixels is measured again
FOLLOW_PX = 1.0  # largest corner move from its prediction when a marker is followed (well inside cornerSubPix's reach)
FOLLOW_SIDE = 0.06  # largest change of a side's length (fraction) between frames when a marker is followed
FOLLOW_CONTRAST = 40.0  # grey levels between a followed marker's darkest and lightest cell, at least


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
    return pose_from_floor_corners(marker_floor_corners(corners_px, calibration, height, camera_position))


def pose_from_floor_corners(c: np.ndarray) -> tuple[float, float, float]:
    """Robot (x, y, theta) from its marker's four corners in the marker's plane (arena x, y)."""
    x, y = c.mean(axis=0)
    v = (c[1] - c[0]) + (c[2] - c[3])
    # The y-parallel sides, turned by -90°, give two more estimates of +x.
    u = (c[0] - c[3]) + (c[1] - c[2])
    v = v + np.array([u[1], -u[0]])
    theta = math.atan2(v[1], v[0])
    return float(x), float(y), float(theta)


def poses_from_floor_corners(c: np.ndarray) -> np.ndarray:
    """:func:`pose_from_floor_corners` for (n, 4, 2) corners at once: (n, 3) x, y, theta."""
    xy = c.mean(axis=1)
    v = (c[:, 1] - c[:, 0]) + (c[:, 2] - c[:, 3])
    u = (c[:, 0] - c[:, 3]) + (c[:, 1] - c[:, 2])
    vx, vy = v[:, 0] + u[:, 1], v[:, 1] - u[:, 0]
    return np.column_stack((xy, np.arctan2(vy, vx)))
