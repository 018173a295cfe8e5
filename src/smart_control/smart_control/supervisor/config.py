"""Supervisor parameters (one typed config object) and the robots' walking specs."""

from __future__ import annotations

from dataclasses import dataclass, fields
import math

from .exceptions import ConfigurationError
from .walking import GaitParams, WalkParams


@dataclass(frozen=True)
class SupervisorConfig:
    """Every tunable of the supervisor; the node's ROS parameters have the same names.

    Distances in m, angles in rad, times in s.
    """

    arrival_tolerance: float = 0.03  # final waypoint reached within this distance
    waypoint_tolerance: float = 0.0  # intermediate waypoints; 0 = max(arrival_tolerance, step length)
    heading_slack: float = 0.02  # heading tolerance = turn angle / 2 + this
    steps_per_decision: int = 1  # gait cycles per turn/forward decision
    max_forward_steps: int = 1  # up to this many forward cycles when far and aligned (1 = re-decide every step)
    step_timeout: float = 8.0  # s beyond the robot's gait cycle time for the bridge to report a step done
    world_timeout: float = 1.0  # no WorldState for this long counts as "world stale"
    invisible_grace: float = 0.3  # a robot unseen this long counts as "robot not visible"
    pause_timeout: float = 10.0  # a paused case fails after this long
    safety_distance: float = 0.30  # robot centres never closer than this (two 0.14 m footprints + 2 cm)
    collision_margin: float = 0.12  # a collision case starts at safety_distance + this
    release_margin: float = 0.20  # ... and its pair is re-armed beyond safety_distance + this
    replan_interval: float = 2.0  # s between replans of one case when its path is blocked
    plan_retries: int = 5  # failed replans of a running case before it fails with "no path"
    retry_delay: float = 2.0  # s between those replans
    blocked_lookahead: float = 0.30  # m of the remaining path checked for new obstacles
    blocked_clearance: float = 0.05  # the path is blocked when it passes closer than this to an obstacle
    goal_obstacle_margin: float = -1.0  # goal refused this close to an obstacle; < 0 = the robot's footprint radius
    clear_path_margin: float = 0.05  # corridor half width = A's radius + this; the pushed obstacle clears it by this
    clear_path_clearance: float = 0.04  # helper's staging gap behind the obstacle
    back_off_distance: float = 0.08  # helper walks backwards this far after the push
    system_publish_period: float = 0.5  # s between TaskStates of the example1 system case
    plan_timeout: float = 10.0  # s for the planner to answer (its first plan compiles its kernels)
    plan_speed: float = 0.05  # m/s the planner's timed waypoints assume (its robot_speed)
    keepalive_period: float = 1.0  # s between republishes of a walking command while it plays (0 = off)

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not math.isfinite(v):
                raise ConfigurationError(f'{f.name}: must be finite, got {v!r}')
        for name in ('arrival_tolerance', 'step_timeout', 'world_timeout', 'pause_timeout', 'safety_distance',
                     'replan_interval', 'plan_timeout', 'plan_speed'):
            if getattr(self, name) <= 0.0:
                raise ConfigurationError(f'{name}: must be > 0, got {getattr(self, name)!r}')
        if self.steps_per_decision < 1 or self.max_forward_steps < 1:
            raise ConfigurationError('steps_per_decision, max_forward_steps: must be >= 1')
        if self.keepalive_period < 0:
            raise ConfigurationError(f'keepalive_period: must be >= 0 (0 = off), got {self.keepalive_period!r}')
        if self.plan_retries < 0:
            raise ConfigurationError(f'plan_retries: must be >= 0, got {self.plan_retries}')

    @property
    def collision_distance(self) -> float:
        return self.safety_distance + self.collision_margin

    @property
    def release_distance(self) -> float:
        return self.safety_distance + max(self.release_margin, self.collision_margin)

    def walk_params(self, arrival_tolerance: float | None = None) -> WalkParams:
        return WalkParams(
            arrival_tolerance=arrival_tolerance or self.arrival_tolerance,
            waypoint_tolerance=self.waypoint_tolerance,
            heading_slack=self.heading_slack,
            steps=self.steps_per_decision,
            max_forward_steps=self.max_forward_steps,
        )


@dataclass(frozen=True)
class RobotSpec:
    """What the supervisor needs of one robot of the robots YAML."""

    id: int
    kind: str
    footprint_radius: float
    gait: GaitParams
    cycle_time: float


def specs_from_robots_config(robots_config) -> dict[int, RobotSpec]:
    """RobotSpecs from a ``smart_common.robot_config.RobotsConfig``."""
    out = {}
    for r in robots_config.robots:
        d = r.description
        out[r.id] = RobotSpec(
            id=r.id,
            kind=r.kind,
            footprint_radius=d.footprint_radius,
            gait=GaitParams(d.gait.step_length, d.gait.turn_angle),
            cycle_time=d.gait.cycle_time,
        )
    return out
