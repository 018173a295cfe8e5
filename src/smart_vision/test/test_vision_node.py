"""In-process tests of the vision node: synthetic images in, WorldState / map / services out."""

from __future__ import annotations

import array
import math
from pathlib import Path

from nav_msgs.msg import OccupancyGrid
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import Image
from std_srvs.srv import Trigger
from vision_scene import Renderer, Scene, SceneObstacle, SceneRobot

from smart_common import topics
from smart_msgs.msg import WorldState
from smart_msgs.srv import GetWorldState
from smart_vision.vision_node import VisionNode

ROOT = Path(__file__).resolve().parents[3]
# config/robots.yaml: robot 1 robot4l (marker 0.08 m at 0.12 m), robot 2 robot3l (marker 0.08 m at 0.11 m).
ROBOTS = [SceneRobot(1, 0.6, 0.5, 0.4, 0.08, 0.12, 0.08), SceneRobot(2, 1.5, 1.1, -2.0, 0.08, 0.11, 0.08)]
OBSTACLE = SceneObstacle(1.0, 1.0, 0.2, 0.15, 0.10, 0.05)


def image_msg(frame: np.ndarray, stamp_s: float) -> Image:
    msg = Image()
    msg.header.stamp.sec = int(stamp_s)
    msg.header.stamp.nanosec = int((stamp_s % 1) * 1e9)
    msg.height, msg.width = frame.shape[:2]
    msg.encoding = 'bgr8'
    msg.step = msg.width * 3
    data = array.array('B')
    data.frombytes(frame.tobytes())
    msg.data = data
    return msg


@pytest.fixture
def vision(ros, tmp_path):
    node = VisionNode(context=ros.context, parameter_overrides=[
        Parameter('robots_file', value=str(ROOT / 'config' / 'robots.yaml')),
        Parameter('arena_file', value=str(ROOT / 'config' / 'arena.yaml')),
        Parameter('calibration_file', value=str(tmp_path / 'calib.yaml')),
        Parameter('stale_after', value=0.3),
    ])
    ros.add(node)
    return node


def test_world_map_services_and_stale(ros, vision, tmp_path):
    frame = Renderer(Scene(robots=ROBOTS, obstacles=[OBSTACLE], noise=3.0)).render()
    pub = ros.node.create_publisher(Image, topics.IMAGE, qos_profile_sensor_data)
    worlds: list[WorldState] = []
    maps: list[OccupancyGrid] = []
    ros.node.create_subscription(WorldState, topics.WORLD, worlds.append,
                                 QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    ros.node.create_subscription(OccupancyGrid, topics.MAP, maps.append,
                                 QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                            durability=DurabilityPolicy.TRANSIENT_LOCAL))
    ros.spin_until(lambda: pub.get_subscription_count() > 0, what='vision subscribed')
    t = [100.0]

    def fresh_visible():
        t[0] += 0.033
        pub.publish(image_msg(frame, t[0]))
        ros.executor.spin_once(timeout_sec=0.05)
        return worlds and not worlds[-1].stale and all(r.visible for r in worlds[-1].robots)

    ros.spin_until(fresh_visible, timeout=20, what='a world with both robots visible')
    w = worlds[-1]
    assert w.header.frame_id == 'arena'
    assert [r.id for r in w.robots] == [1, 2]
    for r, truth in zip(w.robots, ROBOTS, strict=True):
        assert math.hypot(r.pose.x - truth.x, r.pose.y - truth.y) < 0.005
        assert abs(math.atan2(math.sin(r.pose.theta - truth.theta), math.cos(r.pose.theta - truth.theta))) < 0.04
        assert r.last_seen == w.header.stamp
    stamp = w.header.stamp.sec + w.header.stamp.nanosec * 1e-9
    assert 100.0 < stamp <= t[0] + 1e-6
    assert len(w.obstacles) == 1
    assert abs(w.obstacles[0].pose.x - 1.0) < 0.03 and w.obstacles[0].id >= 1
    ros.spin_until(lambda: maps, what='/smart/map')
    grid = np.frombuffer(maps[-1].data, np.int8).reshape(maps[-1].info.height, maps[-1].info.width)
    assert grid.shape == (150, 200) and maps[-1].info.resolution == pytest.approx(0.01)
    assert grid[100, 100] == 100 and grid[20, 20] == 0
    assert (tmp_path / 'calib.yaml').exists()  # the automatic calibration was saved

    client = ros.node.create_client(GetWorldState, topics.WORLD_STATE)
    assert client.wait_for_service(timeout_sec=5)
    fut = client.call_async(GetWorldState.Request())
    ros.spin_until(fut.done, what='world_state response')
    assert fut.result().valid and len(fut.result().world.robots) == 2

    cal = ros.node.create_client(Trigger, '/vision/calibrate')
    assert cal.wait_for_service(timeout_sec=5)
    (tmp_path / 'calib.yaml').unlink()
    fut = cal.call_async(Trigger.Request())
    ros.spin_until(fut.done, what='calibrate response')
    assert fut.result().success, fut.result().message
    assert (tmp_path / 'calib.yaml').exists()

    # No more frames: stale worlds keep coming, with the last poses.
    n = len(worlds)
    ros.spin_until(lambda: len(worlds) > n and worlds[-1].stale, timeout=5, what='a stale world')
    assert worlds[-1].robots[0].pose.x == pytest.approx(w.robots[0].pose.x, abs=1e-3)


def test_saved_calibration_is_used_without_corner_markers(ros, tmp_path):
    # First node calibrates on a full view and saves.
    full = Renderer(Scene(robots=ROBOTS)).render()
    hidden = Renderer(Scene(robots=ROBOTS, show_corners=())).render()
    params = [
        Parameter('robots_file', value=str(ROOT / 'config' / 'robots.yaml')),
        Parameter('arena_file', value=str(ROOT / 'config' / 'arena.yaml')),
        Parameter('calibration_file', value=str(tmp_path / 'calib.yaml')),
    ]
    first = VisionNode(context=ros.context, parameter_overrides=params)
    first._image_callback(image_msg(full, 1.0))
    assert (tmp_path / 'calib.yaml').exists()
    first.destroy_node()
    second = VisionNode(context=ros.context, parameter_overrides=params)
    try:
        second._image_callback(image_msg(hidden, 2.0))
        assert second.messages.valid and all(r.visible for r in second.messages.world().robots)
        bad = image_msg(hidden, 3.0)
        bad.encoding = 'yuv422'
        second._image_callback(bad)
        assert second.stats.bad_frames == 1
    finally:
        second.destroy_node()


def test_debug_image_only_while_subscribed(ros, vision):
    frame = Renderer(Scene(robots=ROBOTS, obstacles=[OBSTACLE])).render()
    published: list[int] = []
    original = vision._debug_pub.publish
    vision._debug_pub.publish = lambda msg: (published.append(1), original(msg))
    vision._image_callback(image_msg(frame, 1.0))
    vision._image_callback(image_msg(frame, 1.1))
    assert vision.messages.valid and published == []  # nobody listens: no overlay drawn
    debug: list[Image] = []
    ros.node.create_subscription(Image, topics.VISION_DEBUG_IMAGE, debug.append, qos_profile_sensor_data)
    ros.spin_until(lambda: vision._debug_pub.get_subscription_count() > 0, what='debug subscriber matched')
    t = [2.0]

    def got():
        t[0] += 0.1
        vision._image_callback(image_msg(frame, t[0]))
        return debug

    ros.spin_until(got, what='a debug image')
    img = np.frombuffer(debug[-1].data, np.uint8).reshape(720, 1280, 3)
    assert debug[-1].encoding == 'bgr8'
    assert not np.array_equal(img, frame)  # the overlay is drawn


def test_only_the_newest_frame_is_processed(ros, vision):
    frame = Renderer(Scene(robots=ROBOTS)).render()
    pub = ros.node.create_publisher(Image, topics.IMAGE, qos_profile_sensor_data)
    worlds: list[WorldState] = []
    ros.node.create_subscription(WorldState, topics.WORLD, worlds.append,
                                 QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE))
    ros.spin_until(lambda: pub.get_subscription_count() > 0, what='vision subscribed')
    warm = [0.0]

    def warmed():  # first frames: discovery and calibration
        warm[0] += 0.01
        pub.publish(image_msg(frame, 50.0 + warm[0]))
        ros.executor.spin_once(timeout_sec=0.05)
        return any(not w.stale and w.robots[0].visible for w in worlds)

    ros.spin_until(warmed, what='a first processed frame')
    worlds.clear()
    # A burst far faster than the node processes: it must skip to the newest, never work through a queue.
    for k in range(12):
        pub.publish(image_msg(frame, 100.0 + k))
    ros.spin_until(lambda: any(w.header.stamp.sec == 111 for w in worlds), what='the newest frame processed')
    processed = [w.header.stamp.sec for w in worlds if not w.stale and w.header.stamp.sec >= 100]
    assert processed[-1] == 111
    assert len(processed) <= 3, processed


def test_compressed_transport_reads_jpeg_and_ignores_raw(ros, tmp_path):
    import cv2
    from sensor_msgs.msg import CompressedImage

    node = VisionNode(context=ros.context, parameter_overrides=[
        Parameter('robots_file', value=str(ROOT / 'config' / 'robots.yaml')),
        Parameter('arena_file', value=str(ROOT / 'config' / 'arena.yaml')),
        Parameter('calibration_file', value=str(tmp_path / 'calib.yaml')),
        Parameter('image_transport', value='compressed'),
    ])
    ros.add(node)
    frame = Renderer(Scene(robots=ROBOTS, obstacles=[OBSTACLE], noise=3.0)).render()
    ok, jpeg = cv2.imencode('.jpg', frame, (cv2.IMWRITE_JPEG_QUALITY, 80))
    assert ok
    raw_pub = ros.node.create_publisher(Image, topics.IMAGE, qos_profile_sensor_data)
    pub = ros.node.create_publisher(CompressedImage, topics.IMAGE_COMPRESSED, qos_profile_sensor_data)
    worlds: list[WorldState] = []
    ros.node.create_subscription(WorldState, topics.WORLD, worlds.append,
                                 QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    ros.spin_until(lambda: pub.get_subscription_count() > 0, what='vision subscribed to the JPEG')
    assert raw_pub.get_subscription_count() == 0  # the raw image is not read at all
    t = [200.0]

    def fresh_visible():
        t[0] += 0.033
        msg = CompressedImage(format='bgr8; jpeg compressed bgr8', data=jpeg.tobytes())
        msg.header.stamp.sec, msg.header.stamp.nanosec = int(t[0]), int((t[0] % 1) * 1e9)
        pub.publish(msg)
        ros.executor.spin_once(timeout_sec=0.05)
        return worlds and not worlds[-1].stale and all(r.visible for r in worlds[-1].robots)

    ros.spin_until(fresh_visible, timeout=20, what='a world with both robots visible from JPEG frames')
    w = worlds[-1]
    for r, truth in zip(w.robots, ROBOTS, strict=True):
        assert math.hypot(r.pose.x - truth.x, r.pose.y - truth.y) < 0.006
    stamp = w.header.stamp.sec + w.header.stamp.nanosec * 1e-9
    assert 200.0 < stamp <= t[0] + 1e-6  # the JPEG's capture stamp, as for a raw image
    assert node.stats.decode_times
    # Bytes that are no image are counted, not fatal.
    bad = node.stats.bad_frames
    pub.publish(CompressedImage(format='jpeg', data=b'not a jpeg'))
    ros.spin_until(lambda: node.stats.bad_frames > bad, what='the bad frame counted')
    assert 'could not be decoded' in node.stats.last_error
