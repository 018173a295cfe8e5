"""A serialised ``smart_msgs/WorldState`` straight to the supervisor's :class:`.model.World`, reading only what it uses.

The supervisor takes ``/smart/world`` raw (30 worlds a second, most of them
with nothing new for it): building the message's Python objects, every
outline point of every obstacle included, was a third of its CPU per world.
This reader walks the CDR bytes (XCDR1, little endian: what ROS 2's
middlewares send for ROS messages) and builds the World directly: robots
(id, pose, visible), obstacles (the rectangle and area; outlines skipped), stale,
arena size, frame number, stamp, reason. Anything else (a big-endian or XCDR2
encapsulation, a buffer cut short) raises :class:`WorldDecodeError`, and
the node falls back to the full deserialisation; the unit test checks it
against rclpy's own serialisation on random worlds.

The field order is WorldState.msg's (and RobotState.msg's, Obstacle.msg's):
a change there must change this reader (the test fails until it does).
"""

from __future__ import annotations

import struct

from smart_common.arena import DEFAULT_LENGTH, DEFAULT_WIDTH
from smart_common.records import Obstacle

from .exceptions import WorldDecodeError
from .model import Pose, RobotView, World

#: Encapsulation kinds read here: CDR little endian (XCDR1), plain or parameter-list (a final type is plain).
_CDR_LE = (b'\x00\x01', b'\x00\x03')
_U32 = struct.Struct('<I')
_TIME = struct.Struct('<iI')
_POSE = struct.Struct('<3d')
_RECT = struct.Struct('<6d')  # pose (x, y, theta), size_x, size_y, area
_TAIL = struct.Struct('<2d')
_F64 = struct.Struct('<d')


class _Reader:
    """A cursor over the CDR payload (alignment counts from the end of the 4-byte encapsulation header)."""

    __slots__ = ('data', 'pos')

    def __init__(self, data: bytes) -> None:
        self.data = data
        self.pos = 4

    def align(self, n: int) -> None:
        self.pos += -(self.pos - 4) % n

    def take(self, s: struct.Struct, align: int) -> tuple:
        self.align(align)
        out = s.unpack_from(self.data, self.pos)
        self.pos += s.size
        return out

    def u32(self) -> int:
        return self.take(_U32, 4)[0]

    def skip_string(self) -> None:
        n = self.u32()  # the length counts the terminating NUL
        self.pos += n

    def byte(self) -> int:
        b = self.data[self.pos]
        self.pos += 1
        return b

    def u16(self) -> int:
        self.align(2)
        v = self.data[self.pos] | self.data[self.pos + 1] << 8
        self.pos += 2
        return v


def world_from_cdr(data: bytes, received: float) -> World:
    """The World of a serialised WorldState (``received``: monotonic receive time); WorldDecodeError if the
    bytes are not a WorldState this reader takes."""
    if bytes(data[:2]) not in _CDR_LE:
        raise WorldDecodeError(f'encapsulation {bytes(data[:2]).hex()} is not CDR little endian')
    r = _Reader(data)
    try:
        sec, nanosec = r.take(_TIME, 4)
        r.skip_string()  # frame_id
        robots = {}
        for _ in range(r.u32()):
            rid = r.byte()
            r.skip_string()  # kind
            r.u16()  # marker_id
            x, y, theta = r.take(_POSE, 8)
            visible = r.byte() != 0
            r.take(_TIME, 4)  # last_seen
            robots[rid] = RobotView(rid, Pose(x, y, theta), visible)
        obstacles = []
        for _ in range(r.u32()):
            oid = r.u32()
            x, y, theta, size_x, size_y, area = r.take(_RECT, 8)
            points = r.u32()  # outline: Point32 (3 float32) each, skipped
            r.pos += 12 * points
            obstacles.append(Obstacle(oid, x, y, theta, size_x, size_y, area))
        stale = r.byte() != 0
        length, width = r.take(_TAIL, 8)
        frame_number = r.u32()
        r.take(_F64, 8)  # processing_time
        reason = r.byte()  # the last field, read to check the length
    except (struct.error, IndexError) as err:
        raise WorldDecodeError(f'WorldState cut short at byte {r.pos} of {len(data)}') from err
    if r.pos > len(data):
        raise WorldDecodeError(f'WorldState cut short: {r.pos} bytes needed, {len(data)} given')
    return World(sec + nanosec * 1e-9, robots, tuple(obstacles), stale, length or DEFAULT_LENGTH,
                 width or DEFAULT_WIDTH, frame_number, received, reason)
