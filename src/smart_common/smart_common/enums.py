"""The enumerations of smart_msgs as Python IntEnums (no ROS).

``TaskStateCode`` has the values of ``smart_msgs/TaskState`` (RUNNING ..
CANCELLED), ``Primitive`` those of ``smart_msgs/MotionCommand`` (STOP ..
TURN_RIGHT); test_enums.py checks them against the .msg files. Helpers turn
values into names; ``PRIMITIVE_ALIASES`` are the short names clients accept.
"""

from __future__ import annotations

import enum


class TaskStateCode(enum.IntEnum):
    """Task case states, equal to smart_msgs/TaskState's constants."""

    RUNNING = 0
    PAUSED = 1
    DONE = 2
    FAILED = 3
    CANCELLED = 4

    @property
    def final(self) -> bool:
        """True for DONE, FAILED and CANCELLED (the case has ended)."""
        return self in FINAL_STATES


FINAL_STATES = frozenset({TaskStateCode.DONE, TaskStateCode.FAILED, TaskStateCode.CANCELLED})


class Primitive(enum.IntEnum):
    """Walking primitives, equal to smart_msgs/MotionCommand's constants."""

    STOP = 0
    FORWARD = 1
    BACKWARD = 2
    TURN_LEFT = 3
    TURN_RIGHT = 4

    @property
    def move_name(self) -> str:
        """The primitive's name in basic-move files and the gait model ('forward', ..., 'turn_right')."""
        return self.name.lower()


#: Short names clients accept besides the full ones ('left' = TURN_LEFT, 'right' = TURN_RIGHT).
PRIMITIVE_ALIASES = {'left': Primitive.TURN_LEFT, 'right': Primitive.TURN_RIGHT}
#: The walking primitives (all but STOP).
WALKING = (Primitive.FORWARD, Primitive.BACKWARD, Primitive.TURN_LEFT, Primitive.TURN_RIGHT)


def state_name(value: int) -> str:
    """'RUNNING' .. 'CANCELLED' for a TaskState value; the number as text for an unknown one."""
    try:
        return TaskStateCode(value).name
    except ValueError:
        return str(value)


def primitive_name(value: int) -> str:
    """'STOP' .. 'TURN_RIGHT' for a MotionCommand value; the number as text for an unknown one."""
    try:
        return Primitive(value).name
    except ValueError:
        return str(value)

