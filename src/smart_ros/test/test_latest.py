from rclpy.serialization import serialize_message

from smart_msgs.msg import RobotState, WorldState
from smart_ros.latest import LatestMessage


def world(frame: int, *ids: int) -> bytes:
    msg = WorldState(frame_number=frame, robots=[RobotState(id=i, visible=True) for i in ids])
    return serialize_message(msg)


def test_nothing_before_the_first_message():
    latest = LatestMessage(WorldState, lambda m: m.frame_number)
    assert latest.get() is None
    assert not latest.received


def test_decodes_the_newest_once_per_message():
    calls = []

    def convert(msg):
        calls.append(msg.frame_number)
        return sorted(r.id for r in msg.robots)

    latest = LatestMessage(WorldState, convert)
    latest.callback(world(1, 1, 2))
    latest.callback(world(2, 3))  # replaces the first one unread: it is never decoded
    assert latest.get() == [3]
    assert latest.get() == [3]
    assert calls == [2]
    latest.callback(world(3, 4, 5))
    assert latest.get() == [4, 5]
    assert calls == [2, 3]


def test_age_and_clear():
    latest = LatestMessage(WorldState, lambda m: m.frame_number)
    assert latest.age() is None
    latest.callback(world(1, 1))
    assert 0.0 <= latest.age() < 5.0
    assert latest.get() == 1
    latest.clear()
    assert latest.get() is None and not latest.received and latest.age() is None
    latest.callback(world(2, 1))
    assert latest.get() == 2
