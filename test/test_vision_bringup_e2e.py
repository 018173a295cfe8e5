"""End to end, issue 26 in vision: simulated arena (the lab's true camera) → camera → vision, faults planted.

The camera pose from the corner markers against the simulator's truth, ~/calibrate writing the pose file,
a covered corner marker named at once on /diagnostics, a bumped camera hiding the robots in a world marked
CAMERA_NOT_CALIBRATED until ~/calibrate, and a wide lens without intrinsics said so instead of 35 mm off.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
import time
import urllib.request

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from smart_harness import write_robots
from std_srvs.srv import Trigger

from smart_common.camera_info import CameraInfo, write_camera_info
from smart_common.camera_pose import angle_between, read_camera_pose
from smart_common.reasons import Reason
from smart_msgs.msg import WorldState

pytestmark = pytest.mark.graph
STATUS = 'vision: calibration'


def http_json(url: str, body: dict | None = None) -> dict:
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(url, data=data, headers={'Content-Type': 'application/json'})
    with urllib.request.urlopen(req, timeout=5) as resp:
        return json.loads(resp.read())


class Vision:
    """The arena, camera and vision processes of a test, and what vision publishes."""

    def __init__(self, graph, ros, tmp_path: Path, arena_args: list[str], intrinsics: bool) -> None:
        robots = write_robots(tmp_path / 'robots.yaml')
        arena = graph.start('arena', ['arena', '--robots', str(robots), '--http-port', '0', '--noise', '2',
                                      *arena_args], ready_output='arena ready')
        camera_url = arena.wait_for_output(r'camera: (http://\S+)').group(1)
        self.base = camera_url.rsplit('/', 1)[0]
        self.truth = http_json(f'{self.base}/state')['camera']
        if intrinsics:  # the true lens, where the bring-up writes it: beside the calibration file
            write_camera_info(CameraInfo.of(self.truth['K'], self.truth['dist'], (1280, 720)),
                              tmp_path / 'camera_info.yaml')
        graph.start('vision', ['vision', '--ros-args', '-p', f'robots_file:={robots}',
                               '-p', f'calibration_file:={tmp_path / "calibration.yaml"}'],
                    topics=['/smart/world'], services=['/vision/calibrate'])
        graph.start('camera', ['camera', '--ros-args', '-p', f'source:={camera_url}', '-p', 'rate:=15.0'],
                    topics=['/smart/camera/image_raw'])
        self.ros = ros
        self.worlds: list[WorldState] = []
        self.status: list[tuple[float, object]] = []  # (receive time, the 'vision: calibration' status)
        ros.node.create_subscription(WorldState, '/smart/world', self._world,
                                     QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE))
        ros.node.create_subscription(DiagnosticArray, '/diagnostics', self._diagnostics, 10)
        self.calibrate_client = ros.node.create_client(Trigger, '/vision/calibrate')

    def _world(self, msg: WorldState) -> None:
        self.worlds = [*self.worlds[-20:], msg]

    def _diagnostics(self, msg: DiagnosticArray) -> None:
        for s in msg.status:
            if s.name == STATUS:
                self.status = [*self.status[-20:], (time.monotonic(), s)]

    def values(self) -> dict[str, str]:
        return {kv.key: kv.value for kv in self.status[-1][1].values} if self.status else {}

    def wait_world(self, pred, what: str, timeout: float = 20.0) -> WorldState:
        self.ros.spin_until(lambda: bool(self.worlds) and not self.worlds[-1].stale and pred(self.worlds[-1]),
                            timeout=timeout, what=what)
        return self.worlds[-1]

    def wait_status(self, pred, what: str, timeout: float = 10.0) -> dict[str, str]:
        self.ros.spin_until(lambda: bool(self.status) and pred(self.status[-1][1], self.values()), timeout=timeout,
                            what=what)
        return self.values()

    def calibrate(self) -> Trigger.Response:
        assert self.calibrate_client.wait_for_service(timeout_sec=10)
        fut = self.calibrate_client.call_async(Trigger.Request())
        self.ros.spin_until(fut.done, timeout=15, what='the /vision/calibrate response')
        return fut.result()


def placed(w: WorldState) -> bool:
    return w.reason == Reason.OK and all(r.visible for r in w.robots)


def test_pose_cover_bump_and_recalibration_against_the_lab(graph, ros, tmp_path: Path):
    v = Vision(graph, ros, tmp_path, ['--scenario', 'bringup'], intrinsics=True)
    v.wait_world(placed, 'every robot placed')
    answer = v.calibrate()  # what smart calibrate pose asks for
    assert answer.success and 'camera at (' in answer.message, answer.message
    pose = read_camera_pose(tmp_path / 'camera_pose.yaml')
    assert math.dist(pose.position, v.truth['position']) < 0.01, (pose.position, v.truth['position'])
    assert angle_between(pose.rotation, np.array(v.truth['rotation'])) < 0.5
    values = v.wait_status(lambda s, kv: kv.get('camera_position_from') == 'pose', 'the status with the pose')
    assert values['lens'] == 'calibrated' and values['missing'] == '[]' and values['camera_moved'] == 'false'

    http_json(f'{v.base}/cover', {'marker_id': 47, 'covered': True})
    t0 = time.monotonic()
    values = v.wait_status(lambda s, kv: kv.get('missing') == '[47]', 'corner marker 47 named')
    assert time.monotonic() - t0 < 2.5  # at once: not the next 5 s diagnostics of an idle arena
    assert 'corner markers not seen: [47]' in v.status[-1][1].message and values['reason'] == 'OK'
    v.wait_world(placed, 'robots still placed with a corner marker covered')
    http_json(f'{v.base}/cover', {'marker_id': 47, 'covered': False})
    v.wait_status(lambda s, kv: kv.get('missing') == '[]', 'corner marker 47 back')

    http_json(f'{v.base}/camera', {'pitch': 0.5})  # the camera knocked after its calibration
    world = v.wait_world(lambda w: w.reason == Reason.CAMERA_NOT_CALIBRATED, 'a world marked not calibrated')
    assert not any(r.visible for r in world.robots)
    values = v.wait_status(lambda s, kv: kv.get('camera_moved') == 'true', 'the camera reported moved')
    assert 'camera moved' in v.status[-1][1].message
    answer = v.calibrate()
    assert answer.success, answer.message
    world = v.wait_world(placed, 'robots placed again after ~/calibrate')
    truth = {r['id']: r for r in http_json(f'{v.base}/state')['robots']}
    for r in world.robots:
        assert math.hypot(r.pose.x - truth[r.id]['x'], r.pose.y - truth[r.id]['y']) < 0.005


def test_a_wide_lens_without_intrinsics_is_said_so_not_published_off(graph, ros, tmp_path: Path):
    v = Vision(graph, ros, tmp_path, ['--scenario', 'example1', '--distortion', '-0.2'], intrinsics=False)
    values = v.wait_status(lambda s, kv: kv.get('lens') == 'uncalibrated', 'the lens reported uncalibrated',
                           timeout=30)
    assert float(values['implied_error_mm']) > 25 and values['reason'] == 'CAMERA_NOT_CALIBRATED'
    assert 'lens uncalibrated' in v.status[-1][1].message
    world = v.wait_world(lambda w: w.reason == Reason.CAMERA_NOT_CALIBRATED, 'a world marked not calibrated')
    assert not any(r.visible for r in world.robots)
    answer = v.calibrate()
    assert not answer.success and 'the lens is not calibrated' in answer.message
