"""smart_ros.demand: a subscription that exists only while wanted (in-process rclpy)."""

from __future__ import annotations

import threading
import time

import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from smart_ros.demand import DemandSubscription

TOPIC = '/smart_test/demand'
QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)


def subscribed(ros) -> int:
    return ros.node.count_subscribers(TOPIC)


def test_subscribed_only_while_some_reason_wants_it(ros):
    got: list[str] = []
    events: list[str] = []
    demand = DemandSubscription(ros.node, String, TOPIC, lambda m: got.append(m.data), QOS,
                                on_subscribe=lambda: events.append('subscribe'), on_drop=lambda: events.append('drop'))
    pub = ros.node.create_publisher(String, TOPIC, QOS)
    ros.spin_until(lambda: True)
    assert not demand.active and subscribed(ros) == 0 and not demand.wanted

    demand.want('pages')
    demand.want('api')  # a second reason: no second subscription
    ros.spin_until(lambda: demand.active, what='the subscription')
    assert subscribed(ros) == 1 and events == ['subscribe']

    def delivered():
        pub.publish(String(data='x'))
        return got

    ros.spin_until(delivered, what='a message through the demanded subscription')
    demand.want('pages', False)
    ros.spin_until(lambda: True)
    assert demand.active, 'another reason still wants it'
    demand.want('api', False)
    ros.spin_until(lambda: not demand.active, what='the subscription to go')
    assert subscribed(ros) == 0 and events == ['subscribe', 'drop']
    demand.want('api', False)  # letting go twice changes nothing
    ros.spin_until(lambda: True)
    assert events == ['subscribe', 'drop']


def test_it_lingers_after_the_last_reason_and_a_new_want_keeps_it(ros):
    drops: list[float] = []
    demand = DemandSubscription(ros.node, String, TOPIC, lambda m: None, QOS, linger=0.3,
                                on_drop=lambda: drops.append(time.monotonic()))
    demand.want('client')
    ros.spin_until(lambda: demand.active, what='the subscription')
    demand.want('client', False)
    t0 = time.monotonic()
    ros.spin_until(lambda: time.monotonic() - t0 > 0.15)
    assert demand.active and not drops  # still lingering
    demand.want('client')  # back within the linger: kept, no drop
    ros.spin_until(lambda: time.monotonic() - t0 > 0.6)
    assert demand.active and not drops
    demand.want('client', False)
    t1 = time.monotonic()
    ros.spin_until(lambda: drops, what='the lingering subscription to go')
    assert drops[0] - t1 >= 0.25 and not demand.active


def test_want_from_another_thread_reaches_the_executor(ros):
    demand = DemandSubscription(ros.node, String, TOPIC, lambda m: None, QOS)
    t = threading.Thread(target=demand.want, args=('io',))
    t.start()
    t.join()
    ros.spin_until(lambda: demand.active, what='the subscription asked for from another thread')
    demand.destroy()
    assert not demand.active and subscribed(ros) == 0


def test_a_negative_linger_is_refused(ros):
    with pytest.raises(ValueError, match='linger'):
        DemandSubscription(ros.node, String, TOPIC, lambda m: None, QOS, linger=-1.0)
