"""The answer to a request: accepted, or refused with a ``smart_msgs/Reason`` constant and a message saying why."""

from __future__ import annotations

from dataclasses import dataclass

from smart_common.reasons import Reason


@dataclass(frozen=True)
class Reply:
    """The answer to a request: accepted or why not (``reason``, a smart_msgs/Reason constant, and a message)."""

    accepted: bool
    message: str
    task_id: str = ''
    reason: Reason = Reason.OK
    name: str = ''  # load_task: the name the net runs under


def refuse(reason: Reason, message: str) -> Reply:
    """A refusal: clients act on ``reason``, people read ``message``."""
    return Reply(False, message, reason=reason)
