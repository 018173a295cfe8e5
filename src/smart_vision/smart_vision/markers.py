"""ArUco marker detection (windows around known markers, whole-image scans now and then), and markers → poses."""

from __future__ import annotations

from dataclasses import dataclass
import math

import cv2
import numpy as np

from smart_vision.calibration import parallax_correct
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
      ``check_every``-th frame otherwise, and whenever the caller asks, e.g.
      because the image changed where no robot is, or when a tracked marker was lost):
      the whole image shrunk by ``detect_scale`` (a quarter of the pixels at 0.5),
      corners refined with ``cornerSubPix`` at full resolution in a small window each;
      a recently seen marker that the small image misses is looked for at full
      resolution around its last place. ``detect_scale = 1`` scans at full size.
    - **tracking** (the other frames): only the markers seen within the last
      ``full_scan_every`` frames. One seen on the last frame is *followed* without the
      detector, all of them in one grey mosaic of small tiles (:meth:`_follow_all`): a
      still marker whose tile has not changed keeps its corners; otherwise its predicted
      corners (last corners + last motion) are refined with ``cornerSubPix`` and kept when
      they moved less than ``FOLLOW_PX``, the sides kept their length and the square reads
      as its id. The others (and a followed one that fails a check) are looked for in a
      small full-resolution window around the predicted place, with detector parameters set
      for that marker's size (one threshold scale, perimeter limits: a tenth of a
      whole-image scan's work per marker). A marker missed in its window is looked for
      in a wider one; one still missed is lost, and the frame becomes a scan. Only the
      tiles and windows are converted to grey.

    ``scan_every`` ≤ 1 scans every frame (no tracking).
    """

    def __init__(self, dictionary: str = 'DICT_4X4_50', detect_scale: float = 0.5, full_scan_every: int = 30,
                 scan_every: int = 1, check_every: int = 60) -> None:
        if not 0.2 <= detect_scale <= 1.0:
            raise ConfigError(f'parameter detect_scale: must be in [0.2, 1], got {detect_scale}')
        if full_scan_every < 0:
            raise ConfigError(f'parameter full_scan_every: must be >= 0, got {full_scan_every}')
        if scan_every < 0:
            raise ConfigError(f'parameter scan_every: must be >= 0, got {scan_every}')
        if check_every < 0:
            raise ConfigError(f'parameter check_every: must be >= 0, got {check_every}')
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
        self.check_every = check_every
        self._criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 20, 0.01)
        self._last: dict[int, _Seen] = {}
        self._frames = 0
        self.last_was_full = False
        self.last_mode = ''  # 'full', 'scan' or 'tracking'
        self.last_recovered: list[int] = []  # ids the last frame found in (or unchanged in) a full-resolution window
        self.last_unchanged: list[int] = []  # ids whose tile had not changed: corners kept
        self._crops: dict[int, tuple[int, int, np.ndarray]] = {}  # this frame's tiles of still markers, by id
        self._bits: dict[int, np.ndarray] = {}  # each id's cells (border included), True = white, row by row
        self._expected: dict[tuple[int, ...], np.ndarray] = {}  # the cells of a list of ids, stacked
        # Where a square is sampled when it is read (_read_ids): 2 x 2 samples per cell, at a quarter
        # and three quarters of it, as weights of its corners TL, TR, BR, BL (bilinear), row by row.
        u = (np.arange(2 * self._cells) + 0.5) / (2 * self._cells)
        v, u = np.repeat(u, u.size), np.tile(u, u.size)
        self._sample_weights = np.column_stack(((1 - u) * (1 - v), u * (1 - v), u * v, (1 - u) * v)).astype(np.float32)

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
        check = self.check_every > 0 and k % self.check_every == 0
        # While a wanted marker is missing: a whole-image scan every scan_every frames, at full size
        # every full_scan_every frames (markers too small for the shrunk image). While all are
        # tracked, nothing new can appear where the image did not change (the caller's scan): only
        # a shrunk scan every check_every frames, which still reports markers seen twice and
        # unknown ids.
        full = k == 0 or (periodic and missing)
        scan = (scan or self.scan_every <= 1 or (missing and k % self.scan_every == 0)
                or (periodic if missing else check))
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
        followed = self._follow_all(image, [s for m, s in self._last.items() if s.age == 0 and m not in skip])
        for marker_id, seen in self._last.items():
            if marker_id in skip:
                continue
            if marker_id in followed:
                det, unchanged = followed[marker_id]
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
            prev = self._last.get(d.marker_id)
            if d.marker_id in kept and kept[d.marker_id].age == 0:
                continue  # seen twice on this frame: the first one is followed
            if prev is not None and prev.det is d and prev.age == 1:
                prev.still(self._crops.get(d.marker_id))  # kept its corners: what _Seen(d, prev) would be
                kept[d.marker_id] = prev
                continue
            kept[d.marker_id] = _Seen(d, prev, self._crops.get(d.marker_id))
        self._last = kept

    def _follow_all(self, image: np.ndarray, seens: list[_Seen]) -> dict[int, tuple[MarkerDetection, bool]]:
        """The markers seen on the last frame, without the detector, all at once: id -> (detection, unchanged).

        Each marker gets a square tile of the image around its predicted box (last corners +
        last motion); the tiles are stacked into one grey mosaic (one copy, one conversion), so
        the steps below are a few calls for all markers instead of a dozen per marker (each
        OpenCV or numpy call costs 5-20 us here, more when the core has idled between frames):

        - **unchanged**: a marker whose corners moved less than ``STILL_MOVE`` when last measured
          keeps that tile as its reference; if its new tile (same place) has at most
          ``STILL_PIXELS`` pixels changed by more than ``STILL_LEVEL`` grey levels (a 0.1 px
          shift changes hundreds along the edges, noise of a few levels almost none), it keeps
          its corners;
        - **followed**: the others' predicted corners are refined with one ``cornerSubPix``, as
          the detector's would be, and kept if each moved less than ``FOLLOW_PX`` from its
          prediction, the sides are within ``FOLLOW_SIDE`` of the last ones, and the square
          read through them (:meth:`_read_ids`) carries the marker's id with every bit and its
          black border right.

        A marker missing here (tile outside the image, a check failed) is looked for in a window.
        """
        if not seens:
            return {}
        t, still, moving = self._place_tiles(image, seens)
        tiles = still + moving
        if not tiles:
            return {}
        gray = to_gray(np.concatenate([image[y0:y0 + t, x0:x0 + t] for _, x0, y0 in tiles]))
        out, changed = self._keep_unchanged(gray, still, t)
        measure = list(range(len(still), len(tiles))) + changed  # tile indices to refine
        if not measure:
            return out
        passed = self._refine(gray, tiles, measure, t)
        if not passed:
            return out
        reads = self._read_ids(gray, [c for _, c in passed], [tiles[k][0].marker_id for k, _ in passed])
        for (k, corners), ok in zip(passed, reads, strict=True):
            if not ok:
                continue
            s, x0, y0 = tiles[k]
            oy = k * t - y0
            det = MarkerDetection(s.marker_id, np.array([(gx + x0, gy - oy) for gx, gy in corners], dtype=np.float64))
            out[s.marker_id] = (det, False)
            # Only a marker that hardly moved may be still on the next frame: its tile is kept to
            # compare with (a view of this frame's mosaic).
            if all(abs(gx + x0 - lx) < STILL_MOVE and abs(gy - oy - ly) < STILL_MOVE
                   for (gx, gy), (lx, ly) in zip(corners, s.pts, strict=True)):
                self._crops[s.marker_id] = (x0, y0, gray[k * t:(k + 1) * t])
        return out

    @staticmethod
    def _place_tiles(image: np.ndarray, seens: list[_Seen]
                     ) -> tuple[int, list[tuple[_Seen, int, int]], list[tuple[_Seen, int, int]]]:
        """The tile side, and (marker, tile x0, y0) of the still markers and of the others.

        A still marker is one with a reference tile (kept when it last hardly moved) that still
        holds its predicted box; the others get a tile around their predicted box, if it is
        inside the image. One side for all (a multiple of 8, so that it rarely changes).
        """
        h, w = image.shape[:2]
        m = math.ceil(FOLLOW_PX) + 5  # cornerSubPix's window (3), a pixel of drift, a pixel more
        size = max(max(s.x1 - s.x0, s.y1 - s.y0) for s in seens)
        t = 8 * math.ceil((math.ceil(size) + 2 * m + 2) / 8)
        still, moving = [], []
        for s in seens:
            ref = s.ref
            bx0, by0 = s.x0 + s.dx, s.y0 + s.dy
            if (ref is not None and ref[2].shape[0] == t and ref[0] + m <= bx0 and ref[1] + m <= by0
                    and s.x1 + s.dx <= ref[0] + t - m - 1 and s.y1 + s.dy <= ref[1] + t - m - 1):
                still.append((s, ref[0], ref[1]))
                continue
            x0, y0 = math.floor(bx0) - m, math.floor(by0) - m
            if x0 >= 0 and y0 >= 0 and x0 + t <= w and y0 + t <= h:
                moving.append((s, x0, y0))
        return t, still, moving

    def _keep_unchanged(self, gray: np.ndarray, still: list[tuple[_Seen, int, int]], t: int
                        ) -> tuple[dict[int, tuple[MarkerDetection, bool]], list[int]]:
        """The still markers whose tile hardly changed keep their corners; the indices of the others."""
        out: dict[int, tuple[MarkerDetection, bool]] = {}
        measure: list[int] = []
        if not still:
            return out, measure
        refs = np.concatenate([s.ref[2] for s, _, _ in still])
        moved = cv2.compare(cv2.absdiff(gray[:len(still) * t], refs), STILL_LEVEL, cv2.CMP_GT)
        # Per tile the sum of its moved pixels (255 each), in one call.
        sums = cv2.reduce(moved.reshape(len(still), -1), 1, cv2.REDUCE_SUM, dtype=cv2.CV_32S).ravel().tolist()
        for k, ((s, _, _), n) in enumerate(zip(still, sums, strict=True)):
            if n <= 255 * STILL_PIXELS:
                out[s.marker_id] = (s.det, True)
                self._crops[s.marker_id] = s.ref
            else:
                measure.append(k)
        return out, measure

    def _refine(self, gray: np.ndarray, tiles: list[tuple[_Seen, int, int]], measure: list[int], t: int
                ) -> list[tuple[int, list[list[float]]]]:
        """(tile index, corners in mosaic coordinates) of the markers whose refined corners pass the checks.

        The predicted corners of all of them in one ``cornerSubPix``; kept when each moved less than
        ``FOLLOW_PX`` from its prediction and every side is within ``FOLLOW_SIDE`` of the last one.
        """
        pred = []
        for k in measure:
            s, x0, y0 = tiles[k]
            oy = k * t - y0
            pred.extend((px + s.dx - x0, py + s.dy + oy) for px, py in s.pts)
        pts = np.array(pred, dtype=np.float32).reshape(-1, 1, 2)
        cv2.cornerSubPix(gray, pts, (3, 3), (-1, -1), self._criteria)
        got = pts.reshape(-1, 2).tolist()
        passed = []
        for j, k in enumerate(measure):
            s = tiles[k][0]
            corners = got[4 * j:4 * j + 4]
            if all(abs(gx - px) <= FOLLOW_PX and abs(gy - py) <= FOLLOW_PX
                   for (gx, gy), (px, py) in zip(corners, pred[4 * j:4 * j + 4], strict=True)):
                limit = FOLLOW_SIDE * s.side
                if all(abs(math.hypot(corners[i - 3][0] - corners[i][0], corners[i - 3][1] - corners[i][1]) - s.side)
                       <= limit for i in range(4)):
                    passed.append((k, corners))
        return passed

    def _read_ids(self, gray: np.ndarray, corners: list[list[list[float]]], ids: list[int]) -> list[bool]:
        """Whether each square with these corners (in ``gray``) shows its marker of ``ids``, unrotated.

        Each cell is read as the mean of four samples at a quarter and three quarters of it
        (its edges blur into the neighbours), thresholded halfway between the square's darkest
        and lightest cell; every cell, the black border included, must match. All squares in
        one ``remap``: the sample points are interpolated between the four corners (bilinear;
        a marker's perspective is negligible over its few dozen pixels).
        """
        n = self._cells
        c = np.array(corners, dtype=np.float32)  # (k, 4, 2)
        at = np.matmul(self._sample_weights, c).reshape(len(ids) * 2 * n, 2 * n, 2)
        samples = cv2.remap(gray, at, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        cells = cv2.resize(samples, (n, len(ids) * n), interpolation=cv2.INTER_AREA).reshape(len(ids), n * n)
        lo, hi = cells.min(axis=1).astype(np.int16), cells.max(axis=1).astype(np.int16)
        bits = 2 * cells.astype(np.int16) > (lo + hi)[:, None]
        key = tuple(ids)
        expected = self._expected.get(key)
        if expected is None:  # the same markers frame after frame: their stacked cells once
            expected = self._expected[key] = np.array([self._bits_of(i) for i in ids])
            if len(self._expected) > 64:
                self._expected = {key: expected}
        return ((hi - lo >= FOLLOW_CONTRAST) & (bits == expected).all(axis=1)).tolist()

    def _bits_of(self, marker_id: int) -> np.ndarray:
        """Marker ``marker_id``'s cells (border included), True = white, row by row."""
        bits = self._bits.get(marker_id)
        if bits is None:
            bits = cv2.aruco.generateImageMarker(self._dictionary, marker_id, self._cells, 1).reshape(-1) > 127
            self._bits[marker_id] = bits
        return bits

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
        return MarkerDetection(seen.marker_id, corners)


class _Seen:
    """What the detector keeps of a marker between frames: where, how big, how it moved."""

    __slots__ = ('age', 'cx', 'cy', 'det', 'dx', 'dy', 'marker_id', 'pts', 'ref', 'side', 'speed', 'x0', 'x1', 'y0',
                 'y1')

    def __init__(self, det: MarkerDetection, prev: _Seen | None = None,
                 ref: tuple[int, int, np.ndarray] | None = None) -> None:
        self.det = det
        self.ref = ref  # (x0, y0, grey tile) of the frame its corners were measured in when still, or None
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

    def still(self, ref: tuple[int, int, np.ndarray] | None) -> None:
        """Seen again on this frame with the same corners (its tile had not changed): no motion."""
        self.age = 0
        self.dx = self.dy = self.speed = 0.0
        self.ref = ref


STILL_LEVEL = 15  # grey levels: a pixel of a marker's box that changed by more has moved
STILL_PIXELS = 8  # a box with more moved pixels is measured again
STILL_MOVE = 0.15  # pixels: a followed marker whose corners moved less gets a box to compare the next frame with
FOLLOW_PX = 1.0  # largest corner move from its prediction when a marker is followed (well inside cornerSubPix's reach)
FOLLOW_SIDE = 0.06  # largest change of a side's length (fraction) between frames when a marker is followed
FOLLOW_CONTRAST = 40.0  # grey levels between a followed marker's darkest and lightest cell, at least


def to_gray(image: np.ndarray) -> np.ndarray:
    """A grey image from a BGR one (a grey one as it is)."""
    return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)


# A marker's mean corner, the sum of its two x-parallel sides (TL -> TR, BL -> BR) and of its two
# y-parallel sides (BL -> TL, BR -> TR), as weights of the corners TL, TR, BR, BL.
_POSE_ROWS = np.array([[0.25, 0.25, 0.25, 0.25], [-1.0, 1.0, 1.0, -1.0], [1.0, 1.0, -1.0, -1.0]])


def marker_poses(floor_corners: np.ndarray, heights: np.ndarray,
                 camera_position: tuple[float, float, float]) -> np.ndarray:
    """(n, 3) robot x, y, theta from their markers' (n, 4, 2) corners where the rays meet the floor.

    The marker is centred on the robot's top with its +x (corner 0 → 1) along the heading.
    Pulled toward the camera's nadir for its height (``calibration.parallax_correct``) the
    four corners form the marker's square in its own plane; the pull scales the square about
    the nadir, so it moves the mean and leaves the sides' direction. Position: the mean of the
    corners, pulled; heading: the mean direction of the two x-parallel sides and of the two
    y-parallel sides turned by -90°. All markers in one product (numpy's per-call cost
    dominates on four points).
    """
    q = np.matmul(_POSE_ROWS, floor_corners)  # (n, 3, 2): mean, x-parallel sides, y-parallel sides
    xy = parallax_correct(q[:, 0], heights, camera_position)
    theta = np.arctan2(q[:, 1, 1] - q[:, 2, 0], q[:, 1, 0] + q[:, 2, 1])
    return np.column_stack((xy, theta))
