"""Occupancy grids in the ``arena`` frame (no ROS types).

A :class:`GridMap` holds the obstacle cells of a map with the geometry of a
``nav_msgs/OccupancyGrid``: ``width`` × ``height`` cells of side
``resolution`` metres, cell (0, 0) with its outer corner at ``origin``
(rotation not supported: the arena frame is axis-aligned with the grid).
Arrays are indexed ``[y, x]``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math

import numpy as np

from .exceptions import MapError

#: Occupancy values of a nav_msgs/OccupancyGrid at or above this are obstacles (map_server's 0.65).
DEFAULT_OCCUPIED_THRESHOLD = 65


@dataclass(frozen=True)
class GridMap:
    """Obstacle cells of a map; ``unknown`` marks cells with no information (-1 in ROS)."""

    obstacle: np.ndarray  # bool [height, width]
    resolution: float
    origin_x: float = 0.0
    origin_y: float = 0.0
    unknown: np.ndarray | None = None  # bool [height, width] or None

    def __post_init__(self) -> None:
        if self.obstacle.ndim != 2 or self.obstacle.size == 0:
            raise MapError(f'obstacle grid must be a non-empty 2-D array, got shape {self.obstacle.shape}')
        if not (math.isfinite(self.resolution) and self.resolution > 0):
            raise MapError(f'resolution must be a positive number of metres, got {self.resolution}')
        if self.unknown is not None and self.unknown.shape != self.obstacle.shape:
            raise MapError(f'unknown mask shape {self.unknown.shape} differs from the grid {self.obstacle.shape}')

    @property
    def height(self) -> int:
        return int(self.obstacle.shape[0])

    @property
    def width(self) -> int:
        return int(self.obstacle.shape[1])

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) of the area the grid covers, metres."""
        return (
            self.origin_x,
            self.origin_y,
            self.origin_x + self.width * self.resolution,
            self.origin_y + self.height * self.resolution,
        )

    def contains(self, x: float, y: float) -> bool:
        """True when the point (metres) lies on the grid."""
        x0, y0, x1, y1 = self.extent
        return x0 <= x <= x1 and y0 <= y <= y1

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """Cell (cx, cy) containing the point; points on the far edge belong to the last cell."""
        cx = math.floor((x - self.origin_x) / self.resolution)
        cy = math.floor((y - self.origin_y) / self.resolution)
        return min(max(cx, 0), self.width - 1), min(max(cy, 0), self.height - 1)

    def centre_of(self, cx: np.ndarray | int, cy: np.ndarray | int) -> tuple[np.ndarray, np.ndarray]:
        """Centre (metres) of cell(s) (cx, cy)."""
        return (
            self.origin_x + (np.asarray(cx) + 0.5) * self.resolution,
            self.origin_y + (np.asarray(cy) + 0.5) * self.resolution,
        )

    def disk_mask(self, x: float, y: float, radius: float) -> np.ndarray:
        """Cells whose centre lies within ``radius`` metres of (x, y), plus the cell containing it."""
        cx, cy = self.centre_of(np.arange(self.width), np.arange(self.height))
        mask = (cx[None, :] - x) ** 2 + (cy[:, None] - y) ** 2 <= radius * radius
        if self.contains(x, y):
            i, j = self.cell_of(x, y)
            mask[j, i] = True
        return mask

    @staticmethod
    def from_occupancy(
        data: Sequence[int] | np.ndarray,
        width: int,
        height: int,
        resolution: float,
        origin_x: float = 0.0,
        origin_y: float = 0.0,
        occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD,
    ) -> GridMap:
        """Build from ``nav_msgs/OccupancyGrid`` fields (values 0-100, -1 unknown, row-major from the origin)."""
        values = np.asarray(data, dtype=np.int16)
        if width <= 0 or height <= 0 or values.size != width * height:
            raise MapError(f'occupancy grid of {width}x{height} cells needs {width * height} values, got {values.size}')
        values = values.reshape(height, width)
        unknown = values < 0
        return GridMap(
            obstacle=values >= occupied_threshold,
            resolution=float(resolution),
            origin_x=float(origin_x),
            origin_y=float(origin_y),
            unknown=unknown if unknown.any() else None,
        )

    @staticmethod
    def empty(length: float, width: float, resolution: float) -> GridMap:
        """An obstacle-free grid covering [0, length] x [0, width] metres."""
        nx = max(1, round(length / resolution))
        ny = max(1, round(width / resolution))
        return GridMap(np.zeros((ny, nx), dtype=bool), resolution)
