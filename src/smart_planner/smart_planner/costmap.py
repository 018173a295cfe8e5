"""Costmaps (Nav2's costmap/planner split): what one robot plans on, built before the planner searches.

:class:`Costmaps` holds the obstacle map and the robots' footprint radii and
builds, for one robot at its start among the others, its :class:`Layers`
(cheap: a goal can be refused on them before any grid work) and from them
its :class:`Costmap`:

- obstacles = the map's obstacles, plus every other robot as a disk of its
  footprint radius and a small buffer (:meth:`Costmaps.robot_buffer`), minus
  the planning robot's own footprint (whatever vision saw there is the robot
  itself);
- inflated with the planning robot's radius (Nav2's values,
  :mod:`smart_planner.inflation`), and A*'s travel costs derived from them.

The last 16 cost grids are kept, keyed by robot, start cell and the other
robots' cells: a robot that asks again from where it stands costs no inflation.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field
import math

import numpy as np

from .config import PlannerConfig
from .exceptions import ConfigError
from .grid import GridMap
from .inflation import LETHAL, InflationParams, inflate, travel_costs

Point = tuple[float, float]
CACHED = 16  # cost grids kept


@dataclass(frozen=True)
class Layers:
    """What one robot's costmap is made of, before inflation: the map's obstacles and the other robots.

    Cheap to make (no grid operation): a goal can be refused on them before any inflation.
    """

    grid: GridMap  # the map (geometry and its obstacles alone)
    obstacle: np.ndarray  # bool [y, x], the map's obstacles (with unknown cells when they count)
    robot_id: int
    start: Point  # m, arena frame
    radius: float  # m, the robot's footprint radius
    inscribed: float  # m, radius + safety margin: a cell centre closer to an obstacle is impassable
    robots: dict[int, Point] = field(default_factory=dict)  # the other robots, drawn in as disks
    keep_out: dict[int, float] = field(default_factory=dict)  # m, the radius of each robot's disk
    at_planned_goal: frozenset[int] = frozenset()  # robots drawn at the goal of their reserved path


@dataclass(frozen=True)
class Costmap:
    """One robot's costs from its start among the other robots: its :class:`Layers`, inflated."""

    layers: Layers
    cost: np.ndarray  # uint8 [y, x] Nav2 values (254 lethal, 253 inscribed, 0-252 inflation)
    travel: np.ndarray  # float64 [y, x] A* cell costs, inf where impassable

    @property
    def grid(self) -> GridMap:
        return self.layers.grid

    @property
    def robot_id(self) -> int:
        return self.layers.robot_id

    @property
    def start(self) -> Point:
        return self.layers.start

    def passable(self, cx: int, cy: int) -> bool:
        """True when the robot's centre may be in cell (cx, cy)."""
        return bool(np.isfinite(self.travel[cy, cx]))

    def clearance(self, cx: int, cy: int) -> float:
        """Distance (m) from cell (cx, cy) to the nearest lethal cell."""
        ys, xs = np.nonzero(self.cost == LETHAL)
        if xs.size == 0:
            return math.inf
        return float(np.sqrt(np.min((xs - cx) ** 2 + (ys - cy) ** 2))) * self.grid.resolution

    def escape(self, cx: int, cy: int) -> tuple[int, int] | None:
        """Nearest passable cell to (cx, cy) (Euclidean, ties by row then column), or None."""
        ys, xs = np.nonzero(np.isfinite(self.travel))
        if xs.size == 0:
            return None
        i = int(np.argmin((xs - cx) ** 2 + (ys - cy) ** 2))
        return int(xs[i]), int(ys[i])


class Costmaps:
    """Builds :class:`Costmap` s from the current map; not thread-safe (one caller thread)."""

    def __init__(self, config: PlannerConfig, radii: dict[int, float] | None = None) -> None:
        self.config = config
        self.radii: dict[int, float] = dict(radii or {})
        self._map: GridMap | None = None
        self._base: np.ndarray | None = None  # the map's obstacles (and unknown cells, if they count)
        self._cache: OrderedDict[tuple, tuple[np.ndarray, np.ndarray]] = OrderedDict()

    @property
    def map(self) -> GridMap | None:
        return self._map

    def set_map(self, grid: GridMap) -> None:
        """Use ``grid`` from now on (drops the cached cost grids)."""
        base = grid.obstacle.copy()
        if self.config.unknown_is_obstacle and grid.unknown is not None:
            base |= grid.unknown
        self._map = grid
        self._base = base
        self._cache.clear()

    def radius_of(self, robot_id: int) -> float:
        return self.radii.get(robot_id, self.config.default_robot_radius)

    def inflation_params(self, robot_radius: float) -> InflationParams:
        c = self.config
        return InflationParams(
            robot_radius=robot_radius,
            safety_margin=c.safety_margin,
            inflation_radius=c.inflation_radius,
            cost_scaling_factor=c.cost_scaling_factor,
            border_is_obstacle=c.border_is_obstacle,
        )

    def robot_buffer(self) -> float:
        """Extra radius of robot disks, so that a robot at rest is never in the timing's way."""
        res = self._map.resolution if self._map else 0.01
        return self.config.timing_step(res) + 1.5 * res

    def static(self) -> np.ndarray:
        """Nav2 cost grid of the map's obstacles alone, inflated for the largest robot (for /smart/costmap)."""
        if self._map is None or self._base is None:
            raise ConfigError('no map yet')
        radius = max([self.config.default_robot_radius, *self.radii.values()])
        return inflate(self._base, self._map.resolution, self.inflation_params(radius))

    def layers(
        self, robot_id: int, start: Point, robots: dict[int, Point], at_planned_goal: frozenset[int] = frozenset()
    ) -> Layers:
        """The layers of ``robot_id`` standing at ``start`` (on the map) with the other ``robots`` (ConfigError
        before a map)."""
        if self._map is None or self._base is None:
            raise ConfigError('no map yet')
        radius = self.radius_of(robot_id)
        buffer = self.robot_buffer()
        return Layers(self._map, self._base, robot_id, start, radius, radius + self.config.safety_margin,
                      dict(robots), {rid: self.radius_of(rid) + buffer for rid in robots}, frozenset(at_planned_goal))

    def inflate(self, layers: Layers) -> Costmap:
        """The costmap of ``layers``: own footprint cleared, other robots drawn in, inflated (kept: the last 16)."""
        grid = layers.grid
        key = (
            layers.robot_id,
            grid.cell_of(*layers.start),
            tuple((rid, grid.cell_of(x, y)) for rid, (x, y) in sorted(layers.robots.items()) if grid.contains(x, y)),
        )
        hit = self._cache.get(key) if grid is self._map else None
        if hit is None:
            obstacle = layers.obstacle & ~grid.disk_mask(layers.start[0], layers.start[1], layers.radius)
            for rid, (x, y) in layers.robots.items():
                obstacle |= grid.disk_mask(x, y, layers.keep_out[rid])
            cost = inflate(obstacle, grid.resolution, self.inflation_params(layers.radius))
            hit = (travel_costs(cost, self.config.cost_travel_multiplier), cost)
            if grid is self._map:
                self._cache[key] = hit
                while len(self._cache) > CACHED:
                    self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(key)
        return Costmap(layers, hit[1], hit[0])
