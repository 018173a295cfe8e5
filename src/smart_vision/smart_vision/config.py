"""The vision node's parameters, read once into one typed object that the node and its parts take whole.

No ROS here: the pipeline (:class:`~smart_vision.pipeline.VisionPipeline`), the marker
detector, the segmenter and the node all read the same :class:`VisionNodeConfig`
(docs/vision.md, "Parameters"); only ``stale_after`` may change at run time.
"""

from __future__ import annotations

from dataclasses import dataclass
import os
from pathlib import Path

from smart_ros.param_spec import param
from smart_vision.exceptions import ConfigError

INTRINSICS_NAME = 'camera_info.yaml'  # the default names of the lab files (bringup.md)
POSE_NAME = 'camera_pose.yaml'


@dataclass
class VisionNodeConfig:
    """The vision node's parameters (docs/vision.md); only stale_after may change at run time."""

    robots_file: str = param('', 'robots YAML (marker ids, kinds: marker size and height, footprint); empty = '
                                 'config/robots.yaml of the repository')
    arena_file: str = param('', 'arena YAML (size, grid cell, corner markers, camera position); empty = '
                                'config/arena.yaml of the repository')
    calibration_file: str = param('', 'where the homography is saved and reloaded; empty = '
                                      '$ROS_HOME/smart/vision_calibration.yaml (~/.ros/...)')
    intrinsics_file: str = param('', 'lens intrinsics: a ROS camera_info YAML (smart calibrate lens writes it) or '
                                     "OpenCV's FileStorage YAML (camera_matrix, distortion_coefficients); empty = "
                                     'camera_info.yaml beside the calibration file if it is there, else no lens '
                                     'model')
    camera_pose_file: str = param('', "the camera's pose in the arena frame (position, rotation, reprojection "
                                      'error), written by ~/calibrate when there are lens intrinsics, read at '
                                      'start; empty = camera_pose.yaml beside the calibration file')
    max_lens_error: float = param(0.01, 'largest floor error the lens check may find (95th percentile over the '
                                         'arena; the radial distortion the corner markers show, against the '
                                         'homography in use) before the lens counts as uncalibrated and no robot '
                                         'is placed (world reason CAMERA_NOT_CALIBRATED)', unit='m',
                                  range=(0.0, None), min_exclusive=True)
    camera_moved_px: float = param(2.0, 'how far (mean over its corners) a corner marker may move in the image '
                                        'from where it was at calibration; beyond, the camera counts as moved '
                                        '(confirmed on the next look): no robot is placed until ~/calibrate',
                                   unit='px', range=(0.0, None), min_exclusive=True)
    dictionary: str = param('DICT_4X4_50', 'ArUco dictionary of the markers (any cv2.aruco DICT_* name)')
    stale_after: float = param(0.5, 'time without a frame before /smart/world is published with stale = true',
                               unit='s', range=(0.0, None), min_exclusive=True, read_only=False)
    detect_scale: float = param(0.5, 'markers are found on the image shrunk by this factor, corners refined at '
                                     'full size (1 = off)')
    full_scan_every: int = param(30, 'frames between whole-image scans at full resolution while a robot of the '
                                     'robots file is not tracked (markers too small for the shrunk image); also '
                                     'how long a lost marker is looked for around its last place; 0 = only the '
                                     'first frame', unit='frames')
    scan_every: int = param(10, 'frames between whole-image scans (at detect_scale) while a robot of the robots '
                                'file is not tracked: a robot entering is found within this many frames (sooner '
                                'when the image changes where no robot is); the frames between only look for the '
                                'known markers in small windows; 1 = scan every frame', unit='frames',
                            range=(1, None))
    check_every: int = param(60, 'frames between whole-image scans (at detect_scale) while every robot of the '
                                 'robots file is tracked: they report markers seen twice and unknown ids (a '
                                 'change of the image where no robot is scans at once); 0 = never', unit='frames',
                             range=(0, None))
    segment_every: int = param(10, 'frames between obstacle segmentations while the image does not change '
                                   'outside the robots (a change is segmented at once)', unit='frames',
                               range=(1, None))
    change_every: int = param(2, 'frames between change tests (the image compared with the last tested one '
                                  'outside the robots): a robot or box put into the arena is noticed within this '
                                  'many frames and makes the frame a scan and a segmentation; 1 = every frame',
                              unit='frames', range=(1, None))
    segmentation_mode: str = param('dark', 'obstacles: dark (dark on a light floor) or hsv (colour range)',
                                   choices=('dark', 'hsv'))
    dark_ratio: float = param(0.6, 'dark mode: a cell is an obstacle below this fraction of the local floor '
                                   'brightness', range=(0.0, 1.0), min_exclusive=True)
    background_window: float = param(0.45, 'dark mode: window of the local floor brightness; larger than any '
                                            'obstacle', unit='m', range=(0.0, None), min_exclusive=True)
    hsv_lower: tuple[int, int, int] = param((0, 0, 0), 'hsv mode: lower H, S, V bound (OpenCV ranges: H 0-180)',
                                            range=(0, 255))
    hsv_upper: tuple[int, int, int] = param((180, 255, 80), 'hsv mode: upper H, S, V bound', range=(0, 255))
    min_obstacle_area: float = param(0.0004, 'smaller blobs are noise', unit='m²', range=(0.0, None))
    footprint_margin: float = param(0.015, "added to each robot's footprint radius before it is cleared from the "
                                           'map', unit='m', range=(0.0, None))
    track_gate: float = param(0.05, 'largest centre jump of a tracked obstacle between frames (at least half its '
                                    'size)', unit='m')
    track_max_missed: int = param(5, 'segmentations (see segment_every) an obstacle track survives without a '
                                       'blob', unit='frames')
    image_transport: str = param('raw', 'raw: /smart/camera/image_raw (bgr8, shared memory on the camera\'s host); '
                                        'compressed: /smart/camera/image_raw/compressed (JPEG, for vision on '
                                        'another host than the camera)', choices=('raw', 'compressed'))
    opencv_threads: int = param(1, "OpenCV's worker threads in this process (cv2.setNumThreads; with "
                                   'camera_vision, for both nodes): 1 = every OpenCV call in the calling thread, '
                                   'the least CPU (a tracking frame is many small calls; a pool splits them for '
                                   'nothing); more = a whole-image scan takes less wall time',
                                range=(1, 64))
    map_confirm_frames: int = param(2, 'a map cell changes only after this many segmentations in a row disagree '
                                       '(a change in the image is segmented on this many frames; 1 = no filter)',
                                    unit='frames')

    def __post_init__(self) -> None:
        """Refuse values the parameter ranges do not cover (also for a config built in Python, not by ROS)."""
        for name in ('segment_every', 'change_every'):
            if getattr(self, name) < 1:
                raise ConfigError(f'parameter {name}: must be >= 1, got {getattr(self, name)}')
        if self.segmentation_mode not in ('dark', 'hsv'):
            raise ConfigError(f"parameter segmentation_mode: must be 'dark' or 'hsv', got {self.segmentation_mode!r}")
        if not 0.0 < self.dark_ratio < 1.0:
            raise ConfigError(f'parameter dark_ratio: must be in (0, 1), got {self.dark_ratio}')
        if self.background_window <= 0:
            raise ConfigError(f'parameter background_window: must be > 0, got {self.background_window}')
        for name in ('hsv_lower', 'hsv_upper'):
            value = getattr(self, name)
            if len(value) != 3 or any(not 0 <= v <= 255 for v in value):
                raise ConfigError(f'parameter {name}: expected three numbers in [0, 255], got {list(value)}')
        for name in ('min_obstacle_area', 'footprint_margin'):
            if getattr(self, name) < 0:
                raise ConfigError(f'parameter {name}: must be >= 0, got {getattr(self, name)}')
        for name in ('max_lens_error', 'camera_moved_px'):
            if not getattr(self, name) > 0:
                raise ConfigError(f'parameter {name}: must be > 0, got {getattr(self, name)}')


def calibration_path(config: VisionNodeConfig) -> Path:
    """Where the calibration is saved: ``calibration_file``, or ``$ROS_HOME/smart/vision_calibration.yaml``.

    ROS_HOME defaults to ``~/.ros``, as for every ROS 2 tool.
    """
    if config.calibration_file:
        return Path(config.calibration_file)
    home = os.environ.get('ROS_HOME') or str(Path.home() / '.ros')
    return Path(home) / 'smart' / 'vision_calibration.yaml'


def intrinsics_path(config: VisionNodeConfig) -> Path | None:
    """The lens intrinsics: ``intrinsics_file``, or ``camera_info.yaml`` beside the calibration file if it is there.

    Beside the calibration file is ``$ROS_HOME/smart/``, where the bring-up commands write it for the
    simulator (bringup.md); None: no lens model.
    """
    if config.intrinsics_file:
        return Path(config.intrinsics_file)
    default = calibration_path(config).with_name(INTRINSICS_NAME)
    return default if default.is_file() else None


def camera_pose_path(config: VisionNodeConfig) -> Path:
    """The camera pose file: ``camera_pose_file``, or ``camera_pose.yaml`` beside the calibration file."""
    if config.camera_pose_file:
        return Path(config.camera_pose_file)
    return calibration_path(config).with_name(POSE_NAME)
