"""Obstacle segmentation onto the arena grid, and obstacle blobs.

The camera image is resampled straight onto the occupancy grid (``SUPERSAMPLE``²
samples per cell, through the calibration's homography and lens model), so
every later step works on a small image of grid size. A cell is an obstacle
when it is much darker than the floor around it (``dark`` mode: brightness below
``dark_ratio`` × the local floor brightness, which follows an uneven lighting)
or when its colour is inside an HSV range (``hsv`` mode). Robots' footprints and
the corner markers are then cleared.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import cv2
import numpy as np

from smart_common.arena import ArenaConfig
from smart_vision.calibration import Calibration
from smart_vision.config import VisionNodeConfig

OCCUPIED = 100
FREE = 0
CORNER_MARGIN = 0.03  # m around each corner marker (its quiet zone) that is never an obstacle
SUPERSAMPLE = 2  # samples per cell along each axis when the image is resampled onto the grid


@dataclass
class Footprint:
    """A robot to clear from the grid.

    The footprint circle (``radius``, legs and body) stands on the floor at
    (x, y); the body's top, seen from the camera, lands farther out at
    (seen_x, seen_y), so a ``body_radius`` circle there and the band between
    are cleared too.
    """

    x: float
    y: float
    radius: float
    seen_x: float | None = None
    seen_y: float | None = None
    body_radius: float = 0.0


class GridSegmenter:
    """Turns camera images into an obstacle grid (rows along y, columns along x, row 0 at y = 0)."""

    def __init__(self, arena: ArenaConfig, calibration: Calibration, config: VisionNodeConfig | None = None) -> None:
        self.arena = arena
        self.config = config or VisionNodeConfig()  # segmentation_mode ... footprint_margin
        self.rows, self.cols = arena.grid_shape
        ss = SUPERSAMPLE
        # Sample centres of the supersampled grid, in arena metres.
        step = arena.cell / ss
        xs = (np.arange(self.cols * ss) + 0.5) * step
        ys = (np.arange(self.rows * ss) + 0.5) * step
        gx, gy = np.meshgrid(xs, ys)
        pix = calibration.floor_to_pixels(np.column_stack((gx.ravel(), gy.ravel())))
        self._map_x = pix[:, 0].reshape(gx.shape).astype(np.float32)
        self._map_y = pix[:, 1].reshape(gx.shape).astype(np.float32)
        self._map_x, self._map_y = cv2.convertMaps(self._map_x, self._map_y, cv2.CV_16SC2)
        win = max(3, round(self.config.background_window / arena.cell) | 1)
        self._bg_kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (win, win))
        self._bg_win = win
        self._open_kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (3, 3))
        self._static_mask = self._corner_mask()
        self.last_sampled: np.ndarray | None = None

    def _corner_mask(self) -> np.ndarray:
        """255 where the corner markers (with their quiet zone) lie: never an obstacle."""
        mask = np.zeros((self.rows, self.cols), np.uint8)
        half = self.arena.corner_size / 2.0 + CORNER_MARGIN
        for cx, cy in self.arena.corner_positions.values():
            x0, x1 = self._cell(cx - half), self._cell(cx + half)
            y0, y1 = self._cell(cy - half), self._cell(cy + half)
            cv2.rectangle(mask, (x0, y0), (x1, y1), 255, -1)
        return mask

    def _cell(self, metres: float) -> int:
        return math.floor(metres / self.arena.cell)

    def sample(self, image: np.ndarray) -> np.ndarray:
        """Resample an image (gray or BGR) onto the grid, averaging SUPERSAMPLE² samples per cell."""
        fine = cv2.remap(image, self._map_x, self._map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        if SUPERSAMPLE == 1:
            return fine
        return cv2.resize(fine, (self.cols, self.rows), interpolation=cv2.INTER_AREA)

    def segment(
        self, image: np.ndarray, footprints: list[Footprint] = (), gray: np.ndarray | None = None
    ) -> np.ndarray:
        """Occupancy grid (uint8 0 free / 1 obstacle) from a BGR or gray image, footprints cleared.

        ``gray``: the image already converted to grey (saves a conversion in dark mode).
        """
        cfg = self.config
        if cfg.segmentation_mode == 'hsv':
            bgr = image if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
            cells = self.sample(bgr)
            hsv = cv2.cvtColor(cells, cv2.COLOR_BGR2HSV)
            mask = cv2.inRange(hsv, np.array(cfg.hsv_lower, np.uint8), np.array(cfg.hsv_upper, np.uint8))
            self.last_sampled = cells
        else:
            if gray is None:
                gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
            cells = self.sample(gray)
            self.last_sampled = cells
            # Local floor brightness: the brightest cells nearby (obstacles are
            # smaller than the window), smoothed; follows a lighting gradient.
            bg = cv2.dilate(cells, self._bg_kernel)
            bg = cv2.blur(bg, (self._bg_win, self._bg_win))
            mask = (cells.astype(np.float32) < cfg.dark_ratio * bg.astype(np.float32)).astype(np.uint8) * 255
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, self._open_kernel)
        mask[self._static_mask > 0] = 0
        self.clear_footprints(mask, footprints)
        return (mask > 0).astype(np.uint8)

    def clear_footprints(self, mask: np.ndarray, footprints: list[Footprint]) -> None:
        """Zero the cells covered by each robot: its footprint circle, stretched toward its parallax image."""
        cell = self.arena.cell
        for fp in footprints:
            r = math.ceil((fp.radius + self.config.footprint_margin) / cell)
            a = (round(fp.x / cell - 0.5), round(fp.y / cell - 0.5))
            cv2.circle(mask, a, r, 0, -1)
            if fp.seen_x is not None and fp.seen_y is not None:
                rb = math.ceil(((fp.body_radius or fp.radius) + self.config.footprint_margin) / cell)
                b = (round(fp.seen_x / cell - 0.5), round(fp.seen_y / cell - 0.5))
                cv2.circle(mask, b, rb, 0, -1)
                cv2.line(mask, a, b, 0, 2 * rb + 1)

    def min_area_cells(self) -> int:
        return math.ceil(self.config.min_obstacle_area / self.arena.cell**2)


@dataclass
class Blob:
    """One connected obstacle region on the grid, in arena metres."""

    x: float
    y: float
    theta: float
    size_x: float
    size_y: float
    area: float
    outline: np.ndarray  # (N, 2) metres, counter-clockwise


def find_blobs(occupied: np.ndarray, cell: float, min_cells: int = 1) -> tuple[list[Blob], np.ndarray]:
    """Connected regions of an occupancy mask (1 = obstacle), small ones removed.

    Returns the blobs and the cleaned mask (uint8 0/1).
    """
    n, labels, stats, _ = cv2.connectedComponentsWithStats(occupied, connectivity=8)
    keep = np.zeros(n, bool)
    keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= max(1, min_cells)
    cleaned = keep[labels].astype(np.uint8)
    blobs: list[Blob] = []
    for label in np.nonzero(keep)[0]:
        x, y, w, h, area = stats[label]
        sub = (labels[y : y + h, x : x + w] == label).astype(np.uint8)
        contours, _ = cv2.findContours(sub, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        contour = max(contours, key=cv2.contourArea)
        # Contour points are boundary cells; their centres are at index + 0.5.
        pts = contour.reshape(-1, 2).astype(np.float64) + np.array([x, y], dtype=np.float64)
        approx = cv2.approxPolyDP(pts.astype(np.float32).reshape(-1, 1, 2), 1.0, True).reshape(-1, 2).astype(np.float64)
        if len(approx) >= 3 and _signed_area(approx) < 0:
            approx = approx[::-1]
        cell_pts = np.argwhere(sub > 0)[:, ::-1].astype(np.float32) + np.array([x + 0.5, y + 0.5], np.float32)
        (rcx, rcy), (rw, rh), angle = cv2.minAreaRect(cell_pts)
        theta = math.radians(angle)
        # One cell of extent: the rectangle through cell centres is a cell smaller.
        size_x, size_y = (rw + 1.0) * cell, (rh + 1.0) * cell
        if size_y > size_x:
            size_x, size_y = size_y, size_x
            theta += math.pi / 2
        theta = math.atan2(math.sin(2 * theta), math.cos(2 * theta)) / 2  # the rectangle's axis, in (-pi/2, pi/2]
        blobs.append(
            Blob(
                x=float(rcx * cell),
                y=float(rcy * cell),
                theta=float(theta),
                size_x=float(size_x),
                size_y=float(size_y),
                area=float(area * cell * cell),
                outline=(approx + 0.5) * cell,
            )
        )
    return blobs, cleaned


def _signed_area(pts: np.ndarray) -> float:
    x, y = pts[:, 0], pts[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
