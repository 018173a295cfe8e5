"""Is the calibration in use still right? The corner markers watched, the verdict for /diagnostics (no ROS).

Once calibrated, the corner markers are no longer looked for between scans
(a tracking frame skips them). :class:`CalibrationHealth` looks for each one
every ``WATCH_PERIOD`` seconds of capture time, and on every frame where the
image changed where no robot is, in a window around where the calibration
put it (a detector run on a small grey crop, ~0.3 ms a marker; a marker whose
tile did not change since the last look keeps its corners, ~20 us):

- a marker not found there is *missing* (covered, or out of view): named at
  once; the calibration stays (the floor map does not need it);
- a marker found more than ``moved_px`` (mean over its corners) from where it
  was at calibration, on ``MOVED_CONFIRM`` looks in a row (the next frames: a
  marker off its place is looked at again at once), means the camera moved
  (bumped) since: every robot pose would be off, so the world is marked
  ``CAMERA_NOT_CALIBRATED`` (already from the first look) until a
  recalibration (``~/calibrate``) clears it;
- the corners found give the reprojection error against the calibration's
  model (the camera pose with the lens, else the homography), in pixels.

With the lens check of the calibration (:mod:`lens_check`) it gives the status
``vision: calibration`` (:meth:`status`): level, message, key-values, and the
world's reason. Before a calibration it names the corner markers the last
scans did not see.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import cv2
import numpy as np

from smart_common.arena import ArenaConfig
from smart_common.camera_pose import rpy_of
from smart_common.floor import marker_floor_corners
from smart_common.reasons import Reason
from smart_vision.calibration import Calibration, pose_projection
from smart_vision.markers import MarkerDetection, MarkerDetector

WATCH_PERIOD = 0.5  # s of capture time between looks at the corner markers
MOVED_CONFIRM = 2  # checks in a row a marker must be off its place before the camera counts as moved
MARKER_SCALE_WARN = 0.03  # robot markers measuring this much off their size (fraction) are a warning
TILE_MARGIN = 4  # px around a marker's corners in the tile compared from one look to the next
TILE_LEVEL = 15  # grey levels a tile's pixel must change by to count (camera noise: 2-4)
TILE_PIXELS = 8  # changed pixels a tile may have and still be the same (a 0.1 px shift changes hundreds)
WINDOW_MARGIN = 1.0  # the window around a marker's calibrated place: its side this much on each side (>= 24 px)
OK, WARN, ERROR = 0, 1, 2
STATUS_NAME = 'vision: calibration'


@dataclass(frozen=True)
class CornerCheck:
    """One look at the corner markers: those found (id → corners), those missing, how far each moved (px)."""

    found: dict[int, np.ndarray]
    missing: tuple[int, ...]
    shift_px: dict[int, float]
    reprojection_px: float | None  # RMS over the corners found against the calibration's model


@dataclass(frozen=True)
class CalibrationStatus:
    """The status ``vision: calibration``: level (0 OK, 1 WARN, 2 ERROR), message, key-values, world reason."""

    level: int
    message: str
    values: tuple[tuple[str, str], ...]
    reason: Reason


class CalibrationHealth:
    """The corner markers watched against the calibration in use, and the calibration's status.

    ``lens_limit``: largest implied floor error (m, 95th percentile) of the lens check before the
    lens counts as uncalibrated; ``moved_px``: how far a corner marker may move in the image.
    """

    def __init__(self, arena: ArenaConfig, detector: MarkerDetector, lens_limit: float, moved_px: float,
                 intrinsics_file: str = '') -> None:
        self.arena = arena
        self._detector = detector
        self.lens_limit = lens_limit
        self.moved_px = moved_px
        self.intrinsics_file = intrinsics_file
        self._corner_ids = tuple(sorted(arena.corner_positions))
        self._calibration: Calibration | None = None
        self._expected: dict[int, np.ndarray] = {}
        self._model: dict[int, np.ndarray] = {}  # the calibration's model of the corner markers' pixels
        self._last_check = -math.inf
        self._off: dict[int, int] = {}  # checks in a row each marker was off its place
        # Per marker the grey tile of its last look, its box (x0, y0, x1, y1) and its corners then.
        self._tiles: dict[int, tuple[tuple[int, int, int, int], np.ndarray, np.ndarray]] = {}
        self.moved: dict[int, float] = {}  # markers that moved, and by how much (px): latched until recalibrated
        self.last: CornerCheck | None = None
        self.unseen: tuple[int, ...] = self._corner_ids  # before a calibration: not seen on the last scan
        self.marker_scale: float | None = None  # robot markers' median size on the floor / their true size
        self.why_not = ''  # why the last calibration attempt failed
        self.checks = 0  # looks at the corner markers so far
        self.version = 0  # counts the changes of the verdict (not of its figures): a status worth sending at once

    # ------------------------------------------------------------ events
    def calibrated(self, calibration: Calibration | None) -> None:
        """A calibration is in use from now on (None: none any more): the watch starts again, moved clears."""
        self._calibration = calibration
        self._expected = calibration.expected_corners(self.arena) if calibration is not None else {}
        self._model = self._model_pixels(calibration) if calibration is not None else {}
        self._off.clear()
        self._tiles.clear()
        self.moved = {}
        self.last = None
        self._last_check = -math.inf
        self.why_not = ''
        if calibration is not None:
            self.unseen = ()
        self.version += 1

    def scanned(self, detections: list[MarkerDetection], why_not: str = '') -> None:
        """A scan before any calibration: which corner markers it saw (the others are named)."""
        seen = {d.marker_id for d in detections}
        unseen = tuple(m for m in self._corner_ids if m not in seen)
        if unseen != self.unseen or (why_not and why_not != self.why_not):
            self.version += 1
        self.unseen = unseen
        if why_not:
            self.why_not = why_not

    def due(self, stamp: float, changed: bool) -> bool:
        """Whether to look at the corner markers on this frame (calibrated; period over, the image changed, or a
        marker was off its place on the last look: confirmed or cleared on the next frames, not in half a second)."""
        return self._calibration is not None and (changed or bool(self._off)
                                                  or stamp - self._last_check >= WATCH_PERIOD)

    def check(self, image: np.ndarray, stamp: float) -> CornerCheck:
        """Look for every corner marker at its calibrated place in ``image`` (BGR or grey)."""
        self._last_check = stamp
        found: dict[int, np.ndarray] = {}
        shift: dict[int, float] = {}
        moved_before, off_before = set(self.moved), set(self._off)
        for m, expected in self._expected.items():
            corners = self._find(image, m, expected)
            if corners is None:
                self._off.pop(m, None)
                continue
            found[m] = corners
            shift[m] = float(np.linalg.norm(corners - expected, axis=1).mean())
            if shift[m] > self.moved_px:
                self._off[m] = self._off.get(m, 0) + 1
                if self._off[m] >= MOVED_CONFIRM:
                    self.moved[m] = shift[m]
            else:
                self._off.pop(m, None)
        missing = tuple(m for m in self._corner_ids if m not in found)
        if (self.last is None or missing != self.last.missing or set(self.moved) != moved_before
                or set(self._off) != off_before):
            self.version += 1
        self.last = CornerCheck(found, missing, shift, self._reprojection(found))
        self.checks += 1
        return self.last

    def _find(self, image: np.ndarray, marker_id: int, expected: np.ndarray) -> np.ndarray | None:
        """The marker's corners in a window around ``expected`` (full-image pixels), or None.

        A marker whose tile (its square and a few pixels) is the one of the last look, but for
        camera noise, is where it was then: its corners are kept without the detector (~20 us
        instead of ~0.3 ms); any other is looked for with it.
        """
        kept = self._tiles.get(marker_id)
        if kept is not None:
            (x0, y0, x1, y1), ref, corners = kept
            crop = image[y0:y1, x0:x1]
            tile = crop if crop.ndim == 2 else cv2.cvtColor(crop, cv2.COLOR_BGR2GRAY)
            changed = cv2.countNonZero(cv2.compare(cv2.absdiff(tile, ref), TILE_LEVEL, cv2.CMP_GT))
            if changed <= TILE_PIXELS:
                return corners
        corners = self._detect(image, marker_id, expected)
        self._tiles.pop(marker_id, None)
        if corners is not None:
            self._keep_tile(image, marker_id, corners)
        return corners

    def _keep_tile(self, image: np.ndarray, marker_id: int, corners: np.ndarray) -> None:
        h, w = image.shape[:2]
        x0, y0 = (max(0, math.floor(v) - TILE_MARGIN) for v in corners.min(axis=0))
        x1 = min(w, math.ceil(corners[:, 0].max()) + TILE_MARGIN + 1)
        y1 = min(h, math.ceil(corners[:, 1].max()) + TILE_MARGIN + 1)
        crop = image[y0:y1, x0:x1]
        tile = crop if crop.ndim == 2 else cv2.cvtColor(crop, cv2.COLOR_BGR2GRAY)
        self._tiles[marker_id] = ((x0, y0, x1, y1), tile.copy(), corners)

    def _detect(self, image: np.ndarray, marker_id: int, expected: np.ndarray) -> np.ndarray | None:
        """The marker found by the detector in a window around ``expected``, or None."""
        h, w = image.shape[:2]
        side = float(np.linalg.norm(expected - np.roll(expected, -1, axis=0), axis=1).mean())
        margin = max(24.0, WINDOW_MARGIN * side)
        x0, y0 = (max(0, math.floor(v - margin)) for v in expected.min(axis=0))
        x1 = min(w, math.ceil(expected[:, 0].max() + margin))
        y1 = min(h, math.ceil(expected[:, 1].max() + margin))
        if x1 - x0 < 8 or y1 - y0 < 8:
            return None  # its calibrated place is outside the image
        crop = image[y0:y1, x0:x1]
        gray = crop if crop.ndim == 2 else cv2.cvtColor(crop, cv2.COLOR_BGR2GRAY)
        for d in self._detector.detect_full(gray):
            if d.marker_id == marker_id:
                return d.corners + np.array([x0, y0], dtype=np.float64)
        return None

    def _model_pixels(self, calib: Calibration) -> dict[int, np.ndarray]:
        """Where the calibration's model puts each corner marker's corners (the pose with the lens, else the
        homography): id → (4, 2) pixels of the real image."""
        ids = sorted(self.arena.corner_positions)
        floor = np.concatenate([marker_floor_corners(self.arena.corner_positions[m], self.arena.corner_size)
                                for m in ids])
        if calib.pose is not None and calib.intrinsics is not None:
            px = pose_projection(calib.pose, calib.intrinsics, np.column_stack((floor, np.zeros(len(floor)))))
        else:
            px = calib.floor_to_pixels(floor)
        return {m: px[4 * k:4 * k + 4] for k, m in enumerate(ids)}

    def _reprojection(self, found: dict[int, np.ndarray]) -> float | None:
        """RMS (px) of the corners found against where the calibration's model puts them."""
        if self._calibration is None or not found:
            return None
        d = np.concatenate([found[m] - self._model[m] for m in found])
        return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))

    # ------------------------------------------------------------ verdict
    def lens_state(self) -> str:
        """'calibrated', 'no intrinsics', 'uncalibrated' (no intrinsics, error beyond the limit) or
        'wrong intrinsics' (intrinsics given, error beyond it); '' before a calibration."""
        calib = self._calibration
        if calib is None or calib.lens is None:
            return ''
        bad = calib.lens.implied_p95 > self.lens_limit
        if calib.intrinsics is None:
            return 'uncalibrated' if bad else 'no intrinsics'
        return 'wrong intrinsics' if bad else 'calibrated'

    def reason(self) -> Reason:
        """The world's reason: CAMERA_NOT_CALIBRATED while no robot may be placed (none, a bad lens, moved).

        A corner marker off its place on the last look already counts, before the next looks confirm the
        move: the poses of those frames would be wrong too.
        """
        if self._calibration is None or self.moved or self._off or self.lens_state() in ('uncalibrated',
                                                                                           'wrong intrinsics'):
            return Reason.CAMERA_NOT_CALIBRATED
        return Reason.OK

    def status(self) -> CalibrationStatus:
        """The status ``vision: calibration`` now (bringup.md): what is wrong first, then the figures."""
        calib = self._calibration
        missing = self.last.missing if self.last is not None else (self.unseen if calib is None else ())
        lens = self.lens_state()
        level, message = self._verdict(calib, missing, lens)
        return CalibrationStatus(level, message, tuple(self._values(calib, missing, lens)), self.reason())

    def _verdict(self, calib: Calibration | None, missing: tuple[int, ...], lens: str) -> tuple[int, str]:
        named = f'corner markers not seen: {list(missing)}' if missing else ''
        if calib is None:
            why = named or self.why_not or 'no frame with the corner markers yet'
            return ERROR, f'not calibrated: {why}; robots are not placed'
        if self.moved:
            worst = max(self.moved, key=self.moved.get)
            return ERROR, (f'camera moved since its calibration (corner marker {worst} is {self.moved[worst]:.1f} px '
                           f'off its place): robots are not placed until ~/calibrate (smart calibrate pose)')
        if self._off and self.last is not None:
            worst = max(self._off, key=lambda m: self.last.shift_px.get(m, 0.0))
            return ERROR, (f'camera moved? corner marker {worst} is {self.last.shift_px.get(worst, 0.0):.1f} px off '
                           'its place (looking again): robots are not placed meanwhile')
        if lens in ('uncalibrated', 'wrong intrinsics'):
            what = 'lens uncalibrated (no intrinsics)' if lens == 'uncalibrated' else 'lens intrinsics wrong'
            return ERROR, (f'{what}: {calib.lens.text()} > {self.lens_limit * 1000:.1f} mm: robots are not placed '
                           'until the lens is calibrated (smart calibrate lens, then intrinsics_file)')
        parts = [named + ' (covered or out of view; the calibration is kept)'] if missing else []
        error = self.last.reprojection_px if self.last is not None else self._calibrated_reprojection(calib)
        if error is not None:
            parts.append(f'reprojection {error:.2f} px')
        parts.append('lens calibrated' if lens == 'calibrated' else
                     f'no lens intrinsics (implied floor error {calib.lens.implied_p95 * 1000:.1f} mm)'
                     if calib.lens is not None else 'no lens intrinsics')
        if self.marker_scale is not None and abs(self.marker_scale - 1.0) > MARKER_SCALE_WARN:
            parts.append(f'robot markers measure {(self.marker_scale - 1) * 100:+.1f} % against the robots file\'s '
                         'size (printed at another scale, or a lens the corner markers do not show)')
            return WARN, 'calibrated: ' + '; '.join(parts)
        return (WARN if missing else OK), 'calibrated: ' + '; '.join(parts)

    def _calibrated_reprojection(self, calib: Calibration) -> float | None:
        if calib.pose is not None and calib.pose.reprojection_px is not None:
            return calib.pose.reprojection_px
        return self._reprojection(calib.corner_pixels) if calib.corner_pixels else None

    def _values(self, calib: Calibration | None, missing: tuple[int, ...], lens: str) -> list[tuple[str, str]]:
        error = None
        if calib is not None:
            error = self.last.reprojection_px if self.last is not None else self._calibrated_reprojection(calib)
        values = [
            ('missing', f'[{", ".join(str(m) for m in missing)}]'),
            ('reprojection_px', '' if error is None else f'{error:.3f}'),
            ('lens', lens),
            ('implied_error_mm', f'{calib.lens.implied_p95 * 1000:.1f}' if calib is not None and calib.lens else ''),
            ('camera_moved', '' if calib is None else ('true' if self.moved else 'false')),
            ('reason', self.reason().name),
            ('intrinsics_file', self.intrinsics_file),
        ]
        if calib is not None:
            position = calib.camera_position(self.arena.camera_position)
            values.append(('camera_position', ','.join(f'{v:.4f}' for v in position)))
            values.append(('camera_position_from', 'pose' if calib.pose is not None else 'arena file'))
            if calib.pose is not None:
                values.append(('camera_rpy_deg', '[' + ', '.join(f'{v:.3f}' for v in rpy_of(calib.pose.rotation))
                               + ']'))
            if calib.lens is not None:
                values.append(('lens_radial_a', f'{calib.lens.a:+.5f}'))
        if self.marker_scale is not None:
            values.append(('robot_marker_scale_pct', f'{(self.marker_scale - 1) * 100:+.2f}'))
        return values
