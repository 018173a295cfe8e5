"""The messages the vision node publishes, built from a frame's result: world, map, debug image.

Each frame's world goes out as CDR bytes written by :mod:`smart_vision.world_cdr` (rclpy's
conversion of the message costs ~10x more); the ``WorldState`` message itself is built only
when asked for (the ``/smart/world_state`` service, a stale world), from the newest frame.
Obstacles change only when segmented: their bytes and messages are made then, from the
product's obstacle record (``smart_common.records.Obstacle``).
"""

from __future__ import annotations

import array
import math

import cv2
from geometry_msgs.msg import Point32
from nav_msgs.msg import OccupancyGrid
import numpy as np
from sensor_msgs.msg import Image
from std_msgs.msg import Header

from smart_common.arena import ArenaConfig
from smart_common.reasons import Reason
from smart_common.records import Obstacle
from smart_msgs.msg import Obstacle as ObstacleMsg
from smart_msgs.msg import RobotState, WorldState
from smart_ros.records import sec_nanosec, time_msg
from smart_vision.calibration import Calibration
from smart_vision.obstacles import OCCUPIED
from smart_vision.pipeline import FrameResult, RobotObservation
from smart_vision.robots import RobotInfo
from smart_vision.world_cdr import RobotFields, WorldEncoder

FRAME_ID = 'arena'


class WorldMessages:
    """The world of the newest frame, as bytes at once and as a message on demand.

    ``valid``: a frame has been processed (before that, the world is every robot unseen).
    While a frame's ``reason`` is not OK (CAMERA_NOT_CALIBRATED: vision cannot place robots) every
    robot goes out not visible, with the last pose and time it was seen while the calibration held,
    and the world carries the reason.
    """

    def __init__(self, arena: ArenaConfig, robots: list[RobotInfo]) -> None:
        self.arena = arena
        self.valid = False
        self._encoder = WorldEncoder([(r.id, r.kind, r.marker_id) for r in robots], arena.length, arena.width,
                                     FRAME_ID)
        self._msg = self._blank_world()
        self._msg.robots = [_robot_msg(r) for r in robots]
        self._pending: tuple[FrameResult, Header, int] | None = None  # the newest world, not built yet
        self._version = -1  # obstacles_version of the obstacles below
        self._obstacles: list[Obstacle] = []
        self._obstacle_msgs: list[ObstacleMsg] = []
        self._msgs_version = -1  # obstacles_version of the messages
        # Per robot the last pose published visible (x, y, theta, capture time): what a robot not placed shows.
        self._placed: list[tuple[float, float, float, float] | None] = [None] * len(robots)

    def frame_bytes(self, result: FrameResult, header: Header, frame_number: int) -> bytes:
        """The serialized world of this frame: what :meth:`world` would give, without building it."""
        stamp = header.stamp
        robots = []
        for k, obs in enumerate(result.robots):
            x, y, theta, seen, visible = self._shown(k, obs, result.reason)
            if seen is None:
                robots.append(RobotFields(0.0, 0.0, 0.0, False, 0, 0))
            elif visible:
                robots.append(RobotFields(x, y, theta, True, stamp.sec, stamp.nanosec))
            else:
                robots.append(RobotFields(x, y, theta, False, *sec_nanosec(seen)))
        if self._version != result.obstacles_version:
            self._obstacles = [t.obstacle() for t in result.obstacles]  # their messages: when asked for
            self._encoder.set_obstacles(self._obstacles)
            self._version = result.obstacles_version
        self._pending = (result, header, frame_number)
        self.valid = True
        return self._encoder.encode((stamp.sec, stamp.nanosec), robots, frame_number, result.timings['total'],
                                    reason=int(result.reason))

    def _shown(self, k: int, obs: RobotObservation, reason: int
               ) -> tuple[float, float, float, float | None, bool]:
        """What the world says of robot ``k``: x, y, theta, when last seen (None: never), visible.

        A pose counts as seen only while the calibration holds (``reason`` OK); otherwise the last
        one that did is shown, not visible.
        """
        if reason == Reason.OK and obs.last_seen is not None:
            if obs.visible:
                self._placed[k] = (obs.x, obs.y, obs.theta, obs.last_seen)
            return obs.x, obs.y, obs.theta, obs.last_seen, obs.visible
        placed = self._placed[k]
        if placed is None:
            return 0.0, 0.0, 0.0, None, False
        return placed[0], placed[1], placed[2], placed[3], False

    def world(self) -> WorldState:
        """The newest world as a message (built from the newest frame's result on first use)."""
        if self._pending is not None:
            result, header, number = self._pending
            self._pending = None
            self._msg = self._world_msg(result, header, number)
        return self._msg

    def stale_world(self) -> WorldState:
        """The newest world marked stale (no frame for stale_after); processing time 0 before any frame."""
        world = self.world()
        world.stale = True
        if not self.valid:
            world.processing_time = 0.0
        return world

    def _blank_world(self) -> WorldState:
        w = WorldState()
        w.header.frame_id = FRAME_ID
        w.arena_length = self.arena.length
        w.arena_width = self.arena.width
        return w

    def _world_msg(self, result: FrameResult, header: Header, frame_number: int) -> WorldState:
        w = self._blank_world()
        w.header.stamp = header.stamp
        w.frame_number = frame_number
        w.processing_time = result.timings['total']
        w.reason = int(result.reason)
        for k, obs in enumerate(result.robots):
            r = _robot_msg(obs.info)
            x, y, theta, seen, visible = self._shown(k, obs, result.reason)
            if seen is not None:
                r.pose.x, r.pose.y, r.pose.theta = x, y, theta
                r.last_seen = header.stamp if visible else time_msg(seen)
            r.visible = visible
            w.robots.append(r)
        if self._msgs_version != self._version:
            self._obstacle_msgs = [_obstacle_msg(o) for o in self._obstacles]
            self._msgs_version = self._version
        w.obstacles = list(self._obstacle_msgs)
        return w

    # ------------------------------------------------------------ map, debug image
    def grid_msg(self, grid: np.ndarray, header: Header) -> OccupancyGrid:
        """``/smart/map``: 0 free / 100 obstacle, row 0 at y = 0, stamped with the frame."""
        m = OccupancyGrid()
        m.header.stamp = header.stamp
        m.header.frame_id = FRAME_ID
        m.info.map_load_time = header.stamp
        m.info.resolution = float(self.arena.cell)
        m.info.height, m.info.width = int(grid.shape[0]), int(grid.shape[1])
        m.info.origin.orientation.w = 1.0
        data = array.array('b')
        data.frombytes((grid.astype(np.int8) * np.int8(OCCUPIED)).tobytes())
        m.data = data
        return m


def debug_msg(image: np.ndarray, result: FrameResult, calibration: Calibration | None, header: Header) -> Image:
    """``/smart/vision/debug_image``: the frame with the markers, robot arrows and ids, obstacle outlines."""
    canvas = image.copy() if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    if result.detections:
        cv2.aruco.drawDetectedMarkers(
            canvas, [d.corners.reshape(1, 4, 2).astype(np.float32) for d in result.detections],
            np.array([[d.marker_id] for d in result.detections], np.int32))
    if calibration is not None:
        for track in result.obstacles:
            pix = calibration.floor_to_pixels(track.blob.outline).astype(np.int32)
            cv2.polylines(canvas, [pix], True, (0, 0, 255), 2)
            cv2.putText(canvas, f'o{track.id}', tuple(int(v) for v in pix[0]), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                        (0, 0, 255), 1)
        for obs in result.robots:
            if not obs.visible:
                continue
            a, b = calibration.floor_to_pixels(np.array([[obs.x, obs.y], [obs.x + 0.1 * math.cos(obs.theta),
                                                                          obs.y + 0.1 * math.sin(obs.theta)]]))
            cv2.arrowedLine(canvas, tuple(int(v) for v in a), tuple(int(v) for v in b), (0, 200, 0), 2)
            cv2.putText(canvas, f'R{obs.info.id}', (int(a[0]) + 8, int(a[1]) - 8), cv2.FONT_HERSHEY_SIMPLEX,
                        0.6, (0, 160, 0), 2)
    msg = Image()
    msg.header = header
    msg.height, msg.width = canvas.shape[:2]
    msg.encoding = 'bgr8'
    msg.step = msg.width * 3
    data = array.array('B')
    data.frombytes(np.ascontiguousarray(canvas).tobytes())
    msg.data = data
    return msg


def _robot_msg(info: RobotInfo) -> RobotState:
    r = RobotState()
    r.id = info.id
    r.kind = info.kind
    r.marker_id = info.marker_id
    return r


def _obstacle_msg(o: Obstacle) -> ObstacleMsg:
    m = ObstacleMsg()
    m.id = o.id
    m.pose.x, m.pose.y, m.pose.theta = o.x, o.y, o.theta
    m.size_x, m.size_y, m.area = o.size_x, o.size_y, o.area
    m.outline.points = [Point32(x=px, y=py, z=0.0) for px, py in o.outline]
    return m
