"""The map between the arena floor and the camera image the page draws on.

The page draws everything in *view* pixels: the pixel grid of the camera image
(whatever size the JPEG it receives is, it is stretched onto that grid).
Overlays given in the ``arena`` frame (metres, on the floor) are projected with
a floor homography ``H`` (arena → view, :class:`smart_common.floor.Homography`,
the one every part uses); the page maps a click back with ``H⁻¹`` itself.

Three ways to get ``H`` (:class:`~.viewport.Viewport` picks one):

- :func:`overhead_homography`: a camera looking straight down from
  ``camera.position`` of ``arena.yaml``, image +u = arena +x, image +v = arena
  −y, principal point at the image centre. With ``pixels_per_metre = 0`` the
  scale fits the arena width plus 0.1 m on each side into the image height,
  which is the simulated camera's default geometry.
- :func:`corners_homography`: the four arena corners as seen in the image
  (the ``image_corners`` parameter, for a real camera that is not overhead).
- the corner markers found in the image (:mod:`.calibration`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math

from smart_common.exceptions import HomographyError
from smart_common.floor import Homography

from .exceptions import DashboardConfigError

#: Margin (m) around the arena's width that the default view keeps visible.
DEFAULT_MARGIN = 0.1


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
    try:
        return Homography.from_points(arena, pts)
    except HomographyError as err:
        raise DashboardConfigError(f'image_corners: {err}') from err
