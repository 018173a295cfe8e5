"""The arena floor seen by a camera: the floor homography from the corner markers (pure numpy).

One definition for every part that maps image pixels to the floor or back
(vision's calibration, the dashboard's view): a plane projective map
:class:`Homography`, a least-squares fit of one from point pairs
(:func:`fit_homography`, the normalised direct linear transform), and the
corner markers' floor points (:func:`marker_floor_corners`).

The corner markers lie flat on the floor with their own axes along the
arena's: a marker's corner 0 → corner 1 runs along arena +x and corner 3 →
corner 0 along +y, so OpenCV's corner order (top-left, top-right,
bottom-right, bottom-left in the marker's own image) is, on the floor,
(−s/2, +s/2), (+s/2, +s/2), (+s/2, −s/2), (−s/2, −s/2) from the centre.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from smart_common.exceptions import HomographyError

# Corner k of a flat marker, in units of its side, in OpenCV's corner order.
_UNIT_CORNERS = np.array([[-0.5, 0.5], [0.5, 0.5], [0.5, -0.5], [-0.5, -0.5]], dtype=np.float64)


def marker_floor_corners(center: Sequence[float], size: float) -> np.ndarray:
    """(4, 2) floor points (metres) of a flat marker's corners, in OpenCV's corner order."""
    return np.asarray(center, dtype=np.float64).reshape(1, 2) + _UNIT_CORNERS * float(size)


class Homography:
    """A plane projective map ``H``: points (x, y) of one plane → points (u, v) of another."""

    def __init__(self, matrix: Sequence[Sequence[float]] | np.ndarray) -> None:
        m = np.asarray(matrix, dtype=np.float64)
        if m.shape != (3, 3) or not np.all(np.isfinite(m)):
            raise HomographyError(f'a homography must be a finite 3x3 matrix, got shape {m.shape}')
        scale = np.abs(m).max()
        if scale == 0.0 or abs(np.linalg.det(m / scale)) < 1e-12:
            raise HomographyError('the homography is singular (its points are collinear or coincide)')
        self.matrix = m / m[2, 2] if abs(m[2, 2]) > 1e-12 * scale else m / scale
        self.inverse_matrix = np.linalg.inv(self.matrix)

    @classmethod
    def from_points(cls, src: Sequence[Sequence[float]] | np.ndarray,
                    dst: Sequence[Sequence[float]] | np.ndarray) -> Homography:
        """The least-squares homography mapping ``src`` (N ≥ 4 points) onto ``dst``."""
        return cls(fit_homography(src, dst))

    def apply(self, points: np.ndarray | Sequence[Sequence[float]]) -> np.ndarray:
        """(N, 2) points → (N, 2) mapped points."""
        return _apply(self.matrix, points)

    def apply_inverse(self, points: np.ndarray | Sequence[Sequence[float]]) -> np.ndarray:
        """(N, 2) points of the target plane → (N, 2) points of the source plane."""
        return _apply(self.inverse_matrix, points)

    def project(self, x: float, y: float) -> tuple[float, float]:
        """The one point (u, v) that (x, y) maps to."""
        p = self.matrix @ np.array([x, y, 1.0])
        return float(p[0] / p[2]), float(p[1] / p[2])

    def inverse(self) -> Homography:
        """The map back, as a homography of its own."""
        return Homography(self.inverse_matrix)

    def as_list(self) -> list[list[float]]:
        """The matrix as nested lists (for JSON and YAML)."""
        return [[float(c) for c in row] for row in self.matrix]


def _apply(matrix: np.ndarray, points: np.ndarray | Sequence[Sequence[float]]) -> np.ndarray:
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    h = pts @ matrix[:, :2].T + matrix[:, 2]
    return h[:, :2] / h[:, 2:3]


def _normaliser(pts: np.ndarray) -> np.ndarray:
    """Hartley's normalisation: centroid to the origin, mean distance √2 (a well-conditioned fit)."""
    c = pts.mean(axis=0)
    d = np.sqrt(((pts - c) ** 2).sum(axis=1)).mean()
    if not np.isfinite(d) or d <= 0.0:
        raise HomographyError('the points coincide: no homography')
    s = np.sqrt(2.0) / d
    return np.array([[s, 0.0, -s * c[0]], [0.0, s, -s * c[1]], [0.0, 0.0, 1.0]])


def fit_homography(src: Sequence[Sequence[float]] | np.ndarray,
                   dst: Sequence[Sequence[float]] | np.ndarray) -> np.ndarray:
    """3×3 matrix H with dst ≈ H·src, by the normalised DLT over all N ≥ 4 pairs (algebraic least squares)."""
    a = np.asarray(src, dtype=np.float64).reshape(-1, 2)
    b = np.asarray(dst, dtype=np.float64).reshape(-1, 2)
    if len(a) != len(b) or len(a) < 4:
        raise HomographyError(f'a homography needs at least 4 point pairs, got {len(a)} and {len(b)}')
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise HomographyError('the points of a homography fit must be finite')
    ta, tb = _normaliser(a), _normaliser(b)
    an = a @ ta[:2, :2].T + ta[:2, 2]
    bn = b @ tb[:2, :2].T + tb[:2, 2]
    n = len(a)
    rows = np.zeros((2 * n, 9))
    x, y, u, v = an[:, 0], an[:, 1], bn[:, 0], bn[:, 1]
    rows[0::2, 0:3] = np.column_stack((x, y, np.ones(n)))
    rows[0::2, 6:9] = -np.column_stack((u * x, u * y, u))
    rows[1::2, 3:6] = np.column_stack((x, y, np.ones(n)))
    rows[1::2, 6:9] = -np.column_stack((v * x, v * y, v))
    _, sv, vt = np.linalg.svd(rows)
    if sv[-2] < 1e-10 * sv[0]:
        raise HomographyError('the points are degenerate (three of them on one line?): no unique homography')
    hn = vt[-1].reshape(3, 3)
    h = np.linalg.inv(tb) @ hn @ ta
    return h / h[2, 2] if abs(h[2, 2]) > 1e-12 else h


@dataclass(frozen=True)
class CornerFit:
    """A floor homography fitted on the corner markers seen in one image."""

    homography: Homography  # image pixels → floor metres
    markers: tuple[int, ...]  # corner markers used, sorted
    rms_m: float  # root mean square of the fitted corners' floor residuals, metres
    max_m: float  # the largest residual, metres


def fit_corner_markers(detections: Mapping[int, np.ndarray], positions: Mapping[int, Sequence[float]],
                       size: float, min_markers: int = 2) -> CornerFit:
    """Fit image → floor on the corners of the corner markers found (id → (4, 2) pixels, OpenCV order).

    Markers not in ``positions`` are ignored; fewer than ``min_markers`` known
    ones raise :class:`HomographyError` naming the ones that are missing.
    """
    used = sorted(int(m) for m in detections if int(m) in positions)
    if len(used) < max(1, min_markers):
        missing = sorted(int(m) for m in positions if int(m) not in used)
        raise HomographyError(f'corner markers not found in the image: {missing} '
                              f'(found {used}; need at least {min_markers})')
    pix = np.concatenate([np.asarray(detections[m], dtype=np.float64).reshape(4, 2) for m in used])
    floor = np.concatenate([marker_floor_corners(positions[m], size) for m in used])
    h = Homography.from_points(pix, floor)
    residual = np.hypot(*(h.apply(pix) - floor).T)
    return CornerFit(h, tuple(used), float(np.sqrt(np.mean(residual ** 2))), float(residual.max()))
