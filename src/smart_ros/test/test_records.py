"""Message ↔ record conversions of smart_ros.records."""

from geometry_msgs.msg import Point32
import pytest

from smart_common.records import LinkState, NetListing
from smart_msgs.msg import Obstacle as ObstacleMsg
from smart_msgs.msg import RobotLink, TaskNets
from smart_ros.records import (
    fill_link_msg,
    fill_nets_msg,
    link_from_msg,
    nets_from_msg,
    obstacle_from_msg,
    sec_nanosec,
    seconds,
    time_msg,
)


@pytest.mark.parametrize('t', [0.0, 1.5, 1234567.000000001, 2.9999999999])
def test_time_round_trip(t):
    _sec, nsec = sec_nanosec(t)
    assert 0 <= nsec <= 999_999_999
    assert seconds(time_msg(t)) == pytest.approx(t, abs=1e-9)


def test_obstacle_from_msg():
    m = ObstacleMsg(id=5, size_x=0.2, size_y=0.1, area=0.018)
    m.pose.x, m.pose.y, m.pose.theta = 1.0, 0.5, 0.25
    m.outline.points = [Point32(x=0.9, y=0.45), Point32(x=1.1, y=0.45), Point32(x=1.1, y=0.55)]
    ob = obstacle_from_msg(m)
    assert (ob.id, ob.x, ob.y, ob.theta, ob.size_x, ob.size_y) == (5, 1.0, 0.5, 0.25, 0.2, 0.1)
    assert ob.area == pytest.approx(0.018)
    assert ob.outline[0] == pytest.approx((0.9, 0.45))
    assert obstacle_from_msg(m, outline=False).outline == ()


def test_link_round_trip_and_clamping():
    s = LinkState(7, connected=True, sequence=(1 << 32) + 3, primitive=2, steps_done=70000, steps_total=4,
                  busy=True, queue_depth=2, bytes_sent=99, reconnects=1, refused=2, last_error='gone',
                  keepalives=5)
    msg = fill_link_msg(RobotLink(), s)
    back = link_from_msg(msg)
    assert (back.sequence, back.steps_done) == (3, 0xFFFF)
    assert (back.robot_id, back.connected, back.primitive, back.busy, back.last_error) == (7, True, 2, True, 'gone')
    assert back.keepalives == 0  # bridge-only counter, not in the message


def test_nets_round_trip():
    nets = [NetListing('goto', 'built-in', '3 places', '<pnml/>'), NetListing('mine', 'loaded', 's', '<x/>')]
    assert nets_from_msg(fill_nets_msg(TaskNets(), nets)) == nets
