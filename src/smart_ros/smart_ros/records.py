"""Messages ↔ the plain records of ``smart_common.records``, and seconds ↔ ``builtin_interfaces/Time``.

One conversion each, for every node that reads or writes these messages.
"""

from __future__ import annotations

import math
from typing import Any

from builtin_interfaces.msg import Time

from smart_common.records import LinkState, NetListing, Obstacle


def seconds(stamp: Any) -> float:
    """A ``builtin_interfaces/Time`` (or anything with ``sec`` and ``nanosec``) in seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def sec_nanosec(t: float) -> tuple[int, int]:
    """Seconds as a Time's (sec, nanosec), nanoseconds rounded and kept below one second."""
    sec = math.floor(t)
    return sec, min(999_999_999, round((t - sec) * 1e9))


def time_msg(t: float) -> Time:
    """Seconds as a ``builtin_interfaces/Time``."""
    sec, nanosec = sec_nanosec(t)
    return Time(sec=sec, nanosec=nanosec)


def obstacle_from_msg(msg: Any, *, outline: bool = True) -> Obstacle:
    """``smart_msgs/Obstacle`` → :class:`Obstacle` (``outline=False`` skips the polygon: cheaper)."""
    points = tuple((p.x, p.y) for p in msg.outline.points) if outline else ()
    return Obstacle(int(msg.id), msg.pose.x, msg.pose.y, msg.pose.theta, msg.size_x, msg.size_y,
                    float(msg.area), points)


def link_from_msg(msg: Any) -> LinkState:
    """``smart_msgs/RobotLink`` → :class:`LinkState` (the bridge-only counters stay 0)."""
    return LinkState(
        robot_id=int(msg.robot_id), connected=bool(msg.connected), sequence=int(msg.sequence),
        primitive=int(msg.primitive), steps_done=int(msg.steps_done), steps_total=int(msg.steps_total),
        busy=bool(msg.busy), queue_depth=int(msg.queue_depth), bytes_sent=int(msg.bytes_sent),
        reconnects=int(msg.reconnects), refused=int(msg.refused), last_error=str(msg.last_error),
        stamp=seconds(msg.header.stamp))


def fill_link_msg(msg: Any, state: LinkState) -> Any:
    """Write ``state`` into a ``smart_msgs/RobotLink`` (counters clamped to the fields' widths); returns it."""
    msg.robot_id = state.robot_id
    msg.connected = state.connected
    msg.sequence = state.sequence & 0xFFFFFFFF
    msg.primitive = state.primitive
    msg.steps_done = min(state.steps_done, 0xFFFF)
    msg.steps_total = min(state.steps_total, 0xFFFF)
    msg.busy = state.busy
    msg.queue_depth = min(state.queue_depth, 0xFFFFFFFF)
    msg.bytes_sent = state.bytes_sent
    msg.reconnects = min(state.reconnects, 0xFFFFFFFF)
    msg.refused = min(state.refused, 0xFFFFFFFF)
    msg.last_error = state.last_error
    return msg


def nets_from_msg(msg: Any) -> list[NetListing]:
    """``smart_msgs/TaskNets`` (parallel arrays) → one :class:`NetListing` per net."""
    return [NetListing(*fields) for fields in zip(msg.names, msg.origins, msg.summaries, msg.pnml, strict=False)]


def fill_nets_msg(msg: Any, nets: list[NetListing]) -> Any:
    """Write the listings into a ``smart_msgs/TaskNets``; returns it."""
    msg.names = [n.name for n in nets]
    msg.origins = [n.origin for n in nets]
    msg.summaries = [n.summary for n in nets]
    msg.pnml = [n.pnml for n in nets]
    return msg
