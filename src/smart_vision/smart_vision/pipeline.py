"""The vision step: one camera image → robot poses, obstacle grid and tracked obstacle blobs."""

from __future__ import annotations

from dataclasses import dataclass
import math
import time

import cv2
import numpy as np

from smart_common.arena import ArenaConfig
from smart_common.reasons import Reason
from smart_vision.calibration import Calibration, Intrinsics, calibrate
from smart_vision.calibration_health import CalibrationHealth
from smart_vision.config import VisionNodeConfig
from smart_vision.exceptions import CalibrationError
from smart_vision.idle import Stillness
from smart_vision.lens_check import RobotMarker
from smart_vision.markers import MarkerDetection, MarkerDetector, marker_poses, to_gray
from smart_vision.obstacles import Blob, Footprint, GridSegmenter, find_blobs
from smart_vision.robots import RobotInfo
from smart_vision.tracking import BlobTracker, Track

CHANGE_LEVEL = 20  # grey levels a thumbnail block must change by (camera noise: ~2 on an 8 x 8 block)
CHANGE_BLOCKS = 2  # changed blocks outside the robots that make a frame a scan and a segmentation
FOOTPRINT_MEMORY = 2.0  # s: a robot not seen for this long no longer clears its footprint
CALIBRATION_MAX_RMS = 0.01  # m: a corner-marker fit worse than this is refused
SCALE_EVERY = 10  # looks at the corner markers (0.5 s apart) between measures of the robot markers' scale
SLOW_FRAME = 0.05  # s: a frame this long after the last one gets a change test whatever change_every says


@dataclass
class RobotObservation:
    """One robot of the robots file after a frame."""

    info: RobotInfo
    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0
    visible: bool = False
    last_seen: float | None = None  # capture time of the last frame it was seen in
    seen_x: float = 0.0  # where its marker's ray meets the floor (for the footprint)
    seen_y: float = 0.0
    corners: np.ndarray | None = None  # pixel corners in the frame it was last seen in


@dataclass
class FrameResult:
    """What one vision step found."""

    robots: list[RobotObservation]
    obstacles: list[Track]
    grid: np.ndarray | None  # uint8 (rows, cols) 0 free / 1 obstacle, row 0 at y = 0; None before calibration
    grid_changed: bool
    calibrated: bool
    unknown_ids: list[int]
    duplicate_ids: list[int]
    detections: list[MarkerDetection]
    full_scan: bool
    timings: dict[str, float]
    calibration_event: str = ''  # message when this frame (re)calibrated
    mode: str = ''  # how markers were found: 'full' (whole image, full size), 'scan' (whole image) or 'tracking'
    segmented: bool = False  # obstacles were segmented on this frame (otherwise the last grid and tracks)
    changed: bool = False  # the image changed where no robot is (since the last frame)
    obstacles_version: int = 0  # segmentations so far: the obstacles are the same while it is
    idle: bool = False  # nothing moved for idle.STILL_FRAMES frames in a row: fewer frames will do
    # Reason.OK, or CAMERA_NOT_CALIBRATED: the poses must not be published (none yet, a bad lens, the camera moved)
    reason: Reason = Reason.OK
    health_version: int = 0  # CalibrationHealth.version: a new value is a changed calibration verdict


class VisionPipeline:
    """Holds the state between frames: calibration, marker tracking, robot poses, obstacle tracks.

    ``config``: the vision node's parameters, taken whole (detection, segmentation, tracking).
    """

    def __init__(
        self,
        arena: ArenaConfig,
        robots: list[RobotInfo],
        config: VisionNodeConfig | None = None,
        calibration: Calibration | None = None,
        intrinsics: Intrinsics | None = None,
    ) -> None:
        self.arena = arena
        self.config = config or VisionNodeConfig()
        self.intrinsics = intrinsics
        self.detector = MarkerDetector(self.config.dictionary, self.config.detect_scale, self.config.full_scan_every,
                                       self.config.scan_every, self.config.check_every)
        self.tracker = BlobTracker(self.config.track_gate, self.config.track_max_missed)
        self.robots = [RobotObservation(info) for info in sorted(robots, key=lambda r: r.id)]
        self._by_marker = {obs.info.marker_id: obs for obs in self.robots}
        self._robot_markers = frozenset(self._by_marker)
        self._corner_ids = set(arena.corner_positions)
        self._corner_seen: dict[int, np.ndarray] = {}
        self.calibration: Calibration | None = None
        self.segmenter: GridSegmenter | None = None
        self._last_grid: np.ndarray | None = None
        # The confirmed occupancy of the last segmentation and its blobs: the same occupancy gives
        # the same blobs, so find_blobs (~0.6 ms) runs only when a cell changed.
        self._last_occupied: tuple[np.ndarray, list[Blob]] | None = None
        self._stable: np.ndarray | None = None
        self._disagree: np.ndarray | None = None
        self._tracks: list[Track] = []
        self._since_segment = 0
        self._segment_left = 0  # frames still to segment after a change
        self._segmentations = 0
        self._thumb: np.ndarray | None = None
        self._since_change = 0  # frames since the last change test
        self._last_stamp: float | None = None
        self._still = Stillness()
        self.unknown_count = 0
        self.duplicate_count = 0
        self._auto_pending = False
        self.health = CalibrationHealth(arena, self.detector, self.config.max_lens_error, self.config.camera_moved_px,
                                        intrinsics.source if intrinsics is not None else '')
        if calibration is not None:
            self.set_calibration(calibration)

    # ------------------------------------------------------------ calibration
    def set_calibration(self, calibration: Calibration) -> None:
        """Use this calibration from now on (rebuilds the grid sampler)."""
        if calibration.intrinsics is None and self.intrinsics is not None:
            calibration.intrinsics = self.intrinsics
        self.calibration = calibration
        for obs in self.robots:  # their poses are computed again (a kept marker keeps its pose otherwise)
            obs.corners = None
        self.segmenter = GridSegmenter(self.arena, calibration, self.config)
        self._last_grid = None
        self._last_occupied = None
        self._stable = None
        self.health.calibrated(calibration)

    def set_intrinsics(self, intrinsics: Intrinsics | None) -> None:
        """Use this lens model for the calibrations from now on (the one in use keeps its own until then)."""
        self.intrinsics = intrinsics
        self.health.intrinsics_file = intrinsics.source if intrinsics is not None else ''

    def request_auto_calibration(self) -> None:
        """Recalibrate from the corner markers seen in the coming full scans (keeps the current one meanwhile)."""
        self._auto_pending = True
        self._corner_seen.clear()

    def calibrate_image(self, image: np.ndarray) -> Calibration:
        """Calibrate from the corner markers of one image (full scan), the robot markers in it checking the lens.

        Raises CalibrationError (the calibration in use is kept).
        """
        gray = to_gray(image)
        detections = self.detector.detect_full(gray)
        found = {d.marker_id: d.corners for d in detections if d.marker_id in self._corner_ids}
        calib = calibrate(found, self.arena, (gray.shape[1], gray.shape[0]), self.intrinsics, CALIBRATION_MAX_RMS,
                          self._robot_markers_in(detections))
        self.set_calibration(calib)
        return calib

    def _robot_markers_in(self, detections: list[MarkerDetection]) -> list[RobotMarker]:
        """The robots' markers among ``detections``, for the lens check (each marker once)."""
        out, seen = [], set()
        for d in detections:
            obs = self._by_marker.get(d.marker_id)
            if obs is not None and d.marker_id not in seen:
                seen.add(d.marker_id)
                out.append(RobotMarker(d.corners, obs.info.marker_size, obs.info.marker_height))
        return out

    # ------------------------------------------------------------------ frame
    def process(self, image: np.ndarray, stamp: float) -> FrameResult:
        """Run the vision step on a BGR (or gray) image captured at ``stamp`` (seconds)."""
        t0 = time.perf_counter()
        c0 = time.thread_time()
        size = (image.shape[1], image.shape[0])
        event = self._check_image_size(size)
        slow = self._last_stamp is not None and stamp - self._last_stamp > SLOW_FRAME
        self._last_stamp = stamp
        changed = self._change_test(image, slow)
        calibrating = self.calibration is None or self._auto_pending
        # Once calibrated the corner markers are not looked for between scans; while calibrating
        # (and when the image changed where no robot is) the whole image is scanned.
        detections = self.detector.detect(image, skip=frozenset() if calibrating else self._corner_ids,
                                          scan=calibrating or changed, wanted=self._robot_markers)
        t1 = time.perf_counter()
        event = self._calibrate_from_corners(detections, size) or event
        if self.health.due(stamp, changed):
            self.health.check(image, stamp)
            if self.health.checks % SCALE_EVERY == 1:
                self.health.marker_scale = self._marker_scale()
        t2 = time.perf_counter()
        by_id, unknown, duplicates = self._sort_markers(detections)
        self._pose_robots(by_id, stamp)
        t3 = time.perf_counter()
        self._since_segment += 1
        if changed:
            # A change is confirmed by map_confirm_frames segmentations in a row (the map's hysteresis).
            self._segment_left = max(self._segment_left, self.config.map_confirm_frames)
        grid, grid_changed, segmented = self._last_grid, False, False
        if self.segmenter is not None and (grid is None or self._segment_left > 0
                                           or self._since_segment >= self.config.segment_every):
            occupied = self._segment(image, stamp)
            t4 = time.perf_counter()
            grid, grid_changed = self._update_obstacles(occupied)
            segmented = True
        else:
            t4 = time.perf_counter()
        if self.segmenter is None:
            grid, self._tracks = None, []
        quiet = self.calibration is not None and not self._auto_pending and not changed and not self._segment_left
        idle = self._still.update(self.robots, quiet)
        t5 = time.perf_counter()
        timings = {'detect': t1 - t0, 'calibrate': t2 - t1, 'poses': t3 - t2, 'segment': t4 - t3, 'grid': t5 - t4,
                   'total': t5 - t0, 'cpu': time.thread_time() - c0}
        return FrameResult(
            robots=list(self.robots), obstacles=list(self._tracks), grid=grid, grid_changed=grid_changed,
            calibrated=self.calibration is not None, unknown_ids=unknown, duplicate_ids=duplicates,
            detections=detections, full_scan=self.detector.last_was_full, timings=timings, calibration_event=event,
            mode=self.detector.last_mode, segmented=segmented, changed=changed,
            obstacles_version=self._segmentations if self.segmenter is not None else -1, idle=idle,
            reason=self.health.reason(), health_version=self.health.version,
        )

    def _check_image_size(self, size: tuple[int, int]) -> str:
        """Forget the calibration when the camera's resolution changed (the homography no longer applies)."""
        if self.calibration is None or self.calibration.image_size == size:
            return ''
        event = (f'image size changed from {self.calibration.image_size[0]}x{self.calibration.image_size[1]} '
                 f'to {size[0]}x{size[1]}: recalibrating')
        self.calibration = None
        self.segmenter = None
        self._stable = None
        self._last_occupied = None
        self._thumb = None
        self._corner_seen.clear()
        self.detector.reset()
        self.health.calibrated(None)
        return event

    def _change_test(self, image: np.ndarray, slow: bool) -> bool:
        """Every ``change_every``-th frame, and every slow one: whether the image changed where no robot is.

        False on the frames not tested. A slow frame (more than ``SLOW_FRAME`` after the last,
        as an idle camera's are) is always tested: a robot or box put in is noticed on the next
        frame then, however far apart frames are.
        """
        self._since_change += 1
        if self._since_change < self.config.change_every and not slow:
            return False
        self._since_change = 0
        return self._changed_outside_robots(image)

    def _calibrate_from_corners(self, detections: list[MarkerDetection], size: tuple[int, int]) -> str:
        """While calibrating: a calibration once every corner marker was seen; its message (empty: none tried)."""
        for d in detections:
            if d.marker_id in self._corner_ids:
                self._corner_seen[d.marker_id] = d.corners
        if not (self.calibration is None or self._auto_pending):
            return ''
        if self.calibration is None:
            self.health.scanned([d for d in detections if d.marker_id in self._corner_ids])
        if not self._corner_ids <= set(self._corner_seen):
            return ''
        self._auto_pending = False
        try:
            calib = calibrate(self._corner_seen, self.arena, size, self.intrinsics, CALIBRATION_MAX_RMS,
                              self._robot_markers_in(detections))
        except CalibrationError as err:
            self._corner_seen.clear()
            self.health.scanned([], f'calibration refused: {err}')
            return f'automatic calibration failed: {err}'
        self.set_calibration(calib)
        return f'calibrated from corner markers, fit error {calib.rms_error * 1000:.2f} mm'

    def _sort_markers(self, detections: list[MarkerDetection]
                      ) -> tuple[dict[int, list[MarkerDetection]], list[int], list[int]]:
        """The robots' detections by marker id; the unknown ids; the robot markers seen more than once."""
        unknown: list[int] = []
        by_id: dict[int, list[MarkerDetection]] = {}
        for d in detections:
            if d.marker_id in self._by_marker:
                by_id.setdefault(d.marker_id, []).append(d)
            elif d.marker_id not in self._corner_ids:
                unknown.append(d.marker_id)
        duplicates = sorted(m for m, ds in by_id.items() if len(ds) > 1)
        self.unknown_count += len(unknown)
        self.duplicate_count += len(duplicates)
        return by_id, unknown, duplicates

    def _pose_robots(self, by_id: dict[int, list[MarkerDetection]], stamp: float) -> None:
        """Each robot whose marker was found: visible, and its pose (kept when the detector kept its corners)."""
        for obs in self.robots:
            obs.visible = False
        if self.calibration is None:
            return
        chosen = []
        for marker_id, ds in by_id.items():
            obs = self._by_marker[marker_id]
            det = ds[0]
            if len(ds) > 1 and obs.corners is not None:  # seen twice: the one nearest its last place
                last = obs.corners.mean(axis=0)
                det = min(ds, key=lambda d: float(np.linalg.norm(d.centre - last)))
            if det.corners is obs.corners:
                # The detector kept this marker's corners (unchanged): the same pose as before.
                obs.visible = True
                obs.last_seen = stamp
                continue
            chosen.append((obs, det))
        if not chosen:
            return
        # All markers at once (numpy's per-call cost dominates on four points): corners and
        # centres to the floor in one call, 5 points per marker, then the parallax and the poses.
        corners = np.array([d.corners for _, d in chosen])  # (n, 4, 2)
        px = np.matmul(_WITH_CENTRE, corners)
        floor = self.calibration.pixels_to_floor(px.reshape(-1, 2)).reshape(-1, 5, 2)
        heights = np.array([obs.info.marker_height for obs, _ in chosen])
        poses = marker_poses(floor[:, :4], heights, self.calibration.camera_position(self.arena.camera_position))
        for (obs, det), (x, y, theta), (sx, sy) in zip(chosen, poses.tolist(), floor[:, 4].tolist(), strict=True):
            obs.x, obs.y, obs.theta = x, y, theta
            obs.seen_x, obs.seen_y = sx, sy
            obs.visible = True
            obs.last_seen = stamp
            obs.corners = det.corners

    def _marker_scale(self) -> float | None:
        """The visible robot markers' median side on the floor (pulled to their height) over their true side."""
        seen = [o for o in self.robots if o.visible and o.corners is not None]
        if not seen or self.calibration is None:
            return None
        floor = self.calibration.pixels_to_floor(np.concatenate([o.corners for o in seen])).reshape(-1, 4, 2)
        cz = self.calibration.camera_position(self.arena.camera_position)[2]
        sides = np.linalg.norm(floor - np.roll(floor, -1, axis=1), axis=2).mean(axis=1)
        truth = np.array([o.info.marker_size * cz / (cz - o.info.marker_height) for o in seen])
        return float(np.median(sides / truth))

    def _segment(self, image: np.ndarray, stamp: float) -> np.ndarray:
        """The confirmed occupancy of this image, the robots seen lately cleared where they stand now."""
        self._segment_left = max(0, self._segment_left - 1)
        footprints = [
            Footprint(o.x, o.y, o.info.footprint_radius, o.seen_x, o.seen_y, o.info.body_radius)
            for o in self.robots
            if o.last_seen is not None and (o.visible or stamp - o.last_seen <= FOOTPRINT_MEMORY)
        ]
        return self._confirm(self.segmenter.segment(image, footprints))

    def _update_obstacles(self, occupied: np.ndarray) -> tuple[np.ndarray, bool]:
        """Blobs and tracks of a segmentation: the grid and whether it changed (the same occupancy: the last blobs)."""
        last = self._last_occupied
        if last is not None and self._last_grid is not None and np.array_equal(occupied, last[0]):
            blobs, grid, grid_changed = last[1], self._last_grid, False  # the last map, as it was
        else:
            blobs, grid = find_blobs(occupied, self.arena.cell, self.segmenter.min_area_cells())
            self._last_occupied = (occupied, blobs)
            grid_changed = self._last_grid is None or not np.array_equal(grid, self._last_grid)
        self._tracks = self.tracker.update(blobs)
        self._last_grid = grid
        self._since_segment = 0
        self._segmentations += 1
        return grid, grid_changed

    def _changed_outside_robots(self, image: np.ndarray) -> bool:
        """Whether the image changed since the last tested frame (``change_every``) anywhere but around the robots.

        Compared on a thumbnail (every 4th pixel of the green channel, then 2 x 2 averaged:
        an 8 x 8 pixel block per sample; ~0.07 ms back to back, 0.3-0.6 ms when frames come 33 ms
        apart, mostly reading every 4th row of the frame; hence only every ``change_every``-th
        frame): a robot or box put into the arena, taken out, or uncovered changes blocks where
        no tracked robot is, and makes the frame a scan and a segmentation. Each robot seen on
        the last frame is masked out with its body (footprint circle on the floor, body circle
        under the marker) plus one marker side of motion: the square around both circles,
        cleared with a slice (drawing the circles and the band between took three OpenCV calls
        a robot, ~0.3 ms for nine).
        """
        sub = image[::4, ::4, 1] if image.ndim == 3 else image[::4, ::4]
        thumb = cv2.resize(sub, (max(1, sub.shape[1] // 2), max(1, sub.shape[0] // 2)),
                           interpolation=cv2.INTER_AREA)
        prev, self._thumb = self._thumb, thumb
        if prev is None or prev.shape != thumb.shape:
            return False
        moved = cv2.compare(cv2.absdiff(thumb, prev), CHANGE_LEVEL, cv2.CMP_GT)
        if cv2.countNonZero(moved) < CHANGE_BLOCKS:
            return False
        seen = [o for o in self.robots if o.visible and o.corners is not None]
        if not seen:
            return True
        fx, fy = thumb.shape[1] / image.shape[1], thumb.shape[0] / image.shape[0]
        floor = None
        if self.calibration is not None:  # where each footprint stands, in pixels (one call)
            floor = self.calibration.floor_to_pixels(np.array([[o.x, o.y] for o in seen])).tolist()
        margin = self.config.footprint_margin
        for k, obs in enumerate(seen):
            (ax, ay), (bx, by), (cx, cy), (dx, dy) = obs.corners.tolist()
            side = math.hypot(bx - ax, by - ay)
            per_m = side / max(obs.info.marker_size, 1e-3)
            extent = max(obs.info.footprint_radius, obs.info.body_radius) + margin
            r = (extent * per_m + side) * fx + 1.0
            mx, my = 0.25 * (ax + bx + cx + dx) * fx, 0.25 * (ay + by + cy + dy) * fy
            px, py = (mx, my) if floor is None else (floor[k][0] * fx, floor[k][1] * fy)
            # The square around both circles (a slice, not three drawing calls: ~1 us, not ~30).
            moved[max(0, math.floor(min(my, py) - r)):max(0, math.ceil(max(my, py) + r) + 1),
                  max(0, math.floor(min(mx, px) - r)):max(0, math.ceil(max(mx, px) + r) + 1)] = 0
        return cv2.countNonZero(moved) >= CHANGE_BLOCKS

    def _confirm(self, raw: np.ndarray) -> np.ndarray:
        """Temporal hysteresis: a cell flips after ``map_confirm_frames`` frames in a row disagree with it."""
        n = self.config.map_confirm_frames
        if n <= 1 or self._stable is None or self._stable.shape != raw.shape:
            self._stable = raw.copy()
            self._disagree = np.zeros(raw.shape, np.uint8)
            return self._stable.copy()
        differ = raw != self._stable
        self._disagree = np.where(differ, np.minimum(self._disagree + 1, 255), 0).astype(np.uint8)
        flip = self._disagree >= n
        self._stable[flip] = raw[flip]
        self._disagree[flip] = 0
        return self._stable.copy()


# A marker's four corners (TL, TR, BR, BL) and its centre, as weights of the corners.
_WITH_CENTRE = np.vstack((np.eye(4), np.full((1, 4), 0.25)))
