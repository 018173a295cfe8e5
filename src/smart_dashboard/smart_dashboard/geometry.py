"""The map between the arena floor and the camera image the page draws on.

The page draws everything in *view* pixels: the pixel grid of the camera image
(whatever size the JPEG it receives is, it is stretched onto that grid).
Overlays given in the ``arena`` frame (metres, on the floor) are projected with
a floor homography ``H`` (arena → view); a click is mapped back with ``H⁻¹``.

Two ways to get ``H``:

- :func:`overhead_homography`: a camera looking straight down from
  ``camera.position`` of ``arena.yaml``, image +u = arena +x, image +v = arena
  −y, principal point at the image centre. With ``pixels_per_metre = 0`` the
  scale fits the arena width plus 0.1 m on each side into the image height,
  which is the simulated camera's default geometry.
- :meth:`Homography.from_points`: the four arena corners as seen in the image
  (for a real camera that is not straight overhead).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math

import numpy as np

from .exceptions import DashboardConfigError

#: Margin (m) around the arena's width that the default view keeps visible.
DEFAULT_MARGIN = 0.1


class Homography:
    """A plane projective map from arena metres to view pixels, and back."""

    def __init__(self, matrix: Sequence[Sequence[float]] | np.ndarray) -> None:
        m = np.asarray(matrix, dtype=float)
        if m.shape != (3, 3) or not np.all(np.isfinite(m)):
            raise DashboardConfigError(f'a homography must be a finite 3x3 matrix, got shape {m.shape}')
        if abs(np.linalg.det(m)) < 1e-12:
            raise DashboardConfigError('the homography is singular (the image corners are collinear)')
        self.matrix = m / m[2, 2] if abs(m[2, 2]) > 1e-12 else m
        self.inverse = np.linalg.inv(self.matrix)

    @classmethod
    def from_points(
        cls, arena_points: Sequence[Sequence[float]], image_points: Sequence[Sequence[float]]
    ) -> Homography:
        """The homography that maps four arena points onto four image points."""
        src = np.asarray(arena_points, dtype=float)
        dst = np.asarray(image_points, dtype=float)
        if src.shape != (4, 2) or dst.shape != (4, 2):
            raise DashboardConfigError(
                f'need four arena points and four image points, got {src.shape} and {dst.shape}'
            )
        rows = []
        rhs = []
        for (x, y), (u, v) in zip(src, dst, strict=True):
            rows.append([x, y, 1, 0, 0, 0, -u * x, -u * y])
            rows.append([0, 0, 0, x, y, 1, -v * x, -v * y])
            rhs.extend([u, v])
        a = np.asarray(rows)
        if abs(np.linalg.det(a)) < 1e-9:
            raise DashboardConfigError('the image corners are degenerate (three of them on one line?)')
        h = np.linalg.solve(a, np.asarray(rhs))
        return cls(np.append(h, 1.0).reshape(3, 3))

    def project(self, x: float, y: float) -> tuple[float, float]:
        """View pixel (u, v) of the arena point (x, y)."""
        p = self.matrix @ np.array([x, y, 1.0])
        return float(p[0] / p[2]), float(p[1] / p[2])

    def unproject(self, u: float, v: float) -> tuple[float, float]:
        """Arena point (x, y) on the floor seen at view pixel (u, v)."""
        p = self.inverse @ np.array([u, v, 1.0])
        return float(p[0] / p[2]), float(p[1] / p[2])

    def as_list(self) -> list[list[float]]:
        """The matrix as nested lists (for JSON)."""
        return [[float(c) for c in row] for row in self.matrix]


@dataclass(frozen=True)
class View:
    """The pixel grid the page draws on and the floor homography into it."""

    width: int
    height: int
    homography: Homography
    source: str = ''  # how the homography was found, for the page

    def to_json(self) -> dict:
        return {'width': self.width, 'height': self.height, 'H': self.homography.as_list(), 'source': self.source}


def overhead_homography(
    camera_x: float,
    camera_y: float,
    width: int,
    height: int,
    arena_width: float,
    pixels_per_metre: float = 0.0,
) -> Homography:
    """Floor homography of a camera straight above (camera_x, camera_y), +u = +x, +v = −y."""
    if width <= 0 or height <= 0:
        raise DashboardConfigError(f'image size must be positive, got {width}x{height}')
    if pixels_per_metre < 0 or not math.isfinite(pixels_per_metre):
        raise DashboardConfigError(f'pixels_per_metre must be >= 0, got {pixels_per_metre}')
    s = pixels_per_metre if pixels_per_metre > 0 else height / (arena_width + 2 * DEFAULT_MARGIN)
    cx, cy = width / 2.0, height / 2.0
    return Homography([[s, 0.0, cx - s * camera_x], [0.0, -s, cy + s * camera_y], [0.0, 0.0, 1.0]])


def corners_homography(
    arena_length: float, arena_width: float, image_corners: Sequence[float]
) -> Homography:
    """Floor homography from the image pixels of the arena corners (0,0), (L,0), (L,W), (0,W).

    ``image_corners`` is flat: ``[u0, v0, u1, v1, u2, v2, u3, v3]``.
    """
    if len(image_corners) != 8:
        raise DashboardConfigError(
            f'image_corners needs 8 numbers (u, v of the corners (0,0), (L,0), (L,W), (0,W)), '
            f'got {len(image_corners)}'
        )
    pts = [(float(image_corners[2 * i]), float(image_corners[2 * i + 1])) for i in range(4)]
    arena = [(0.0, 0.0), (arena_length, 0.0), (arena_length, arena_width), (0.0, arena_width)]
    return Homography.from_points(arena, pts)
