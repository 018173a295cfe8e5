"""The vision node's side of the bring-up (issue 26): ~/calibrate writes the camera pose and says it, the
status ``vision: calibration`` goes out at once when it changes, a world vision cannot place robots in."""

from __future__ import annotations

import math
from pathlib import Path
import time

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger
from test_vision_node import ROBOTS, image_msg
from vision_scene import Renderer, Scene

from smart_common import topics
from smart_common.camera_info import CameraInfo, write_camera_info
from smart_common.camera_pose import read_camera_pose, rotation_of
from smart_common.reasons import Reason
from smart_vision.vision_node import VisionNode

ROOT = Path(__file__).resolve().parents[3]


def make(ros, tmp_path: Path, **extra) -> VisionNode:
    params = [Parameter('robots_file', value=str(ROOT / 'config' / 'robots.yaml')),
              Parameter('arena_file', value=str(ROOT / 'config' / 'arena.yaml')),
              Parameter('calibration_file', value=str(tmp_path / 'calib.yaml')),
              *(Parameter(k, value=v) for k, v in extra.items())]
    node = VisionNode(context=ros.context, parameter_overrides=params)
    ros.add(node)
    return node


def calibrate(node: VisionNode) -> Trigger.Response:
    return node._calibrate_callback(Trigger.Request(), Trigger.Response())


def test_calibrate_writes_the_camera_pose_and_answers_with_it(ros, tmp_path):
    scene = Scene(robots=ROBOTS, noise=2.0, camera=(1.0, 0.75, 2.04), rotation=rotation_of(0.3, -0.4, 0.0),
                  focal=720 / 1.7 * 2.0)
    # The intrinsics of the camera in the default place: camera_info.yaml beside the calibration file.
    write_camera_info(CameraInfo.of(scene.camera_matrix, np.zeros(5), scene.size), tmp_path / 'camera_info.yaml')
    node = make(ros, tmp_path)
    frame = Renderer(scene).render()
    node._image_callback(image_msg(frame, 1.0))
    response = calibrate(node)
    assert response.success, response.message
    pose_file = tmp_path / 'camera_pose.yaml'  # beside the calibration file too
    assert f'pose written to {pose_file}' in response.message and 'reprojection' in response.message
    pose = read_camera_pose(pose_file)
    assert math.dist(pose.position, scene.camera) < 0.01 and pose.markers == (46, 47, 48, 49)
    assert pose.intrinsics_file == str(tmp_path / 'camera_info.yaml')
    assert f'({pose.position[0]:.4f}, {pose.position[1]:.4f}, {pose.position[2]:.4f}) m' in response.message
    values = dict((kv.key, kv.value) for kv in node._diagnostics_msg().status[1].values)
    assert values['camera_position_from'] == 'pose' and values['lens'] == 'calibrated'
    assert [float(v) for v in values['camera_position'].split(',')] == \
        [round(v, 4) for v in node.pipeline.calibration.pose.position]


def test_without_intrinsics_no_pose_until_the_lens_is_calibrated_while_vision_runs(ros, tmp_path):
    scene = Scene(robots=ROBOTS)
    node = make(ros, tmp_path)
    node._image_callback(image_msg(Renderer(scene).render(), 1.0))
    response = calibrate(node)
    assert response.success and 'no camera pose: no lens intrinsics' in response.message
    assert not (tmp_path / 'camera_pose.yaml').exists()
    # smart calibrate lens writes the intrinsics while vision runs; smart calibrate pose then asks again.
    info = tmp_path / 'camera_info.yaml'
    info.write_text('image_width: 1280\n')  # a bad file: refused, the lens in use (none) kept
    response = calibrate(node)
    assert not response.success and 'image_height' in response.message and node.pipeline.intrinsics is None
    write_camera_info(CameraInfo.of(scene.camera_matrix, np.zeros(5), scene.size), info)
    response = calibrate(node)
    assert response.success and response.message.startswith(f'lens intrinsics read again from {info}')
    assert (tmp_path / 'camera_pose.yaml').exists() and node.pipeline.calibration.pose is not None
    assert 'read again' not in calibrate(node).message  # the same file: not read again


def test_the_calibration_status_goes_out_at_once_when_a_corner_marker_is_covered(ros, tmp_path):
    node = make(ros, tmp_path)
    node._diag_timer.cancel()  # only the status sent on a change can arrive
    arrays: list[DiagnosticArray] = []
    ros.node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, arrays.append, 10)
    node._image_callback(image_msg(Renderer(Scene(robots=ROBOTS)).render(), 1.0))
    ros.spin_until(lambda: any(s.name == 'vision: calibration' for a in arrays for s in a.status),
                   what='the calibration status after the calibration')
    covered = Renderer(Scene(robots=ROBOTS, show_corners=(46, 48, 49))).render()
    arrays.clear()
    t0 = time.monotonic()
    node._image_callback(image_msg(covered, 1.6))  # 0.6 s later: the corner markers are looked at
    ros.spin_until(lambda: arrays, timeout=5, what='the status sent at once')
    assert time.monotonic() - t0 < 1.0
    status = next(s for s in arrays[-1].status if s.name == 'vision: calibration')
    values = {kv.key: kv.value for kv in status.values}
    assert 'corner markers not seen: [47]' in status.message and values['missing'] == '[47]'
    assert status.level == b'\x01' and values['reason'] == 'OK'
    assert all(r.visible for r in node.messages.world().robots)


def test_a_bumped_camera_hides_every_robot_in_a_world_marked_with_the_reason(ros, tmp_path):
    node = make(ros, tmp_path)
    scene = Scene(robots=ROBOTS, noise=2.0)
    steady = Renderer(scene).render()
    for k in range(3):
        node._image_callback(image_msg(steady, 0.8 + 0.1 * k))
    placed = node.messages.world()
    assert placed.reason == Reason.OK and all(r.visible for r in placed.robots)
    scene.rotation = rotation_of(0.0, 0.5, 0.0)
    bumped = Renderer(scene).render()
    for k in range(12):
        node._image_callback(image_msg(bumped, 1.1 + 0.1 * k))
    world = node.messages.world()
    assert world.reason == Reason.CAMERA_NOT_CALIBRATED and not any(r.visible for r in world.robots)
    for r, before in zip(world.robots, placed.robots, strict=True):  # the last pose placed, not the wrong one
        assert (r.pose.x, r.pose.y, r.last_seen) == (before.pose.x, before.pose.y, before.last_seen)
    main = node._diagnostics_msg().status[0]
    assert main.level == b'\x02' and 'camera moved' in main.message
    assert calibrate(node).success
    node._image_callback(image_msg(bumped, 3.0))
    world = node.messages.world()
    assert world.reason == Reason.OK and all(r.visible for r in world.robots)
