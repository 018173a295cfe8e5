"""``smart_msgs/WorldState`` written straight to its serialized (CDR) bytes, for ``publish(bytes)``.

rclpy's ``publish(msg)`` converts the Python message field by field into its C struct
(every robot, every obstacle's outline point), and building the Python message costs as
much again: together 0.3-0.4 ms of CPU per world in the vision node, more than half a
tracking frame's step. The world's layout is the same on every frame (the robots of the
robots file in the same order; only the obstacles vary, and they change only when
segmented), so the bytes are written here from plain values, with the obstacles' part
kept between segmentations: ~0.02 ms. The output reads back as what
``rclpy.serialization.serialize_message`` gives, at the same length (plain CDR, little
endian, as Fast DDS and Cyclone DDS send for ROS 2; padding zeroed; ``test_world_cdr.py``
checks it), so subscribers see the same message.

Layout (CDR aligns each primitive to its size, counted from the byte after the 4-byte
encapsulation header): ``std_msgs/Header`` (int32 sec, uint32 nanosec, string frame_id),
``RobotState[]`` (uint32 count; per robot uint8 id, string kind, uint16 marker_id, Pose2D
(3 float64), bool visible, Time last_seen), ``Obstacle[]`` (uint32 count; per obstacle
uint32 id, Pose2D, float64 size_x, size_y, area, Polygon (uint32 count, float32 x, y, z per
point)), bool stale, float64 arena_length, float64 arena_width, uint32 frame_number,
float64 processing_time, uint8 reason. A string is a uint32 length (NUL included), its UTF-8 bytes and NUL.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import struct

from smart_common.records import Obstacle

ENCAPSULATION = b'\x00\x01\x00\x00'  # plain CDR, little endian


@dataclass(frozen=True)
class RobotFields:
    """One robot's fields of a world."""

    x: float
    y: float
    theta: float
    visible: bool
    last_seen_sec: int
    last_seen_nanosec: int


class _Writer:
    """CDR bytes with alignment counted from the end of the encapsulation header."""

    def __init__(self, start: int = 0) -> None:
        self.buf = bytearray()
        self.start = start  # payload offset the buffer begins at (alignment of a part written apart)

    def align(self, n: int) -> None:
        pad = -(self.start + len(self.buf)) % n
        if pad:
            self.buf += b'\x00' * pad

    def put(self, fmt: str, size: int, *values) -> None:
        self.align(size)
        self.buf += struct.pack('<' + fmt, *values)

    def string(self, text: str) -> None:
        data = text.encode()
        self.put('I', 4, len(data) + 1)
        self.buf += data + b'\x00'


class WorldEncoder:
    """Serialized WorldStates for one robots list and arena size.

    The part before the robots depends only on the frame id, the robots' part has a fixed
    layout (its pose, visibility and last-seen fields are written in place each frame), and
    the obstacles' part is kept until :meth:`set_obstacles` is given others.
    """

    def __init__(self, robots: Sequence[tuple[int, str, int]], arena_length: float, arena_width: float,
                 frame_id: str = 'arena') -> None:
        head = _Writer()
        head.put('iI', 4, 0, 0)  # stamp, written per frame
        head.string(frame_id)
        head.put('I', 4, len(robots))
        self._head = head.buf
        w = _Writer(len(self._head))
        self._slots: list[tuple[int, int, int]] = []  # per robot: offsets of its pose (3 d), visible, last_seen
        for rid, kind, marker_id in robots:
            w.put('B', 1, rid)
            w.string(kind)
            w.put('H', 2, marker_id)
            w.align(8)
            pose = len(w.buf)
            w.put('ddd', 8, 0.0, 0.0, 0.0)
            visible = len(w.buf)
            w.put('B', 1, 0)
            w.align(4)
            seen = len(w.buf)
            w.put('iI', 4, 0, 0)
            self._slots.append((pose, visible, seen))
        self._robots = w.buf
        self._obstacles_at = len(self._head) + len(self._robots)
        self._obstacles = b''
        self.set_obstacles([])
        self._arena = (arena_length, arena_width)
        self._count = len(robots)

    def set_obstacles(self, obstacles: Sequence[Obstacle]) -> None:
        """The obstacles of the following worlds (``smart_common.records.Obstacle``: outline in metres)."""
        w = _Writer(self._obstacles_at)
        w.put('I', 4, len(obstacles))
        for o in obstacles:
            w.put('I', 4, o.id)
            w.put('dddddd', 8, o.x, o.y, o.theta, o.size_x, o.size_y, o.area)
            w.put('I', 4, len(o.outline))
            for px, py in o.outline:
                w.buf += struct.pack('<fff', px, py, 0.0)  # float32s stay 4-aligned
        self._obstacles = bytes(w.buf)

    def encode(self, stamp: tuple[int, int], robots: Sequence[RobotFields], frame_number: int,
               processing_time: float, stale: bool = False, reason: int = 0) -> bytes:
        """The serialized world (encapsulation header included), robots in the constructor's order."""
        if len(robots) != self._count:
            raise ValueError(f'{len(robots)} robots given, the encoder was made for {self._count}')
        head = bytearray(self._head)
        struct.pack_into('<iI', head, 0, *stamp)
        body = self._robots
        for (pose, visible, seen), r in zip(self._slots, robots, strict=True):
            struct.pack_into('<ddd', body, pose, r.x, r.y, r.theta)
            body[visible] = 1 if r.visible else 0
            struct.pack_into('<iI', body, seen, r.last_seen_sec, r.last_seen_nanosec)
        tail = _Writer(self._obstacles_at + len(self._obstacles))
        tail.put('B', 1, 1 if stale else 0)
        tail.put('dd', 8, *self._arena)
        tail.put('I', 4, frame_number)
        tail.put('d', 8, processing_time)
        tail.put('B', 1, reason)
        return b''.join((ENCAPSULATION, head, body, self._obstacles, tail.buf))

