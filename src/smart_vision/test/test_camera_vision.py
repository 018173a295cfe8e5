"""In-process tests of vision taking frames straight from the camera (``camera_vision``, direct mode)."""

from __future__ import annotations

from dataclasses import fields, replace
import math
from pathlib import Path

import cv2
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import Image
from test_vision_node import OBSTACLE, ROBOTS, image_msg
from vision_scene import Renderer, Scene

from smart_camera.camera_node import CameraConfig
from smart_camera.exceptions import SourceReadError
from smart_common import topics
from smart_msgs.msg import WorldState
from smart_vision.camera_vision import CameraVision
from smart_vision.vision_node import VisionNode, VisionNodeConfig

ROOT = Path(__file__).resolve().parents[3]
WORLD_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)


def vision_params(tmp_path: Path, name: str) -> list[Parameter]:
    return [Parameter('robots_file', value=str(ROOT / 'config' / 'robots.yaml')),
            Parameter('arena_file', value=str(ROOT / 'config' / 'arena.yaml')),
            Parameter('calibration_file', value=str(tmp_path / f'{name}.yaml')),
            Parameter('stale_after', value=0.3)]


def moving_frames(n: int) -> list:
    """Robot 1 walks 6 mm and turns 0.02 rad a frame (tracking windows follow it), robot 2 stands."""
    frames = []
    for k in range(n):
        moved = [replace(ROBOTS[0], x=ROBOTS[0].x + 0.006 * k, theta=ROBOTS[0].theta + 0.02 * k), ROBOTS[1]]
        frames.append(Renderer(Scene(robots=moved, obstacles=[OBSTACLE], noise=3.0)).render())
    return frames


def world_key(w: WorldState) -> tuple:
    robots = tuple((r.id, r.visible, r.pose.x, r.pose.y, r.pose.theta, r.last_seen.sec, r.last_seen.nanosec)
                   for r in w.robots)
    obstacles = tuple((o.id, o.pose.x, o.pose.y, o.size_x, o.size_y) for o in w.obstacles)
    return (w.header.stamp.sec, w.header.stamp.nanosec, w.header.frame_id, w.frame_number, w.stale, robots,
            obstacles)


def image_msg_ns(frame, stamp_ns: int) -> Image:
    """The topic's Image of ``frame``, stamped exactly ``stamp_ns`` (as the camera stamps it)."""
    msg = image_msg(frame, 0.0)
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    msg.header.frame_id = 'camera'
    return msg


def fresh(worlds: list[WorldState]) -> list[WorldState]:
    return [w for w in worlds if not w.stale]


def test_parameter_names_of_the_two_nodes_differ():
    # One process, one command line: a -p NAME:=VALUE must reach exactly one of the two nodes.
    camera = {f.name for f in fields(CameraConfig)}
    vision = {f.name for f in fields(VisionNodeConfig)}
    assert camera and vision and not camera & vision


def test_direct_mode_gives_the_worlds_of_topic_mode(ros, tmp_path):
    frames = moving_frames(14)
    stamps = [1_000_000_000_000 + k * 33_333_333 for k in range(len(frames))]
    worlds: list[WorldState] = []
    ros.node.create_subscription(WorldState, topics.WORLD, worlds.append, WORLD_QOS)

    # Topic mode: each frame published and waited for (none dropped).
    topic = VisionNode(context=ros.context, parameter_overrides=vision_params(tmp_path, 'topic'))
    ros.add(topic)
    pub = ros.node.create_publisher(Image, topics.IMAGE, qos_profile_sensor_data)
    ros.spin_until(lambda: pub.get_subscription_count() > 0, what='vision subscribed')
    for frame, stamp in zip(frames, stamps, strict=True):
        n = len(fresh(worlds))
        pub.publish(image_msg_ns(frame, stamp))  # once: a frame processed twice would count twice
        ros.spin_until(lambda: len(fresh(worlds)) > n, timeout=10, what='the world of a published frame')  # noqa: B023
    ros.executor.remove_node(topic)
    topic.destroy_node()
    by_topic = fresh(worlds)
    worlds.clear()

    direct = VisionNode(context=ros.context, direct=True, parameter_overrides=vision_params(tmp_path, 'direct'))
    ros.add(direct)
    for frame, stamp in zip(frames, stamps, strict=True):
        n = len(fresh(worlds))
        direct.offer_frame(frame, stamp, 'camera')
        ros.spin_until(lambda: len(fresh(worlds)) > n, timeout=10, what='the world of an offered frame')  # noqa: B023
    by_direct = fresh(worlds)

    assert len(by_topic) == len(by_direct) == len(frames)
    assert [w.frame_number for w in by_direct] == list(range(1, len(frames) + 1))
    assert sum(w.robots[0].visible and w.robots[1].visible for w in by_direct) >= len(frames) - 1
    for a, b, stamp in zip(by_topic, by_direct, stamps, strict=True):
        assert b.header.stamp.sec * 1_000_000_000 + b.header.stamp.nanosec == stamp
        assert world_key(a) == world_key(b)
    last = by_direct[-1].robots[0]
    assert math.hypot(last.pose.x - (ROBOTS[0].x + 0.006 * 13), last.pose.y - ROBOTS[0].y) < 0.005
    # Nothing comes: stale worlds, from the direct node's own thread.
    ros.spin_until(lambda: worlds[-1].stale, timeout=5, what='a stale world')


def test_camera_vision_publishes_worlds_and_still_the_topic(ros, tmp_path):
    folder = tmp_path / 'frames'
    folder.mkdir()
    for k, frame in enumerate(moving_frames(4)):
        cv2.imwrite(str(folder / f'{k:03d}.png'), frame)
    both = CameraVision(context=ros.context,
                        camera_overrides=[Parameter('source', value=str(folder)), Parameter('rate', value=30.0)],
                        vision_overrides=vision_params(tmp_path, 'both'))
    for node in both.nodes:
        ros.add(node)
    worlds: list[WorldState] = []
    ros.node.create_subscription(WorldState, topics.WORLD, worlds.append, WORLD_QOS)
    ros.spin_until(lambda: any(w.robots[0].visible and w.robots[1].visible for w in fresh(worlds)), timeout=20,
                   what='worlds with both robots, no image subscriber')
    assert both.camera.published == 0 and both.camera.handed > 0  # no DDS image while nobody subscribes

    # Someone else (dashboard, recorder, remote vision) subscribes: the topic is published too,
    # with the capture stamps the worlds carry.
    images: list[Image] = []
    ros.node.create_subscription(Image, topics.IMAGE, images.append, qos_profile_sensor_data)
    ros.spin_until(lambda: len(images) >= 5, timeout=10, what='images on the topic')
    assert (images[-1].width, images[-1].height, images[-1].encoding) == (1280, 720, 'bgr8')
    image_stamps = {(m.header.stamp.sec, m.header.stamp.nanosec) for m in images}
    ros.spin_until(lambda: image_stamps & {(w.header.stamp.sec, w.header.stamp.nanosec) for w in fresh(worlds)},
                   timeout=5, what='a world stamped as an image of the topic')
    assert not both.ended.done()

    # A camera that stops delivering (source failing) is not a fault of the process: stale worlds.
    def failing():
        raise SourceReadError('camera unplugged')

    both.camera.source.read = failing
    ros.spin_until(lambda: worlds[-1].stale, timeout=5, what='stale worlds while the camera fails')
    assert not both.ended.done()

    # The capture thread dying is: `ended` says why (camera_vision's main then exits non-zero).
    def broken():
        raise RuntimeError('bug in the capture code')

    both.camera.source.read = broken
    ros.spin_until(both.ended.done, timeout=10, what='the process told that the camera part died')
    assert 'capture thread failed' in both.ended.result() and 'bug in the capture code' in both.ended.result()
    for node in both.nodes:
        ros.executor.remove_node(node)
    both.destroy()


def test_split_params_gives_each_node_its_own():
    from smart_vision.camera_vision import split_params

    argv = ['camera_vision', '--ros-args', '--params-file', 'c.yaml', '-p', 'source:=http://h/s.bmp',
            '-p', 'rate:=15.0', '--param', 'stale_after:=0.3', '-p', 'use_sim_time:=false', '-p', 'typo:=1']
    rest, camera, vision = split_params(argv)
    assert [(p.name, p.value) for p in camera] == [('source', 'http://h/s.bmp'), ('rate', 15.0)]
    assert [(p.name, p.value) for p in vision] == [('stale_after', 0.3)]
    assert rest == ['camera_vision', '--ros-args', '--params-file', 'c.yaml', '-p', 'use_sim_time:=false',
                    '-p', 'typo:=1']


def test_direct_vision_tells_when_the_arena_is_idle_and_when_something_moves(ros, tmp_path):
    from smart_vision.idle import STILL_FRAMES

    calls: list[float | None] = []
    direct = VisionNode(context=ros.context, direct=True, on_idle=calls.append,
                        parameter_overrides=vision_params(tmp_path, 'idle'))  # stale_after 0.3
    ros.add(direct)
    worlds: list[WorldState] = []
    ros.node.create_subscription(WorldState, topics.WORLD, worlds.append, WORLD_QOS)
    still = [Renderer(Scene(robots=ROBOTS, obstacles=[OBSTACLE], noise=3.0, seed=k)).render() for k in range(4)]
    stamp = [2_000_000_000_000]

    def offer(frames: list, what: str) -> None:
        for frame in frames:
            n = len(fresh(worlds))
            stamp[0] += 33_333_333
            direct.offer_frame(frame, stamp[0], 'camera')
            ros.spin_until(lambda: len(fresh(worlds)) > n, timeout=10, what=what)  # noqa: B023

    offer([still[k % 4] for k in range(STILL_FRAMES + 8)], 'the world of a still frame')  # calibrating, then still
    assert calls == [pytest.approx(0.1)]  # idle once, with the longest gap that leaves two frames before stale
    offer([moving_frames(3)[2]], 'the world of the frame where robot 1 moved 12 mm')
    assert calls == [pytest.approx(0.1), None]
    assert direct._diag_timer.timer_period_ns == 1_000_000_000  # diagnostics every second while not idle
    offer([moving_frames(3)[2]] * (STILL_FRAMES + 2), 'standing again')
    assert calls[-1] == pytest.approx(0.1) and direct._diag_timer.timer_period_ns == 5_000_000_000
    # No frame for stale_after while idle: stale worlds, and the camera told to come back at its rate.
    ros.spin_until(lambda: worlds[-1].stale and calls[-1] is None, timeout=5, what='stale, and no longer idle')
    assert direct._diag_timer.timer_period_ns == 1_000_000_000


def test_a_parameter_neither_node_declares_is_refused_by_name(ros, tmp_path):
    from smart_ros.params import ParameterError
    from smart_vision.camera_vision import refuse_unknown_to_both

    folder = tmp_path / 'frames'
    folder.mkdir()
    cv2.imwrite(str(folder / '000.png'), moving_frames(1)[0])
    # One parameters file gives both nodes every value: a vision name on the camera is not a typo.
    both = CameraVision(context=ros.context,
                        camera_overrides=[Parameter('source', value=str(folder)), Parameter('stale_after', value=0.4),
                                          Parameter('stale_aftre', value=0.4)],
                        vision_overrides=vision_params(tmp_path, 'typo'))
    try:
        with pytest.raises(ParameterError, match='stale_aftre'):
            refuse_unknown_to_both(both.nodes)
    finally:
        both.destroy()
