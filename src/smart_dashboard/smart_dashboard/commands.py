"""Commands the page sends (JSON) and the answers it gets back.

The page POSTs one JSON object to ``/api/command``; :func:`parse_command`
turns it into one of the frozen command types below or raises
:class:`CommandError` naming the field and the reason. The node turns a
command into a supervisor service request; its answer comes back as a
:class:`CommandResult`.

JSON forms::

    {"command": "move_to",   "robot_id": 1, "x": 0.5, "y": 0.4}
    {"command": "stop",      "robot_id": 0}                      # 0 = all robots
    {"command": "free_ride", "robot_id": 1, "primitive": "forward", "steps": 3}
    {"command": "run_task",  "name": "clear_path", "robot_ids": [1, 2], "x": 1.5, "y": 0.7}

``primitive`` is ``forward``, ``backward``, ``left``/``turn_left``,
``right``/``turn_right``, ``stop`` or the MotionCommand number. For
``clear_path`` the robot ids are ``[blocked robot, helper robot]``
(smart_msgs/srv/RunTask); the page also accepts ``"blocked"`` and ``"helper"``
fields instead of ``robot_ids``.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
from dataclasses import dataclass
import math
import re
from typing import Any, Protocol

from smart_common import topics
from smart_common.enums import PRIMITIVE_ALIASES, Primitive
from smart_common.reasons import Reason
from smart_common.robot_config import MAX_ROBOT_ID
from smart_common.text import shown

from .exceptions import CommandError

#: Names the page may send for a primitive: smart_msgs/MotionCommand's, lower case, and 'left'/'right'.
PRIMITIVE_NAMES = {p.name.lower(): int(p) for p in Primitive} | {k: int(p) for k, p in PRIMITIVE_ALIASES.items()}
_TASK_NAME = re.compile(r'^[A-Za-z][A-Za-z0-9_\-]{0,63}$')


@dataclass(frozen=True)
class MoveTo:
    robot_id: int
    x: float
    y: float
    service = 'move_to'


@dataclass(frozen=True)
class Stop:
    robot_id: int  # 0 = every robot
    service = 'stop'


@dataclass(frozen=True)
class FreeRide:
    robot_id: int
    primitive: int
    steps: int
    service = 'free_ride'


@dataclass(frozen=True)
class RunTask:
    name: str
    robot_ids: tuple[int, ...]
    x: float
    y: float
    service = 'run_task'


Command = MoveTo | Stop | FreeRide | RunTask
#: The supervisor's service of each command (``Command.service``).
SERVICE_OF = {'move_to': topics.MOVE_TO, 'stop': topics.STOP, 'free_ride': topics.FREE_RIDE,
              'run_task': topics.RUN_TASK}


@dataclass(frozen=True)
class CommandResult:
    """A supervisor's answer (or the dashboard's own reason why there is none)."""

    accepted: bool
    message: str
    task_id: str = ''
    error: str = ''  # '' = the supervisor answered; else 'unavailable', 'timeout', 'invalid', 'failed'
    reason: int = 0  # the supervisor's smart_msgs/Reason constant (the page shows its name, never parses text)

    def to_json(self) -> dict:
        return {'accepted': self.accepted, 'message': self.message, 'task_id': self.task_id, 'error': self.error,
                'reason': self.reason, 'reason_name': reason_name(self.reason)}


def reason_name(code: int) -> str:
    """The lower-case name of a smart_msgs/Reason constant ('no_path'), or 'reason_N' for an unknown one."""
    try:
        return Reason(code).label
    except ValueError:
        return f'reason_{code}'


class CommandSink(Protocol):
    """Who carries commands out (the node): thread-safe, returns at once."""

    def submit(self, command: Command) -> Any:
        """Start the command; return a ``concurrent.futures.Future`` of a :class:`CommandResult`."""
        ...


def _is_integral(value: Any) -> bool:
    """True for an int or a float with an integer value (JSON numbers); never for bool."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return False
    return isinstance(value, int) or (math.isfinite(value) and value == int(value))


def _robot_id(obj: dict, field: str, allow_zero: bool = False) -> int:
    if field not in obj:
        raise CommandError(f'{field}: missing')
    value = obj[field]
    if not _is_integral(value):
        raise CommandError(f'{field}: must be an integer robot id, got {shown(value)}')
    number = int(value)
    low = 0 if allow_zero else 1
    if not low <= number <= MAX_ROBOT_ID:
        extra = ' (0 = all robots)' if allow_zero else ''
        raise CommandError(f'{field}: robot ids are {low}-{MAX_ROBOT_ID}{extra}, got {shown(number)}')
    return number


def _coordinate(obj: dict, field: str) -> float:
    if field not in obj:
        raise CommandError(f'{field}: missing')
    value = obj[field]
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise CommandError(f'{field}: must be a number (metres), got {shown(value)}')
    f = float(value)
    if not math.isfinite(f):
        raise CommandError(f'{field}: must be finite, got {shown(value)}')
    return f


def _steps(obj: dict) -> int:
    value = obj.get('steps', 1)
    if not _is_integral(value):
        raise CommandError(f'steps: must be an integer, got {shown(value)}')
    if not 1 <= int(value) <= 255:
        raise CommandError(f'steps: must be 1-255, got {shown(int(value))}')
    return int(value)


def _primitive(obj: dict) -> int:
    if 'primitive' not in obj:
        raise CommandError('primitive: missing')
    value = obj['primitive']
    if isinstance(value, str):
        key = value.strip().lower()
        if key not in PRIMITIVE_NAMES:
            raise CommandError(f'primitive: unknown {value!r}; one of {", ".join(sorted(PRIMITIVE_NAMES))}')
        return PRIMITIVE_NAMES[key]
    if isinstance(value, int) and not isinstance(value, bool) and value in Primitive.__members__.values():
        return value
    raise CommandError(f'primitive: must be a name or 0-4, got {shown(value)}')


def parse_command(obj: Any) -> Command:
    """The command of one JSON object from the page; raises :class:`CommandError`."""
    if not isinstance(obj, dict):
        raise CommandError(f'a command must be a JSON object, got {type(obj).__name__}')
    kind = obj.get('command')
    if kind == 'move_to':
        return MoveTo(_robot_id(obj, 'robot_id'), _coordinate(obj, 'x'), _coordinate(obj, 'y'))
    if kind == 'stop':
        return Stop(_robot_id(obj, 'robot_id', allow_zero=True))
    if kind == 'free_ride':
        return FreeRide(_robot_id(obj, 'robot_id'), _primitive(obj), _steps(obj))
    if kind == 'run_task':
        name = obj.get('name')
        if not isinstance(name, str) or not _TASK_NAME.match(name):
            raise CommandError(f'name: must be a task net name like "clear_path", got {shown(name)}')
        if 'robot_ids' in obj:
            ids = obj['robot_ids']
            if not isinstance(ids, list) or not ids:
                raise CommandError(f'robot_ids: must be a non-empty list of robot ids, got {shown(ids)}')
            robot_ids = tuple(_robot_id({'robot_ids': v}, 'robot_ids') for v in ids)
        elif 'blocked' in obj or 'helper' in obj:
            robot_ids = (_robot_id(obj, 'blocked'), _robot_id(obj, 'helper'))
        else:
            raise CommandError('robot_ids: missing (or give "blocked" and "helper")')
        if len(set(robot_ids)) != len(robot_ids):
            raise CommandError(f'robot_ids: a robot cannot take part twice, got {list(robot_ids)}')
        x = _coordinate(obj, 'x') if 'x' in obj else 0.0
        y = _coordinate(obj, 'y') if 'y' in obj else 0.0
        return RunTask(name, robot_ids, x, y)
    if kind is None:
        raise CommandError('command: missing (move_to, stop, free_ride or run_task)')
    raise CommandError(f'command: unknown {kind!r} (move_to, stop, free_ride or run_task)')


def describe(command: Command) -> str:
    """A short human text of a command, for logs and the page's result list."""
    if isinstance(command, MoveTo):
        return f'move robot {command.robot_id} to ({command.x:.2f}, {command.y:.2f})'
    if isinstance(command, Stop):
        return 'stop all robots' if command.robot_id == 0 else f'stop robot {command.robot_id}'
    if isinstance(command, FreeRide):
        name = Primitive(command.primitive).move_name.replace('_', ' ')
        return f'robot {command.robot_id} {name} x{command.steps}'
    ids = ', '.join(str(i) for i in command.robot_ids)
    return f'{command.name} with robots {ids} to ({command.x:.2f}, {command.y:.2f})'


def http_status(result: CommandResult) -> int:
    """The HTTP status of an answer: 200 when the supervisor answered (accepted or refused)."""
    return {'': 200, 'invalid': 400, 'unavailable': 503, 'timeout': 504}.get(result.error, 500)


async def relay(sink: CommandSink | None, command: Command, timeout: float) -> CommandResult:
    """Hand ``command`` to ``sink`` and await its answer (in an asyncio loop) for at most ``timeout`` s."""
    if sink is None:
        return CommandResult(False, 'no supervisor connection in this dashboard', error='unavailable')
    future: concurrent.futures.Future = sink.submit(command)
    try:
        return await asyncio.wait_for(asyncio.wrap_future(future), timeout)
    except TimeoutError:
        future.cancel()
        return CommandResult(False, f'no answer from {SERVICE_OF[command.service]} within {timeout:g} s',
                             error='timeout')
    except Exception as err:
        return CommandResult(False, f'{SERVICE_OF[command.service]} failed: {err}', error='failed')
