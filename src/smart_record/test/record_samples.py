"""Serialized (CDR) messages and small recordings for the recording tests (no ROS: rosbags' type store)."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np

from smart_common import topics
from smart_record import bag

T0 = 1_700_000_000_000_000_000  # ns since the epoch: the first message of a sample recording


def header(store, stamp_ns: int, frame_id: str = 'arena'):
    t = store.types
    return t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](sec=stamp_ns // 10**9,
                                                                           nanosec=stamp_ns % 10**9),
                                    frame_id=frame_id)


def world_cdr(store, stamp_ns: int, frame: int, x: float, *,
              robots: dict[int, tuple[float, float, float]] | None = None,
              obstacles: Iterable[tuple[float, float, float, float, float]] = (), stale: bool = False,
              invisible: Iterable[int] = ()) -> bytes:
    """A WorldState: robot 1 at (x, 0.5) or ``robots`` (id → x, y, theta); obstacles (x, y, theta, size x, y)."""
    t = store.types
    h = header(store, stamp_ns)
    poses = robots if robots is not None else {1: (x, 0.5, 0.1)}
    hidden = set(invisible)
    states = [t['smart_msgs/msg/RobotState'](id=rid, kind='robot4l', marker_id=rid,
                                             pose=t['geometry_msgs/msg/Pose2D'](x=px, y=py, theta=th),
                                             visible=rid not in hidden, last_seen=h.stamp)
              for rid, (px, py, th) in poses.items()]
    obs = [t['smart_msgs/msg/Obstacle'](id=k, pose=t['geometry_msgs/msg/Pose2D'](x=ox, y=oy, theta=oth),
                                        size_x=sx, size_y=sy, area=sx * sy,
                                        outline=t['geometry_msgs/msg/Polygon'](points=[]))
           for k, (ox, oy, oth, sx, sy) in enumerate(obstacles)]
    world = t['smart_msgs/msg/WorldState'](header=h, robots=states, obstacles=obs, stale=stale,
                                           arena_length=2.0, arena_width=1.5, frame_number=frame,
                                           processing_time=0.01, reason=0)
    return bytes(store.serialize_cdr(world, 'smart_msgs/msg/WorldState'))


def task_cdr(store, stamp_ns: int, task_id: str, robots: list[int], state: int, message: str = '',
             net: str = 'goto') -> bytes:
    t = store.types
    msg = t['smart_msgs/msg/TaskState'](header=header(store, stamp_ns), task_id=task_id, net=net,
                                        robot_ids=np.array(robots, dtype=np.uint8), places=[],
                                        tokens=np.array([], dtype=np.uint32), last_transition='', state=state,
                                        message=message)
    return bytes(store.serialize_cdr(msg, 'smart_msgs/msg/TaskState'))


def motion_cdr(store, decided_ns: int, robot: int, primitive: int, sequence: int, steps: int = 1) -> bytes:
    msg = store.types['smart_msgs/msg/MotionCommand'](header=header(store, decided_ns), robot_id=robot,
                                                      primitive=primitive, steps=steps, sequence=sequence)
    return bytes(store.serialize_cdr(msg, 'smart_msgs/msg/MotionCommand'))


def link_cdr(store, stamp_ns: int, robot: int, connected: bool) -> bytes:
    msg = store.types['smart_msgs/msg/RobotLink'](header=header(store, stamp_ns), robot_id=robot,
                                                  connected=connected, sequence=0, primitive=0, steps_done=0,
                                                  steps_total=0, busy=False, queue_depth=0, bytes_sent=0,
                                                  reconnects=0, refused=0, last_error='')
    return bytes(store.serialize_cdr(msg, 'smart_msgs/msg/RobotLink'))


def path_cdr(store, stamp_ns: int, points: list[tuple[float, float]]) -> bytes:
    t = store.types
    h = header(store, stamp_ns)
    poses = [t['geometry_msgs/msg/PoseStamped'](
        header=h, pose=t['geometry_msgs/msg/Pose'](position=t['geometry_msgs/msg/Point'](x=x, y=y, z=0.0),
                                                   orientation=t['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0,
                                                                                                 z=0.0, w=1.0)))
             for x, y in points]
    return bytes(store.serialize_cdr(t['nav_msgs/msg/Path'](header=h, poses=poses), 'nav_msgs/msg/Path'))


def image_cdr(store, stamp_ns: int, encoding: str = 'bgr8') -> bytes:
    """A 128 x 72 image of one grey level (``stamp_ns % 251``)."""
    channels = {'bgr8': 3, 'rgb8': 3, 'mono8': 1, '16UC1': 2}[encoding]
    pixels = np.full((72, 128 * channels), stamp_ns % 251, dtype=np.uint8)
    img = store.types['sensor_msgs/msg/Image'](header=header(store, stamp_ns, 'camera'), height=72, width=128,
                                               encoding=encoding, is_bigendian=0, step=128 * channels,
                                               data=pixels.reshape(-1))
    return bytes(store.serialize_cdr(img, 'sensor_msgs/msg/Image'))


TYPES = {topics.WORLD: 'smart_msgs/msg/WorldState', topics.TASKS: 'smart_msgs/msg/TaskState',
         topics.IMAGE: 'sensor_msgs/msg/Image',
         topics.IMAGE_COMPRESSED: 'sensor_msgs/msg/CompressedImage'}


def topic_type(topic: str) -> str:
    """The message type of a sample recording's topic (the robots' topics by their last part)."""
    if topic in TYPES:
        return TYPES[topic]
    return {'path': 'nav_msgs/msg/Path', 'motion': 'smart_msgs/msg/MotionCommand',
            'link': 'smart_msgs/msg/RobotLink'}[topic.rsplit('/', 1)[1]]


def write_recording(store, path: Path, messages: Iterable[tuple[str, int, bytes]], *,
                    qos: dict[str, list[bag.Qos]] | None = None, close: bool = True) -> bag.BagWriter:
    """A recording of ``messages`` (topic, log time ns, CDR bytes); topics declared as they first come."""
    w = bag.BagWriter(path, store, checkpoint_interval=1e9)
    for topic, log_ns, data in messages:
        if topic not in w.topics:
            w.add_topic(topic, topic_type(topic), (qos or {}).get(topic, [bag.Qos()]))
        w.write(topic, log_ns, data)
    if close:
        w.close()
    return w
