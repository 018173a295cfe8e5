"""Reference implementations for the planner tests: plain Dijkstra and a brute-force distance transform."""

from __future__ import annotations

import heapq
import math

import numpy as np


def dijkstra(cost: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> float:
    """Optimal cost on the 8-connected grid, same model as the A* kernel (trapezoid rule, no corner cutting)."""
    h, w = cost.shape
    dist = np.full((h, w), math.inf)
    sx, sy = start
    if not math.isfinite(cost[sy, sx]) or not math.isfinite(cost[goal[1], goal[0]]):
        return math.inf
    dist[sy, sx] = 0.0
    heap = [(0.0, sx, sy)]
    while heap:
        d, x, y = heapq.heappop(heap)
        if d > dist[y, x]:
            continue
        if (x, y) == goal:
            return d
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                if dx == dy == 0:
                    continue
                nx, ny = x + dx, y + dy
                if not (0 <= nx < w and 0 <= ny < h) or not math.isfinite(cost[ny, nx]):
                    continue
                if dx and dy and not (math.isfinite(cost[y, nx]) and math.isfinite(cost[ny, x])):
                    continue
                step = math.sqrt(2.0) if dx and dy else 1.0
                nd = d + step * 0.5 * (cost[y, x] + cost[ny, nx])
                if nd < dist[ny, nx]:
                    dist[ny, nx] = nd
                    heapq.heappush(heap, (nd, nx, ny))
    return math.inf


def brute_edt(obstacle: np.ndarray) -> np.ndarray:
    ys, xs = np.nonzero(obstacle)
    h, w = obstacle.shape
    gy, gx = np.mgrid[0:h, 0:w]
    if xs.size == 0:
        return np.full((h, w), np.inf)
    d2 = (gx[..., None] - xs) ** 2 + (gy[..., None] - ys) ** 2
    return np.sqrt(d2.min(axis=-1))
