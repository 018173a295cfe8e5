"""A kinematic stand-in for world, bridge and planner around a supervisor core (test support, no ROS).

Used by the supervisor's tests and its benchmark (bench/supervisor_latency.py):
robots execute basic moves by :func:`smart_control.supervisor.walking.apply_step`
(optionally with a per-step error), a move takes the robot's gait cycle time
per step, the "camera" reports a WorldState every ``frame_period`` seconds
(capture stamp = its time), the "bridge" reports RobotLink changes like
bt_bridge, and the "planner" answers after ``plan_delay`` with a path from a
pluggable function: a straight line by default, or :func:`grid_planner`,
smart_planner's own planner core on a grid of the world's obstacles. Time is
simulated: :meth:`KinematicWorld.advance` moves it on.

The "bridge" applies bt_bridge's rules from smart_common.motion: a walking
command with the sequence of the move being played is a keep-alive
(:func:`~smart_common.motion.classify`; recorded in ``keepalives``, not in
``motions``; it never restarts the move), and with ``max_silence`` > 0 a
walking robot stops past :func:`~smart_common.motion.silence_deadline`.
``supervisor_alive = False`` stands for a killed supervisor process:
``advance`` then no longer calls it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
import math
import random

import numpy as np

from smart_common.arena import ArenaConfig
from smart_common.motion import LastMove, Verdict, classify, silence_deadline, stale_window
from smart_common.records import LinkState, Obstacle
from smart_control.supervisor import geometry
from smart_control.supervisor.builtin_nets import default_nets_dir, load_builtin_nets
from smart_control.supervisor.catalog import NetCatalog
from smart_control.supervisor.config import RobotSpec, SupervisorConfig
from smart_control.supervisor.core import Supervisor
from smart_control.supervisor.model import (
    Motion,
    PathResult,
    Pose,
    Primitive,
    RobotView,
    TaskStateData,
    World,
)
from smart_control.supervisor.walking import GaitParams, apply_step
from smart_planner.grid import GridMap
from smart_planner.planner import Planner as PlannerCore
from smart_planner.planner import PlannerConfig

Planner = Callable[['KinematicWorld', int, Pose, tuple[float, float]], PathResult]

GRID_CELL = 0.01  # m, the grid planner's map resolution (vision's default map cell)


def straight_planner(world: KinematicWorld, robot_id: int, start: Pose, goal: tuple[float, float]) -> PathResult:
    """A path straight from the start to the goal."""
    return PathResult(True, 'straight', ((start.x, start.y, 0.0), (goal[0], goal[1], 0.0)),
                      math.hypot(goal[0] - start.x, goal[1] - start.y))


def obstacle_grid(obstacles: list[Obstacle], arena: tuple[float, float], cell: float = GRID_CELL) -> GridMap:
    """The obstacles' rectangles as a smart_planner grid of the arena (what vision's /smart/map would hold)."""
    grid = GridMap.empty(arena[0], arena[1], cell)
    cx, cy = grid.centre_of(np.arange(grid.width), np.arange(grid.height))
    dx, dy = cx[None, :], cy[:, None]
    occupied = np.zeros((grid.height, grid.width), dtype=bool)
    for ob in obstacles:
        c, s = math.cos(ob.theta), math.sin(ob.theta)
        lx = c * (dx - ob.x) + s * (dy - ob.y)
        ly = -s * (dx - ob.x) + c * (dy - ob.y)
        occupied |= (np.abs(lx) <= ob.size_x / 2.0) & (np.abs(ly) <= ob.size_y / 2.0)
    return GridMap(occupied, cell)


def grid_planner(world: KinematicWorld, robot_id: int, start: Pose, goal: tuple[float, float]) -> PathResult:
    """smart_planner's core (inflation, A*, simplification; no timing) on the world's current obstacles.

    The other robots are obstacles at their current poses, as the planner node
    passes them from the WorldState.
    """
    key = tuple(world.obstacles)
    if world.planner_map_key != key:
        world.planner_core.set_map(obstacle_grid(world.obstacles, world.arena))
        world.planner_map_key = key
    others = {rid: (r.pose.x, r.pose.y) for rid, r in world.robots.items() if rid != robot_id}
    result = world.planner_core.plan_path(robot_id, (start.x, start.y), goal, others, now=world.t)
    if not result.success:
        return PathResult(False, result.message)
    wps = tuple((float(x), float(y), 0.0) for x, y in result.waypoints)
    return PathResult(True, result.message, wps, float(result.length))


@dataclass
class SimRobot:
    spec: RobotSpec
    pose: Pose
    visible: bool = True
    connected: bool = True
    sequence: int = 0
    primitive: int = 0
    steps_total: int = 0
    steps_done: int = 0
    busy: bool = False
    next_step_end: float = 0.0
    heard_at: float = 0.0  # last command or keep-alive of the move being played
    started_at: float = 0.0  # when that move started
    last: LastMove = field(default_factory=LastMove)  # the latest walking move, for keep-alives
    silence_stops: int = 0


@dataclass
class KinematicWorld:
    """Simulated robots, camera, bridge and planner; ``sup`` is the supervisor under test."""

    specs: dict[int, RobotSpec]
    poses: dict[int, Pose]
    config: SupervisorConfig = field(default_factory=SupervisorConfig)
    nets_dir: str | None = None
    obstacles: list[Obstacle] = field(default_factory=list)
    frame_period: float = 0.1
    plan_delay: float = 0.05
    step_noise: float = 0.0  # relative error of each step's length and turn
    seed: int = 0
    planner: Planner = straight_planner
    arena: tuple[float, float] = ArenaConfig().size
    movable: set[int] = field(default_factory=set)  # obstacle ids the robots can push
    max_silence: float = 0.0  # the bridge's silence watchdog (s; 0 = off)

    def __post_init__(self) -> None:
        self.t = 1000.0
        self.rng = random.Random(self.seed)
        self.robots = {rid: SimRobot(self.specs[rid], self.poses[rid]) for rid in self.specs}
        self.motions: list[Motion] = []
        self.keepalives: list[tuple[float, Motion]] = []  # (time, command) of each keep-alive received
        self.supervisor_alive = True
        self.tasks: list[TaskStateData] = []
        self.paths: dict[int, list[tuple[float, float]]] = {}
        self.stale = False
        self.world_reason = 0  # WorldState.reason: Reason.CAMERA_NOT_CALIBRATED while vision cannot place robots
        self.camera_frozen = False
        self.min_distance = math.inf
        self._path_requests: list[tuple[float, int, tuple[float, float], Callable[[PathResult], None]]] = []
        self._next_frame = self.t
        self._frame = 0
        self.planner_core = PlannerCore(PlannerConfig(coordination=False),
                                        {rid: spec.footprint_radius for rid, spec in self.specs.items()})
        self.planner_map_key: tuple | None = None
        catalog = NetCatalog(load_builtin_nets(self.nets_dir or default_nets_dir()))
        self.sup = Supervisor(self.config, self.specs, catalog, self,
                              self.arena, monotonic=lambda: self.t)
        for rid in self.robots:
            self._link(rid)

    # ------------------------------------------------------------- ports
    def now(self) -> float:
        return self.t

    def publish_motion(self, m: Motion) -> None:
        r = self.robots.get(m.robot_id)
        if r is not None and r.connected:
            verdict = classify(int(m.primitive), m.steps, m.sequence, r.last, self.t,
                               window=stale_window(self.max_silence))
            if verdict is not Verdict.COMMAND:
                self.keepalives.append((self.t, m))  # refreshes the silence watchdog only, or is dropped
                if verdict is Verdict.KEEPALIVE:
                    r.heard_at = self.t
                return
        self.motions.append(m)
        if r is None:
            return
        if not r.connected:
            return  # the bridge refuses it
        self._end_move(r)  # preempted
        r.sequence = m.sequence
        r.primitive = int(m.primitive)
        if m.primitive == Primitive.STOP or m.steps == 0:
            r.busy, r.steps_total, r.steps_done = False, 0, 0
        else:
            r.busy, r.steps_total, r.steps_done = True, m.steps, 0
            r.next_step_end = self.t + r.spec.cycle_time
            r.heard_at, r.started_at = self.t, self.t
            r.last = LastMove(m.sequence, True)
        self._link(m.robot_id)

    def _end_move(self, r: SimRobot) -> None:
        r.busy = False
        r.last = r.last.ended(self.t)

    def publish_path(self, robot_id: int, points: list[tuple[float, float]]) -> None:
        self.paths[robot_id] = list(points)

    def publish_task(self, state: TaskStateData) -> None:
        self.tasks.append(state)

    def request_path(self, robot_id: int, goal: tuple[float, float], callback: Callable[[PathResult], None]) -> None:
        self._path_requests.append((self.t + self.plan_delay, robot_id, goal, callback))

    # ------------------------------------------------------------- simulation
    def _link(self, rid: int) -> None:
        r = self.robots[rid]
        if not self.supervisor_alive:
            return
        self.sup.on_link(LinkState(rid, r.connected, r.sequence, r.primitive, r.steps_done, r.steps_total, r.busy,
                                   stamp=self.t))

    def _gait(self, r: SimRobot) -> GaitParams:
        if not self.step_noise:
            return r.spec.gait
        k = 1.0 + self.rng.uniform(-self.step_noise, self.step_noise)
        return GaitParams(r.spec.gait.step_length * k, r.spec.gait.turn_angle * k)

    def world_state(self) -> World:
        robots = {rid: RobotView(rid, r.pose, r.visible) for rid, r in self.robots.items()}
        return World(self.t, robots, tuple(self.obstacles), self.stale, self.arena[0], self.arena[1], self._frame,
                     reason=self.world_reason)

    def advance(self, seconds: float, dt: float = 0.02) -> None:
        """Run the simulation for ``seconds`` of simulated time."""
        end = self.t + seconds
        while self.t < end - 1e-9:
            self.t = round(self.t + dt, 9)
            for rid, r in self.robots.items():
                if r.busy and self.t > silence_deadline(r.heard_at, r.started_at, r.spec.cycle_time,
                                                        self.max_silence):
                    self._end_move(r)
                    r.primitive, r.silence_stops = int(Primitive.STOP), r.silence_stops + 1
                    self._link(rid)
                if r.busy and self.t >= r.next_step_end:
                    r.pose = apply_step(r.pose, Primitive(r.primitive), self._gait(r))
                    self._push(r, Primitive(r.primitive))
                    r.steps_done += 1
                    if r.steps_done >= r.steps_total:
                        self._end_move(r)
                    else:
                        r.next_step_end = self.t + r.spec.cycle_time
                    self._link(rid)
            ids = sorted(self.robots)
            for i, a in enumerate(ids):
                for b in ids[i + 1:]:
                    pa, pb = self.robots[a].pose, self.robots[b].pose
                    self.min_distance = min(self.min_distance, pa.distance_to(pb.x, pb.y))
            due = [p for p in self._path_requests if p[0] <= self.t]
            self._path_requests = [p for p in self._path_requests if p[0] > self.t]
            if not self.supervisor_alive:
                continue
            for _t, rid, goal, cb in due:
                cb(self.planner(self, rid, self.robots[rid].pose, goal))
                self.sup.run()
            if self.t >= self._next_frame:
                self._next_frame = self.t + self.frame_period
                if not self.camera_frozen:
                    self._frame += 1
                    self.sup.on_world(self.world_state())
            self.sup.on_timer()

    def run_until(self, predicate: Callable[[], bool], timeout: float, what: str = 'condition') -> float:
        """Advance until ``predicate()``; return the simulated seconds it took (AssertionError after ``timeout``)."""
        start = self.t
        while not predicate():
            if self.t - start > timeout:
                raise AssertionError(f'simulated {timeout:.0f} s passed waiting for {what}')
            self.advance(0.1)
        return self.t - start

    def _push(self, r: SimRobot, primitive: Primitive) -> None:
        """Movable obstacles the robot's disc overlaps are pushed along the robot's walking direction."""
        if primitive not in (Primitive.FORWARD, Primitive.BACKWARD):
            return
        sign = 1.0 if primitive is Primitive.FORWARD else -1.0
        ux, uy = sign * math.cos(r.pose.theta), sign * math.sin(r.pose.theta)
        rad = r.spec.footprint_radius * 0.7  # the legs, not the whole footprint, touch the box
        for k, ob in enumerate(self.obstacles):
            if ob.id not in self.movable:
                continue
            for _ in range(50):
                if geometry.point_rect_distance(ob, (r.pose.x, r.pose.y)) >= rad:
                    break
                ob = replace(ob, x=ob.x + 0.005 * ux, y=ob.y + 0.005 * uy)
            self.obstacles[k] = ob

    def set_link(self, rid: int, connected: bool) -> None:
        r = self.robots[rid]
        r.connected = connected
        if not connected:
            self._end_move(r)
        self._link(rid)

    def states_of(self, task_id: str) -> list[TaskStateData]:
        return [s for s in self.tasks if s.task_id == task_id]

    def last_state(self, task_id: str) -> TaskStateData | None:
        states = self.states_of(task_id)
        return states[-1] if states else None


def default_specs() -> dict[int, RobotSpec]:
    """Robot 1 = robot4l and robot 2 = robot3l with the shipped gait numbers (for tests and benches)."""
    return {
        1: RobotSpec(1, 'robot4l', 0.14, GaitParams(0.05, 0.35), 1.92),
        2: RobotSpec(2, 'robot3l', 0.14, GaitParams(0.04, 0.30), 1.8),
    }
