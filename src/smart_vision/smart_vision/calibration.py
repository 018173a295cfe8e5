"""Pixel → arena calibration: a floor homography from the corner markers, lens model, parallax.

The homography ``H`` maps undistorted pixel coordinates to floor points
(z = 0) of the ``arena`` frame; it is fitted by ``smart_common.floor`` (the
one corner-marker fit of the product, the dashboard's too) on the corners of
the corner markers, undistorted first when the lens model is known. A point
seen at height ``h`` above the floor (a robot's marker) maps through ``H`` to
where its camera ray meets the floor; the true point lies on that ray, so its
floor position is pulled toward the camera's nadir by ``1 - h / camera_z``.

The steps are apart so that a bring-up can use them one by one: the lens
(:class:`Intrinsics`), the undistorted corner points (:func:`undistorted_corners`),
the fit (:func:`calibrate`), the parallax (:func:`parallax_correct`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import os
from pathlib import Path
import time

import cv2
import numpy as np
import yaml

from smart_common.arena import ArenaConfig
from smart_common.exceptions import HomographyError
from smart_common.floor import Homography, fit_corner_markers
from smart_vision.exceptions import CalibrationError, ConfigError


@dataclass
class Intrinsics:
    """Pinhole camera matrix and OpenCV distortion coefficients."""

    camera_matrix: np.ndarray
    dist_coeffs: np.ndarray

    def undistort(self, pixels: np.ndarray) -> np.ndarray:
        """Undistort (N, 2) pixel coordinates; the result is in pixels of the same camera matrix."""
        pts = np.asarray(pixels, dtype=np.float64).reshape(-1, 1, 2)
        out = cv2.undistortPoints(pts, self.camera_matrix, self.dist_coeffs, P=self.camera_matrix)
        return out.reshape(-1, 2)

    def distort(self, pixels: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`undistort`: ideal pixels (N, 2) → pixels of the real lens."""
        pts = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        k = self.camera_matrix
        norm = np.column_stack(((pts[:, 0] - k[0, 2]) / k[0, 0], (pts[:, 1] - k[1, 2]) / k[1, 1], np.ones(len(pts))))
        out, _ = cv2.projectPoints(norm, np.zeros(3), np.zeros(3), k, self.dist_coeffs)
        return out.reshape(-1, 2)


def load_intrinsics(path: str | Path) -> Intrinsics:
    """Read an OpenCV calibration YAML (``camera_matrix`` and ``distortion_coefficients`` nodes).

    Both the OpenCV ``FileStorage`` form (``!!opencv-matrix``) and a plain YAML
    form (``camera_matrix: {data: [...]}`` or nested lists) are accepted.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f'{path}: camera intrinsics file does not exist')
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        try:
            k = fs.getNode('camera_matrix').mat() if fs.isOpened() else None
            d = fs.getNode('distortion_coefficients').mat() if fs.isOpened() else None
        finally:
            fs.release()
    except cv2.error:
        k = d = None  # not OpenCV's own YAML dialect: read it as plain YAML below
    if k is not None and d is not None:
        return _checked_intrinsics(path, k, d)
    try:
        data = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (OSError, yaml.YAMLError) as err:
        raise ConfigError(f'{path}: cannot read camera intrinsics: {err}') from err
    if not isinstance(data, dict):
        raise ConfigError(f'{path}: camera intrinsics must be a mapping with camera_matrix, distortion_coefficients')

    def matrix(name: str) -> np.ndarray:
        node = data.get(name)
        if isinstance(node, dict):
            node = node.get('data')
        if node is None:
            raise ConfigError(f'{path}: field {name!r}: missing')
        try:
            return np.asarray(node, dtype=np.float64)
        except (TypeError, ValueError) as err:
            raise ConfigError(f'{path}: field {name!r}: not a list of numbers') from err

    return _checked_intrinsics(path, matrix('camera_matrix'), matrix('distortion_coefficients'))


def _checked_intrinsics(path: Path, k: np.ndarray, d: np.ndarray) -> Intrinsics:
    k = np.asarray(k, dtype=np.float64)
    if k.size != 9:
        raise ConfigError(f'{path}: field camera_matrix: expected 9 numbers (3×3), got {k.size}')
    k = k.reshape(3, 3)
    if k[0, 0] <= 0 or k[1, 1] <= 0:
        raise ConfigError(f'{path}: field camera_matrix: focal lengths must be > 0')
    d = np.asarray(d, dtype=np.float64).reshape(-1)
    if d.size not in (4, 5, 8, 12, 14):
        raise ConfigError(f'{path}: field distortion_coefficients: expected 4, 5, 8, 12 or 14 numbers, got {d.size}')
    return Intrinsics(k, d)


@dataclass
class Calibration:
    """A pixel → floor homography for one image size, with its quality and origin."""

    homography: np.ndarray
    image_size: tuple[int, int]  # (width, height)
    rms_error: float  # metres, corner markers reprojected onto the floor
    markers: list[int] = field(default_factory=list)
    created: float = 0.0  # UNIX time
    intrinsics: Intrinsics | None = None

    def __post_init__(self) -> None:
        # The map itself (smart_common.floor): checked finite and invertible, scaled to H[2, 2] = 1.
        try:
            self.floor = Homography(np.asarray(self.homography, dtype=np.float64).reshape(3, 3))
        except (HomographyError, ValueError) as err:
            raise CalibrationError(f'not a pixel -> floor homography: {err}') from err
        self.homography = self.floor.matrix

    def undistort(self, pixels: np.ndarray) -> np.ndarray:
        """Pixels of the real lens → ideal (undistorted) pixels; identity without intrinsics."""
        pts = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        return pts if self.intrinsics is None else self.intrinsics.undistort(pts)

    def pixels_to_floor(self, pixels: np.ndarray) -> np.ndarray:
        """(N, 2) pixels of the real image → (N, 2) floor points (metres) where their rays meet z = 0."""
        # OpenCV applies the homography's matrix: 1.7 us for a frame's markers, numpy's apply 7 us.
        return cv2.perspectiveTransform(self.undistort(pixels).reshape(-1, 1, 2), self.floor.matrix).reshape(-1, 2)

    def floor_to_pixels(self, points: np.ndarray) -> np.ndarray:
        """(N, 2) floor points → pixels of the real image (inverse of :meth:`pixels_to_floor`)."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 1, 2)
        ideal = cv2.perspectiveTransform(pts, self.floor.inverse_matrix).reshape(-1, 2)
        return ideal if self.intrinsics is None else self.intrinsics.distort(ideal)

    # ------------------------------------------------------------------ files
    def save(self, path: str | Path) -> None:
        """Write the calibration as YAML (homography row-major, image size, error, markers)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        data = {
            'homography': [[float(v) for v in row] for row in self.homography],
            'image_width': int(self.image_size[0]),
            'image_height': int(self.image_size[1]),
            'rms_error_m': float(self.rms_error),
            'markers': [int(m) for m in self.markers],
            'created': float(self.created),
        }
        tmp = path.with_name(f'.{path.name}.{os.getpid()}.tmp')  # unique: several nodes may share the file
        tmp.write_text(
            '# pixel -> arena floor homography written by smart_vision (see docs/vision.md)\n'
            + yaml.safe_dump(data, sort_keys=False),
            encoding='utf-8',
        )
        tmp.replace(path)

    @classmethod
    def load(cls, path: str | Path, intrinsics: Intrinsics | None = None) -> Calibration:
        """Read a file written by :meth:`save`; raise CalibrationError naming file, field and reason."""
        path = Path(path)
        try:
            data = yaml.safe_load(path.read_text(encoding='utf-8'))
        except (OSError, yaml.YAMLError) as err:
            raise CalibrationError(f'{path}: cannot read the calibration file: {err}') from err
        if not isinstance(data, dict):
            raise CalibrationError(f'{path}: a calibration file must be a mapping')
        try:
            h = np.asarray(data['homography'], dtype=np.float64)
            size = (int(data['image_width']), int(data['image_height']))
        except (KeyError, TypeError, ValueError) as err:
            raise CalibrationError(f'{path}: field {err}: missing or malformed') from err
        if h.shape != (3, 3):
            raise CalibrationError(f'{path}: field homography: expected an invertible 3×3 matrix')
        try:
            return cls(h, size, float(data.get('rms_error_m', math.nan)), [int(m) for m in data.get('markers', [])],
                       float(data.get('created', 0.0)), intrinsics)
        except CalibrationError as err:
            raise CalibrationError(f'{path}: field homography: expected an invertible 3×3 matrix ({err})') from err


def undistorted_corners(detections: dict[int, np.ndarray], intrinsics: Intrinsics | None) -> dict[int, np.ndarray]:
    """Marker id → its (4, 2) pixel corners as an ideal (undistorted) camera sees them; as given without a lens."""
    if intrinsics is None:
        return detections
    return {m: intrinsics.undistort(np.asarray(c, dtype=np.float64).reshape(4, 2)) for m, c in detections.items()}


def calibrate(
    detections: dict[int, np.ndarray],
    arena: ArenaConfig,
    image_size: tuple[int, int],
    intrinsics: Intrinsics | None = None,
    max_rms: float = 0.01,
) -> Calibration:
    """Compute the homography from detected corner markers (id → (4, 2) pixel corners).

    Needs all corner markers of the arena file (their 16 corners are fitted by
    least squares, ``smart_common.floor.fit_corner_markers``). Raises CalibrationError
    naming the missing markers, or the fit error when above ``max_rms`` metres.
    """
    try:
        fit = fit_corner_markers(undistorted_corners(detections, intrinsics), arena.corner_positions,
                                 arena.corner_size, min_markers=len(arena.corner_positions))
    except HomographyError as err:
        raise CalibrationError(str(err)) from err
    if fit.rms_m > max_rms:
        raise CalibrationError(
            f'corner-marker fit error {fit.rms_m * 1000:.1f} mm exceeds {max_rms * 1000:.1f} mm '
            '(wrong marker positions in the arena file, or a distorted lens without intrinsics)'
        )
    return Calibration(fit.homography.matrix, image_size, fit.rms_m, list(fit.markers), time.time(), intrinsics)


def parallax_correct(floor_xy: np.ndarray, height: float | np.ndarray,
                     camera_position: tuple[float, float, float]) -> np.ndarray:
    """Floor intersections (N, 2) of the rays through points at ``height`` → those points' true (x, y).

    ``height``: one height for all points, or one per point (N,): many markers at once.
    """
    cx, cy, cz = camera_position
    pts = np.asarray(floor_xy, dtype=np.float64).reshape(-1, 2)
    scale = 1.0 - np.asarray(height, dtype=np.float64) / cz
    c = np.array([cx, cy])
    return c + (pts - c) * (scale[:, None] if scale.ndim else scale)
