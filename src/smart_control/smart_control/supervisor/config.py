"""Supervisor parameters (one typed config object) and the robots' walking specs."""

from __future__ import annotations

from dataclasses import dataclass

from smart_ros.param_spec import param, validate

from .exceptions import ConfigurationError
from .walking import GaitParams, WalkParams


def _dyn(default: float | int, description: str, **kw: object) -> object:
    """A supervisor parameter: every one may change at run time."""
    return param(default, description, read_only=False, **kw)


@dataclass(frozen=True)
class SupervisorConfig:
    """Every tunable of the supervisor; the node's ROS parameters have the same names (docs/supervisor.md).

    Distances in m, angles in rad, times in s. All may be changed at run time.
    """

    arrival_tolerance: float = _dyn(0.03, 'the final waypoint is reached within this distance', unit='m',
                                    range=(0.0, None), min_exclusive=True)
    waypoint_tolerance: float = _dyn(0.0, 'intermediate waypoints are passed within this; 0 = max(arrival, step '
                                          'length)', unit='m')
    heading_slack: float = _dyn(0.02, 'heading tolerance = turn angle per step / 2 + this', unit='rad')
    steps_per_decision: int = _dyn(1, 'gait cycles per walking decision', range=(1, None))
    max_forward_steps: int = _dyn(1, 'up to this many forward cycles in one command when far and aligned (1 = '
                                     're-decide every step)', range=(1, None))
    step_timeout: float = _dyn(8.0, "time beyond the robot's gait cycle time x steps for the bridge to report a "
                                    'move done', unit='s', range=(0.0, None), min_exclusive=True)
    world_timeout: float = _dyn(1.0, 'time without a WorldState that counts as "world stale"', unit='s',
                                range=(0.0, None), min_exclusive=True)
    invisible_grace: float = _dyn(0.3, 'time a robot may be unseen before its case pauses ("robot not visible")',
                                  unit='s')
    pause_timeout: float = _dyn(10.0, 'time a paused case waits before it fails with the reason', unit='s',
                                range=(0.0, None), min_exclusive=True)
    safety_distance: float = _dyn(0.30, 'robot centres are never brought closer than this by a step (two 0.14 m '
                                        'footprints + 2 cm)', unit='m', range=(0.0, None), min_exclusive=True)
    collision_margin: float = _dyn(0.12, 'a collision case starts at safety_distance + this', unit='m')
    release_margin: float = _dyn(0.20, 'the pair is re-armed (and the waiting robot released) beyond '
                                       'safety_distance + this', unit='m')
    replan_interval: float = _dyn(2.0, 'time between replans of a blocked case', unit='s', range=(0.0, None),
                                  min_exclusive=True)
    plan_retries: int = _dyn(5, 'failed replans of a running case before it fails with "no path"',
                             range=(0, None))
    retry_delay: float = _dyn(2.0, 'time between those replans', unit='s')
    blocked_lookahead: float = _dyn(0.30, 'length of the remaining path checked for new obstacles', unit='m')
    blocked_clearance: float = _dyn(0.05, 'the path is blocked when it passes closer than this to an obstacle',
                                    unit='m')
    goal_obstacle_margin: float = _dyn(-1.0, "a goal this close to an obstacle is refused; < 0 = the robot's "
                                             'footprint radius', unit='m')
    clear_path_margin: float = _dyn(0.05, "clear_path: corridor half width = A's radius + this; the pushed "
                                          'obstacle clears it by this', unit='m')
    clear_path_clearance: float = _dyn(0.04, "clear_path: the helper's gap behind the obstacle before pushing",
                                       unit='m')
    back_off_distance: float = _dyn(0.08, 'clear_path: the helper walks backwards this far after the push',
                                    unit='m')
    system_publish_period: float = _dyn(0.5, 'time between TaskStates of the example1 system case', unit='s')
    plan_timeout: float = _dyn(10.0, 'time for /smart/plan_path to answer (its first plan compiles its kernels)',
                               unit='s', range=(0.0, None), min_exclusive=True)
    plan_speed: float = _dyn(0.05, "speed the planner's timed waypoints assume (the planner's robot_speed)",
                             unit='m/s', range=(0.0, None), min_exclusive=True)
    keepalive_period: float = _dyn(1.0, 'time between republishes of a walking command while the robot plays it '
                                        "(the bridge's keep-alive: same sequence); 0 = off", unit='s',
                                   range=(0.0, None))

    def __post_init__(self) -> None:
        problems = validate(self)  # types, finiteness and the ranges of the fields' metadata
        if problems:
            raise ConfigurationError('; '.join(problems))

    def move_deadline(self, cycle_time: float, steps: int) -> float:
        """Seconds the bridge has to report a move of ``steps`` gait cycles played (at least one cycle):
        cycle time × steps + ``step_timeout``. A step, a free ride and a keep-alive all give up after it."""
        return cycle_time * max(1, steps) + self.step_timeout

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
