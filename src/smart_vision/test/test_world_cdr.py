"""The WorldState bytes written by smart_vision.world_cdr are rclpy's own serialization.

Same length and the same message when read back (the padding bytes rclpy leaves are not
zeroed, so the bytes themselves are not compared).
"""

from __future__ import annotations

import random

from geometry_msgs.msg import Point32
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from smart_common.records import Obstacle as ObstacleRecord
from smart_msgs.msg import Obstacle, RobotState, WorldState
from smart_vision.world_cdr import RobotFields, WorldEncoder


def reference(robots, kinds, obstacles, stamp, frame_number, processing_time, stale, reason, size) -> bytes:
    w = WorldState()
    w.header.stamp.sec, w.header.stamp.nanosec = stamp
    w.header.frame_id = 'arena'
    w.arena_length, w.arena_width = size
    w.frame_number = frame_number
    w.processing_time = processing_time
    w.stale = stale
    w.reason = reason
    for (rid, kind, marker), r in zip(kinds, robots, strict=True):
        m = RobotState(id=rid, kind=kind, marker_id=marker, visible=r.visible)
        m.pose.x, m.pose.y, m.pose.theta = r.x, r.y, r.theta
        m.last_seen.sec, m.last_seen.nanosec = r.last_seen_sec, r.last_seen_nanosec
        w.robots.append(m)
    for o in obstacles:
        m = Obstacle(id=o.id, size_x=o.size_x, size_y=o.size_y, area=o.area)
        m.pose.x, m.pose.y, m.pose.theta = o.x, o.y, o.theta
        m.outline.points = [Point32(x=px, y=py, z=0.0) for px, py in o.outline]
        w.obstacles.append(m)
    return serialize_message(w)


@pytest.mark.parametrize('seed', range(12))
def test_same_bytes_as_rclpy(seed):
    rng = random.Random(seed)
    names = ['robot4l', 'robot3l', 'r', 'long_kind_name_x', '']
    kinds = [(i + 1, rng.choice(names), rng.randrange(0, 46)) for i in range(rng.randrange(0, 12))]
    size = (rng.uniform(1, 5), rng.uniform(1, 3))
    enc = WorldEncoder(kinds, *size)
    obstacles: list[ObstacleRecord] = []
    for _ in range(3):  # the same encoder over several frames, the obstacles changing now and then
        if rng.random() < 0.7:
            obstacles = [ObstacleRecord(rng.randrange(1, 99), rng.uniform(0, 2), rng.uniform(0, 2),
                                        rng.uniform(-1.5, 1.5), rng.uniform(0, 0.3), rng.uniform(0, 0.3),
                                        rng.uniform(0, 0.1),
                                        tuple((rng.uniform(0, 2), rng.uniform(0, 2))
                                              for _ in range(rng.randrange(0, 9))))
                         for _ in range(rng.randrange(0, 7))]
            enc.set_obstacles(obstacles)
        robots = [RobotFields(rng.uniform(0, 2), rng.uniform(0, 2), rng.uniform(-3, 3), rng.random() < 0.5,
                              rng.randrange(0, 2**31), rng.randrange(0, 10**9)) for _ in kinds]
        stamp = (rng.randrange(0, 2**31), rng.randrange(0, 10**9))
        args = (stamp, rng.randrange(0, 2**32), rng.uniform(0, 0.05), rng.random() < 0.3, rng.choice([0, 16]))
        data = enc.encode(args[0], robots, *args[1:])
        ref = reference(robots, kinds, obstacles, *args, size)
        assert len(data) == len(ref)
        got, want = deserialize_message(data, WorldState), deserialize_message(ref, WorldState)
        assert got == want
        assert got.reason == args[4]
        assert got.frame_number == args[1] and len(got.robots) == len(kinds) and len(got.obstacles) == len(obstacles)


def test_robot_count_must_match():
    enc = WorldEncoder([(1, 'robot4l', 1)], 2.0, 1.5)
    with pytest.raises(ValueError):
        enc.encode((0, 0), [], 1, 0.0)
