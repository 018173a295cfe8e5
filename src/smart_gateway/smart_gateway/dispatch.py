"""The command table of the legacy protocol: validation, cells ↔ metres, and the backend interface.

The dispatcher turns one decoded :class:`~.codec.Frame` into exactly one reply
(through the ``reply`` callback it is given, at once or later) and, for an
accepted MOVE_TO, into one later notification (through ``notify``). Work that
needs the supervisor goes to a :class:`Backend` as a :class:`ServiceRequest`;
WHERE is answered synchronously from :meth:`Backend.where`.

Check order for every frame: command id (status 1), robot id (status 2),
parameter range (status 3), then the backend (0, or the status mapped from the
supervisor's refusal reason by ``STATUS_OF_REASON``). WHERE never carries a status: an unknown or unseen
robot is answered ``7 R , 255 , 255 %``; the backend answers it at once, or (:data:`LATER`) once
the world it has just started to follow arrives.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from enum import IntEnum
import math
from typing import Protocol

from smart_common.arena import DEFAULT_CELL, DEFAULT_LENGTH, DEFAULT_WIDTH
from smart_common.enums import Primitive
from smart_common.reasons import Reason

from .codec import NOT_SEEN, Frame, encode_notification, encode_reply, encode_where


class Status(IntEnum):
    """Status digit of a reply frame (DESIGN.md)."""

    ACCEPTED = 0
    UNKNOWN_COMMAND = 1
    UNKNOWN_ROBOT = 2
    OUT_OF_RANGE = 3
    NO_PATH = 4
    UNAVAILABLE = 5
    RATE_LIMITED = 8
    MALFORMED = 9


class Command(IntEnum):
    """Command ids of the legacy protocol."""

    MOVE_TO = 1
    STOP = 2
    FORWARD = 3
    BACKWARD = 4
    TURN_LEFT = 5
    TURN_RIGHT = 6
    WHERE = 7


#: Free-ride commands → smart_msgs/MotionCommand primitives (the commands' names are the primitives').
PRIMITIVES: dict[int, Primitive] = {
    command: Primitive[command.name]
    for command in (Command.FORWARD, Command.BACKWARD, Command.TURN_LEFT, Command.TURN_RIGHT)
}

#: The supervisor's refusal reason (smart_msgs/Reason, the response's ``reason``) → status digit.
#: The table in docs/gateway.md is this one. The message text is never read: rewording a
#: refusal cannot change the protocol. A reason not in the table (none on a refusal: a
#: supervisor that gives no reason, or one newer than this table) is status 5.
STATUS_OF_REASON: dict[Reason, Status] = {
    Reason.OK: Status.ACCEPTED,
    Reason.UNKNOWN_ROBOT: Status.UNKNOWN_ROBOT,
    Reason.OUT_OF_ARENA: Status.OUT_OF_RANGE,
    Reason.BAD_ARGUMENT: Status.OUT_OF_RANGE,
    Reason.GOAL_IN_OBSTACLE: Status.NO_PATH,
    Reason.NO_PATH: Status.NO_PATH,
    Reason.NOT_VISIBLE: Status.UNAVAILABLE,
    Reason.LINK_DOWN: Status.UNAVAILABLE,
    Reason.WORLD_STALE: Status.UNAVAILABLE,
    Reason.BUSY: Status.UNAVAILABLE,
    Reason.NOT_READY: Status.UNAVAILABLE,
    Reason.UNKNOWN_TASK: Status.UNAVAILABLE,
    Reason.INVALID_NET: Status.UNAVAILABLE,
    Reason.PREEMPTED: Status.UNAVAILABLE,
    Reason.CANCELLED: Status.UNAVAILABLE,
    Reason.TASK_FAILED: Status.UNAVAILABLE,
    Reason.CAMERA_NOT_CALIBRATED: Status.UNAVAILABLE,
}


def status_from_refusal(reason: int) -> Status:
    """The status digit for a refusal (``accepted == false``) with the supervisor's ``reason`` constant."""
    try:
        status = STATUS_OF_REASON[Reason(reason)]
    except (ValueError, KeyError):
        return Status.UNAVAILABLE
    return Status.UNAVAILABLE if status is Status.ACCEPTED else status  # a refusal is never 'accepted'


@dataclass(frozen=True)
class Grid:
    """The legacy coordinate grid: cell (X, Y) of ``cell`` metres from the arena origin.

    Valid cells are ``0 <= X < nx`` and ``0 <= Y < ny`` (nx = length / cell);
    a cell stands for its centre, ``((X + 0.5) cell, (Y + 0.5) cell)``.
    """

    cell: float = DEFAULT_CELL
    length: float = DEFAULT_LENGTH
    width: float = DEFAULT_WIDTH

    @property
    def nx(self) -> int:
        return math.floor(self.length / self.cell + 1e-9)

    @property
    def ny(self) -> int:
        return math.floor(self.width / self.cell + 1e-9)

    def contains(self, x: int, y: int) -> bool:
        """True when cell (x, y) lies inside the arena."""
        return 0 <= x < self.nx and 0 <= y < self.ny

    def centre(self, x: int, y: int) -> tuple[float, float]:
        """Metres of the centre of cell (x, y) in the arena frame."""
        return ((x + 0.5) * self.cell, (y + 0.5) * self.cell)

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """The cell under a point in metres, clamped to 0-254 (255 means 'not seen')."""
        if not (math.isfinite(x) and math.isfinite(y)):
            return (NOT_SEEN, NOT_SEEN)
        cx = min(max(math.floor(x / self.cell), 0), NOT_SEEN - 1)
        cy = min(max(math.floor(y / self.cell), 0), NOT_SEEN - 1)
        return (cx, cy)


@dataclass(frozen=True, slots=True)
class ServiceRequest:
    """A call the backend makes to the supervisor: ``service`` is 'move_to', 'stop' or 'free_ride'.

    ``x``, ``y`` are metres (move_to); ``primitive`` and ``steps`` are for free_ride.
    """

    service: str
    robot_id: int
    x: float = 0.0
    y: float = 0.0
    primitive: int = 0
    steps: int = 0


@dataclass(frozen=True, slots=True)
class ServiceOutcome:
    """What the supervisor answered, already mapped to a status digit; ``task_id`` for an accepted move_to."""

    status: int
    task_id: str = ''


class _Later:
    """The type of :data:`LATER`."""

    def __repr__(self) -> str:
        return 'LATER'


#: What :meth:`Backend.where` returns when it answers through its ``later`` callback instead.
LATER = _Later()

Cell = tuple[int, int]
#: An answer of :meth:`Backend.where`: the cell, None (not seen), or LATER.
WhereAnswer = Cell | _Later | None


class Backend(Protocol):
    """What the dispatcher needs from the outside world (the ROS node, or a fake in tests)."""

    def where(self, robot_id: int, later: Callable[[Cell | None], None]) -> WhereAnswer:
        """The robot's current cell, or None when it is not seen. Must not block.

        Or :data:`LATER` when the answer is not known yet (the world is being subscribed to):
        then ``later(cell or None)`` is called once, soon (any thread).
        """

    def call(
        self,
        request: ServiceRequest,
        done: Callable[[ServiceOutcome], None],
        task_ended: Callable[[bool], None] | None,
    ) -> None:
        """Start the call; later call ``done`` once with the outcome.

        For an accepted move_to, call ``task_ended(reached)`` once when that
        task ends (DONE → True; FAILED or CANCELLED → False). Must not block.
        """


ReplyFn = Callable[[bytes], None]


class Dispatcher:
    """Table from command id to handler; shared by every connection of a gateway."""

    def __init__(self, backend: Backend, robot_ids: frozenset[int] | set[int], grid: Grid) -> None:
        self.backend = backend
        self.robot_ids = frozenset(robot_ids)
        self.grid = grid
        self._handlers: dict[int, Callable[[Frame, ReplyFn, ReplyFn], None]] = {
            Command.MOVE_TO: self._move_to,
            Command.STOP: self._stop,
            Command.FORWARD: self._free_ride,
            Command.BACKWARD: self._free_ride,
            Command.TURN_LEFT: self._free_ride,
            Command.TURN_RIGHT: self._free_ride,
            Command.WHERE: self._where,
        }

    def dispatch(self, frame: Frame, reply: ReplyFn, notify: ReplyFn) -> None:
        """Answer ``frame`` through ``reply`` exactly once (now or later)."""
        handler = self._handlers.get(frame.command)
        if handler is None:
            reply(encode_reply(frame.command, frame.robot, Status.UNKNOWN_COMMAND))
            return
        handler(frame, reply, notify)

    @staticmethod
    def limited_reply(frame: Frame) -> bytes:
        """The reply to a rate-limited frame: ``C R , 8 , 0 %``, for WHERE ``7 R , 255 , 255 %``.

        A WHERE reply has no status byte (X sits there), so a limited WHERE
        says 'no position now' rather than a status that would read as a cell.
        """
        if frame.command == Command.WHERE:
            return encode_where(frame.robot, NOT_SEEN, NOT_SEEN)
        return encode_reply(frame.command, frame.robot, Status.RATE_LIMITED)

    # ------------------------------------------------------------------ handlers
    def _where(self, frame: Frame, reply: ReplyFn, notify: ReplyFn) -> None:
        robot = frame.robot

        def answer(cell: Cell | None) -> None:
            reply(encode_where(robot, NOT_SEEN, NOT_SEEN) if cell is None else encode_where(robot, *cell))

        cell = self.backend.where(robot, answer) if robot in self.robot_ids else None
        if cell is not LATER:
            answer(cell)  # type: ignore[arg-type]

    def _move_to(self, frame: Frame, reply: ReplyFn, notify: ReplyFn) -> None:
        if frame.robot not in self.robot_ids:
            reply(encode_reply(frame.command, frame.robot, Status.UNKNOWN_ROBOT))
            return
        if not self.grid.contains(frame.x, frame.y):
            reply(encode_reply(frame.command, frame.robot, Status.OUT_OF_RANGE))
            return
        x, y = self.grid.centre(frame.x, frame.y)
        robot = frame.robot

        def ended(reached: bool) -> None:
            notify(encode_notification(robot, reached))

        self._call(frame, ServiceRequest('move_to', robot, x=x, y=y), reply, ended)

    def _stop(self, frame: Frame, reply: ReplyFn, notify: ReplyFn) -> None:
        if frame.robot != 0 and frame.robot not in self.robot_ids:
            reply(encode_reply(frame.command, frame.robot, Status.UNKNOWN_ROBOT))
            return
        self._call(frame, ServiceRequest('stop', frame.robot), reply, None)

    def _free_ride(self, frame: Frame, reply: ReplyFn, notify: ReplyFn) -> None:
        if frame.robot not in self.robot_ids:
            reply(encode_reply(frame.command, frame.robot, Status.UNKNOWN_ROBOT))
            return
        if frame.x == 0:  # FreeRide takes 1-255 steps
            reply(encode_reply(frame.command, frame.robot, Status.OUT_OF_RANGE))
            return
        request = ServiceRequest('free_ride', frame.robot, primitive=PRIMITIVES[frame.command], steps=frame.x)
        self._call(frame, request, reply, None)

    def _call(
        self,
        frame: Frame,
        request: ServiceRequest,
        reply: ReplyFn,
        ended: Callable[[bool], None] | None,
    ) -> None:
        command, robot = frame.command, frame.robot

        def done(outcome: ServiceOutcome) -> None:
            reply(encode_reply(command, robot, outcome.status))

        self.backend.call(request, done, ended)
