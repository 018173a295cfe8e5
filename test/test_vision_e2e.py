"""End to end: simulated arena → camera node → vision node; /smart/world against the arena's GET /state."""

from __future__ import annotations

import json
import math
from pathlib import Path
import urllib.request

import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from smart_harness import wait_until, write_robots
from std_srvs.srv import Trigger

from smart_msgs.msg import WorldState
from smart_msgs.srv import GetWorldState

pytestmark = pytest.mark.graph


def http_json(url: str, body: dict | None = None) -> dict:
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(url, data=data, headers={'Content-Type': 'application/json'})
    with urllib.request.urlopen(req, timeout=5) as resp:
        return json.loads(resp.read())


def angle_diff(a: float, b: float) -> float:
    return abs(math.atan2(math.sin(a - b), math.cos(a - b)))


def test_world_matches_ground_truth(graph, ros, tmp_path: Path):
    robots = write_robots(tmp_path / 'robots.yaml')
    arena = graph.start('arena', ['arena', '--scenario', 'example1', '--robots', str(robots), '--http-port', '0',
                                  '--noise', '3', '--blur', '0.7', '--lighting', '0.3'],
                        ready_output='arena ready')
    camera_url = arena.wait_for_output(r'camera: (http://\S+)').group(1)
    base = camera_url.rsplit('/', 1)[0]
    graph.start('vision', ['vision', '--ros-args', '-p', f'robots_file:={robots}',
                           '-p', f'calibration_file:={tmp_path / "calibration.yaml"}', '-p', 'stale_after:=0.5'],
                topics=['/smart/world'], services=['/smart/world_state', '/vision/calibrate'])
    graph.start('camera', ['camera', '--ros-args', '-p', f'source:={camera_url}', '-p', 'rate:=15.0'],
                topics=['/smart/camera/image_raw'])

    latest: list[WorldState] = []
    ros.node.create_subscription(WorldState, '/smart/world', lambda m: latest.append(m),
                                 QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE))

    def fresh(pred):
        def check():
            while len(latest) > 50:
                latest.pop(0)
            return bool(latest) and not latest[-1].stale and pred(latest[-1])
        return check

    ros.spin_until(fresh(lambda w: all(r.visible for r in w.robots)), timeout=30,
                   what='a world with every robot visible')
    truth = http_json(f'{base}/state')
    world = latest[-1]
    assert [r.id for r in world.robots] == [1, 2]
    for r in world.robots:
        t = next(t for t in truth['robots'] if t['id'] == r.id)
        assert math.hypot(r.pose.x - t['x'], r.pose.y - t['y']) < 0.01, (r, t)
        assert angle_diff(r.pose.theta, t['theta']) < math.radians(2.0)
    (box,) = truth['obstacles']
    assert len(world.obstacles) == 1
    ob = world.obstacles[0]
    assert math.hypot(ob.pose.x - box['x'], ob.pose.y - box['y']) < 0.02
    assert abs(ob.area - box['size_x'] * box['size_y']) < 0.25 * box['size_x'] * box['size_y']
    first_id = ob.id

    # Services work across processes with the shipped DDS profile.
    client = ros.node.create_client(GetWorldState, '/smart/world_state')
    assert client.wait_for_service(timeout_sec=10)
    fut = client.call_async(GetWorldState.Request())
    ros.spin_until(fut.done, timeout=10, what='the /smart/world_state response')
    assert fut.result().valid and [r.id for r in fut.result().world.robots] == [1, 2]
    cal = ros.node.create_client(Trigger, '/vision/calibrate')
    assert cal.wait_for_service(timeout_sec=10)
    fut = cal.call_async(Trigger.Request())
    ros.spin_until(fut.done, timeout=10, what='the /vision/calibrate response')
    assert fut.result().success, fut.result().message
    assert (tmp_path / 'calibration.yaml').exists()

    # Move robot 2 and the box: the world follows, the box keeps its id (small move) ...
    http_json(f'{base}/place', {'robot': 2, 'x': 1.6, 'y': 0.3, 'theta': 1.2})
    http_json(f'{base}/place', {'obstacle': box['id'], 'x': 1.02, 'y': 0.76, 'theta': 0.0})

    def moved(w: WorldState) -> bool:
        r2 = w.robots[1]
        return (r2.visible and math.hypot(r2.pose.x - 1.6, r2.pose.y - 0.3) < 0.01
                and angle_diff(r2.pose.theta, 1.2) < math.radians(2.0)
                and len(w.obstacles) == 1 and abs(w.obstacles[0].pose.x - 1.02) < 0.02)

    ros.spin_until(fresh(moved), timeout=20, what='robot 2 and the box at their new places')
    assert latest[-1].obstacles[0].id == first_id

    # A frozen camera (the same frame served again) means no new frames: stale, then fresh again.
    http_json(f'{base}/faults/camera', {'seconds': 2.0})
    ros.spin_until(lambda: bool(latest) and latest[-1].stale, timeout=10, what='a stale world while frozen')
    ros.spin_until(fresh(lambda w: all(r.visible for r in w.robots)), timeout=15,
                   what='a fresh world after the freeze')

    # ... and when the camera stops, the world goes stale but keeps coming.
    graph.stop('camera')
    ros.spin_until(lambda: bool(latest) and latest[-1].stale, timeout=10, what='a stale world after the camera stopped')


def test_bad_settings_fail_at_start_with_a_clear_message(graph, tmp_path: Path):
    camera = graph.start('camera', ['camera', '--ros-args', '-p', f'source:={tmp_path / "missing.avi"}'])
    vision = graph.start('vision', ['vision', '--ros-args', '-p', 'dictionary:=DICT_9X9_1'])
    wait_until(lambda: not camera.alive and not vision.alive, 20, 'both nodes to exit')
    assert camera.popen.returncode == 2 and 'missing.avi' in camera.output() and 'no such file' in camera.output()
    assert vision.popen.returncode == 2 and 'DICT_9X9_1' in vision.output()
