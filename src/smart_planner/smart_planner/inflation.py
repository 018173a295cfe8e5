"""Inflation of an obstacle grid with Nav2's semantics, and the A* travel costs derived from it.

Cell costs as Nav2's ``InflationLayer`` (values of ``nav2_costmap_2d``):

- ``LETHAL`` (254): an obstacle cell;
- ``INSCRIBED`` (253): the cell's centre lies within the inscribed radius
  (robot radius + safety margin) of an obstacle cell's centre — the robot
  centred there would touch it, so the cell is impassable;
- ``floor(252 * exp(-decay * (d - inscribed)))`` for inscribed < d <= inflation
  radius (d in metres): passable, more expensive nearer obstacles;
- 0 beyond the inflation radius.

A* uses the travel cost ``1 + multiplier * cost / 252`` per cell (inf for
lethal and inscribed cells), as Nav2's Smac 2-D planner does with its
``cost_travel_multiplier``: paths keep clearance where it costs little length.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from .exceptions import ConfigError
from .kernels import distance_transform

LETHAL = 254
INSCRIBED = 253
MAX_NON_OBSTACLE = 252
FREE = 0


@dataclass(frozen=True)
class InflationParams:
    """Inflation parameters (metres, 1/m)."""

    robot_radius: float = 0.08
    safety_margin: float = 0.02
    inflation_radius: float = 0.30
    cost_scaling_factor: float = 10.0
    border_is_obstacle: bool = True

    def __post_init__(self) -> None:
        for name in ('robot_radius', 'safety_margin', 'inflation_radius', 'cost_scaling_factor'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f'{name} must be a finite number >= 0, got {value}')

    @property
    def inscribed_radius(self) -> float:
        """Radius within which a cell is impassable: robot radius plus safety margin."""
        return self.robot_radius + self.safety_margin


def inflate(obstacle: np.ndarray, resolution: float, params: InflationParams) -> np.ndarray:
    """Nav2-style cost grid (uint8, same shape) of a boolean obstacle grid.

    With ``border_is_obstacle`` the ring of cells just outside the grid counts
    as obstacle (the robot must stay inside the arena).
    """
    obstacle = np.asarray(obstacle, dtype=np.bool_)
    if params.border_is_obstacle:
        padded = np.ones((obstacle.shape[0] + 2, obstacle.shape[1] + 2), dtype=np.bool_)
        padded[1:-1, 1:-1] = obstacle
        dist = distance_transform(padded)[1:-1, 1:-1]
    elif obstacle.any():
        dist = distance_transform(obstacle)
    else:
        return np.zeros(obstacle.shape, dtype=np.uint8)
    dist *= resolution
    inscribed = params.inscribed_radius
    reach = max(params.inflation_radius, inscribed)
    cost = np.zeros(obstacle.shape, dtype=np.uint8)
    band = (dist > inscribed) & (dist <= reach)
    cost[band] = (MAX_NON_OBSTACLE * np.exp(-params.cost_scaling_factor * (dist[band] - inscribed))).astype(np.uint8)
    cost[dist <= inscribed] = INSCRIBED
    cost[obstacle] = LETHAL
    return cost


def travel_costs(cost: np.ndarray, multiplier: float) -> np.ndarray:
    """A* cell travel costs (float64, same shape): ``1 + multiplier * cost / 252``, inf when impassable."""
    travel = 1.0 + multiplier * cost.astype(np.float64) / MAX_NON_OBSTACLE
    travel[cost >= INSCRIBED] = np.inf
    return travel


def to_occupancy(cost: np.ndarray, unknown: np.ndarray | None = None) -> np.ndarray:
    """Costs as ``nav_msgs/OccupancyGrid`` values (int8), Nav2's translation: 0 → 0, 1-252 → 1-98,
    253 → 99, 254 → 100, unknown → -1."""
    c = cost.astype(np.int32)
    out = np.where(c == 0, 0, 1 + (c - 1) * 97 // 251)
    out[c == INSCRIBED] = 99
    out[c == LETHAL] = 100
    if unknown is not None:
        out[unknown & (c != LETHAL)] = -1
    return out.astype(np.int8)
