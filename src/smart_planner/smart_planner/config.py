"""The planner core's parameters (no ROS): one frozen record, checked when it is built."""

from __future__ import annotations

from dataclasses import dataclass
import math

from .exceptions import ConfigError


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
    coordination: bool = True  # time paths around the other robots' reserved paths
    robot_speed: float = 0.05  # m/s, nominal walking speed for the timing
    coordination_step: float = 0.0  # m, sampling step of the timing; 0 = one map cell
    reservation_hold: float = 5.0  # s, a reserved path stays this long after its planned end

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

    def timing_step(self, resolution: float) -> float:
        """Sampling step (m) of the timing along a path: ``coordination_step``, or one map cell."""
        return self.coordination_step or resolution
