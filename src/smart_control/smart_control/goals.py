"""What the supervisor's actions report about a goal, without ROS: distance left, outcome and reason.

The action servers (:mod:`smart_control.actions`) keep one :class:`GoalTrack`
per goal; they feed it the case's TaskStates and the paths the supervisor
publishes for its robots, and read feedback values and the end verdict from
it. Everything here is plain Python, tested without rclpy.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from enum import Enum
import math

from smart_common.reasons import Reason
from smart_control.supervisor.model import CaseState, World, wrap_angle

Point = tuple[float, float]


def path_remaining(position: Point, path: Sequence[Point], goal: Point) -> float:
    """Metres left along ``path`` from ``position``: to the nearest point of the path, then along it to its end.

    The path's last point is the goal as planned; without a path (not planned
    yet, or a straight walk) it is the straight distance to ``goal``.
    """
    px, py = position
    if len(path) < 2:
        end = path[-1] if path else goal
        return math.hypot(end[0] - px, end[1] - py)
    best_i, best_d, best_t = 0, math.inf, 0.0
    for i in range(len(path) - 1):
        (ax, ay), (bx, by) = path[i], path[i + 1]
        dx, dy = bx - ax, by - ay
        seg2 = dx * dx + dy * dy
        t = 0.0 if seg2 == 0.0 else min(1.0, max(0.0, ((px - ax) * dx + (py - ay) * dy) / seg2))
        d = math.hypot(ax + t * dx - px, ay + t * dy - py)
        if d < best_d:
            best_i, best_d, best_t = i, d, t
    (ax, ay), (bx, by) = path[best_i], path[best_i + 1]
    rest = (1.0 - best_t) * math.hypot(bx - ax, by - ay)
    rest += sum(math.hypot(path[k + 1][0] - path[k][0], path[k + 1][1] - path[k][1])
                for k in range(best_i + 1, len(path) - 1))
    return best_d + rest


def marking_text(marking: Mapping[str, int]) -> str:
    """A marking in multiset notation, as smart_petri prints it: ``[walking]``, ``[a, 2·b]``."""
    return '[' + ', '.join(p if n == 1 else f'{n}·{p}' for p, n in marking.items() if n) + ']'


class Ending(Enum):
    """How an action goal ends (the goal status the server sets)."""

    SUCCEEDED = 'succeeded'
    CANCELED = 'canceled'
    ABORTED = 'aborted'


def end_reason(state: CaseState, case_reason: int, cancel_requested: bool, taken_over: bool) -> Reason:
    """Why a goal's case ended, as a Reason constant.

    ``case_reason`` is the reason the supervisor gave the case's last
    TaskState (0 when it gives none); it wins when set. Otherwise: DONE is OK;
    CANCELLED is CANCELLED when this goal's client asked for it, PREEMPTED
    when another case has taken one of its robots (``taken_over``), else
    CANCELLED (a stop); FAILED is TASK_FAILED.
    """
    if case_reason:
        try:
            return Reason(case_reason)
        except ValueError:
            return Reason.TASK_FAILED
    if state == CaseState.DONE:
        return Reason.OK
    if state == CaseState.CANCELLED:
        if cancel_requested:
            return Reason.CANCELLED
        return Reason.PREEMPTED if taken_over else Reason.CANCELLED
    return Reason.TASK_FAILED


def ending(state: CaseState, cancel_requested: bool) -> Ending:
    """The goal status for a case that ended in ``state``: DONE succeeds; a cancel asked for is CANCELED."""
    if state == CaseState.DONE:
        return Ending.SUCCEEDED
    if state == CaseState.CANCELLED and cancel_requested:
        return Ending.CANCELED
    return Ending.ABORTED


def turn_steps(theta_now: float, theta_goal: float, turn_angle: float) -> tuple[int, int]:
    """(direction, gait cycles) that turn a robot from ``theta_now`` towards ``theta_goal`` on the spot.

    direction is +1 (turn left, counter-clockwise) or -1 (right); cycles is
    0 when the heading is within half a turn step already.
    """
    diff = wrap_angle(theta_goal - theta_now)
    if turn_angle <= 0.0:
        return (1, 0)
    cycles = min(255, round(abs(diff) / turn_angle))
    return (1 if diff >= 0.0 else -1, cycles)


@dataclass
class GoalTrack:
    """One action goal: the case that carries it and what is known of its progress.

    ``goal`` is the point the robot walks to (navigate) or None (a task net);
    ``speed`` the robot's walking speed (m/s) for the time estimate.
    """

    robot_ids: list[int]
    goal: Point | None = None
    speed: float = 0.0
    task_id: str = ''
    state: CaseState = CaseState.RUNNING
    marking: dict[str, int] = field(default_factory=dict)
    last_transition: str = ''
    message: str = ''
    reason: int = 0
    path: list[Point] = field(default_factory=list)
    replans: int = 0
    paths_seen: int = 0
    cancel_requested: bool = False

    @property
    def final(self) -> bool:
        return self.state in (CaseState.DONE, CaseState.FAILED, CaseState.CANCELLED)

    def on_task(self, state: CaseState, marking: Mapping[str, int], last_transition: str, message: str,
                reason: int = 0) -> bool:
        """A TaskState of this goal's case; True when it changed the state or the marking (worth a feedback)."""
        if self.final:
            return False
        changed = state != self.state or dict(marking) != self.marking or last_transition != self.last_transition
        self.state, self.marking = CaseState(state), dict(marking)
        self.last_transition, self.message, self.reason = last_transition, message, int(reason)
        return changed

    def on_path(self, points: Sequence[Point]) -> None:
        """A path the supervisor published for this goal's robot; a second and later one is a replan."""
        if self.final or not points:
            return
        self.paths_seen += 1
        self.replans = max(0, self.paths_seen - 1)
        self.path = [(float(x), float(y)) for x, y in points]

    def position(self, world: World | None) -> Point | None:
        """The first robot's position in ``world`` if the camera sees it."""
        if world is None or not self.robot_ids:
            return None
        r = world.robots.get(self.robot_ids[0])
        if r is None or not r.visible:
            return None
        return (r.pose.x, r.pose.y)

    def distance_remaining(self, world: World | None) -> float:
        """Metres left along the path (-1 when the robot is not seen or the goal has no point)."""
        pos = self.position(world)
        if pos is None or self.goal is None:
            return -1.0
        return path_remaining(pos, self.path, self.goal)

    def time_remaining(self, distance: float) -> float:
        """Seconds of walking for ``distance`` at the robot's speed (-1 when unknown)."""
        if distance < 0.0 or self.speed <= 0.0:
            return -1.0
        return distance / self.speed

    def final_error(self, world: World | None) -> float:
        """Straight distance from the robot to the goal now (-1 when unknown)."""
        pos = self.position(world)
        if pos is None or self.goal is None:
            return -1.0
        return math.hypot(self.goal[0] - pos[0], self.goal[1] - pos[1])
