"""Ctrl-C of the supervisor process: it stops every robot and exits without a traceback."""

from __future__ import annotations

import signal
import time

import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from smart_harness import write_robots

from smart_msgs.msg import MotionCommand
from smart_msgs.srv import Stop

pytestmark = pytest.mark.graph


def test_ctrl_c_stops_every_robot_and_leaves_no_traceback(graph, ros, tmp_path):
    # rclpy's own SIGINT handler shut the context down from its thread while the node's shutdown
    # published the STOPs: "RCLError: Failed to publish: publisher's context is invalid" in the log
    # and no STOP sent (found by bench/soak.py).
    from smart_graph import node_part

    robots = write_robots(tmp_path / 'robots.yaml')
    stops = set()
    for rid in (1, 2):
        ros.node.create_subscription(MotionCommand, f'/smart/robot_{rid}/motion',
                                     lambda m: stops.add(m.robot_id) if m.primitive == MotionCommand.STOP else None,
                                     QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    proc = graph.start_part(node_part('supervisor', {'robots_file': str(robots)}), timeout=60)
    ros.spin_until(lambda: all(ros.node.count_publishers(f'/smart/robot_{r}/motion') for r in (1, 2))
                   and all(ros.node.count_subscribers(f'/smart/robot_{r}/motion') for r in (1, 2)), 30,
                   'the motion topics matched')
    # A /smart/stop first: its STOPs arriving prove the supervisor's writers have matched our readers
    # (discovery is not symmetric: our side may see the match before the supervisor's side does).
    client = ros.node.create_client(Stop, '/smart/stop')
    ros.spin_until(client.service_is_ready, 30, 'the stop service')
    deadline = time.monotonic() + 30
    while stops != {1, 2}:
        assert time.monotonic() < deadline, 'no STOP from /smart/stop within 30 s'
        req = Stop.Request()
        req.robot_id = 0
        fut = client.call_async(req)
        ros.spin_until(fut.done, 10, 'the stop reply')
        until = time.monotonic() + 1.0
        ros.spin_until(lambda until=until: stops == {1, 2} or time.monotonic() > until, 5, 'STOPs of /smart/stop')
    stops.clear()
    proc.popen.send_signal(signal.SIGINT)
    ros.spin_until(lambda: stops == {1, 2}, 20, 'a STOP for both robots on Ctrl-C')
    assert proc.popen.wait(20) == 0
    proc.finish_log()
    assert 'Traceback' not in proc.output(), proc.output()
