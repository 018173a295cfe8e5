"""Whole-process tests of the bt_bridge executable against fake serial endpoints."""

from __future__ import annotations

from pathlib import Path
import subprocess
import sys

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'src' / 'smart_bt_bridge' / 'test'))

from fake_endpoint import FakeEndpoint  # noqa: E402

from smart_common import protocols, topics  # noqa: E402
from smart_common.moves import load_moves_for, to_servo_poses  # noqa: E402
from smart_common.robot_config import load_robots  # noqa: E402

pytestmark = pytest.mark.graph


@pytest.fixture
def endpoint():
    ep = FakeEndpoint()
    yield ep
    ep.close()


def test_bt_bridge_process_walks_and_stops(graph, ros, tmp_path, endpoint):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from smart_msgs.msg import MotionCommand, RobotLink

    robots = tmp_path / 'robots.yaml'
    robots.write_text(yaml.safe_dump({'robots': [
        {'id': 3, 'kind': 'robot4l', 'marker_id': 3, 'serial_url': endpoint.url, 'baud': 9600,
         'protocol': 'maestro'}]}))
    graph.start('bt_bridge', ['bt_bridge', '--ros-args', '--params-file', str(ROOT / 'config' / 'bt_bridge.yaml'),
                              '-p', f'robots_file:={robots}'], topics=[topics.robot_topic(3, topics.LINK)])
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    links: list = []
    ros.node.create_subscription(RobotLink, topics.robot_topic(3, topics.LINK), links.append, qos)
    pub = ros.node.create_publisher(MotionCommand, topics.robot_topic(3, topics.MOTION), 10)
    ros.spin_until(lambda: links and links[-1].connected, 20, 'robot 3 link up')
    ros.spin_until(lambda: pub.get_subscription_count() > 0, 10, 'bt_bridge subscribed')
    robot = load_robots(robots).require(3)
    mv = load_moves_for('robot4l')
    fwd = b''.join(protocols.encode_pose('maestro', p.values) for p in to_servo_poses(mv['forward'], robot))
    stand = protocols.encode_pose('maestro', to_servo_poses(mv['stand'], robot)[0].values)
    m = MotionCommand(robot_id=3, primitive=MotionCommand.FORWARD, steps=1, sequence=11)
    pub.publish(m)
    ros.spin_until(lambda: links[-1].sequence == 11 and links[-1].steps_done == 1 and not links[-1].busy, 15,
                   'one FORWARD step')
    ros.spin_until(lambda: len(endpoint.received()) >= len(fwd), 5, 'the step\'s bytes')
    assert endpoint.received() == fwd
    pub.publish(MotionCommand(robot_id=3, primitive=MotionCommand.STOP, steps=0, sequence=12))
    ros.spin_until(lambda: endpoint.received() == fwd + stand, 5, 'the stand pose')
    # The link reports the stop pose's bytes after they are on the wire: wait for that report.
    ros.spin_until(lambda: links[-1].bytes_sent >= len(fwd) + len(stand), 5, 'the link reporting the stand pose')
    assert links[-1].bytes_sent == len(fwd) + len(stand)
    assert endpoint.received() == fwd + stand


def test_bt_bridge_rejects_a_bad_robots_file(tmp_path):
    robots = tmp_path / 'robots.yaml'
    robots.write_text(yaml.safe_dump({'robots': [{'id': 1, 'kind': 'robot4l', 'serial_url': 'loop://',
                                                  'baud': -5}]}))
    res = subprocess.run(['bt_bridge', '--ros-args', '-p', f'robots_file:={robots}'], capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 2  # a configuration it cannot run with, as every node
    assert f'cannot start: {robots}: robots[0].baud:' in res.stderr
