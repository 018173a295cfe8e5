"""The supervisor's WorldState reader gives exactly what the full deserialisation gives, and refuses what it cannot."""

from __future__ import annotations

import random

from geometry_msgs.msg import Point32
import pytest
from rclpy.serialization import serialize_message

from smart_control.supervisor.exceptions import WorldDecodeError
from smart_control.supervisor.world_cdr import world_from_cdr
from smart_control.world_intake import world_from_msg
from smart_msgs.msg import Obstacle, RobotState, WorldState


def random_world(rng: random.Random) -> WorldState:
    m = WorldState()
    m.header.stamp.sec, m.header.stamp.nanosec = rng.randrange(0, 2**31), rng.randrange(0, 10**9)
    m.header.frame_id = rng.choice(['', 'arena', 'a' * rng.randrange(1, 9)])
    for rid in rng.sample(range(1, 46), rng.randrange(0, 10)):
        r = RobotState()
        r.id, r.kind, r.marker_id = rid, rng.choice(['', 'robot4l', 'robot3l', 'k' * rng.randrange(1, 7)]), rid
        r.pose.x, r.pose.y, r.pose.theta = rng.uniform(0, 2), rng.uniform(0, 1.5), rng.uniform(-3.14, 3.14)
        r.visible = rng.random() < 0.7
        r.last_seen.sec, r.last_seen.nanosec = rng.randrange(0, 2**31), rng.randrange(0, 10**9)
        m.robots.append(r)
    for oid in range(rng.randrange(0, 5)):
        o = Obstacle()
        o.id = oid + rng.randrange(0, 1000)
        o.pose.x, o.pose.y, o.pose.theta = rng.uniform(0, 2), rng.uniform(0, 1.5), rng.uniform(-1, 1)
        o.size_x, o.size_y, o.area = rng.uniform(0.01, 0.5), rng.uniform(0.01, 0.5), rng.uniform(0, 0.2)
        o.outline.points = [Point32(x=rng.uniform(0, 2), y=rng.uniform(0, 1.5), z=0.0)
                            for _ in range(rng.randrange(0, 30))]
        m.obstacles.append(o)
    m.stale = rng.random() < 0.3
    m.arena_length, m.arena_width = rng.choice([(0.0, 0.0), (2.0, 1.5), (rng.uniform(1, 4), rng.uniform(1, 3))])
    m.frame_number = rng.randrange(0, 2**32)
    m.processing_time = rng.uniform(0, 0.05)
    m.reason = rng.choice([0, 0, 16])
    return m


@pytest.mark.parametrize('seed', range(60))
def test_the_reader_gives_what_the_full_deserialisation_gives(seed):
    msg = random_world(random.Random(seed))
    data = serialize_message(msg)
    assert world_from_cdr(data, 12.5) == world_from_msg(msg, 12.5)


def test_an_empty_world():
    msg = WorldState()
    assert world_from_cdr(serialize_message(msg), 1.0) == world_from_msg(msg, 1.0)


def test_a_buffer_cut_short_is_refused_at_every_length():
    data = serialize_message(random_world(random.Random(7)))
    for n in range(len(data) - 1):  # the last field's final byte missing, and every shorter cut
        with pytest.raises(WorldDecodeError):
            world_from_cdr(data[:n], 0.0)


def test_another_encapsulation_is_refused():
    data = bytearray(serialize_message(random_world(random.Random(3))))
    data[0:2] = b'\x00\x00'  # CDR big endian
    with pytest.raises(WorldDecodeError, match='not CDR little endian'):
        world_from_cdr(bytes(data), 0.0)
