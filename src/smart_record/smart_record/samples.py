"""Small serialized messages for tests and benchmarks of recordings (no ROS)."""

from __future__ import annotations

import numpy as np


def world_cdr(store, stamp_ns: int, frame: int, x: float) -> bytes:
    t = store.types
    header = t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](sec=stamp_ns // 10**9,
                                                                               nanosec=stamp_ns % 10**9),
                                      frame_id='arena')
    robot = t['smart_msgs/msg/RobotState'](id=1, kind='robot4l', marker_id=1,
                                           pose=t['geometry_msgs/msg/Pose2D'](x=x, y=0.5, theta=0.1), visible=True,
                                           last_seen=header.stamp)
    world = t['smart_msgs/msg/WorldState'](header=header, robots=[robot], obstacles=[], stale=False,
                                           arena_length=2.0, arena_width=1.5, frame_number=frame,
                                           processing_time=0.01)
    return bytes(store.serialize_cdr(world, 'smart_msgs/msg/WorldState'))


def image_cdr(store, stamp_ns: int) -> bytes:
    t = store.types
    header = t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](sec=stamp_ns // 10**9,
                                                                               nanosec=stamp_ns % 10**9),
                                      frame_id='camera')
    pixels = np.full((72, 128, 3), stamp_ns % 251, dtype=np.uint8)
    img = t['sensor_msgs/msg/Image'](header=header, height=72, width=128, encoding='bgr8', is_bigendian=0,
                                     step=128 * 3, data=pixels.reshape(-1))
    return bytes(store.serialize_cdr(img, 'sensor_msgs/msg/Image'))
