"""Why a request was refused or a goal ended: the ``reason`` constants of smart_msgs/msg/Reason.msg.

Every service response and action result of SMART carries one of these; clients
(gateway, dashboard, CLI) act on the constant, never on the message text. The
values must equal the message's constants (a test checks them).
"""

from __future__ import annotations

from enum import IntEnum


class Reason(IntEnum):
    """smart_msgs/Reason constants."""

    OK = 0
    UNKNOWN_ROBOT = 1
    OUT_OF_ARENA = 2
    GOAL_IN_OBSTACLE = 3
    NO_PATH = 4
    NOT_VISIBLE = 5
    LINK_DOWN = 6
    WORLD_STALE = 7
    BUSY = 8
    BAD_ARGUMENT = 9
    UNKNOWN_TASK = 10
    PREEMPTED = 11
    CANCELLED = 12
    TASK_FAILED = 13
    INVALID_NET = 14
    NOT_READY = 15
    CAMERA_NOT_CALIBRATED = 16

    @property
    def label(self) -> str:
        """Lower-case name for logs and JSON, e.g. ``'no_path'``."""
        return self.name.lower()
