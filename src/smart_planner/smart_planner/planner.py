"""The planner core: costmaps per robot, optimal A*, simplification, checks and coordination (no ROS).

:class:`Planner` keeps the current obstacle map, the robots' footprint radii
and the reservation table. :meth:`Planner.plan` answers one request:

1. obstacles = map obstacles + every other robot's footprint (a disk of its
   footprint radius plus a small buffer, at its current pose — or at its
   planned goal while it has a reserved plan), minus the planning robot's own
   footprint; inflated with the planning robot's radius (Nav2 semantics);
2. the goal is refused when outside the arena, inside an obstacle, another
   robot's footprint or the impassable inflated zone; a start inside the
   inflated zone first escapes to the nearest passable cell;
3. optimal 8-connected A* on the travel costs, then line-of-sight
   simplification to waypoints;
4. with coordination on, a timing along the waypoints that keeps clear of the
   other robots' reserved plans (see :mod:`smart_planner.coordination`); the
   new timed plan is reserved for the robot.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field
import math

import numpy as np

from smart_common.reasons import Reason
from smart_common.text import shown

from . import kernels
from .coordination import ReservationTable, ScheduleError, Trajectory, Wait, schedule
from .exceptions import ConfigError
from .grid import GridMap
from .inflation import INSCRIBED, LETHAL, InflationParams, inflate, travel_costs


@dataclass(frozen=True)
class PlannerConfig:
    """Planner parameters; see docs/planner.md for their meaning."""

    default_robot_radius: float = 0.08  # m, for robots whose footprint is unknown
    safety_margin: float = 0.02  # m, added to the robot radius: impassable zone and robot-robot distance
    inflation_radius: float = 0.30  # m, where the inflation cost reaches 0
    cost_scaling_factor: float = 10.0  # 1/m, exponential decay of the inflation cost
    cost_travel_multiplier: float = 2.0  # cell travel cost = 1 + multiplier * cost / 252
    border_is_obstacle: bool = True  # the map's edge counts as an obstacle
    unknown_is_obstacle: bool = False  # cells of unknown occupancy (-1) count as obstacles
    simplify: bool = True  # line-of-sight simplification of the A* cell path
    coordination: bool = True  # time plans around the other robots' reserved plans
    robot_speed: float = 0.05  # m/s, nominal walking speed for the timing
    coordination_step: float = 0.0  # m, sampling step of the timing; 0 = one map cell
    reservation_hold: float = 5.0  # s, a reserved plan stays this long after its planned end

    def __post_init__(self) -> None:
        for name in (
            'default_robot_radius',
            'safety_margin',
            'inflation_radius',
            'cost_scaling_factor',
            'cost_travel_multiplier',
            'coordination_step',
            'reservation_hold',
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ConfigError(f'parameter {name} must be a finite number >= 0, got {value!r}')
        if not (math.isfinite(self.robot_speed) and self.robot_speed > 0):
            raise ConfigError(f'parameter robot_speed must be > 0 m/s, got {self.robot_speed!r}')


@dataclass
class PlanResult:
    """Answer to one planning request; on failure ``message`` says why and the path is empty."""

    success: bool
    message: str
    waypoints: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # (m, 2) metres, arena frame
    times: np.ndarray | None = None  # absolute planned time of each waypoint (s) when coordination is on
    waits: list[Wait] = field(default_factory=list)
    length: float = 0.0  # m, along the waypoints
    cost: float = 0.0  # A* path cost (cells x travel cost)
    cells: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # flat cells of the A* path
    expanded: int = 0
    #: smart_msgs/Reason of a refusal (None: NO_PATH on failure, OK on success; see :meth:`reason_code`).
    reason: Reason | None = None

    def reason_code(self) -> Reason:
        """The /smart/plan_path ``reason``: OK for a path, else why there is none."""
        if self.success:
            return Reason.OK
        return self.reason if self.reason is not None else Reason.NO_PATH


class Planner:
    """Plans paths for the robots of one arena; not thread-safe (the node calls it from one thread)."""

    def __init__(self, config: PlannerConfig | None = None, radii: dict[int, float] | None = None) -> None:
        self.config = config or PlannerConfig()
        self.radii: dict[int, float] = dict(radii or {})
        self.reservations = ReservationTable(hold=self.config.reservation_hold)
        self._map: GridMap | None = None
        self._base: np.ndarray | None = None
        self._cache: OrderedDict[tuple, tuple[np.ndarray, np.ndarray]] = OrderedDict()

    # ------------------------------------------------------------------ state
    @property
    def map(self) -> GridMap | None:
        return self._map

    def set_map(self, grid: GridMap) -> None:
        """Use ``grid`` from now on (drops cached costmaps)."""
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

    def static_costmap(self) -> np.ndarray:
        """Nav2 cost grid of the map's obstacles alone, inflated for the largest robot (for /smart/costmap)."""
        if self._map is None or self._base is None:
            raise ConfigError('no map yet')
        radius = max([self.config.default_robot_radius, *self.radii.values()])
        return inflate(self._base, self._map.resolution, self.inflation_params(radius))

    def _robot_buffer(self) -> float:
        """Extra radius of robot obstacles so that a robot at rest is never in the timing's way."""
        res = self._map.resolution if self._map else 0.01
        return self._step() + 1.5 * res

    def _step(self) -> float:
        res = self._map.resolution if self._map else 0.01
        return self.config.coordination_step or res

    # ------------------------------------------------------------------ planning
    def plan(
        self,
        robot_id: int,
        start: tuple[float, float],
        goal: tuple[float, float],
        robots: dict[int, tuple[float, float]] | None = None,
        now: float = 0.0,
    ) -> PlanResult:
        """Plan for ``robot_id`` from ``start`` to ``goal`` (metres, arena frame).

        ``robots`` maps the other robots' ids to their current positions (the
        planning robot's own entry is ignored); ``now`` is the absolute time
        (s) the plan starts, used for the reservation table.
        """
        grid = self._map
        if grid is None or self._base is None:
            return PlanResult(False, 'no map yet: waiting for /smart/map (or set map_file)', reason=Reason.NOT_READY)
        for what, (x, y) in (('start', start), ('goal', goal)):
            if not (math.isfinite(x) and math.isfinite(y)):
                return PlanResult(False, f'{what} ({x}, {y}) is not a finite position', reason=Reason.BAD_ARGUMENT)
        x0, y0, x1, y1 = grid.extent
        gx, gy = goal
        if not grid.contains(gx, gy):
            return PlanResult(
                False,
                f'goal ({shown(gx, 3)}, {shown(gy, 3)}) is outside the arena '
                f'(x in [{x0:.2f}, {x1:.2f}], y in [{y0:.2f}, {y1:.2f}] m)',
                reason=Reason.OUT_OF_ARENA,
            )
        sx, sy = start
        if not grid.contains(sx, sy):
            return PlanResult(
                False,
                f'start ({shown(sx, 3)}, {shown(sy, 3)}) of robot {robot_id} is outside the arena '
                f'(x in [{x0:.2f}, {x1:.2f}], y in [{y0:.2f}, {y1:.2f}] m)',
                reason=Reason.OUT_OF_ARENA,
            )
        radius = self.radius_of(robot_id)
        cfg = self.config
        reserved = self.reservations.active(now, exclude=robot_id) if cfg.coordination else []
        # Other robots: at their planned goal while they have a reserved plan, else where they are.
        others: dict[int, tuple[float, float]] = {}
        for rid, pos in sorted((robots or {}).items()):
            if rid != robot_id:
                others[rid] = (float(pos[0]), float(pos[1]))
        for traj in reserved:
            others[traj.robot_id] = traj.goal
        gcx, gcy = grid.cell_of(gx, gy)
        if self._base[gcy, gcx]:
            return PlanResult(False, f'goal ({gx:.3f}, {gy:.3f}) is inside an obstacle', reason=Reason.GOAL_IN_OBSTACLE)
        buffer = self._robot_buffer()
        for rid, (ox, oy) in others.items():
            need = self.radius_of(rid) + buffer + radius + cfg.safety_margin
            dist = math.hypot(ox - gx, oy - gy)
            if dist < need:
                where = 'planned goal' if any(t.robot_id == rid for t in reserved) else 'position'
                return PlanResult(
                    False,
                    f'goal ({gx:.3f}, {gy:.3f}) is too close to robot {rid} ({where} ({ox:.2f}, {oy:.2f}): '
                    f'{dist:.3f} m, needs {need:.3f} m)',
                )
        travel, cost = self._costs(robot_id, (sx, sy), others)
        width, height = grid.width, grid.height
        if cost[gcy, gcx] >= INSCRIBED:
            clearance = self._clearance(cost, gcx, gcy)
            return PlanResult(
                False,
                f'goal ({gx:.3f}, {gy:.3f}) is too close to an obstacle for robot {robot_id}: '
                f'clearance about {clearance:.3f} m, needs more than {radius + cfg.safety_margin:.3f} m',
                reason=Reason.GOAL_IN_OBSTACLE,
            )
        flat = travel.ravel()
        scx, scy = grid.cell_of(sx, sy)
        notes = []
        if not np.isfinite(travel[scy, scx]):
            esc = self._escape(travel, scx, scy)
            if esc is None:
                return PlanResult(False, f'start ({sx:.3f}, {sy:.3f}): no passable cell anywhere on the map')
            ex, ey = grid.centre_of(esc[0], esc[1])
            notes.append(f'start inside the inflated zone: escapes first to ({float(ex):.3f}, {float(ey):.3f})')
            scx, scy = esc
        hscale = float(np.min(flat[np.isfinite(flat)]))
        cells, path_cost, expanded = kernels.astar(
            flat, width, height, scy * width + scx, gcy * width + gcx, hscale, False
        )
        if cells.size == 0:
            return PlanResult(
                False,
                f'no path for robot {robot_id} from ({sx:.3f}, {sy:.3f}) to ({gx:.3f}, {gy:.3f}): '
                'the goal is cut off by obstacles or other robots',
                expanded=expanded,
            )
        kept = kernels.simplify(flat, width, cells) if cfg.simplify else cells
        cx, cy = grid.centre_of(kept % width, kept // width)
        pts = np.stack([cx, cy], axis=1).astype(np.float64)
        pts = np.concatenate([[[sx, sy]], pts[1:-1] if pts.shape[0] > 1 else pts[:0], [[gx, gy]]])
        if notes:  # keep the escape cell as a waypoint: the straight line from the start crosses the zone
            ex, ey = grid.centre_of(scx, scy)
            pts = np.concatenate([pts[:1], [[float(ex), float(ey)]], pts[1:]])
        pts = _dedupe(pts)
        times = None
        waits: list[Wait] = []
        if cfg.coordination:
            try:
                sched = schedule(
                    robot_id, pts, radius, now, cfg.robot_speed, self._step(), reserved, cfg.safety_margin
                )
            except ScheduleError as err:
                return PlanResult(False, str(err), expanded=expanded)
            pts, times, waits = sched.xy, sched.times, sched.waits
            self.reservations.reserve(Trajectory(robot_id, times, pts, radius))
        length = float(np.sum(np.hypot(*np.diff(pts, axis=0).T))) if pts.shape[0] > 1 else 0.0
        message = f'path of {length:.3f} m with {pts.shape[0]} waypoints'
        if waits:
            message += '; ' + '; '.join(w.describe(now) for w in waits)
        if notes:
            message += '; ' + '; '.join(notes)
        return PlanResult(True, message, pts, times, waits, length, float(path_cost), cells, expanded)

    def _costs(
        self, robot_id: int, start: tuple[float, float], others: dict[int, tuple[float, float]]
    ) -> tuple[np.ndarray, np.ndarray]:
        """(travel costs, Nav2 costs) for robot_id with the other robots as obstacles; cached."""
        grid = self._map
        radius = self.radius_of(robot_id)
        res = grid.resolution
        own = grid.cell_of(*start)
        key = (
            robot_id,
            own,
            tuple((rid, grid.cell_of(x, y)) for rid, (x, y) in sorted(others.items()) if grid.contains(x, y)),
        )
        hit = self._cache.get(key)
        if hit is not None:
            self._cache.move_to_end(key)
            return hit
        obstacle = self._base.copy()
        # Own footprint: the robot stands there, so whatever vision saw there is the robot itself.
        obstacle &= ~grid.disk_mask(start[0], start[1], radius)
        buffer = self._robot_buffer()
        for rid, (x, y) in others.items():
            obstacle |= grid.disk_mask(x, y, self.radius_of(rid) + buffer)
        cost = inflate(obstacle, res, self.inflation_params(radius))
        travel = travel_costs(cost, self.config.cost_travel_multiplier)
        self._cache[key] = (travel, cost)
        while len(self._cache) > 16:
            self._cache.popitem(last=False)
        return travel, cost

    def _clearance(self, cost: np.ndarray, cx: int, cy: int) -> float:
        """Distance (m) from cell (cx, cy) to the nearest lethal cell."""
        ys, xs = np.nonzero(cost == LETHAL)
        if xs.size == 0:
            return math.inf
        return float(np.sqrt(np.min((xs - cx) ** 2 + (ys - cy) ** 2))) * self._map.resolution

    @staticmethod
    def _escape(travel: np.ndarray, cx: int, cy: int) -> tuple[int, int] | None:
        """Nearest passable cell (Euclidean, ties by row then column), or None."""
        ys, xs = np.nonzero(np.isfinite(travel))
        if xs.size == 0:
            return None
        d2 = (xs - cx) ** 2 + (ys - cy) ** 2
        i = int(np.argmin(d2))
        return int(xs[i]), int(ys[i])


def _dedupe(pts: np.ndarray) -> np.ndarray:
    """Drop consecutive duplicate points (keeps at least the first and last)."""
    if pts.shape[0] <= 1:
        return pts
    keep = np.concatenate([[True], np.hypot(*np.diff(pts, axis=0).T) > 1e-9])
    out = pts[keep]
    if out.shape[0] == 1:
        out = np.concatenate([out, pts[-1:]])
    return out
