"""The planner core: a path on a built costmap, with optimal A*, simplification and timing (no ROS).

Nav2's split: a :class:`~smart_planner.costmap.Costmap` is built first (the
map's obstacles and the other robots, inflated for the planning robot), and
:meth:`Planner.plan` finds the path on it:

1. the goal is refused when outside the arena, inside an obstacle, too close
   to another robot (or to the goal of its reserved path) or in the
   impassable inflated zone; a start inside the inflated zone first escapes
   to the nearest passable cell;
2. optimal 8-connected A* on the travel costs, then line-of-sight
   simplification to waypoints;
3. with coordination on, a timing along the waypoints that keeps clear of the
   other robots' reserved paths (see :mod:`smart_planner.coordination`); the
   new timed path is reserved for the robot.

:meth:`Planner.plan_path` is one ``/smart/plan_path`` request end to end:
:meth:`Planner.costmap` (other robots at the goal of their reserved path
while they have one, else where they are), then :meth:`Planner.plan`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from smart_common.reasons import Reason
from smart_common.text import shown

from . import kernels
from .config import PlannerConfig
from .coordination import ReservationTable, ScheduleError, Trajectory, Wait, schedule
from .costmap import Costmap, Costmaps, Layers, Point
from .grid import GridMap
from .inflation import INSCRIBED

__all__ = ['PathResult', 'Planner', 'PlannerConfig']


@dataclass
class PathResult:
    """Answer to one path request; on failure ``message`` says why and the path is empty."""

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
    """Paths for the robots of one arena; not thread-safe (the node calls it from one thread)."""

    def __init__(self, config: PlannerConfig | None = None, radii: dict[int, float] | None = None) -> None:
        self.config = config or PlannerConfig()
        self.costmaps = Costmaps(self.config, radii)
        self.reservations = ReservationTable(hold=self.config.reservation_hold)

    # ------------------------------------------------------------------ state
    @property
    def map(self) -> GridMap | None:
        return self.costmaps.map

    def set_map(self, grid: GridMap) -> None:
        """Use ``grid`` from now on (drops cached costmaps)."""
        self.costmaps.set_map(grid)

    def static_costmap(self) -> np.ndarray:
        """Nav2 cost grid of the map's obstacles alone, inflated for the largest robot (for /smart/costmap)."""
        return self.costmaps.static()

    # ------------------------------------------------------------------ paths
    def plan_path(
        self,
        robot_id: int,
        start: Point,
        goal: Point,
        robots: dict[int, Point] | None = None,
        now: float = 0.0,
    ) -> PathResult:
        """A path for ``robot_id`` from ``start`` to ``goal`` (metres, arena frame): its costmap, then :meth:`plan`.

        ``robots`` maps the other robots' ids to their current positions (the
        planning robot's own entry is ignored); ``now`` is the absolute time
        (s) the path starts, used for the reservation table.
        """
        grid = self.map
        if grid is None:
            return PathResult(False, 'no map yet: waiting for /smart/map (or set map_file)', reason=Reason.NOT_READY)
        refusal = _point_refusal('start', start, grid, f' of robot {robot_id}')
        layers = self.layers(robot_id, start, robots, now) if refusal is None else None
        refusal = refusal or _point_refusal('goal', goal, grid) or _goal_blocked(layers, goal)
        if refusal is not None:  # refused before any inflation
            return refusal
        return self.plan(self.costmaps.inflate(layers), goal, now)

    def layers(self, robot_id: int, start: Point, robots: dict[int, Point] | None = None,
               now: float = 0.0) -> Layers:
        """What the costmap of ``robot_id`` from ``start`` (on the map) is made of; ConfigError before a map.

        Another robot counts at the goal of its reserved path while it has one
        (the timing handles its motion), else where it is now.
        """
        others = {rid: (float(p[0]), float(p[1])) for rid, p in sorted((robots or {}).items()) if rid != robot_id}
        planned = set()
        for traj in self._reserved(now, robot_id):
            others[traj.robot_id] = traj.goal
            planned.add(traj.robot_id)
        return self.costmaps.layers(robot_id, (float(start[0]), float(start[1])), others, frozenset(planned))

    def costmap(self, robot_id: int, start: Point, robots: dict[int, Point] | None = None,
                now: float = 0.0) -> Costmap:
        """The costmap ``robot_id`` plans on from ``start``: its :meth:`layers`, inflated."""
        return self.costmaps.inflate(self.layers(robot_id, start, robots, now))

    def plan(self, costmap: Costmap, goal: Point, now: float = 0.0) -> PathResult:
        """A path on ``costmap`` from its start to ``goal``, timed and reserved when coordination is on."""
        refusal = (_point_refusal('goal', goal, costmap.grid) or _goal_blocked(costmap.layers, goal)
                   or _goal_in_inflated_zone(costmap, goal))
        if refusal is not None:
            return refusal
        grid, travel = costmap.grid, costmap.travel
        (sx, sy), (gx, gy) = costmap.start, goal
        scx, scy = grid.cell_of(sx, sy)
        notes = []
        if not costmap.passable(scx, scy):
            esc = costmap.escape(scx, scy)
            if esc is None:
                return PathResult(False, f'start ({sx:.3f}, {sy:.3f}): no passable cell anywhere on the map')
            ex, ey = grid.centre_of(esc[0], esc[1])
            notes.append(f'start inside the inflated zone: escapes first to ({float(ex):.3f}, {float(ey):.3f})')
            scx, scy = esc
        flat = travel.ravel()
        width = grid.width
        gcx, gcy = grid.cell_of(gx, gy)
        cells, path_cost, expanded = kernels.astar(
            flat, width, grid.height, scy * width + scx, gcy * width + gcx, float(np.min(flat[np.isfinite(flat)])),
            False,
        )
        if cells.size == 0:
            return PathResult(
                False,
                f'no path for robot {costmap.robot_id} from ({sx:.3f}, {sy:.3f}) to ({gx:.3f}, {gy:.3f}): '
                'the goal is cut off by obstacles or other robots',
                expanded=expanded,
            )
        pts = self._waypoints(costmap, goal, cells, (scx, scy) if notes else None)
        return self._timed(costmap, pts, now, notes, float(path_cost), cells, expanded)

    # ------------------------------------------------------------------ pieces
    def _reserved(self, now: float, robot_id: int) -> list[Trajectory]:
        """The other robots' reserved paths at ``now`` (none with coordination off)."""
        return self.reservations.active(now, exclude=robot_id) if self.config.coordination else []

    def _waypoints(self, costmap: Costmap, goal: Point, cells: np.ndarray,
                   escape: tuple[int, int] | None) -> np.ndarray:
        """Waypoints (m, 2): the exact start, the kept cells' centres (simplified), the exact goal.

        An escape cell stays a waypoint: the straight line from the start would cross the zone.
        """
        grid = costmap.grid
        kept = kernels.simplify(costmap.travel.ravel(), grid.width, cells) if self.config.simplify else cells
        cx, cy = grid.centre_of(kept % grid.width, kept // grid.width)
        pts = np.stack([cx, cy], axis=1).astype(np.float64)
        pts = np.concatenate([[costmap.start], pts[1:-1] if pts.shape[0] > 1 else pts[:0], [goal]])
        if escape is not None:
            ex, ey = grid.centre_of(*escape)
            pts = np.concatenate([pts[:1], [[float(ex), float(ey)]], pts[1:]])
        return _dedupe(pts)

    def _timed(self, costmap: Costmap, pts: np.ndarray, now: float, notes: list[str], cost: float,
               cells: np.ndarray, expanded: int) -> PathResult:
        """The result: with coordination, the timing around the reserved paths, then reserved itself."""
        cfg = self.config
        times = None
        waits: list[Wait] = []
        if cfg.coordination:
            try:
                timed = schedule(costmap.robot_id, pts, costmap.layers.radius, now, cfg.robot_speed,
                                 cfg.timing_step(costmap.grid.resolution), self._reserved(now, costmap.robot_id),
                                 cfg.safety_margin)
            except ScheduleError as err:
                return PathResult(False, str(err), expanded=expanded)
            pts, times, waits = timed.xy, timed.times, timed.waits
            self.reservations.reserve(Trajectory(costmap.robot_id, times, pts, costmap.layers.radius))
        length = float(np.sum(np.hypot(*np.diff(pts, axis=0).T))) if pts.shape[0] > 1 else 0.0
        message = f'path of {length:.3f} m with {pts.shape[0]} waypoints'
        if waits:
            message += '; ' + '; '.join(w.describe(now) for w in waits)
        if notes:
            message += '; ' + '; '.join(notes)
        return PathResult(True, message, pts, times, waits, length, cost, cells, expanded)


def _point_refusal(what: str, point: Point, grid: GridMap, whose: str = '') -> PathResult | None:
    """A refusal when ``point`` is not a finite position on the map, else None."""
    x, y = point
    if not (math.isfinite(x) and math.isfinite(y)):
        return PathResult(False, f'{what} ({x}, {y}) is not a finite position', reason=Reason.BAD_ARGUMENT)
    if not grid.contains(x, y):
        x0, y0, x1, y1 = grid.extent
        return PathResult(
            False,
            f'{what} ({shown(x, 3)}, {shown(y, 3)}){whose} is outside the arena '
            f'(x in [{x0:.2f}, {x1:.2f}], y in [{y0:.2f}, {y1:.2f}] m)',
            reason=Reason.OUT_OF_ARENA,
        )
    return None


def _goal_blocked(layers: Layers, goal: Point) -> PathResult | None:
    """A refusal when ``goal`` (on the map) is inside an obstacle or too close to another robot, else None."""
    gx, gy = goal
    gcx, gcy = layers.grid.cell_of(gx, gy)
    if layers.obstacle[gcy, gcx]:
        return PathResult(False, f'goal ({gx:.3f}, {gy:.3f}) is inside an obstacle', reason=Reason.GOAL_IN_OBSTACLE)
    for rid, (ox, oy) in layers.robots.items():
        need = layers.keep_out[rid] + layers.inscribed
        dist = math.hypot(ox - gx, oy - gy)
        if dist < need:
            where = 'planned goal' if rid in layers.at_planned_goal else 'position'
            return PathResult(
                False,
                f'goal ({gx:.3f}, {gy:.3f}) is too close to robot {rid} ({where} ({ox:.2f}, {oy:.2f}): '
                f'{dist:.3f} m, needs {need:.3f} m)',
            )
    return None


def _goal_in_inflated_zone(costmap: Costmap, goal: Point) -> PathResult | None:
    """A refusal when the robot centred at ``goal`` would touch an obstacle (the impassable zone), else None."""
    gx, gy = goal
    gcx, gcy = costmap.grid.cell_of(gx, gy)
    if costmap.cost[gcy, gcx] < INSCRIBED:
        return None
    return PathResult(
        False,
        f'goal ({gx:.3f}, {gy:.3f}) is too close to an obstacle for robot {costmap.robot_id}: '
        f'clearance about {costmap.clearance(gcx, gcy):.3f} m, needs more than {costmap.layers.inscribed:.3f} m',
        reason=Reason.GOAL_IN_OBSTACLE,
    )


def _dedupe(pts: np.ndarray) -> np.ndarray:
    """Drop consecutive duplicate points (keeps at least the first and last)."""
    if pts.shape[0] <= 1:
        return pts
    keep = np.concatenate([[True], np.hypot(*np.diff(pts, axis=0).T) > 1e-9])
    out = pts[keep]
    if out.shape[0] == 1:
        out = np.concatenate([out, pts[-1:]])
    return out
