"""Plain records of what SMART's messages carry, shared by every part that reads them (no ROS).

One definition each, so the supervisor, the dashboard, the recorder's report
and the simulator do not keep their own copies of the same fields:

- :class:`Obstacle`: one obstacle blob of ``/smart/world`` (``smart_msgs/Obstacle``);
- :func:`rect_corners`: the corners of a rotated rectangle (an obstacle, a box);
- :class:`LinkState`: one robot's serial link and the move it plays (``smart_msgs/RobotLink``);
- :class:`NetListing`: one task net the supervisor has loaded (``smart_msgs/TaskNets``).

The conversions from and to the messages live in ``smart_ros.records``.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

Point = tuple[float, float]


def rect_corners(x: float, y: float, theta: float, size_x: float, size_y: float) -> list[Point]:
    """The four corners of a rectangle centred at (x, y), turned by theta, counter-clockwise from (+x, +y)."""
    c, s = math.cos(theta), math.sin(theta)
    hx, hy = size_x / 2.0, size_y / 2.0
    return [(x + c * ax - s * ay, y + s * ax + c * ay) for ax, ay in ((hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy))]


@dataclass(frozen=True)
class Obstacle:
    """One obstacle blob: centre, orientation and side lengths of its minimum-area rectangle (metres, rad)."""

    id: int
    x: float
    y: float
    theta: float
    size_x: float
    size_y: float
    area: float = 0.0  # m² of the blob on the floor (0 = not given)
    outline: tuple[Point, ...] = ()  # the blob's outline on the floor, counter-clockwise (empty = not given)

    def corners(self) -> list[Point]:
        """The minimum-area rectangle's corners, counter-clockwise."""
        return rect_corners(self.x, self.y, self.theta, self.size_x, self.size_y)

    @property
    def reach(self) -> float:
        """Half diagonal: no point of the rectangle is farther from its centre."""
        return 0.5 * math.hypot(self.size_x, self.size_y)


@dataclass(frozen=True)
class LinkState:
    """One robot's serial link and the move it is playing, as ``smart_msgs/RobotLink`` carries it.

    The counters after ``last_error`` are the bridge's own (its diagnostics);
    they are not in the message and stay 0 where a link state is read from it.
    """

    robot_id: int
    connected: bool = False
    sequence: int = 0
    primitive: int = 0  # MotionCommand constant; STOP (0) when idle
    steps_done: int = 0
    steps_total: int = 0
    busy: bool = False
    queue_depth: int = 0
    bytes_sent: int = 0
    reconnects: int = 0
    refused: int = 0
    last_error: str = ''
    stamp: float = 0.0  # s: time of the change (the message's header stamp)
    bytes_received: int = 0
    watchdog_stops: int = 0
    preempted: int = 0
    superseded: int = 0
    clamped: int = 0
    keepalives: int = 0


#: Where a loaded task net came from (``smart_msgs/TaskNets.origins``).
NET_ORIGINS = ('built-in', 'example', 'task_dir', 'loaded')


@dataclass(frozen=True)
class NetListing:
    """One task net the supervisor has loaded, as listed on ``/smart/task_nets``."""

    name: str
    origin: str  # one of NET_ORIGINS
    summary: str
    pnml: str
