"""The vision node's calibration files and what they say about the calibration in use (no ROS).

At start the node recalibrates from the corner markers as soon as they are seen; the file
written by the last run bridges the gap (its image size must match the first frame), with
the camera pose file when there are lens intrinsics. Every successful calibration,
automatic or asked for, saves the homography; one asked for (``~/calibrate``, which
``smart calibrate pose`` calls) also writes the camera pose file, so that the lab's pose
file is the one its bring-up made. The node logs what these methods return.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from smart_common.camera_pose import CameraPose, read_camera_pose, write_camera_pose
from smart_common.exceptions import ModelError
from smart_vision.calibration import Calibration, Intrinsics, load_intrinsics
from smart_vision.exceptions import CalibrationError
from smart_vision.pipeline import VisionPipeline


class CalibrationKeeper:
    """The calibration file at ``path`` and the pose file at ``pose_path``: read once, written after calibrations.

    ``message``: what the last calibration event was, for diagnostics.
    """

    def __init__(self, path: Path, intrinsics: Intrinsics | None = None, pose_path: Path | None = None,
                 lens_file: Path | None = None) -> None:
        self.path = path
        self.pose_path = pose_path
        self.message = 'not calibrated yet'
        self._intrinsics = intrinsics
        self._lens_stamp = _stamp(lens_file)  # the intrinsics file as read: (path, mtime ns), or None
        self._saved: Calibration | None = None  # read at start, not used yet

    def reload_intrinsics(self, pipeline: VisionPipeline, lens_file: Path | None) -> str:
        """Read the lens intrinsics again when their file is new or changed since it was read; what was done.

        ``smart calibrate lens`` may write the file while vision runs, then ``smart calibrate pose``
        asks for ``~/calibrate``: the pose needs the new lens. '' when nothing changed (a file that went
        away leaves the lens in use). ConfigError when the new file cannot be used (the old lens stays).
        """
        stamp = _stamp(lens_file)
        if stamp is None or stamp == self._lens_stamp:
            return ''
        intrinsics = load_intrinsics(stamp[0])
        self._lens_stamp = stamp
        self._intrinsics = intrinsics
        pipeline.set_intrinsics(intrinsics)
        return f'lens intrinsics read again from {stamp[0]}'

    def load(self) -> list[str]:
        """Read the saved calibration (and pose) if there are some; why any was ignored (empty: all read or absent)."""
        notes = []
        if self.path.exists():
            try:
                self._saved = Calibration.load(self.path, self._intrinsics)
            except CalibrationError as err:
                notes.append(f'ignoring the saved calibration: {err}')
        pose = self._read_pose()
        if isinstance(pose, str):
            notes.append(pose)
        elif pose is not None and self._saved is not None:
            self._saved.pose = pose
        return notes

    def _read_pose(self) -> CameraPose | str | None:
        """The pose file's pose (with lens intrinsics only: it was computed with them); why not, or None."""
        if self.pose_path is None or not self.pose_path.exists() or self._intrinsics is None:
            return None
        try:
            return read_camera_pose(self.pose_path)
        except ModelError as err:
            return f'ignoring the camera pose file: {err}'

    def use_saved(self, pipeline: VisionPipeline, size: tuple[int, int]) -> tuple[bool, str] | None:
        """Until a calibration is in use: the saved one, if made for ``size`` (width, height).

        (used, what to log) the first time, None afterwards or without a saved file.
        """
        if pipeline.calibration is not None or self._saved is None:
            return None
        saved, self._saved = self._saved, None
        if saved.image_size != size:
            return False, f'saved calibration is for {saved.image_size}, images are {size[0]}x{size[1]}: ignored'
        pipeline.set_calibration(saved)
        self.message = f'loaded {self.path}'
        return True, f'using the saved calibration {self.path}' + (
            f' and camera pose {self.pose_path}' if saved.pose is not None else '')

    def calibrated(self, event: str, calibration: Calibration | None) -> str:
        """A frame's calibration event (``FrameResult.calibration_event``); saves a new calibration.

        Returns why saving failed ('' when it did not).
        """
        self.message = event
        if not event.startswith('calibrated') or calibration is None:
            return ''
        return self.save(calibration)

    def recalibrate(self, pipeline: VisionPipeline, image: np.ndarray | None) -> tuple[bool, str]:
        """Calibrate from the corner markers in ``image`` now, save, write the pose (``~/calibrate``).

        (success, message): the message carries the figures (fit error, camera pose and its
        reprojection error, the lens verdict) and where they were written. Success is False when
        the calibration was refused (the previous one is kept) and when the lens check finds
        the lens uncalibrated (the new floor calibration is in use, but robots are not placed).
        """
        if image is None:
            return False, 'no camera image received yet'
        try:
            calib = pipeline.calibrate_image(image)
        except CalibrationError as err:
            return False, f'calibration failed, the previous one is kept: {err}'
        self.message = f'calibrated on request, fit error {calib.rms_error * 1000:.2f} mm'
        parts = [self.message, pose_text(calib)]
        lens = pipeline.health.lens_state()
        if calib.lens is not None:
            parts.append(f'lens {lens or "unchecked"}: {calib.lens.text()}')
        if calib.pose is not None and self.pose_path is not None:
            try:
                write_camera_pose(calib.pose, self.pose_path)
                parts.append(f'pose written to {self.pose_path}')
            except (OSError, ModelError) as err:
                parts.append(f'cannot write the camera pose to {self.pose_path}: {err}')
        error = self.save(calib)
        parts.append(error or f'saved to {self.path}')
        ok = lens not in ('uncalibrated', 'wrong intrinsics')
        if not ok:
            parts.insert(0, 'the lens is not calibrated: robots are not placed until it is (smart calibrate lens, '
                            'then intrinsics_file)')
        return ok, '; '.join(parts)

    def save(self, calibration: Calibration) -> str:
        """Write ``calibration`` to the file; why it could not be written ('' when it was)."""
        try:
            calibration.save(self.path)
        except OSError as err:
            return f'cannot save the calibration to {self.path}: {err}'
        return ''


def _stamp(path: Path | None) -> tuple[Path, int] | None:
    """(path, modification time in ns) of a file that is there, else None."""
    if path is None:
        return None
    try:
        return (path, path.stat().st_mtime_ns)
    except OSError:
        return None


def pose_text(calib: Calibration) -> str:
    """The camera pose of a calibration in one line (or why there is none)."""
    pose = calib.pose
    if pose is None:
        return 'no camera pose: no lens intrinsics (the arena file\'s camera.position is used for the markers\' height)'
    x, y, z = pose.position
    roll, pitch, yaw = pose.rpy_deg
    return (f'camera at ({x:.4f}, {y:.4f}, {z:.4f}) m, roll {roll:+.3f} pitch {pitch:+.3f} yaw {yaw:+.3f} deg '
            f'(tilt {pose.tilt_deg:.2f} deg), reprojection {pose.reprojection_px:.3f} px over '
            f'{4 * len(pose.markers)} corners of markers {list(pose.markers)}')
