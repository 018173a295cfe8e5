"""The vision node's calibration file and what it says about the calibration in use (no ROS).

At start the node recalibrates from the corner markers as soon as they are seen; the file
written by the last run bridges the gap (its image size must match the first frame). Every
successful calibration, automatic or asked for, is saved. The node logs what these
methods return.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from smart_vision.calibration import Calibration, Intrinsics
from smart_vision.exceptions import CalibrationError
from smart_vision.pipeline import VisionPipeline


class CalibrationKeeper:
    """The calibration file at ``path``: read once, written after each calibration; ``message`` for diagnostics."""

    def __init__(self, path: Path, intrinsics: Intrinsics | None = None) -> None:
        self.path = path
        self.message = 'not calibrated yet'
        self._intrinsics = intrinsics
        self._saved: Calibration | None = None  # read at start, not used yet

    def load(self) -> str:
        """Read the saved calibration if there is one; why it is ignored ('' when read or absent)."""
        if not self.path.exists():
            return ''
        try:
            self._saved = Calibration.load(self.path, self._intrinsics)
        except CalibrationError as err:
            return f'ignoring the saved calibration: {err}'
        return ''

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
        return True, f'using the saved calibration {self.path}'

    def calibrated(self, event: str, calibration: Calibration | None) -> str:
        """A frame's calibration event (``FrameResult.calibration_event``); saves a new calibration.

        Returns why saving failed ('' when it did not).
        """
        self.message = event
        if not event.startswith('calibrated') or calibration is None:
            return ''
        return self.save(calibration)

    def recalibrate(self, pipeline: VisionPipeline, image: np.ndarray | None) -> tuple[bool, str]:
        """Calibrate from the corner markers in ``image`` now and save (``~/calibrate``): (success, message)."""
        if image is None:
            return False, 'no camera image received yet'
        try:
            calib = pipeline.calibrate_image(image)
        except CalibrationError as err:
            return False, f'calibration failed, the previous one is kept: {err}'
        error = self.save(calib)
        self.message = f'calibrated on request, fit error {calib.rms_error * 1000:.2f} mm'
        if error:
            return True, f'{self.message}; {error}'
        return True, f'{self.message}; saved to {self.path}'

    def save(self, calibration: Calibration) -> str:
        """Write ``calibration`` to the file; why it could not be written ('' when it was)."""
        try:
            calibration.save(self.path)
        except OSError as err:
            return f'cannot save the calibration to {self.path}: {err}'
        return ''
