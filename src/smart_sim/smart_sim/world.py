"""The simulated world: arena, box obstacles, robots, contacts, fixed time step.

:class:`World` is plain, single-threaded logic guarded by one lock
(``world.lock``) so that the stepping thread, the HTTP handlers and the
camera can share it. It never sleeps and knows nothing about sockets: the
runtime (:mod:`smart_sim.runtime`) drives :meth:`World.step` in real time,
faster, or as fast as bytes are processed.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
import math
import threading
from typing import Any

from smart_common.arena import ArenaConfig

from . import physics
from .board import BoardView
from .camera import RobotView, SceneView
from .exceptions import RequestError, RobotModelError
from .physics import Box, Circle
from .robot import RobotBatch, SimRobot
from .scenario import Scenario

DEFAULT_DT = 0.01


class World:
    """Arena, robots and obstacles; see the module docstring."""

    def __init__(self, arena: ArenaConfig, robots: list[SimRobot], scenario: Scenario, dt: float = DEFAULT_DT) -> None:
        if not 0.0 < dt <= 0.1:
            raise ValueError(f'time step must be in (0, 0.1] s, not {dt}')
        self.arena = arena
        self.dt = dt
        self.lock = threading.RLock()
        self.robots: dict[int, SimRobot] = {r.id: r for r in sorted(robots, key=lambda r: r.id)}
        self._circles = {r.id: Circle(r.id, 0.0, 0.0, 0.0, r.model.footprint_radius) for r in self.robots.values()}
        self._batch = RobotBatch(list(self.robots.values()))  # every robot's servos stepped at once
        self.time = 0.0
        self.steps = 0
        self.version = 0  # grows whenever something the camera sees may have moved
        self.boxes: dict[int, Box] = {}
        self.board: BoardView | None = None  # the ChArUco board, when someone holds it under the camera
        self.scenario = scenario
        self.reset(scenario)

    # ------------------------------------------------------------ setup
    def reset(self, scenario: Scenario) -> None:
        """Put robots and obstacles where ``scenario`` says; servos to stand, counters to zero."""
        with self.lock:
            self.scenario = scenario
            self.boxes = {o.id: Box.of(o) for o in scenario.obstacles}
            self.board = None
            placed: list[tuple[float, float, float]] = []
            for rid, robot in self.robots.items():
                start = scenario.start_of(rid)
                if start is not None:
                    robot.x, robot.y, robot.theta = start.x, start.y, physics.wrap_angle(start.theta)
                placed.append((robot.x, robot.y, robot.model.footprint_radius) if start else None)
            for rid, robot in self.robots.items():
                if scenario.start_of(rid) is None:
                    robot.x, robot.y = self._free_spot(robot.model.footprint_radius, placed)
                    robot.theta = math.pi / 2
                    placed.append((robot.x, robot.y, robot.model.footprint_radius))
                robot.reset_servos()
            self._batch.sync()
            self.contacts: dict[tuple, float] = {}
            self.collision_counts = {k: 0 for k in (
                'robot-robot', 'robot-wall', 'robot-obstacle', 'obstacle-obstacle', 'obstacle-wall')}
            self.collision_events: deque[dict[str, Any]] = deque(maxlen=100)
            self.min_robot_distance_since_reset: float | None = None
            self._dirty = True
            self._boxes_placed = True
            self._resolve()

    def _free_spot(self, radius: float, placed: list) -> tuple[float, float]:
        """A place for a robot the scenario does not place: along the lower edge, then further in."""
        a = self.arena
        margin = radius + 0.02
        y = margin
        while y < a.width - margin:
            x = margin
            while x < a.length - margin:
                ok = all(p is None or math.hypot(x - p[0], y - p[1]) > radius + p[2] + 0.02 for p in placed)
                ok = ok and all(physics.circle_box(x, y, radius + 0.02, b) is None for b in self.boxes.values())
                if ok:
                    return x, y
                x += 0.05
            y += 0.05
        return a.length / 2, a.width / 2

    # ----------------------------------------------------------- placing
    def _check_xy(self, what: str, x: Any, y: Any, theta: Any) -> tuple[float, float, float | None]:
        for name, v in (('x', x), ('y', y)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise RequestError(f'{what}: field {name!r} must be a number in metres, not {v!r}')
        if theta is not None and (isinstance(theta, bool) or not isinstance(theta, (int, float))
                                  or not math.isfinite(theta)):
            raise RequestError(f'{what}: field theta must be a number in radians, not {theta!r}')
        if not (0.0 <= x <= self.arena.length and 0.0 <= y <= self.arena.width):
            raise RequestError(
                f'{what}: ({x}, {y}) is outside the {self.arena.length} x {self.arena.width} m arena', 422)
        return float(x), float(y), None if theta is None else float(theta)

    def place_robot(self, robot_id: int, x: Any, y: Any, theta: Any = None) -> None:
        """Move a robot to a pose at once (overlaps are separated at the next step)."""
        with self.lock:
            robot = self.robots.get(robot_id)
            if robot is None:
                raise RequestError(f'unknown robot {robot_id!r}; robots: {sorted(self.robots)}', 404)
            x, y, theta = self._check_xy(f'robot {robot_id}', x, y, theta)
            robot.x, robot.y = x, y
            if theta is not None:
                robot.theta = physics.wrap_angle(theta)
            self._circles[robot_id].moved = 1.0
            self._dirty = True

    def place_obstacle(self, obstacle_id: int, x: Any, y: Any, theta: Any = None) -> None:
        """Move a box obstacle to a pose at once."""
        with self.lock:
            box = self.boxes.get(obstacle_id)
            if box is None:
                raise RequestError(f'unknown obstacle {obstacle_id!r}; obstacles: {sorted(self.boxes)}', 404)
            x, y, theta = self._check_xy(f'obstacle {obstacle_id}', x, y, theta)
            box.x, box.y = x, y
            if theta is not None:
                box.theta = physics.wrap_angle(theta)
            self._dirty = True
            self._boxes_placed = True

    def set_board(self, board: BoardView | None) -> None:
        """Show the ChArUco board at its pose (``None``: put it away)."""
        with self.lock:
            self.board = board
            self.version += 1

    def set_servo_errors(self, robot_id: int, errors_deg: Mapping[int, float]) -> None:
        """Set neutral errors (degrees) of robot ``robot_id``'s channels named; RequestError naming what is wrong."""
        with self.lock:
            robot = self.robots.get(robot_id)
            if robot is None:
                raise RequestError(f'unknown robot {robot_id!r}; robots: {sorted(self.robots)}', 404)
            try:
                robot.set_servo_errors(errors_deg)
            except RobotModelError as err:
                raise RequestError(str(err)) from err
            self._batch.refresh()
            self.version += 1

    # -------------------------------------------------------------- step
    @property
    def busy(self) -> bool:
        """True while some robot has bytes to process or a servo moving."""
        return any(r.busy for r in self.robots.values())

    @property
    def needs_step(self) -> bool:
        """True when the next step has work: bytes, moving servos, or a placement to settle."""
        return self._dirty or self.busy

    def idle_until(self, t: float) -> None:
        """Let time pass with nothing to do (no bytes, no servo motion): no physics needed."""
        with self.lock:
            if t > self.time:
                self.time = t

    def step(self) -> None:
        """Advance the world by one time step."""
        with self.lock:
            for robot, motion in zip(self.robots.values(), self._batch.step(self.dt), strict=True):
                if motion is None:
                    continue
                circle = self._circles[robot.id]
                dx, dy, dth = motion
                robot.x += dx
                robot.y += dy
                robot.theta = physics.wrap_angle(robot.theta + dth)
                circle.moved += math.hypot(dx, dy) + abs(dth) * robot.model.footprint_radius
                self._dirty = True
            if self._dirty:
                self._resolve()
            if any(r.moving for r in self.robots.values()):
                self.version += 1  # legs move even when the body does not
            self.time += self.dt
            self.steps += 1

    def _resolve(self) -> None:
        circles = []
        for rid, robot in self.robots.items():
            c = self._circles[rid]
            c.x, c.y, c.theta = robot.x, robot.y, robot.theta
            circles.append(c)
        boxes = list(self.boxes.values())
        for b in boxes:
            b.moved = self._boxes_placed
        self._boxes_placed = False
        found = physics.resolve(circles, boxes, self.arena.length, self.arena.width)
        for c in circles:
            robot = self.robots[c.key]
            robot.x, robot.y = c.x, c.y
            c.moved = 0.0
        now = {}
        for ct in found:
            key = (ct.kind, ct.a, ct.b)
            since = self.contacts.get(key)
            if since is None:
                since = self.time
                self.collision_counts[ct.kind] = self.collision_counts.get(ct.kind, 0) + 1
                self.collision_events.append({'time': round(self.time, 4), 'kind': ct.kind, 'a': ct.a, 'b': ct.b,
                                              'x': round(ct.x, 4), 'y': round(ct.y, 4)})
            now[key] = since
        self.contacts = now
        self.version += 1
        d = physics.min_distance(circles)
        if d is not None and (self.min_robot_distance_since_reset is None or d < self.min_robot_distance_since_reset):
            self.min_robot_distance_since_reset = d
        self._dirty = False

    # ------------------------------------------------------------- views
    def scene(self) -> SceneView:
        """A copy of what the camera sees."""
        with self.lock:
            robots = [RobotView(r.look, r.x, r.y, r.theta, r.feet.copy(), r.id) for r in self.robots.values()]
            boxes = [b.record() for b in self.boxes.values()]
            return SceneView(self.time, robots, boxes, self.version, self.board)

    def state(self) -> dict[str, Any]:
        """Ground truth as a JSON-ready dict (the ``GET /state`` body)."""
        with self.lock:
            robots = []
            circles = []
            for r in self.robots.values():
                circles.append(Circle(r.id, r.x, r.y, r.theta, r.model.footprint_radius))
                robots.append({
                    'id': r.id, 'kind': r.model.kind, 'marker_id': r.marker_id,
                    'x': r.x, 'y': r.y, 'theta': r.theta,
                    'footprint_radius': r.model.footprint_radius,
                    'protocol': r.protocol, 'serial_url': r.serial_url,
                    'link_open': r.link_open, 'connected': r.connected,
                    'bytes_received': r.bytes_received, 'bytes_processed': r.bytes_processed,
                    'bytes_queued': r.queued, 'commands': r.commands,
                    'decode_errors': r.decode_errors, 'last_decode_error': r.decoder.last_error,
                    'moving': r.moving, 'stance_feet': r.stance_count(),
                    'servo_errors_deg': {str(c): v for c, v in r.servo_errors_deg.items()},
                    'servo_errors_us': {str(c): float(e) for c, e in zip(r.model.channels, r.servo_errors_us,
                                                                         strict=True)},
                    'joints': {str(c): j for c, j in r.joints().items()},
                })
            obstacles = [b.record().state() for b in self.boxes.values()]
            collisions = [{'kind': k[0], 'a': k[1], 'b': k[2], 'since': round(since, 4)}
                          for k, since in sorted(self.contacts.items(), key=lambda kv: (kv[1], str(kv[0])))]
            return {
                'time': self.time,
                'steps': self.steps,
                'dt': self.dt,
                'scenario': self.scenario.name,
                'arena': {'length': self.arena.length, 'width': self.arena.width},
                'robots': robots,
                'obstacles': obstacles,
                'collisions': collisions,
                'collision_counts': dict(self.collision_counts),
                'collision_events': list(self.collision_events),
                'min_robot_distance': physics.min_distance(circles),
                'min_robot_distance_since_reset': self.min_robot_distance_since_reset,
                'min_robot_gap': physics.min_gap(circles),
                'goals': {str(k): list(v) for k, v in self.scenario.goals.items()},
                'board': None if self.board is None else {**self.board.pose.state(), **self.board.spec.state()},
            }
