"""ROS 2 shell of the planner: /smart/map + /smart/world in, /smart/costmap and /smart/plan_path out."""

from __future__ import annotations

import array
from dataclasses import dataclass, fields, replace
import math

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid
from nav_msgs.msg import Path as PathMsg
import numpy as np
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from smart_common.arena import load_arena
from smart_common.exceptions import ModelError
from smart_common.paths import config_file
from smart_common.reasons import Reason
from smart_common.text import shown
from smart_common.topics import COSTMAP, MAP, PLAN_PATH, WORLD
from smart_msgs.msg import WorldState
from smart_msgs.srv import PlanPath
from smart_planner import kernels
from smart_planner.exceptions import ConfigError, MapError, MapFileError, PlannerError
from smart_planner.grid import DEFAULT_OCCUPIED_THRESHOLD, GridMap
from smart_planner.inflation import to_occupancy
from smart_planner.map_io import load_map
from smart_planner.planner import PathResult, Planner, PlannerConfig
from smart_ros.node_main import run_node
from smart_ros.on_demand import OnDemandMessage
from smart_ros.param_spec import param
from smart_ros.params import ParameterError, declare_config
from smart_ros.records import time_msg

FRAME = 'arena'


@dataclass
class PlannerNodeConfig:
    """The planner node's parameters (docs/planner.md): the files are read once, the rest may change at run time."""

    robots_file: str = param('', 'robots YAML (ids, kinds; footprint radii come from the kinds); empty = '
                                 'config/robots.yaml')
    arena_file: str = param('', 'arena YAML (length, width): goals outside it are refused, cells outside are '
                                'obstacles; empty = config/arena.yaml')
    map_file: str = param('', f'Nav2 map_server YAML (+ PGM/PNG): static map instead of {MAP}; empty = '
                              f'subscribe to {MAP}')
    occupied_threshold: int = param(DEFAULT_OCCUPIED_THRESHOLD, f'{MAP} cells with occupancy at or above '
                                                                'this are obstacles', range=(0, 100),
                                    read_only=False)
    default_robot_radius: float = param(0.08, 'footprint radius of a robot whose kind gives none', unit='m',
                                        range=(0.0, None), read_only=False)
    safety_margin: float = param(0.02, 'added to the robot radius: impassable zone round obstacles, distance kept '
                                       'between robots', unit='m', range=(0.0, None), read_only=False)
    inflation_radius: float = param(0.30, 'distance from an obstacle where the inflation cost reaches 0', unit='m',
                                    range=(0.0, None), read_only=False)
    cost_scaling_factor: float = param(10.0, 'exponential decay of the inflation cost (Nav2)', unit='1/m',
                                       range=(0.0, None), read_only=False)
    cost_travel_multiplier: float = param(2.0, 'cell travel cost = 1 + multiplier * cost / 252 (Smac 2D)',
                                          range=(0.0, None), read_only=False)
    border_is_obstacle: bool = param(True, 'the edge of the map counts as an obstacle (robots stay inside the '
                                           'arena)', read_only=False)
    unknown_is_obstacle: bool = param(False, 'cells of unknown occupancy (-1) are obstacles', read_only=False)
    simplify: bool = param(True, 'line-of-sight simplification of the A* path into waypoints', read_only=False)
    coordination: bool = param(True, "time new paths around the other robots' reserved paths (waits)",
                               read_only=False)
    robot_speed: float = param(0.05, 'nominal walking speed used for the timing of paths', unit='m/s',
                               range=(0.0, None), min_exclusive=True, read_only=False)
    coordination_step: float = param(0.0, 'sampling step of the timing along a path; 0 = one map cell', unit='m',
                                     range=(0.0, None), read_only=False)
    reservation_hold: float = param(5.0, 'time a reserved path stays in the table after its planned end', unit='s',
                                    range=(0.0, None), read_only=False)


_PLANNER_FIELDS = {f.name for f in fields(PlannerConfig)}


def load_radii(robots_file: str) -> dict[int, float]:
    """Footprint radius of every robot of the robots YAML (from its kind's description)."""
    try:
        from smart_common.robot_config import load_robots
    except ImportError as err:  # pragma: no cover - declared dependency
        raise ConfigError(f'{robots_file}: smart_common.robot_config is not available: {err}') from err
    try:
        robots = load_robots(robots_file)
    except Exception as err:  # the bridge's ConfigError names file, field and reason
        raise ConfigError(f'robots_file {robots_file}: {err}') from err
    return {int(r.id): float(r.description.footprint_radius) for r in robots.robots}


class PlannerNode(Node):
    """Path planner: Nav2-style inflation, optimal 8-connected A*, multi-robot space-time coordination.

    Parameters: the fields of :class:`PlannerNodeConfig` (robots_file, arena_file, map_file,
    occupied_threshold, default_robot_radius, safety_margin, inflation_radius,
    cost_scaling_factor, cost_travel_multiplier, border_is_obstacle,
    unknown_is_obstacle, simplify, coordination, robot_speed,
    coordination_step, reservation_hold). The planning parameters can be
    changed at run time; file parameters are read once.

    Subscribes ``/smart/map`` (OccupancyGrid, transient local; not in static
    mode, when ``map_file`` is set) and ``/smart/world`` (WorldState, reliable
    depth 1; never waited on: the newest is taken from the middleware when a
    request needs it, :mod:`smart_ros.on_demand`). Publishes ``/smart/costmap``
    (OccupancyGrid of the map's obstacles inflated for the largest robot, Nav2
    values, transient local) whenever the map changes. Serves ``/smart/plan_path``
    (smart_msgs/PlanPath): the path in frame ``arena``; each pose's header.stamp
    is the planned time at that waypoint when coordination makes the robot wait
    (0 otherwise), and ``message`` says who waits where for whom. Every path
    found is kept in the reservation table as that robot's latest path.

    Event-driven: with nothing asked and the map unchanged, no callback of this
    node runs (no timer after the one-shot warm-up, no work per world).
    """

    def __init__(self, **kwargs) -> None:
        super().__init__('planner', **kwargs)
        self.config: PlannerNodeConfig = declare_config(self, PlannerNodeConfig, on_change=self._config_changed)
        cfg = self.config
        robots_file = cfg.robots_file or str(config_file('robots.yaml'))
        arena_file = cfg.arena_file or config_file('arena.yaml')
        self.radii = load_radii(robots_file)
        self.arena_size = load_arena(arena_file).size
        self.planner = Planner(self._planner_config(cfg), self.radii)
        # The newest world, taken from the middleware only when a request reads it: it arrives 30
        # times a second, the planner plans a few times a minute.
        self._world: OnDemandMessage[WorldState] = OnDemandMessage(
            self, WorldState, WORLD, QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
        self._static = bool(cfg.map_file)

        latched = QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        self._costmap_pub = self.create_publisher(OccupancyGrid, COSTMAP, latched)
        self._map_info = None
        self._received_map: GridMap | None = None  # the last /smart/map as received (before the arena's bounds)
        if self._static:
            grid = load_map(cfg.map_file)  # MapFileError names the file and the problem
            self._use_map(grid, None)
        else:
            self.create_subscription(OccupancyGrid, MAP, self._map_callback, latched)
        self.create_service(PlanPath, PLAN_PATH, self._plan_path_callback)
        self._warm_timer = self.create_timer(0.0, self._warm_up_callback)
        mode = f'static map {cfg.map_file}' if self._static else f'map from {MAP}'
        self.get_logger().info(f'planner ready: {mode}; robots {sorted(self.radii)} from {robots_file}')

    # ------------------------------------------------------------ parameters
    @staticmethod
    def _planner_config(cfg: PlannerNodeConfig) -> PlannerConfig:
        return PlannerConfig(**{name: getattr(cfg, name) for name in _PLANNER_FIELDS})

    def _config_changed(self, new: PlannerNodeConfig, _names: frozenset[str]) -> str | None:
        """A run-time change: a new Planner with the same reservations and map (None = accepted)."""
        try:
            planner_config = self._planner_config(new)
        except ConfigError as err:
            return str(err)
        reservations = self.planner.reservations
        reservations.hold = planner_config.reservation_hold
        grid = self.planner.map
        self.planner = Planner(planner_config, self.radii)
        self.planner.reservations = reservations
        if grid is not None:
            self._use_map(grid, self._map_info)
        return None

    # ------------------------------------------------------------- callbacks
    def _warm_up_callback(self) -> None:
        self.destroy_timer(self._warm_timer)  # one shot: no timer is left in the wait set
        kernels.warm_up()  # compile or load the numba kernels before the first request

    def _map_callback(self, msg: OccupancyGrid) -> None:
        info = msg.info
        if abs(info.origin.orientation.z) > 1e-6 or abs(info.origin.orientation.x) > 1e-6:
            self.get_logger().error(
                f'ignoring {MAP}: rotated maps are not supported', throttle_duration_sec=10.0
            )
            return
        try:
            data = msg.data
            values = np.frombuffer(data, dtype=np.int8) if isinstance(data, array.array) else np.asarray(data)
            grid = GridMap.from_occupancy(
                values,
                info.width, info.height, info.resolution,
                info.origin.position.x, info.origin.position.y, self.config.occupied_threshold,
            )
        except MapError as err:
            self.get_logger().error(f'ignoring {MAP}: {err}', throttle_duration_sec=10.0)
            return
        if _same_map(self._received_map, grid):
            return  # the same obstacles again: nothing to rebuild or publish
        self._received_map = grid
        self._use_map(grid, info)

    def _use_map(self, grid: GridMap, info) -> None:
        length, width = self.arena_size
        x0, y0, _, _ = grid.extent
        cx, cy = grid.centre_of(np.arange(grid.width), np.arange(grid.height))
        outside = (cx[None, :] < 0.0) | (cx[None, :] > length) | (cy[:, None] < 0.0) | (cy[:, None] > width)
        if outside.any():  # cells beyond the arena are not floor
            grid = replace(grid, obstacle=grid.obstacle | outside)
        self.planner.set_map(grid)
        self._map_info = info
        cost = self.planner.static_costmap()
        msg = OccupancyGrid()
        msg.header.frame_id = FRAME
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.info.resolution = float(grid.resolution)
        msg.info.width = grid.width
        msg.info.height = grid.height
        msg.info.origin.position.x = float(x0)
        msg.info.origin.position.y = float(y0)
        msg.info.origin.orientation.w = 1.0
        if info is not None:
            msg.info.map_load_time = info.map_load_time
        data = array.array('b')
        data.frombytes(to_occupancy(cost, grid.unknown).ravel().tobytes())
        msg.data = data
        self._costmap_pub.publish(msg)

    def _plan_path_callback(self, request: PlanPath.Request, response: PlanPath.Response) -> PlanPath.Response:
        try:
            result = self._path_for(request)
        except PlannerError as err:
            result = PathResult(False, str(err), reason=Reason.BAD_ARGUMENT)
        response.success = bool(result.success)
        response.message = result.message
        response.reason = int(result.reason_code())
        response.length = float(result.length) if result.success else 0.0
        response.path = self._path_msg(result)
        if result.success:
            self.get_logger().info(f'robot {request.robot_id}: {result.message}')
        else:
            self.get_logger().warning(f'robot {request.robot_id}: {result.message}')
        return response

    # ---------------------------------------------------------------- logic
    def _path_for(self, request: PlanPath.Request) -> PathResult:
        rid = int(request.robot_id)
        if rid not in self.radii:
            return PathResult(False, f'unknown robot {rid} (robots: {", ".join(map(str, sorted(self.radii)))})',
                              reason=Reason.UNKNOWN_ROBOT)
        length, width = self.arena_size
        gx, gy = float(request.goal.x), float(request.goal.y)
        if math.isfinite(gx) and math.isfinite(gy) and not (0.0 <= gx <= length and 0.0 <= gy <= width):
            return PathResult(False, f'goal ({shown(gx, 3)}, {shown(gy, 3)}) is outside the arena '
                                     f'(x in [0, {length}], y in [0, {width}] m)', reason=Reason.OUT_OF_ARENA)
        world = self._world.get()
        others: dict[int, tuple[float, float]] = {}
        own = None
        if world is not None:
            for r in world.robots:
                seen = r.visible or r.last_seen.sec or r.last_seen.nanosec
                if int(r.id) == rid:
                    own = r
                elif seen:  # not seen right now: assume it is still where it was last seen
                    others[int(r.id)] = (float(r.pose.x), float(r.pose.y))
        if request.use_start:
            start = (float(request.start.x), float(request.start.y))
        else:
            if world is None:
                return PathResult(False, f'robot {rid}: no {WORLD} yet, so no start pose (or set use_start)',
                                  reason=Reason.NOT_READY)
            if world.stale:
                return PathResult(False, f'robot {rid}: {WORLD} is stale (no camera frames): start pose unknown',
                                  reason=Reason.WORLD_STALE)
            if own is None or not own.visible:
                return PathResult(False, f'robot {rid} is not visible, so its start pose is unknown',
                                  reason=Reason.NOT_VISIBLE)
            start = (float(own.pose.x), float(own.pose.y))
        now = self.get_clock().now().nanoseconds * 1e-9
        return self.planner.plan_path(rid, start, (gx, gy), others, now=now)

    def _path_msg(self, result: PathResult) -> PathMsg:
        path = PathMsg()
        path.header.frame_id = FRAME
        path.header.stamp = self.get_clock().now().to_msg()
        if not result.success:
            return path
        pts = result.waypoints
        timed = bool(result.waits) and result.times is not None
        heading = 0.0
        for i, (x, y) in enumerate(pts):
            # Heading along the next segment that moves (the last pose keeps the previous heading).
            for j in range(i + 1, len(pts)):
                dx, dy = pts[j, 0] - x, pts[j, 1] - y
                if math.hypot(dx, dy) > 1e-9:
                    heading = math.atan2(dy, dx)
                    break
            pose = PoseStamped()
            pose.header.frame_id = FRAME
            if timed:
                pose.header.stamp = time_msg(float(result.times[i]))
            pose.pose.position.x = float(x)
            pose.pose.position.y = float(y)
            pose.pose.orientation.z = math.sin(heading / 2.0)
            pose.pose.orientation.w = math.cos(heading / 2.0)
            path.poses.append(pose)
        return path


def _same_map(a: GridMap | None, b: GridMap) -> bool:
    """True when ``b`` has the geometry, obstacles and unknown cells of ``a``."""
    if a is None or (a.resolution, a.origin_x, a.origin_y) != (b.resolution, b.origin_x, b.origin_y):
        return False
    if (a.unknown is None) != (b.unknown is None) or not np.array_equal(a.obstacle, b.obstacle):
        return False
    return a.unknown is None or np.array_equal(a.unknown, b.unknown)


def main(args: list[str] | None = None) -> int:
    # The default executor, not rclpy.experimental.EventsExecutor: with the
    # latter, /smart/plan_path stopped answering once a transient-local
    # /smart/map had arrived, and SIGINT did not stop the node.
    return run_node('planner', PlannerNode, (PlannerError, MapFileError, ParameterError, ModelError), args=args,
                    executor=SingleThreadedExecutor)


if __name__ == '__main__':
    raise SystemExit(main())
