"""bt_bridge against the simulated arena: the robots walk from bt_bridge's bytes; a link fault heals."""

from __future__ import annotations

import json
import math
from pathlib import Path
import re
import time
import urllib.request

import pytest
from smart_harness import free_port, write_robots

from smart_common import topics
from smart_common.robot_config import load_description

ROOT = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.graph


def http(base: str, path: str, body: dict | None = None) -> dict:
    req = urllib.request.Request(base + path, data=None if body is None else json.dumps(body).encode(),
                                 headers={'Content-Type': 'application/json'})
    with urllib.request.urlopen(req, timeout=5) as r:
        return json.loads(r.read())


def test_robots_walk_from_bridge_bytes_and_a_link_fault_heals(graph, ros, tmp_path):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from smart_msgs.msg import MotionCommand, RobotLink

    ports = [free_port(), free_port()]
    robots = write_robots(tmp_path / 'robots.yaml', ports)
    arena = graph.start('arena', ['arena', '--scenario', 'empty', '--robots', str(robots), '--http-port', '0'],
                        ready_output=r'^arena ready$')
    base = re.search(r'^camera: (http://127\.0\.0\.1:\d+)/snapshot\.bmp$', arena.output(), re.M).group(1)
    graph.start('bt_bridge', ['bt_bridge', '--ros-args', '--params-file', str(ROOT / 'config' / 'bt_bridge.yaml'),
                              '-p', f'robots_file:={robots}'],
                topics=[topics.robot_topic(rid, topics.LINK) for rid in (1, 2)])
    qos = QoSProfile(depth=20, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    links: dict[int, list] = {1: [], 2: []}
    pubs = {}
    for rid in (1, 2):
        ros.node.create_subscription(RobotLink, topics.robot_topic(rid, topics.LINK), links[rid].append, qos)
        pubs[rid] = ros.node.create_publisher(MotionCommand, topics.robot_topic(rid, topics.MOTION), 10)
    ros.spin_until(lambda: all(links[r] and links[r][-1].connected for r in (1, 2))
                   and all(p.get_subscription_count() for p in pubs.values()), 20, 'both links up')

    def truth(rid: int) -> dict:
        return next(r for r in http(base, '/state')['robots'] if r['id'] == rid)

    seq = [0]

    def walk(rid: int, primitive: int, steps: int) -> tuple[float, float, float]:
        before = truth(rid)
        seq[0] += 1
        s = seq[0]
        cmd = MotionCommand(robot_id=rid, primitive=primitive, steps=steps, sequence=s)
        pubs[rid].publish(cmd)
        sent = [time.monotonic()]

        def finished() -> bool:
            if time.monotonic() - sent[0] >= 1.0:  # keep-alive: the same command within max_silence
                pubs[rid].publish(cmd)
                sent[0] = time.monotonic()
            return (m := links[rid][-1]).sequence == s and m.steps_done == steps and not m.busy

        ros.spin_until(finished, 10 + 3 * steps, f'robot {rid} to finish {steps} steps')
        after = truth(rid)
        c, sn = math.cos(before['theta']), math.sin(before['theta'])
        dx, dy = after['x'] - before['x'], after['y'] - before['y']
        return c * dx + sn * dy, -sn * dx + c * dy, after['theta'] - before['theta']

    for rid in (1, 2):
        g = load_description('robot4l' if rid == 1 else 'robot3l').gait
        fwd, side, _ = walk(rid, MotionCommand.FORWARD, 3)
        assert fwd == pytest.approx(3 * g.step_length, rel=0.25) and abs(side) < 0.3 * fwd
        _, _, turn = walk(rid, MotionCommand.TURN_LEFT, 2)
        assert turn == pytest.approx(2 * g.turn_angle, rel=0.25)
        assert truth(rid)['decode_errors'] == 0

    # The arena closes robot 1's endpoint for 1 s: the link goes down, motions are refused, it comes back.
    http(base, '/faults/link', {'robot': 1, 'seconds': 1.0})
    ros.spin_until(lambda: any(not m.connected for m in links[1][1:]), 10, 'robot 1 link down')
    up = ros.spin_until(lambda: (m := links[1][-1]).connected and m.reconnects >= 1 and m, 15, 'robot 1 link back')
    assert up.reconnects >= 1
    # Robot 2 never noticed.
    assert all(m.connected for m in links[2][1:])
    fwd, _, _ = walk(1, MotionCommand.FORWARD, 1)
    assert fwd > 0.02
