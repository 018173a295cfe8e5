"""Domain types of the supervisor: the world as seen, motion commands, plans, task states.

Obstacles and robot links are the shared records of :mod:`smart_common.records`
(one definition for every part that reads them).

All lengths in metres, angles in radians, times in seconds (float, the ROS
clock's epoch: WorldState capture stamps and RobotLink stamps are comparable).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

from smart_common.arena import DEFAULT_LENGTH, DEFAULT_WIDTH
from smart_common.enums import FINAL_STATES as FINAL_STATES  # re-exported for the supervisor's modules
from smart_common.enums import Primitive as Primitive
from smart_common.enums import TaskStateCode
from smart_common.records import LinkState, Obstacle

#: The supervisor's names of smart_common's enums (task case states are TaskState's).
CaseState = TaskStateCode


def wrap_angle(a: float) -> float:
    """The angle ``a`` wrapped to (-pi, pi]."""
    w = math.atan2(math.sin(a), math.cos(a))
    return math.pi if w == -math.pi else w


@dataclass(frozen=True)
class Pose:
    """A planar pose in the arena frame."""

    x: float
    y: float
    theta: float = 0.0

    def distance_to(self, x: float, y: float) -> float:
        return math.hypot(x - self.x, y - self.y)


@dataclass(frozen=True)
class RobotView:
    """One robot as the vision node reported it."""

    id: int
    pose: Pose
    visible: bool


@dataclass(frozen=True)
class World:
    """One WorldState: capture ``stamp`` (s), robots by id, obstacles, arena size, staleness."""

    stamp: float
    robots: dict[int, RobotView]
    obstacles: tuple[Obstacle, ...] = ()
    stale: bool = False
    arena_length: float = DEFAULT_LENGTH
    arena_width: float = DEFAULT_WIDTH
    frame_number: int = 0
    received: float = 0.0  # monotonic time the supervisor got it (for latency)
    reason: int = 0  # smart_msgs/Reason: OK, or CAMERA_NOT_CALIBRATED (vision cannot place robots now)


@dataclass(frozen=True)
class Motion:
    """A motion command to publish for one robot."""

    robot_id: int
    primitive: Primitive
    steps: int
    sequence: int
    world_stamp: float = 0.0  # capture stamp of the world this decision was taken on (0 = none)
    world_received: float = 0.0  # monotonic receive time of that world (for decision latency)
    world_frame: int = 0  # frame number of that world


@dataclass(frozen=True)
class PathResult:
    """The planner's answer: success, message and the waypoints (x, y, planned time or 0)."""

    success: bool
    message: str
    waypoints: tuple[tuple[float, float, float], ...] = ()
    length: float = 0.0
    answered: bool = True  # False: the planner is not available or did not answer (not a "no path")


@dataclass
class TaskStateData:
    """A TaskState to publish."""

    task_id: str
    net: str
    robot_ids: list[int]
    marking: dict[str, int]
    last_transition: str
    state: CaseState
    message: str = ''
    stamp: float = 0.0
    extra: dict[str, float] = field(default_factory=dict)
    reason: int = 0  # smart_common.reasons.Reason: why the case ended (OK while running or when DONE)


def link_up(link: LinkState | None) -> bool:
    """Whether a robot's last RobotLink says its link is connected (no RobotLink yet: not connected)."""
    return link is not None and link.connected
