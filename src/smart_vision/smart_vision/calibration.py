"""Pixel → arena calibration: a floor homography from the corner markers, lens model, camera pose, parallax.

The homography ``H`` maps undistorted pixel coordinates to floor points
(z = 0) of the ``arena`` frame; it is fitted by ``smart_common.floor`` (the
one corner-marker fit of the product, the dashboard's too) on the corners of
the corner markers, undistorted first when the lens model is known. A point
seen at height ``h`` above the floor (a robot's marker) maps through ``H`` to
where its camera ray meets the floor; the true point lies on that ray, the
line from the floor point to the camera's optical centre ``C``, where it
crosses the plane z = h: ``C_xy + (F - C_xy) (1 - h / C_z)``. That is exact
for any tilt of the camera, given its true optical centre: the pose's
(:func:`solve_pose`, ``solvePnP`` on the corner markers with the intrinsics)
when there is one, else the arena file's hand-measured ``camera.position``.

The steps are apart so that a bring-up can use them one by one: the lens
(:class:`Intrinsics`, :func:`load_intrinsics`), the undistorted corner points
(:func:`undistorted_corners`), the fit (:func:`calibrate`), the lens check
(:func:`check_lens_of`), the camera pose (:func:`solve_pose`), the parallax
(:func:`parallax_correct`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
import math
import os
from pathlib import Path
import time

import cv2
import numpy as np
import yaml

from smart_common.arena import ArenaConfig
from smart_common.camera_info import read_camera_info
from smart_common.camera_pose import CameraPose
from smart_common.exceptions import HomographyError, ModelError
from smart_common.floor import Homography, fit_corner_markers, marker_floor_corners
from smart_vision.exceptions import CalibrationError, ConfigError
from smart_vision.lens_check import LensCheck, RobotMarker, check_lens

#: Undistortion of points: iterate until the point reprojects within 1e-6 px, at most 40 steps (a k1 = -0.25,
#: k2 = 0.05 lens converges to 1e-6 px within 20 steps at the image corners).
UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-6)


@dataclass
class Intrinsics:
    """Pinhole camera matrix and OpenCV distortion coefficients (and the image size they are for, when known)."""

    camera_matrix: np.ndarray
    dist_coeffs: np.ndarray
    image_size: tuple[int, int] | None = None  # (width, height); None: not said (an OpenCV file without it)
    source: str = ''  # the file it was read from

    @property
    def principal_point(self) -> tuple[float, float]:
        return (float(self.camera_matrix[0, 2]), float(self.camera_matrix[1, 2]))

    def undistort(self, pixels: np.ndarray) -> np.ndarray:
        """Undistort (N, 2) pixel coordinates; the result is in pixels of the same camera matrix.

        Iterated until it converges (:data:`UNDISTORT_CRITERIA`): OpenCV's default, five fixed-point
        steps, leaves up to 1.2 px near the corners of a k1 = -0.25 lens, where the corner markers are.
        """
        pts = np.asarray(pixels, dtype=np.float64).reshape(-1, 1, 2)
        out = cv2.undistortPoints(pts, self.camera_matrix, self.dist_coeffs, None, None, self.camera_matrix,
                                  UNDISTORT_CRITERIA)
        return out.reshape(-1, 2)

    def distort(self, pixels: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`undistort`: ideal pixels (N, 2) → pixels of the real lens."""
        pts = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        k = self.camera_matrix
        norm = np.column_stack(((pts[:, 0] - k[0, 2]) / k[0, 0], (pts[:, 1] - k[1, 2]) / k[1, 1], np.ones(len(pts))))
        out, _ = cv2.projectPoints(norm, np.zeros(3), np.zeros(3), k, self.dist_coeffs)
        return out.reshape(-1, 2)

    def check_image_size(self, size: tuple[int, int]) -> None:
        """CalibrationError when the intrinsics were made for other images than ``size`` (width, height)."""
        if self.image_size is not None and tuple(self.image_size) != tuple(size):
            raise CalibrationError(f'the lens intrinsics {self.source or ""} are for {self.image_size[0]}x'
                                   f'{self.image_size[1]} images, the camera sends {size[0]}x{size[1]}: '
                                   'calibrate the lens at this resolution (smart calibrate lens)')


def load_intrinsics(path: str | Path) -> Intrinsics:
    """Read the lens intrinsics: a ROS camera_info YAML (``smart_common.camera_info``) or OpenCV's own file.

    OpenCV's ``FileStorage`` form (``%YAML:1.0``, ``!!opencv-matrix`` nodes ``camera_matrix`` and
    ``distortion_coefficients``, optional ``image_width``/``image_height``), as ``cv2.FileStorage`` and
    OpenCV's calibration samples write it, is read as before; anything else must be a camera_info file.
    ConfigError names the file, the field and the reason.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f'{path}: camera intrinsics file does not exist')
    try:
        head = path.read_text(encoding='utf-8', errors='replace')[:4096]
    except OSError as err:
        raise ConfigError(f'{path}: cannot read camera intrinsics: {err}') from err
    if head.lstrip().startswith('%YAML') or '!!opencv-matrix' in head:
        return _opencv_intrinsics(path)
    try:
        info = read_camera_info(path)
    except ModelError as err:
        raise ConfigError(f'camera intrinsics: {err}') from err
    return Intrinsics(info.camera_matrix, info.dist_coeffs, info.image_size, str(path))


def _opencv_intrinsics(path: Path) -> Intrinsics:
    """OpenCV's FileStorage YAML (``camera_matrix``, ``distortion_coefficients``, maybe the image size)."""
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        try:
            k = fs.getNode('camera_matrix').mat() if fs.isOpened() else None
            d = fs.getNode('distortion_coefficients').mat() if fs.isOpened() else None
            w, h = (fs.getNode(n).real() if fs.isOpened() else 0.0 for n in ('image_width', 'image_height'))
        finally:
            fs.release()
    except cv2.error as err:
        raise ConfigError(f'{path}: not an OpenCV camera file: {err}') from err
    for name, value in (('camera_matrix', k), ('distortion_coefficients', d)):
        if value is None:
            raise ConfigError(f'{path}: field {name!r}: missing')
    k = np.asarray(k, dtype=np.float64)
    if k.size != 9:
        raise ConfigError(f'{path}: field camera_matrix: expected 9 numbers (3×3), got {k.size}')
    k = k.reshape(3, 3)
    if not np.all(np.isfinite(k)) or k[0, 0] <= 0 or k[1, 1] <= 0:
        raise ConfigError(f'{path}: field camera_matrix: focal lengths must be finite and > 0')
    d = np.asarray(d, dtype=np.float64).reshape(-1)
    if d.size not in (4, 5, 8, 12, 14) or not np.all(np.isfinite(d)):
        raise ConfigError(f'{path}: field distortion_coefficients: expected 4, 5, 8, 12 or 14 finite numbers, '
                          f'got {d.size}')
    size = (int(w), int(h)) if w > 0 and h > 0 else None
    return Intrinsics(k, d, size, str(path))


@dataclass
class Calibration:
    """A pixel → floor homography for one image size, with its quality and origin."""

    homography: np.ndarray
    image_size: tuple[int, int]  # (width, height)
    rms_error: float  # metres, corner markers reprojected onto the floor
    markers: list[int] = field(default_factory=list)
    created: float = 0.0  # UNIX time
    intrinsics: Intrinsics | None = None
    pose: CameraPose | None = None  # the camera's pose from the corner markers (needs the intrinsics)
    lens: LensCheck | None = None  # what the corner markers say about the lens model (lens_check)
    # The corner markers' pixel corners it was fitted on (id -> (4, 2), the real image); empty when loaded.
    corner_pixels: dict[int, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        # The map itself (smart_common.floor): checked finite and invertible, scaled to H[2, 2] = 1.
        try:
            self.floor = Homography(np.asarray(self.homography, dtype=np.float64).reshape(3, 3))
        except (HomographyError, ValueError) as err:
            raise CalibrationError(f'not a pixel -> floor homography: {err}') from err
        self.homography = self.floor.matrix

    def camera_position(self, configured: tuple[float, float, float]) -> tuple[float, float, float]:
        """The camera's optical centre for the robot markers' height: the pose's, else ``configured``."""
        return self.pose.position if self.pose is not None else configured

    def expected_corners(self, arena: ArenaConfig) -> dict[int, np.ndarray]:
        """Where each corner marker's corners are in the real image while the camera has not moved (id → (4, 2))."""
        out = dict(self.corner_pixels)
        for m, centre in arena.corner_positions.items():
            if m not in out:
                out[m] = self.floor_to_pixels(marker_floor_corners(centre, arena.corner_size))
        return out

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
    robots: Sequence[RobotMarker] = (),
) -> Calibration:
    """Calibrate from detected corner markers (id → (4, 2) pixel corners): homography, lens check, camera pose.

    Needs all corner markers of the arena file (their 16 corners are fitted by
    least squares, ``smart_common.floor.fit_corner_markers``). Raises CalibrationError
    naming the missing markers, or the fit error when above ``max_rms`` metres (with what
    the lens check says about it), or intrinsics made for another image size. The camera
    pose (:func:`solve_pose`) needs the intrinsics; without them it is None. ``robots``: the robot
    markers seen in the same image (real pixels), more evidence for the lens check.
    """
    if intrinsics is not None:
        intrinsics.check_image_size(image_size)
    ideal = undistorted_corners(detections, intrinsics)
    try:
        fit = fit_corner_markers(ideal, arena.corner_positions, arena.corner_size,
                                 min_markers=len(arena.corner_positions))
    except HomographyError as err:
        raise CalibrationError(str(err)) from err
    if intrinsics is not None:
        robots = [RobotMarker(intrinsics.undistort(r.corners), r.size, r.height) for r in robots]
    lens = check_lens_of(ideal, arena, image_size, intrinsics, robots)
    if fit.rms_m > max_rms:
        raise CalibrationError(
            f'corner-marker fit error {fit.rms_m * 1000:.1f} mm exceeds {max_rms * 1000:.1f} mm '
            '(wrong marker positions in the arena file, or a distorted lens without intrinsics: '
            f'{lens.text()})')
    pose = solve_pose(detections, arena, intrinsics) if intrinsics is not None else None
    used = {m: np.asarray(detections[m], dtype=np.float64).reshape(4, 2) for m in fit.markers}
    return Calibration(fit.homography.matrix, image_size, fit.rms_m, list(fit.markers), time.time(), intrinsics,
                       pose, lens, used)


def check_lens_of(ideal: dict[int, np.ndarray], arena: ArenaConfig, image_size: tuple[int, int],
                  intrinsics: Intrinsics | None, robots: Sequence[RobotMarker] = (),
                  camera_z: float | None = None) -> LensCheck:
    """:func:`lens_check.check_lens` on corner markers as the homography sees them (``ideal``: undistorted)."""
    w, h = image_size
    centre = intrinsics.principal_point if intrinsics is not None else ((w - 1) / 2.0, (h - 1) / 2.0)
    try:
        return check_lens(ideal, arena.corner_positions, arena.corner_size, arena.size, centre, image_size,
                          camera_z or arena.camera_position[2], robots)
    except HomographyError as err:
        raise CalibrationError(str(err)) from err


def solve_pose(detections: dict[int, np.ndarray], arena: ArenaConfig, intrinsics: Intrinsics) -> CameraPose:
    """The camera's pose in the arena frame from the corner markers' corners (real pixels) and the lens.

    ``solvePnP`` (IPPE, for points on a plane) on every corner of every corner marker, refined by
    Levenberg-Marquardt (``solvePnPRefineLM``); the reprojection error is the RMS in pixels over
    those corners. CalibrationError when fewer than 4 corners are known or the camera comes out
    below the floor.
    """
    used = sorted(m for m in detections if m in arena.corner_positions)
    if not used:
        raise CalibrationError('no corner marker to compute the camera pose from')
    floor = np.concatenate([marker_floor_corners(arena.corner_positions[m], arena.corner_size) for m in used])
    obj = np.column_stack((floor, np.zeros(len(floor))))
    img = np.concatenate([np.asarray(detections[m], dtype=np.float64).reshape(4, 2) for m in used])
    k, d = intrinsics.camera_matrix, intrinsics.dist_coeffs
    try:
        ok, rvec, tvec = cv2.solvePnP(obj, img, k, d, flags=cv2.SOLVEPNP_IPPE)
        if not ok:
            raise CalibrationError('solvePnP found no camera pose for the corner markers')
        rvec, tvec = cv2.solvePnPRefineLM(obj, img, k, d, rvec, tvec)
    except cv2.error as err:
        raise CalibrationError(f'camera pose: {err}') from err
    r_ac = cv2.Rodrigues(rvec)[0]  # arena -> camera
    position = (-r_ac.T @ tvec.reshape(3)).tolist()
    if not position[2] > 0:
        raise CalibrationError(f'camera pose: the camera comes out below the floor (z = {position[2]:.3f} m)')
    projected, _ = cv2.projectPoints(obj, rvec, tvec, k, d)
    rms = float(np.sqrt(np.mean(np.sum((projected.reshape(-1, 2) - img) ** 2, axis=1))))
    return CameraPose((position[0], position[1], position[2]), r_ac.T, rms, tuple(used), intrinsics.source,
                      time.strftime('%Y-%m-%dT%H:%M:%S%z'))


def pose_projection(pose: CameraPose, intrinsics: Intrinsics, points: np.ndarray) -> np.ndarray:
    """(N, 3) arena points → (N, 2) pixels of the real image seen by a camera at ``pose``."""
    r_ac = np.asarray(pose.rotation, dtype=np.float64).T
    tvec = -r_ac @ np.asarray(pose.position, dtype=np.float64)
    out, _ = cv2.projectPoints(np.asarray(points, dtype=np.float64).reshape(-1, 3), cv2.Rodrigues(r_ac)[0], tvec,
                               intrinsics.camera_matrix, intrinsics.dist_coeffs)
    return out.reshape(-1, 2)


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
