"""What the page shows, as plain records (no ROS, no locks).

The node converts messages into these frozen types (obstacles and links into
the shared records of :mod:`smart_common.records`) and hands them to
:class:`~smart_dashboard.state.DashboardState`. Times are ``time.monotonic()``
seconds unless a name says otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from smart_common.enums import state_name
from smart_common.records import Obstacle

#: diagnostic_msgs/DiagnosticStatus levels.
DIAG_LEVELS = {0: 'OK', 1: 'WARN', 2: 'ERROR', 3: 'STALE'}
#: Supervisor services the dashboard calls, by command name.
SERVICE_NAMES = ('move_to', 'stop', 'free_ride', 'run_task')


@dataclass(frozen=True)
class RobotInfo:
    """A robot of the robots YAML."""

    id: int
    kind: str = ''
    marker_id: int = 0
    footprint_radius: float = 0.1


@dataclass(frozen=True)
class RobotPose:
    """One robot as the vision node sees it."""

    id: int
    x: float
    y: float
    theta: float
    visible: bool
    kind: str = ''


@dataclass(frozen=True)
class WorldView:
    """One /smart/world message (``stale`` is vision's own verdict: no camera frames)."""

    stamp: float
    robots: tuple[RobotPose, ...]
    obstacles: tuple[Obstacle, ...] = ()
    stale: bool = False
    frame_number: int = 0
    arena_length: float = 0.0
    arena_width: float = 0.0


@dataclass(frozen=True)
class TaskView:
    """One /smart/tasks message (smart_msgs/TaskState)."""

    task_id: str
    net: str
    robot_ids: tuple[int, ...]
    marking: tuple[tuple[str, int], ...]
    last_transition: str = ''
    state: int = 0
    message: str = ''

    @property
    def state_name(self) -> str:
        return state_name(self.state)

    @property
    def active(self) -> bool:
        return self.state in (0, 1)


@dataclass(frozen=True)
class DiagView:
    """One diagnostic_msgs/DiagnosticStatus."""

    name: str
    level: int
    message: str = ''
    hardware_id: str = ''

    @property
    def level_name(self) -> str:
        return DIAG_LEVELS.get(self.level, str(self.level))


@dataclass(frozen=True)
class CostmapView:
    """A nav_msgs/OccupancyGrid in the arena frame (row-major, row 0 at origin_y)."""

    width: int
    height: int
    resolution: float
    origin_x: float
    origin_y: float
    data: bytes  # int8 values as bytes: -1 unknown, 0 free .. 100 lethal


@dataclass
class StateConfig:
    """What the page's status needs beyond what the messages say."""

    world_timeout: float = 2.0  # s without any /smart/world → "no world from vision" (vision cannot say it)
    task_keep: float = 30.0  # s a finished task stays listed
    max_finished_tasks: int = 20


def json_number(v: float, digits: int = 4) -> float | None:
    """A float for JSON: rounded, and None instead of NaN/inf (JSON.parse rejects them)."""
    f = float(v)
    if not math.isfinite(f):
        return None
    return round(f, digits)
