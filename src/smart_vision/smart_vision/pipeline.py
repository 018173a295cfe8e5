"""The vision step: one camera image → robot poses, obstacle grid and tracked obstacle blobs."""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import time

import cv2
import numpy as np

from smart_common.arena import ArenaConfig
from smart_vision.calibration import Calibration, Intrinsics, calibrate
from smart_vision.exceptions import CalibrationError
from smart_vision.markers import MarkerDetection, MarkerDetector, marker_pose
from smart_vision.obstacles import Footprint, GridSegmenter, SegmentationConfig, find_blobs
from smart_vision.robots import RobotInfo
from smart_vision.tracking import BlobTracker, Track


@dataclass
class VisionConfig:
    """Parameters of the vision step (lengths in metres, times in seconds)."""

    dictionary: str = 'DICT_4X4_50'
    detect_scale: float = 0.5
    full_scan_every: int = 30
    segmentation: SegmentationConfig = field(default_factory=SegmentationConfig)
    track_gate: float = 0.05
    track_max_missed: int = 5
    footprint_memory: float = 2.0  # a robot not seen for this long no longer clears its footprint
    calibration_max_rms: float = 0.01
    map_confirm_frames: int = 2  # a grid cell changes only after this many frames in a row disagree with it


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


class VisionPipeline:
    """Holds the state between frames: calibration, marker tracking, robot poses, obstacle tracks."""

    def __init__(
        self,
        arena: ArenaConfig,
        robots: list[RobotInfo],
        config: VisionConfig | None = None,
        calibration: Calibration | None = None,
        intrinsics: Intrinsics | None = None,
    ) -> None:
        self.arena = arena
        self.config = config or VisionConfig()
        self.config.segmentation.validate()
        self.intrinsics = intrinsics
        self.detector = MarkerDetector(self.config.dictionary, self.config.detect_scale, self.config.full_scan_every)
        self.tracker = BlobTracker(self.config.track_gate, self.config.track_max_missed)
        self.robots = [RobotObservation(info) for info in sorted(robots, key=lambda r: r.id)]
        self._by_marker = {obs.info.marker_id: obs for obs in self.robots}
        self._corner_ids = set(arena.corner_positions)
        self._corner_seen: dict[int, np.ndarray] = {}
        self.calibration: Calibration | None = None
        self.segmenter: GridSegmenter | None = None
        self._last_grid: np.ndarray | None = None
        self._stable: np.ndarray | None = None
        self._disagree: np.ndarray | None = None
        self.unknown_count = 0
        self.duplicate_count = 0
        self._auto_pending = False
        if calibration is not None:
            self.set_calibration(calibration)

    # ------------------------------------------------------------ calibration
    def set_calibration(self, calibration: Calibration) -> None:
        """Use this calibration from now on (rebuilds the grid sampler)."""
        if calibration.intrinsics is None and self.intrinsics is not None:
            calibration.intrinsics = self.intrinsics
        self.calibration = calibration
        self.segmenter = GridSegmenter(self.arena, calibration, self.config.segmentation)
        self._last_grid = None
        self._stable = None

    def request_auto_calibration(self) -> None:
        """Recalibrate from the corner markers seen in the coming full scans (keeps the current one meanwhile)."""
        self._auto_pending = True
        self._corner_seen.clear()

    def calibrate_image(self, image: np.ndarray) -> Calibration:
        """Calibrate from the corner markers of one image (full scan); raise CalibrationError."""
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        found = {d.marker_id: d.corners for d in self.detector.detect_full(gray) if d.marker_id in self._corner_ids}
        calib = calibrate(found, self.arena, (gray.shape[1], gray.shape[0]), self.intrinsics,
                          self.config.calibration_max_rms)
        self.set_calibration(calib)
        return calib

    # ------------------------------------------------------------------ frame
    def process(self, image: np.ndarray, stamp: float) -> FrameResult:
        """Run the vision step on a BGR (or gray) image captured at ``stamp`` (seconds)."""
        t0 = time.perf_counter()
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        event = ''
        size = (gray.shape[1], gray.shape[0])
        if self.calibration is not None and self.calibration.image_size != size:
            # The camera's resolution changed: the homography no longer applies.
            event = (f'image size changed from {self.calibration.image_size[0]}x{self.calibration.image_size[1]} '
                     f'to {size[0]}x{size[1]}: recalibrating')
            self.calibration = None
            self.segmenter = None
            self._stable = None
            self._corner_seen.clear()
            self.detector.reset()
        detections = self.detector.detect(gray)
        t1 = time.perf_counter()
        for d in detections:
            if d.marker_id in self._corner_ids:
                self._corner_seen[d.marker_id] = d.corners
        if (self.calibration is None or self._auto_pending) and self._corner_ids <= set(self._corner_seen):
            self._auto_pending = False
            try:
                calib = calibrate(self._corner_seen, self.arena, size, self.intrinsics, self.config.calibration_max_rms)
            except CalibrationError as err:
                event = f'automatic calibration failed: {err}'
                self._corner_seen.clear()
            else:
                self.set_calibration(calib)
                event = f'calibrated from corner markers, fit error {calib.rms_error * 1000:.2f} mm'
        t2 = time.perf_counter()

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
        for obs in self.robots:
            obs.visible = False
        if self.calibration is not None:
            cam = self.arena.camera_position
            for marker_id, ds in by_id.items():
                obs = self._by_marker[marker_id]
                det = ds[0]
                if len(ds) > 1 and obs.corners is not None:
                    last = obs.corners.mean(axis=0)
                    det = min(ds, key=lambda d: float(np.linalg.norm(d.centre - last)))
                x, y, theta = marker_pose(det.corners, self.calibration, obs.info.marker_height, cam)
                seen = self.calibration.pixels_to_floor(det.centre.reshape(1, 2))[0]
                obs.x, obs.y, obs.theta = x, y, theta
                obs.seen_x, obs.seen_y = float(seen[0]), float(seen[1])
                obs.visible = True
                obs.last_seen = stamp
                obs.corners = det.corners
        t3 = time.perf_counter()

        grid = None
        changed = False
        tracks: list[Track] = []
        if self.segmenter is not None:
            footprints = [
                Footprint(o.x, o.y, o.info.footprint_radius, o.seen_x, o.seen_y, o.info.body_radius)
                for o in self.robots
                if o.last_seen is not None and (o.visible or stamp - o.last_seen <= self.config.footprint_memory)
            ]
            occupied = self._confirm(self.segmenter.segment(image, footprints, gray))
            t4 = time.perf_counter()
            blobs, grid = find_blobs(occupied, self.arena.cell, self.segmenter.min_area_cells())
            tracks = self.tracker.update(blobs)
            changed = self._last_grid is None or not np.array_equal(grid, self._last_grid)
            self._last_grid = grid
        else:
            t4 = time.perf_counter()
        t5 = time.perf_counter()
        timings = {
            'detect': t1 - t0,
            'calibrate': t2 - t1,
            'poses': t3 - t2,
            'segment': t4 - t3,
            'grid': t5 - t4,
            'total': t5 - t0,
        }
        return FrameResult(
            robots=list(self.robots),
            obstacles=tracks,
            grid=grid,
            grid_changed=changed,
            calibrated=self.calibration is not None,
            unknown_ids=unknown,
            duplicate_ids=duplicates,
            detections=detections,
            full_scan=self.detector.last_was_full,
            timings=timings,
            calibration_event=event,
        )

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


def wrap_angle(a: float) -> float:
    """Angle in (-pi, pi]."""
    a = math.fmod(a + math.pi, 2 * math.pi)
    if a <= 0:
        a += 2 * math.pi
    return a - math.pi
