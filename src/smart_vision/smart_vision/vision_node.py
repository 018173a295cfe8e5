"""The vision node: camera images → /smart/world (robots, obstacles), /smart/map, calibration service."""

from __future__ import annotations

import array
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, replace
import math
import os
from pathlib import Path
import statistics
import threading
import time

import cv2
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point32
from nav_msgs.msg import OccupancyGrid
import numpy as np
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from smart_common.arena import load_arena
from smart_common.exceptions import ModelError
from smart_common.paths import config_file
from smart_msgs.msg import Obstacle, RobotState, WorldState
from smart_msgs.srv import GetWorldState
from smart_ros.node_main import run_node
from smart_ros.param_spec import param
from smart_ros.params import ParameterError, declare_config
from smart_vision.calibration import Calibration, load_intrinsics
from smart_vision.exceptions import CalibrationError, VisionError
from smart_vision.handoff import LatestSlot
from smart_vision.image_cdr import CdrImage, parse_image_cdr
from smart_vision.obstacles import OCCUPIED, SegmentationConfig
from smart_vision.pipeline import FrameResult, VisionConfig, VisionPipeline
from smart_vision.robots import load_robot_infos
from smart_vision.world_cdr import ObstacleFields, RobotFields, WorldEncoder

IMAGE_TOPIC = '/smart/camera/image_raw'
COMPRESSED_TOPIC = IMAGE_TOPIC + '/compressed'
WORLD_TOPIC = '/smart/world'
MAP_TOPIC = '/smart/map'
DEBUG_TOPIC = '/smart/vision/debug_image'


def default_calibration_file() -> str:
    """``$ROS_HOME/smart/vision_calibration.yaml`` (ROS_HOME defaults to ~/.ros)."""
    home = os.environ.get('ROS_HOME') or str(Path.home() / '.ros')
    return str(Path(home) / 'smart' / 'vision_calibration.yaml')


@dataclass
class VisionNodeConfig:
    """The vision node's parameters (docs/vision.md); only stale_after may change at run time."""

    robots_file: str = param('', 'robots YAML (marker ids, kinds: marker size and height, footprint); empty = '
                                 'config/robots.yaml of the repository')
    arena_file: str = param('', 'arena YAML (size, grid cell, corner markers, camera position); empty = '
                                'config/arena.yaml of the repository')
    calibration_file: str = param('', 'where the homography is saved and reloaded; empty = '
                                      '$ROS_HOME/smart/vision_calibration.yaml (~/.ros/...)')
    intrinsics_file: str = param('', 'OpenCV camera YAML (camera_matrix, distortion_coefficients); empty = no '
                                     'lens model')
    dictionary: str = param('DICT_4X4_50', 'ArUco dictionary of the markers (any cv2.aruco DICT_* name)')
    stale_after: float = param(0.5, 'time without a frame before /smart/world is published with stale = true',
                               unit='s', range=(0.0, None), min_exclusive=True, read_only=False)
    detect_scale: float = param(0.5, 'markers are found on the image shrunk by this factor, corners refined at '
                                     'full size (1 = off)')
    full_scan_every: int = param(30, 'frames between whole-image scans at full resolution while a robot of the '
                                     'robots file is not tracked (markers too small for the shrunk image); also '
                                     'how long a lost marker is looked for around its last place; 0 = only the '
                                     'first frame', unit='frames')
    scan_every: int = param(10, 'frames between whole-image scans (at detect_scale) while a robot of the robots '
                                'file is not tracked: a robot entering is found within this many frames (sooner '
                                'when the image changes where no robot is); the frames between only look for the '
                                'known markers in small windows; 1 = scan every frame', unit='frames',
                            range=(1, None))
    check_every: int = param(60, 'frames between whole-image scans (at detect_scale) while every robot of the '
                                 'robots file is tracked: they report markers seen twice and unknown ids (a '
                                 'change of the image where no robot is scans at once); 0 = never', unit='frames',
                             range=(0, None))
    segment_every: int = param(10, 'frames between obstacle segmentations while the image does not change '
                                   'outside the robots (a change is segmented at once)', unit='frames',
                               range=(1, None))
    change_every: int = param(2, 'frames between change tests (the image compared with the last tested one '
                                  'outside the robots): a robot or box put into the arena is noticed within this '
                                  'many frames and makes the frame a scan and a segmentation; 1 = every frame',
                              unit='frames', range=(1, None))
    segmentation_mode: str = param('dark', 'obstacles: dark (dark on a light floor) or hsv (colour range)',
                                   choices=('dark', 'hsv'))
    dark_ratio: float = param(0.6, 'dark mode: a cell is an obstacle below this fraction of the local floor '
                                   'brightness', range=(0.0, 1.0), min_exclusive=True)
    background_window: float = param(0.45, 'dark mode: window of the local floor brightness; larger than any '
                                            'obstacle', unit='m', range=(0.0, None), min_exclusive=True)
    hsv_lower: tuple[int, int, int] = param((0, 0, 0), 'hsv mode: lower H, S, V bound (OpenCV ranges: H 0-180)',
                                            range=(0, 255))
    hsv_upper: tuple[int, int, int] = param((180, 255, 80), 'hsv mode: upper H, S, V bound', range=(0, 255))
    min_obstacle_area: float = param(0.0004, 'smaller blobs are noise', unit='m²', range=(0.0, None))
    footprint_margin: float = param(0.015, "added to each robot's footprint radius before it is cleared from the "
                                           'map', unit='m', range=(0.0, None))
    track_gate: float = param(0.05, 'largest centre jump of a tracked obstacle between frames (at least half its '
                                    'size)', unit='m')
    track_max_missed: int = param(5, 'segmentations (see segment_every) an obstacle track survives without a '
                                       'blob', unit='frames')
    image_transport: str = param('raw', 'raw: /smart/camera/image_raw (bgr8, shared memory on the camera\'s host); '
                                        'compressed: /smart/camera/image_raw/compressed (JPEG, for vision on '
                                        'another host than the camera)', choices=('raw', 'compressed'))
    opencv_threads: int = param(1, "OpenCV's worker threads in this process (cv2.setNumThreads; with "
                                   'camera_vision, for both nodes): 1 = every OpenCV call in the calling thread, '
                                   'the least CPU (a tracking frame is many small calls; a pool splits them for '
                                   'nothing); more = a whole-image scan takes less wall time',
                                range=(1, 64))
    map_confirm_frames: int = param(2, 'a map cell changes only after this many segmentations in a row disagree '
                                       '(a change in the image is segmented on this many frames; 1 = no filter)',
                                    unit='frames')


def _stamp_of(t: float) -> tuple[int, int]:
    """A time in seconds as a builtin_interfaces/Time's (sec, nanosec)."""
    sec = math.floor(t)
    return sec, min(999_999_999, round((t - sec) * 1e9))


@dataclass(frozen=True)
class _Frame:
    """What the messages built from a frame take from its image message: the header."""

    header: Header


class VisionNode(Node):
    """Finds robots and obstacles in the newest camera image.

    Parameters: the fields of :class:`VisionNodeConfig` (robots_file, arena_file, calibration_file,
    intrinsics_file, dictionary, stale_after, detect_scale, full_scan_every, scan_every,
    check_every, segment_every, change_every, segmentation_mode, dark_ratio, background_window, hsv_lower, hsv_upper,
    min_obstacle_area, footprint_margin, track_gate, track_max_missed,
    map_confirm_frames).

    Subscribes ``/smart/camera/image_raw`` (sensor-data QoS, depth 1: only the
    newest frame is ever processed). Publishes ``/smart/world``
    (smart_msgs/WorldState, reliable depth 1) per frame, and with
    ``stale = true`` at 20 Hz while no frame arrived for ``stale_after``;
    ``/smart/map`` (OccupancyGrid, transient local) when it changes;
    ``/smart/vision/debug_image`` only while subscribed; ``/diagnostics``.
    Services: ``~/calibrate`` (std_srvs/Trigger: recalibrate from the corner
    markers in the latest image, save the file) and ``/smart/world_state``
    (smart_msgs/GetWorldState).

    With ``direct=True`` (in-process use, not a parameter: ``camera_vision``) it subscribes
    to no image: the camera node of the same process hands each frame to
    :meth:`offer_frame` from its capture thread, through a newest-only slot, and a thread of
    this node processes it (and publishes the stale worlds when none comes for
    ``stale_after``). ``on_thread_end(reason)`` is called once if that thread ends without
    :meth:`destroy_node` asking it to.
    """

    def __init__(self, *, direct: bool = False, on_thread_end: Callable[[str], None] | None = None,
                 **kwargs) -> None:
        super().__init__('vision', **kwargs)
        self._direct = direct
        self._on_thread_end = on_thread_end
        # Held while a frame is processed and by the callbacks that read or use the pipeline: in
        # direct mode frames are processed in this node's own thread, the callbacks in the executor's.
        self._lock = threading.Lock()
        self.config: VisionNodeConfig = declare_config(self, VisionNodeConfig)
        cfg = self.config
        cv2.setNumThreads(cfg.opencv_threads)  # process-wide: the camera's (camera_vision) too
        self.arena = load_arena(cfg.arena_file or config_file('arena.yaml'))
        self.robots = load_robot_infos(cfg.robots_file or str(config_file('robots.yaml')))
        intrinsics = load_intrinsics(cfg.intrinsics_file) if cfg.intrinsics_file else None
        self.calibration_file = Path(cfg.calibration_file or default_calibration_file())
        seg = SegmentationConfig(
            mode=cfg.segmentation_mode, dark_ratio=cfg.dark_ratio, background_window=cfg.background_window,
            hsv_lower=cfg.hsv_lower, hsv_upper=cfg.hsv_upper, min_area=cfg.min_obstacle_area,
            footprint_margin=cfg.footprint_margin,
        )
        self.pipeline = VisionPipeline(
            self.arena, self.robots,
            VisionConfig(dictionary=cfg.dictionary, detect_scale=cfg.detect_scale,
                         full_scan_every=cfg.full_scan_every, scan_every=cfg.scan_every,
                         check_every=cfg.check_every,
                         segment_every=cfg.segment_every, change_every=cfg.change_every, segmentation=seg,
                         track_gate=cfg.track_gate, track_max_missed=cfg.track_max_missed,
                         map_confirm_frames=cfg.map_confirm_frames),
            intrinsics=intrinsics,
        )
        self._saved_calibration: Calibration | None = None
        if self.calibration_file.exists():
            try:
                self._saved_calibration = Calibration.load(self.calibration_file, intrinsics)
            except CalibrationError as err:
                self.get_logger().warning(f'ignoring the saved calibration: {err}')
        # Always recalibrate from the corner markers at start; the saved file bridges the gap.
        self.pipeline.request_auto_calibration()

        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        # No QoS-event handlers: each would be two more waitables in the wait set the executor
        # rebuilds on every wake-up, 30+ times a second here (docs/latency.md, vision section).
        quiet_pub = PublisherEventCallbacks(use_default_callbacks=False)
        self._world_pub = self.create_publisher(WorldState, WORLD_TOPIC,
                                                QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE),
                                                event_callbacks=quiet_pub)
        self._map_pub = self.create_publisher(OccupancyGrid, MAP_TOPIC, latched, event_callbacks=quiet_pub)
        self._debug_pub = self.create_publisher(Image, DEBUG_TOPIC, qos_profile_sensor_data,
                                                event_callbacks=quiet_pub)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10, event_callbacks=quiet_pub)
        quiet_sub = SubscriptionEventCallbacks(use_default_callbacks=False)
        image_qos = QoSProfile(depth=1, reliability=qos_profile_sensor_data.reliability,
                               durability=qos_profile_sensor_data.durability)
        if direct:
            pass  # frames come through offer_frame (camera_vision)
        elif cfg.image_transport == 'compressed':
            self.create_subscription(CompressedImage, COMPRESSED_TOPIC, self._compressed_callback, image_qos,
                                     event_callbacks=quiet_sub)
        else:
            # raw: the serialized bytes, read by image_cdr without copying the pixels (docs/latency.md)
            self.create_subscription(Image, IMAGE_TOPIC, self._raw_image_callback, image_qos, raw=True,
                                     event_callbacks=quiet_sub)
        self.create_service(Trigger, '~/calibrate', self._calibrate_callback)
        self.create_service(GetWorldState, '/smart/world_state', self._world_state_callback)
        # Staleness without a timer firing between frames (each executor wake-up costs ~1 ms of CPU
        # here): a watchdog restarted by every frame fires stale_after after the last one, then
        # starts the 20 Hz stale timer, which the next frame stops.
        # In direct mode the frame thread does this itself: it waits for a frame at most that long.
        self._watchdog_period = cfg.stale_after
        if not direct:
            self._watchdog = self.create_timer(cfg.stale_after, self._watchdog_callback)
            self._stale_timer = self.create_timer(0.05, self._stale_callback)
            self._stale_timer.cancel()
        self.create_timer(1.0, self._diagnostics_callback)

        self._world_msg_now = WorldState()
        self._world_msg_now.header.frame_id = 'arena'
        self._world_msg_now.arena_length = self.arena.length
        self._world_msg_now.arena_width = self.arena.width
        self._world_msg_now.robots = [self._robot_msg_blank(r) for r in self.robots]
        # Each frame's world is published as bytes written by world_cdr (rclpy's conversion of the
        # message costs ~10x more); the message itself is built only when asked for (_world).
        self._encoder = WorldEncoder([(o.info.id, o.info.kind, o.info.marker_id) for o in self.pipeline.robots],
                                     self.arena.length, self.arena.width)
        self._world_source: tuple[FrameResult, _Frame, int] | None = None  # the newest world, not built yet
        self._valid = False
        self._frames = 0
        self._last_frame_time: float | None = None
        self._last_image: np.ndarray | None = None
        self._last_result: FrameResult | None = None
        self._bad_frames = 0
        self._image_ages: deque[float] = deque(maxlen=300)  # capture stamp → image taken here, s
        self._decode_times: deque[float] = deque(maxlen=300)  # JPEG decoding, s
        # CPU time (this thread) per frame and stage, s: the callback's own cost, not the executor's.
        self._cpu: dict[str, deque[float]] = {k: deque(maxlen=300)
                                               for k in ('frame', 'take', 'pipeline', 'messages', 'publish')}
        self._cpu_start: float | None = None
        self._modes: dict[str, int] = {}  # frames by how markers were found (tracking, scan, full)
        self._segmented = 0
        self._obstacle_msgs: list[Obstacle] = []
        self._obstacles_version = -1
        self._encoded_obstacles: int | None = None  # obstacles_version whose bytes the encoder holds
        self._last_error = ''
        self._calibration_message = 'not calibrated yet'
        self._started = time.monotonic()
        self._slot: LatestSlot[tuple[np.ndarray, int, str]] = LatestSlot()
        self._thread: threading.Thread | None = None
        if direct:
            self._thread = threading.Thread(target=self._direct_main, name='vision-direct', daemon=True)
            self._thread.start()
        self.get_logger().info(
            f'vision: {len(self.robots)} robots, arena {self.arena.length} x {self.arena.width} m, '
            f'calibration file {self.calibration_file}'
            + (', frames straight from the camera in this process' if direct else '')
        )

    # ------------------------------------------------------------ frames in this process (direct)
    def offer_frame(self, frame: np.ndarray, stamp_ns: int, frame_id: str) -> None:
        """A new camera frame (BGR, capture stamp in ns), from the camera's capture thread; never blocks.

        Made contiguous here (a bottom-up BMP is a reversed view of the snapshot: the one copy,
        as ``image_cdr`` makes for the topic); a frame not taken yet is replaced.
        """
        self._slot.put((np.ascontiguousarray(frame), stamp_ns, frame_id))

    @property
    def frames_dropped(self) -> int:
        """Direct mode: frames replaced in the slot before this node took them."""
        return self._slot.dropped

    def _direct_main(self) -> None:
        from smart_camera.camera_node import set_thread_name

        set_thread_name('vision-direct')  # bench/graph_cpu.py counts this thread apart
        reason = 'vision frame thread ended'
        try:
            self._direct_loop()
        except Exception as err:  # a bug: say so, and let the process exit rather than go quiet
            reason = f'vision frame thread failed: {type(err).__name__}: {err}'
            self.get_logger().fatal(reason)
        if not self._slot.closed and self._on_thread_end is not None:
            self._on_thread_end(reason)

    def _direct_loop(self) -> None:
        while not self._slot.closed:
            last = self._last_frame_time if self._last_frame_time is not None else self._started
            left = last + self.config.stale_after - time.monotonic()
            # Until stale_after after the last frame, then the 20 Hz of the stale worlds.
            item = self._slot.take(left if left > 0 else 0.05)
            if item is None:
                if not self._slot.closed:
                    with self._lock:
                        self._stale_callback()
                continue
            frame, stamp_ns, frame_id = item
            received = time.time()
            with self._lock:
                self._cpu_start = time.thread_time()
                self._image_ages.append(received - stamp_ns * 1e-9)
                header = Header(frame_id=frame_id)
                header.stamp.sec, header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
                self._process(frame, header, f'{frame.shape[1]}x{frame.shape[0]} direct')

    # ------------------------------------------------------------ frames
    @staticmethod
    def image_array(msg: Image) -> np.ndarray:
        """The image as a BGR (or gray) numpy array without copying; VisionError for other encodings."""
        channels = {'bgr8': 3, 'rgb8': 3, 'mono8': 1, 'bgra8': 4, 'rgba8': 4}.get(msg.encoding)
        if channels is None:
            raise VisionError(f'image encoding {msg.encoding!r} not supported (bgr8, rgb8, mono8, bgra8, rgba8)')
        buf = np.frombuffer(msg.data, np.uint8)
        if buf.size < msg.step * msg.height or msg.step < msg.width * channels:
            raise VisionError(f'image {msg.width}x{msg.height} step {msg.step}: only {buf.size} bytes')
        rows = buf[: msg.step * msg.height].reshape(msg.height, msg.step)[:, : msg.width * channels]
        img = rows.reshape(msg.height, msg.width, channels) if channels > 1 else rows
        if msg.encoding == 'rgb8':
            img = cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
        elif msg.encoding == 'bgra8':
            img = cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
        elif msg.encoding == 'rgba8':
            img = cv2.cvtColor(img, cv2.COLOR_RGBA2BGR)
        return img

    def _raw_image_callback(self, data: bytes) -> None:
        """A serialized Image: the header fields parsed, the pixels a view of ``data``."""
        received = time.time()
        self._cpu_start = time.thread_time()
        try:
            view = parse_image_cdr(data)
        except VisionError as err:
            self._bad_frames += 1
            self._last_error = str(err)
            self.get_logger().warning(str(err), throttle_duration_sec=5.0)
            return
        if view is None:  # not little-endian CDR: the usual (copying) way
            self._image_callback(deserialize_message(data, Image))
            return
        self._image_ages.append(received - (view.header.stamp.sec + view.header.stamp.nanosec * 1e-9))
        header = Header(frame_id=view.header.frame_id)
        header.stamp.sec, header.stamp.nanosec = view.header.stamp.sec, view.header.stamp.nanosec
        self._image_callback(replace(view, header=header))

    def _compressed_callback(self, msg: CompressedImage) -> None:
        """A JPEG (or PNG) frame from another host: decoded, then processed as a raw one."""
        received = time.time()
        self._cpu_start = time.thread_time()
        self._image_ages.append(received - (msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9))
        t0 = time.perf_counter()
        image = cv2.imdecode(np.frombuffer(msg.data, np.uint8), cv2.IMREAD_COLOR)
        if image is None:
            self._bad_frames += 1
            self._last_error = f'compressed image ({msg.format!r}, {len(msg.data)} bytes) could not be decoded'
            self.get_logger().warning(self._last_error, throttle_duration_sec=5.0)
            return
        self._decode_times.append(time.perf_counter() - t0)
        self._process(image, msg.header, f'compressed {msg.format}')

    def _image_callback(self, msg: Image | CdrImage) -> None:
        try:
            image = self.image_array(msg)
        except VisionError as err:
            self._bad_frames += 1
            self._last_error = str(err)
            self.get_logger().warning(str(err), throttle_duration_sec=5.0)
            return
        self._process(image, msg.header, f'{msg.width}x{msg.height} {msg.encoding}')

    def _process(self, image: np.ndarray, header: Header, what: str) -> None:
        """One frame (BGR or gray) with its camera header: the pipeline, then world, map, debug image."""
        msg = _Frame(header)
        if self.pipeline.calibration is None and self._saved_calibration is not None:
            saved, self._saved_calibration = self._saved_calibration, None
            if saved.image_size == (image.shape[1], image.shape[0]):
                self.pipeline.set_calibration(saved)
                self._calibration_message = f'loaded {self.calibration_file}'
                self.get_logger().info(f'using the saved calibration {self.calibration_file}')
            else:
                self.get_logger().warning(f'saved calibration is for {saved.image_size}, images are '
                                          f'{image.shape[1]}x{image.shape[0]}: ignored')
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        c_pipeline = time.thread_time()
        try:
            result = self.pipeline.process(image, stamp)
        except (VisionError, cv2.error) as err:  # one bad frame must not end the node
            self._bad_frames += 1
            self._last_error = f'frame {what}: {err}'
            self.get_logger().error(self._last_error, throttle_duration_sec=5.0)
            return
        self._frames += 1
        self._last_frame_time = time.monotonic()
        if not self._direct:
            self._restart_watchdog()
        self._last_image = image
        self._last_result = result
        if result.calibration_event:
            self._calibration_message = result.calibration_event
            if result.calibration_event.startswith('calibrated'):
                self._save_calibration()
                self.get_logger().info(result.calibration_event)
            else:
                self.get_logger().warning(result.calibration_event, throttle_duration_sec=5.0)
        if result.unknown_ids:
            self.get_logger().info(f'unknown marker ids ignored: {sorted(set(result.unknown_ids))}',
                                   throttle_duration_sec=10.0)
        if result.duplicate_ids:
            self.get_logger().warning(f'marker ids seen more than once: {result.duplicate_ids}',
                                      throttle_duration_sec=5.0)
        c_messages = time.thread_time()
        world = self._world_bytes(result, msg)
        self._world_source = (result, msg, self._frames)
        self._valid = True
        c_publish = time.thread_time()
        self._world_pub.publish(world)
        if result.grid is not None and result.grid_changed:
            self._map_pub.publish(self._grid_msg(result.grid, msg))
        if self._debug_pub.get_subscription_count() > 0:
            self._debug_pub.publish(self._debug_msg(image, result, msg))
        c_end = time.thread_time()
        self._modes[result.mode] = self._modes.get(result.mode, 0) + 1
        self._segmented += result.segmented
        start = self._cpu_start if self._cpu_start is not None else c_pipeline
        for name, value in (('frame', c_end - start), ('take', c_pipeline - start),
                            ('pipeline', c_messages - c_pipeline), ('messages', c_publish - c_messages),
                            ('publish', c_end - c_publish)):
            self._cpu[name].append(value)
        self._cpu_start = None

    def _save_calibration(self) -> None:
        calib = self.pipeline.calibration
        if calib is None:
            return
        try:
            calib.save(self.calibration_file)
        except OSError as err:
            self.get_logger().error(f'cannot save the calibration to {self.calibration_file}: {err}')

    # ------------------------------------------------------------ messages
    @staticmethod
    def _robot_msg_blank(info) -> RobotState:
        r = RobotState()
        r.id = info.id
        r.kind = info.kind
        r.marker_id = info.marker_id
        return r

    @property
    def _world(self) -> WorldState:
        """The newest world as a message (built from the newest frame's result on first use)."""
        if self._world_source is not None:
            result, image, number = self._world_source
            self._world_source = None
            self._world_msg_now = self._world_msg(result, image, number)
        return self._world_msg_now

    def _world_bytes(self, result: FrameResult, image: _Frame) -> bytes:
        """The serialized world of this frame: what ``_world_msg`` would give, without building it."""
        stamp = image.header.stamp
        robots = []
        for obs in result.robots:
            if obs.last_seen is None:
                robots.append(RobotFields(0.0, 0.0, 0.0, False, 0, 0))
            elif obs.visible:
                robots.append(RobotFields(obs.x, obs.y, obs.theta, True, stamp.sec, stamp.nanosec))
            else:
                robots.append(RobotFields(obs.x, obs.y, obs.theta, False, *_stamp_of(obs.last_seen)))
        if self._encoded_obstacles != result.obstacles_version:
            # Obstacles change only when segmented: their bytes (outlines) are written then.
            self._encoder.set_obstacles([
                ObstacleFields(t.id, t.blob.x, t.blob.y, t.blob.theta, t.blob.size_x, t.blob.size_y, t.blob.area,
                               [(float(px), float(py)) for px, py in t.blob.outline])
                for t in result.obstacles])
            self._encoded_obstacles = result.obstacles_version
        return self._encoder.encode((stamp.sec, stamp.nanosec), robots, self._frames, result.timings['total'])

    def _world_msg(self, result: FrameResult, image: _Frame, frame_number: int) -> WorldState:
        w = WorldState()
        w.header.stamp = image.header.stamp
        w.header.frame_id = 'arena'
        w.arena_length = self.arena.length
        w.arena_width = self.arena.width
        w.frame_number = frame_number
        w.processing_time = result.timings['total']
        for obs in result.robots:
            r = self._robot_msg_blank(obs.info)
            if obs.last_seen is not None:
                r.pose.x, r.pose.y, r.pose.theta = obs.x, obs.y, obs.theta
                if obs.visible:
                    r.last_seen = image.header.stamp
                else:
                    r.last_seen.sec, r.last_seen.nanosec = _stamp_of(obs.last_seen)
            r.visible = obs.visible
            w.robots.append(r)
        if self._obstacles_version != result.obstacles_version:
            # Obstacles change only when segmented: their messages (outlines) are built then.
            self._obstacle_msgs = [self._obstacle_msg(t) for t in result.obstacles]
            self._obstacles_version = result.obstacles_version
        w.obstacles = list(self._obstacle_msgs)
        return w

    @staticmethod
    def _obstacle_msg(track) -> Obstacle:
        b = track.blob
        o = Obstacle()
        o.id = track.id
        o.pose.x, o.pose.y, o.pose.theta = b.x, b.y, b.theta
        o.size_x, o.size_y, o.area = b.size_x, b.size_y, b.area
        o.outline.points = [Point32(x=float(px), y=float(py), z=0.0) for px, py in b.outline]
        return o

    def _grid_msg(self, grid: np.ndarray, image: _Frame) -> OccupancyGrid:
        m = OccupancyGrid()
        m.header.stamp = image.header.stamp
        m.header.frame_id = 'arena'
        m.info.map_load_time = image.header.stamp
        m.info.resolution = float(self.arena.cell)
        m.info.height, m.info.width = int(grid.shape[0]), int(grid.shape[1])
        m.info.origin.orientation.w = 1.0
        cells = (grid.astype(np.int8) * np.int8(OCCUPIED)).tobytes()
        data = array.array('b')
        data.frombytes(cells)
        m.data = data
        return m

    def _debug_msg(self, image: np.ndarray, result: FrameResult, src: _Frame) -> Image:
        canvas = image.copy() if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
        calib = self.pipeline.calibration
        if result.detections:
            cv2.aruco.drawDetectedMarkers(
                canvas, [d.corners.reshape(1, 4, 2).astype(np.float32) for d in result.detections],
                np.array([[d.marker_id] for d in result.detections], np.int32))
        if calib is not None:
            for track in result.obstacles:
                pix = calib.floor_to_pixels(track.blob.outline).astype(np.int32)
                cv2.polylines(canvas, [pix], True, (0, 0, 255), 2)
                cv2.putText(canvas, f'o{track.id}', tuple(int(v) for v in pix[0]), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                            (0, 0, 255), 1)
            for obs in result.robots:
                if not obs.visible:
                    continue
                a = calib.floor_to_pixels(np.array([[obs.x, obs.y]]))[0]
                b = calib.floor_to_pixels(np.array([[obs.x + 0.1 * math.cos(obs.theta),
                                                     obs.y + 0.1 * math.sin(obs.theta)]]))[0]
                cv2.arrowedLine(canvas, tuple(int(v) for v in a), tuple(int(v) for v in b), (0, 200, 0), 2)
                cv2.putText(canvas, f'R{obs.info.id}', (int(a[0]) + 8, int(a[1]) - 8), cv2.FONT_HERSHEY_SIMPLEX,
                            0.6, (0, 160, 0), 2)
        msg = Image()
        msg.header = src.header
        msg.height, msg.width = canvas.shape[:2]
        msg.encoding = 'bgr8'
        msg.step = msg.width * 3
        data = array.array('B')
        data.frombytes(np.ascontiguousarray(canvas).tobytes())
        msg.data = data
        return msg

    # ------------------------------------------------------------ timers, services
    def _restart_watchdog(self) -> None:
        """A frame came: staleness is stale_after away again (no timer fires in between)."""
        if not self._stale_timer.is_canceled():
            self._stale_timer.cancel()
        if self._watchdog_period != self.config.stale_after:  # changed at run time
            self.destroy_timer(self._watchdog)
            self._watchdog_period = self.config.stale_after
            self._watchdog = self.create_timer(self._watchdog_period, self._watchdog_callback)
        else:
            self._watchdog.reset()

    def _watchdog_callback(self) -> None:
        """No frame for stale_after: stale worlds at 20 Hz from now until the next frame."""
        self._watchdog.cancel()
        self._stale_timer.reset()
        self._stale_callback()

    def _stale_callback(self) -> None:
        now = time.monotonic()
        since = None if self._last_frame_time is None else now - self._last_frame_time
        if since is not None and since <= self.config.stale_after:
            return
        if since is None and now - self._started <= self.config.stale_after:
            return
        world = self._world
        world.stale = True
        if not self._valid:
            world.processing_time = 0.0
        self._world_pub.publish(world)

    def _calibrate_callback(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        with self._lock:
            return self._calibrate(response)

    def _calibrate(self, response: Trigger.Response) -> Trigger.Response:
        if self._last_image is None:
            response.success = False
            response.message = 'no camera image received yet'
            return response
        try:
            calib = self.pipeline.calibrate_image(self._last_image)
        except CalibrationError as err:
            response.success = False
            response.message = f'calibration failed, the previous one is kept: {err}'
            return response
        self._save_calibration()
        self._calibration_message = f'calibrated on request, fit error {calib.rms_error * 1000:.2f} mm'
        response.success = True
        response.message = f'{self._calibration_message}; saved to {self.calibration_file}'
        return response

    def _world_state_callback(self, request, response):
        with self._lock:  # the frame thread (direct mode) must not change the result while it is read
            response.valid = self._valid
            response.world = self._world
        return response

    def _diagnostics_callback(self) -> None:
        with self._lock:
            arr = self._diagnostics_msg()
        self._diag_pub.publish(arr)

    def _diagnostics_msg(self) -> DiagnosticArray:
        status = DiagnosticStatus()
        status.name = 'smart/vision'
        status.hardware_id = 'vision'
        stale = (self._world_source is None and self._world_msg_now.stale) or not self._valid
        if self.pipeline.calibration is None:
            status.level = DiagnosticStatus.ERROR
            status.message = f'not calibrated: {self._calibration_message}'
        elif stale:
            status.level = DiagnosticStatus.WARN
            status.message = 'no camera frames (stale)'
        else:
            status.level = DiagnosticStatus.OK
            status.message = 'tracking'
        res = self._last_result
        visible = [str(o.info.id) for o in (res.robots if res else []) if o.visible]
        status.values = [
            KeyValue(key='frames', value=str(self._frames)),
            KeyValue(key='calibration', value=self._calibration_message),
            KeyValue(key='visible_robots', value=','.join(visible)),
            KeyValue(key='obstacles', value=str(len(res.obstacles) if res else 0)),
            KeyValue(key='unknown_markers_seen', value=str(self.pipeline.unknown_count)),
            KeyValue(key='duplicate_markers_seen', value=str(self.pipeline.duplicate_count)),
            KeyValue(key='bad_frames', value=str(self._bad_frames)),
            KeyValue(key='last_error', value=self._last_error),
            KeyValue(key='last_processing_ms', value=f'{res.timings["total"] * 1000:.2f}' if res else ''),
        ]
        if self._image_ages:
            status.values.append(KeyValue(key='capture_to_image_taken_ms',
                                          value=f'{statistics.median(self._image_ages) * 1000:.2f}'))
        for name, values in self._cpu.items():
            if values:
                status.values.append(KeyValue(key=f'cpu_{name}_ms', value=f'{statistics.median(values) * 1000:.2f}'))
        if self._cpu['frame']:  # the mean counts the scans and segmentations the median hides
            status.values.append(KeyValue(key='cpu_frame_mean_ms',
                                          value=f'{statistics.fmean(self._cpu["frame"]) * 1000:.2f}'))
        for mode in ('tracking', 'scan', 'full'):
            status.values.append(KeyValue(key=f'frames_{mode}', value=str(self._modes.get(mode, 0))))
        status.values.append(KeyValue(key='frames_segmented', value=str(self._segmented)))
        if self._decode_times:
            status.values.append(KeyValue(key='jpeg_decode_ms',
                                          value=f'{statistics.median(self._decode_times) * 1000:.2f}'))
        if self._direct:
            status.values += [KeyValue(key='image_source', value='direct'),
                              KeyValue(key='frames_dropped_direct', value=str(self._slot.dropped))]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [status]
        return arr

    def destroy_node(self) -> None:
        self._slot.close()
        if self._thread is not None and self._thread.is_alive():
            self._thread.join(timeout=5.0)
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node('vision', VisionNode, (VisionError, ParameterError, ModelError), args=args)


if __name__ == '__main__':
    raise SystemExit(main())
