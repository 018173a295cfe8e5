"""Is the lens model right? The corner markers' shapes and the robot markers' sizes tell (numpy, no ROS).

The floor homography is fitted on the 16 corners of the four corner markers:
near the four image corners, where it is pinned by construction, so its fit
error says little about the rest of the floor. A wide lens without
intrinsics (k1 = -0.2) leaves a fit of 8.7 mm there and every robot 35 mm off
in the middle. But every marker is a square of known size: under a radial
distortion the corner markers are squeezed along the image radius and the
markers in the middle of the image are magnified against those at its edge.

:func:`check_lens` fits the one radial term that explains what the markers
show, a lens that puts an ideal pixel ``p`` at ``c + (p - c) (1 + a r^2)``
(``c`` the principal point, ``r`` the distance of ``p`` from it over the
image's half diagonal: OpenCV's k1 term in other units, negative for a
barrel; on the pixels the homography sees, undistorted ones when intrinsics
are given), then measures what it
implies: the floor points of the arena mapped through that model and through
the plain homography in use, over the whole arena (:class:`LensCheck`). With
the right intrinsics ``a`` is ~0 and so is the implied error; without them,
or with another camera's, it says how far off the floor map is, before any
robot is placed wrongly. Cost: ~40 fits of 16 points, a few ms, once per
calibration (and when the robots' markers are measured).

The evidence: the corner markers' 16 corners (their positions, so their
shapes and sizes), and the robot markers seen (their four sides and two
diagonals on the floor, pulled to their own height, over their true size,
against the mean of those ratios: how the scale varies across the image, not
the scale itself, which a detector's corner bias or a misprint changes too).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
import math

import numpy as np

from smart_common.exceptions import HomographyError
from smart_common.floor import fit_homography, marker_floor_corners

A_LIMIT = 0.6  # the largest |a| looked for: beyond any lens a floor camera has
COARSE = 13  # values of a tried before the fine search
FINE = 24  # golden-section steps after it (the bracket shrinks to ~1e-6)
ITERATIONS = 8  # fixed-point steps of the inverse radial map
GRID_STEP = 0.05  # m between the arena points the implied error is measured on
ROBOT_WEIGHT = 1.0  # a robot marker's side residual against a corner's position residual (both metres)


@dataclass(frozen=True)
class RobotMarker:
    """One robot marker seen: its (4, 2) pixel corners, true side (m) and height above the floor (m)."""

    corners: np.ndarray
    size: float
    height: float


@dataclass(frozen=True)
class LensCheck:
    """What the markers say about the lens model in use.

    ``a``: the radial term that explains them (0: the model is right); ``implied_*``: the floor
    error (m) the homography in use then has over the arena, median, 95th percentile and largest;
    ``marker_scale``: the robot markers' median side on the floor over their true size as the
    homography in use measures them (None: no robot marker), ``robots``: how many were used.
    """

    a: float
    implied_median: float
    implied_p95: float
    implied_max: float
    corner_rms: float  # m, the corner fit as it is (a = 0)
    corner_rms_fitted: float  # m, the corner fit with the radial term
    marker_scale: float | None
    robots: int

    def text(self) -> str:
        """One line for logs and diagnostics."""
        scale = '' if self.marker_scale is None else (
            f', {self.robots} robot marker{"s" if self.robots != 1 else ""} measure '
            f'{(self.marker_scale - 1) * 100:+.1f} % against their size')
        return (f'implied floor error {self.implied_p95 * 1000:.1f} mm (p95; median {self.implied_median * 1000:.1f}) '
                f'from radial distortion a = {self.a:+.4f}{scale}; corner fit {self.corner_rms * 1000:.2f} mm, '
                f'{self.corner_rms_fitted * 1000:.2f} mm with it')


class _Model:
    """The corner markers and robot markers of one check, and the radial correction of their pixels."""

    def __init__(self, corners: np.ndarray, floor: np.ndarray, robots: Sequence[RobotMarker],
                 centre: np.ndarray, half_diagonal: float, camera_z: float) -> None:
        self.centre = centre
        self.norm = 1.0 / half_diagonal
        self.corners = corners
        self.floor = floor
        self.robot_px = np.concatenate([r.corners.reshape(4, 2) for r in robots]) if robots else np.zeros((0, 2))
        self.robot_size = np.array([r.size for r in robots])
        self.robot_pull = np.array([1.0 - r.height / camera_z for r in robots])

    def distort(self, px: np.ndarray, a: float) -> np.ndarray:
        """Ideal pixels → where a lens with the radial term ``a`` puts them: ``c + (p - c) (1 + a r^2)``."""
        d = px - self.centre
        r2 = (d * d).sum(axis=1, keepdims=True) * self.norm ** 2
        return self.centre + d * (1.0 + a * r2)

    def correct(self, px: np.ndarray, a: float) -> np.ndarray:
        """The inverse of :meth:`distort` (fixed point: |a r^2| is well below 1 here)."""
        d = px - self.centre
        out = d
        for _ in range(ITERATIONS):
            r2 = (out * out).sum(axis=1, keepdims=True) * self.norm ** 2
            out = d / (1.0 + a * r2)
        return self.centre + out

    def fit(self, a: float) -> tuple[np.ndarray, float, np.ndarray]:
        """(homography, corner residuals' sum of squares, robot residuals) with the radial term ``a``."""
        h = fit_homography(self.correct(self.corners, a), self.floor)
        res = _apply(h, self.correct(self.corners, a)) - self.floor
        return h, float((res * res).sum()), self._robot_residuals(h, a)

    def _robot_residuals(self, h: np.ndarray, a: float) -> np.ndarray:
        if not len(self.robot_size):
            return np.zeros(0)
        f = _apply(h, self.correct(self.robot_px, a)).reshape(-1, 4, 2)
        sides = np.linalg.norm(f - np.roll(f, -1, axis=1), axis=2)  # (n, 4)
        diagonals = np.linalg.norm(f[:, [2, 3]] - f[:, [0, 1]], axis=2) / math.sqrt(2.0)  # (n, 2)
        ratio = np.hstack((sides, diagonals)) * (self.robot_pull / self.robot_size)[:, None]
        # Against their common scale, not their nominal size: a detector's corner bias (~1 % on a
        # 25 px marker) or markers printed at another scale change every marker alike; a lens changes
        # them with their place in the image.
        return ((ratio - ratio.mean()) * self.robot_size[:, None]).ravel()

    def robot_scale(self, h: np.ndarray) -> float | None:
        """The robot markers' median side on the floor over their true side, through ``h`` as it is."""
        if not len(self.robot_size):
            return None
        f = _apply(h, self.robot_px).reshape(-1, 4, 2)
        sides = np.linalg.norm(f - np.roll(f, -1, axis=1), axis=2) * (self.robot_pull / self.robot_size)[:, None]
        return float(np.median(sides))

    def cost(self, a: float) -> float:
        try:
            _, corner, robots = self.fit(a)
        except HomographyError:
            return math.inf
        return corner + ROBOT_WEIGHT * float((robots * robots).sum())


def _apply(h: np.ndarray, pts: np.ndarray) -> np.ndarray:
    q = pts @ h[:, :2].T + h[:, 2]
    return q[:, :2] / q[:, 2:3]


def _minimise(cost, lo: float, hi: float) -> float:
    """The a of least cost: a coarse scan of [lo, hi], then a golden-section search around its best."""
    grid = np.linspace(lo, hi, COARSE)
    values = [cost(float(a)) for a in grid]
    k = int(np.argmin(values))
    left, right = float(grid[max(k - 1, 0)]), float(grid[min(k + 1, COARSE - 1)])
    g = (math.sqrt(5.0) - 1.0) / 2.0
    x1, x2 = right - g * (right - left), left + g * (right - left)
    f1, f2 = cost(x1), cost(x2)
    for _ in range(FINE):
        if f1 < f2:
            right, x2, f2 = x2, x1, f1
            x1 = right - g * (right - left)
            f1 = cost(x1)
        else:
            left, x1, f1 = x1, x2, f2
            x2 = left + g * (right - left)
            f2 = cost(x2)
    return (left + right) / 2.0


def check_lens(detections: Mapping[int, np.ndarray], positions: Mapping[int, Sequence[float]], size: float,
               arena_size: tuple[float, float], centre: Sequence[float], image_size: tuple[int, int],
               camera_z: float, robots: Sequence[RobotMarker] = ()) -> LensCheck:
    """The lens check of one calibration (module docstring).

    ``detections``: corner marker id → (4, 2) pixels as the homography sees them (undistorted with
    the intrinsics when there are some); ``positions``, ``size``: the corner markers of the arena
    file; ``centre``: the principal point (pixels); ``camera_z``: the camera's height (robots' pull).
    HomographyError when fewer than two corner markers are given.
    """
    used = sorted(m for m in detections if m in positions)
    if len(used) < 2:
        raise HomographyError(f'the lens check needs at least two corner markers, got {used}')
    corners = np.concatenate([np.asarray(detections[m], dtype=np.float64).reshape(4, 2) for m in used])
    floor = np.concatenate([marker_floor_corners(positions[m], size) for m in used])
    model = _Model(corners, floor, list(robots), np.asarray(centre, dtype=np.float64),
                   0.5 * math.hypot(*image_size), camera_z)
    a = _minimise(model.cost, -A_LIMIT, A_LIMIT)
    h0, rss0, _ = model.fit(0.0)
    ha, rssa, _ = model.fit(a)
    errors = _implied_errors(model, h0, ha, a, arena_size)
    n = len(corners)
    return LensCheck(a, float(np.median(errors)), float(np.percentile(errors, 95)), float(errors.max()),
                     math.sqrt(rss0 / n), math.sqrt(rssa / n), model.robot_scale(h0), len(model.robot_size))


def _implied_errors(model: _Model, h0: np.ndarray, ha: np.ndarray, a: float,
                    arena_size: tuple[float, float]) -> np.ndarray:
    """|floor point through the plain homography − the true one| over a grid of the arena (m)."""
    length, width = arena_size
    xs = np.linspace(0.0, length, max(2, round(length / GRID_STEP) + 1))
    ys = np.linspace(0.0, width, max(2, round(width / GRID_STEP) + 1))
    gx, gy = np.meshgrid(xs, ys)
    truth = np.column_stack((gx.ravel(), gy.ravel()))
    pixels = model.distort(_apply(np.linalg.inv(ha), truth), a)  # where the lens puts them
    return np.hypot(*(_apply(h0, pixels) - truth).T)
