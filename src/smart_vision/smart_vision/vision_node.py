"""The vision node: camera images → /smart/world (robots, obstacles), /smart/map, calibration service.

A shell over the parts its constructor builds, each in its own module: the pipeline
(``pipeline``), the calibration file (``calibration_keeper``), the one staleness verdict
(``staleness``), the messages (``world_msgs``), the counters of its diagnostics
(``frame_stats``) and, in direct mode, the frame thread (``handoff``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
import threading
import time

import cv2
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import OccupancyGrid
import numpy as np
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from smart_common import topics
from smart_common.arena import load_arena
from smart_common.exceptions import ModelError
from smart_common.paths import config_file
from smart_common.reasons import Reason
from smart_msgs.msg import WorldState
from smart_msgs.srv import GetWorldState
from smart_ros.node_main import run_node
from smart_ros.params import ParameterError, declare_config
from smart_ros.records import seconds
from smart_vision.calibration import load_intrinsics
from smart_vision.calibration_health import STATUS_NAME as CALIBRATION_STATUS
from smart_vision.calibration_keeper import CalibrationKeeper
from smart_vision.config import VisionNodeConfig, calibration_path, camera_pose_path, intrinsics_path
from smart_vision.exceptions import VisionError
from smart_vision.frame_stats import FrameStats
from smart_vision.handoff import FrameThread
from smart_vision.image_cdr import CdrImage, image_array, parse_image_cdr
from smart_vision.pipeline import FrameResult, VisionPipeline
from smart_vision.robots import load_robot_infos
from smart_vision.staleness import STALE_PERIOD, Staleness
from smart_vision.world_msgs import WorldMessages, debug_msg

__all__ = ['VisionNode', 'VisionNodeConfig', 'main']

DirectFrame = tuple[np.ndarray, int, str]  # (BGR frame, capture stamp ns, frame_id) from the camera's thread
DIAGNOSTICS_PERIOD = 1.0  # s between /diagnostics
IDLE_DIAGNOSTICS_PERIOD = 5.0  # s between them while the arena is idle and the world fresh: nothing changes


class VisionNode(Node):
    """Finds robots and obstacles in the newest camera image.

    Parameters: the fields of :class:`VisionNodeConfig` (docs/vision.md), taken whole by the
    pipeline; only ``stale_after`` may change at run time.

    Subscribes ``/smart/camera/image_raw`` (sensor-data QoS, depth 1: only the
    newest frame is ever processed). Publishes ``/smart/world``
    (smart_msgs/WorldState, reliable depth 1) per frame, and with
    ``stale = true`` at 20 Hz while no frame arrived for ``stale_after``;
    ``/smart/map`` (OccupancyGrid, transient local) when it changes;
    ``/smart/vision/debug_image`` only while subscribed; ``/diagnostics``.
    Services: ``~/calibrate`` (std_srvs/Trigger: recalibrate from the corner
    markers in the latest image, save the file and, with lens intrinsics, the
    camera pose file; the message carries the figures) and ``/smart/world_state``
    (smart_msgs/GetWorldState). ``/diagnostics`` has two statuses: ``smart/vision``
    and ``vision: calibration`` (corner markers missing, reprojection error, lens,
    camera moved, camera pose), the latter also at once when its verdict changes.

    With ``direct=True`` (in-process use, not a parameter: ``camera_vision``) it subscribes
    to no image: the camera node of the same process hands each frame to
    :meth:`offer_frame` from its capture thread, through a newest-only slot, and a thread of
    this node processes it (and publishes the stale worlds when none comes for
    ``stale_after``). ``on_thread_end(reason)`` is called once if that thread ends without
    :meth:`destroy_node` asking it to. ``on_idle(longest)`` is called from that thread when
    the arena becomes idle (``FrameResult.idle``: nothing moved for a second) with the longest
    gap between frames vision can take without going stale (a third of ``stale_after``), and
    with None on the first frame where something moved again: the camera paces itself by it
    (``CameraNode.set_idle``).
    """

    def __init__(self, *, direct: bool = False, on_thread_end: Callable[[str], None] | None = None,
                 on_idle: Callable[[float | None], None] | None = None, **kwargs) -> None:
        super().__init__('vision', **kwargs)
        self._on_thread_end = on_thread_end
        self._on_idle = on_idle
        self._idle = False  # what on_idle was last told
        # Held while a frame is processed and by the callbacks that read or use the pipeline: in
        # direct mode frames are processed in this node's own thread, the callbacks in the executor's.
        self._lock = threading.Lock()
        self.config: VisionNodeConfig = declare_config(self, VisionNodeConfig)
        cfg = self.config
        cv2.setNumThreads(cfg.opencv_threads)  # process-wide: the camera's (camera_vision) too
        self.arena = load_arena(cfg.arena_file or config_file('arena.yaml'))
        self.robots = load_robot_infos(cfg.robots_file or str(config_file('robots.yaml')))
        lens_file = intrinsics_path(cfg)
        intrinsics = load_intrinsics(lens_file) if lens_file is not None else None
        self.pipeline = VisionPipeline(self.arena, self.robots, cfg, intrinsics=intrinsics)
        self.calibration = CalibrationKeeper(calibration_path(cfg), intrinsics, camera_pose_path(cfg), lens_file)
        for note in self.calibration.load():
            self.get_logger().warning(note)
        self._health_sent = -1  # the calibration verdict (CalibrationHealth.version) last sent on /diagnostics
        # Always recalibrate from the corner markers at start; the saved file bridges the gap.
        self.pipeline.request_auto_calibration()
        self.staleness = Staleness(cfg, time.monotonic())
        self.messages = WorldMessages(self.arena, [o.info for o in self.pipeline.robots])  # the worlds' order
        self.stats = FrameStats()
        self._last_image: np.ndarray | None = None  # for ~/calibrate
        self._last_result: FrameResult | None = None
        self._cpu_start: float | None = None  # thread time when the frame's message was taken
        self._create_publishers()
        self._diag_timer = self.create_timer(DIAGNOSTICS_PERIOD, self._diagnostics_callback)
        self._frames: FrameThread[DirectFrame] | None = None
        if direct:
            self._start_frame_thread()
        else:
            self._subscribe_images()
        self.create_service(Trigger, '~/calibrate', self._calibrate_callback)
        self.create_service(GetWorldState, topics.WORLD_STATE, self._world_state_callback)
        self.get_logger().info(
            f'vision: {len(self.robots)} robots, arena {self.arena.length} x {self.arena.width} m, '
            f'calibration file {self.calibration.path}, '
            + (f'lens intrinsics {lens_file}' if lens_file is not None else 'no lens intrinsics')
            + (', frames straight from the camera in this process' if direct else '')
        )

    def _create_publishers(self) -> None:
        # No QoS-event handlers: each would be two more waitables in the wait set the executor
        # rebuilds on every wake-up, 30+ times a second here (docs/latency.md, vision section).
        quiet = PublisherEventCallbacks(use_default_callbacks=False)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._world_pub = self.create_publisher(WorldState, topics.WORLD,
                                                QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE),
                                                event_callbacks=quiet)
        self._map_pub = self.create_publisher(OccupancyGrid, topics.MAP, latched, event_callbacks=quiet)
        self._debug_pub = self.create_publisher(Image, topics.VISION_DEBUG_IMAGE, qos_profile_sensor_data,
                                                event_callbacks=quiet)
        self._diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10, event_callbacks=quiet)

    def _subscribe_images(self) -> None:
        quiet = SubscriptionEventCallbacks(use_default_callbacks=False)
        image_qos = QoSProfile(depth=1, reliability=qos_profile_sensor_data.reliability,
                               durability=qos_profile_sensor_data.durability)
        if self.config.image_transport == 'compressed':
            self.create_subscription(CompressedImage, topics.IMAGE_COMPRESSED, self._compressed_callback, image_qos,
                                     event_callbacks=quiet)
        else:
            # raw: the serialized bytes, read by image_cdr without copying the pixels (docs/latency.md)
            self.create_subscription(Image, topics.IMAGE, self._raw_image_callback, image_qos, raw=True,
                                     event_callbacks=quiet)
        # Staleness without a timer firing between frames (each executor wake-up costs ~1 ms of CPU
        # here): a watchdog restarted by every frame fires when the staleness verdict is due, then
        # starts the 20 Hz stale timer, which the next frame stops.
        self._watchdog_period = self.staleness.stale_after
        self._watchdog = self.create_timer(self._watchdog_period, self._watchdog_callback)
        self._stale_timer = self.create_timer(STALE_PERIOD, self._stale_callback)
        self._stale_timer.cancel()

    # ------------------------------------------------------------ frames in this process (direct)
    def _start_frame_thread(self) -> None:
        """Frames from :meth:`offer_frame`, processed in a thread of their own; stale worlds when none comes."""
        from smart_camera.camera_node import set_thread_name

        def quiet() -> None:
            with self._lock:
                self._stale_callback()

        self._frames = FrameThread('vision frame thread', self._direct_frame, quiet,
                                   lambda: self.staleness.wait(time.monotonic()), self._frame_thread_ended,
                                   lambda: set_thread_name('vision-direct'))  # bench/graph_cpu.py counts it apart
        self._frames.start()

    def offer_frame(self, frame: np.ndarray, stamp_ns: int, frame_id: str) -> None:
        """A new camera frame (BGR, capture stamp in ns), from the camera's capture thread; never blocks.

        Made contiguous here (a bottom-up BMP is a reversed view of the snapshot: the one copy,
        as ``image_cdr`` makes for the topic); a frame not taken yet is replaced.
        """
        if self._frames is not None:
            self._frames.put((np.ascontiguousarray(frame), stamp_ns, frame_id))

    def _direct_frame(self, item: DirectFrame) -> None:
        frame, stamp_ns, frame_id = item
        received = time.time()
        with self._lock:
            self._cpu_start = time.thread_time()
            self.stats.image_ages.append(received - stamp_ns * 1e-9)
            header = Header(frame_id=frame_id)
            header.stamp.sec, header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
            self._process(frame, header, f'{frame.shape[1]}x{frame.shape[0]} direct')

    def _frame_thread_ended(self, reason: str) -> None:
        if not self.context.ok():
            return  # shut down under it (Ctrl-C, SIGTERM): its last publish failed for that, not a fault
        if 'failed' in reason:
            self.get_logger().fatal(reason)
        if self._on_thread_end is not None:
            self._on_thread_end(reason)

    # ------------------------------------------------------------ frames from the topic
    def _raw_image_callback(self, data: bytes) -> None:
        """A serialized Image: the header fields parsed, the pixels a view of ``data``."""
        received = time.time()
        self._cpu_start = time.thread_time()
        try:
            view = parse_image_cdr(data)
        except VisionError as err:
            self._bad_frame(str(err))
            return
        if view is None:  # not little-endian CDR: the usual (copying) way
            self._image_callback(deserialize_message(data, Image))
            return
        self.stats.image_ages.append(received - seconds(view.header.stamp))
        header = Header(frame_id=view.header.frame_id)
        header.stamp.sec, header.stamp.nanosec = view.header.stamp.sec, view.header.stamp.nanosec
        self._image_callback(replace(view, header=header))

    def _compressed_callback(self, msg: CompressedImage) -> None:
        """A JPEG (or PNG) frame from another host: decoded, then processed as a raw one."""
        received = time.time()
        self._cpu_start = time.thread_time()
        self.stats.image_ages.append(received - seconds(msg.header.stamp))
        t0 = time.perf_counter()
        image = cv2.imdecode(np.frombuffer(msg.data, np.uint8), cv2.IMREAD_COLOR)
        if image is None:
            self._bad_frame(f'compressed image ({msg.format!r}, {len(msg.data)} bytes) could not be decoded')
            return
        self.stats.decode_times.append(time.perf_counter() - t0)
        self._process(image, msg.header, f'compressed {msg.format}')

    def _image_callback(self, msg: Image | CdrImage) -> None:
        try:
            image = image_array(msg)
        except VisionError as err:
            self._bad_frame(str(err))
            return
        self._process(image, msg.header, f'{msg.width}x{msg.height} {msg.encoding}')

    def _bad_frame(self, error: str) -> None:
        self.stats.bad(error)
        self.get_logger().warning(error, throttle_duration_sec=5.0)

    # ------------------------------------------------------------ one frame
    def _process(self, image: np.ndarray, header: Header, what: str) -> None:
        """One frame (BGR or gray) with its camera header: the pipeline, then world, map, debug image."""
        saved = self.calibration.use_saved(self.pipeline, (image.shape[1], image.shape[0]))
        if saved is not None:
            (self.get_logger().info if saved[0] else self.get_logger().warning)(saved[1])
        c_pipeline = time.thread_time()
        try:
            result = self.pipeline.process(image, seconds(header.stamp))
        except (VisionError, cv2.error) as err:  # one bad frame must not end the node
            self.stats.bad(f'frame {what}: {err}')
            self.get_logger().error(self.stats.last_error, throttle_duration_sec=5.0)
            return
        self.staleness.frame(time.monotonic())
        if self._frames is None:
            self._restart_watchdog()
        self._last_image = image
        self._last_result = result
        self._log_events(result)
        self._tell_idle(result.idle)
        if result.health_version != self._health_sent:
            self._calibration_changed()
        c_messages = time.thread_time()
        world = self.messages.frame_bytes(result, header, self.stats.frames + 1)
        c_publish = time.thread_time()
        self._world_pub.publish(world)
        if result.grid is not None and result.grid_changed:
            self._map_pub.publish(self.messages.grid_msg(result.grid, header))
        if self._debug_pub.get_subscription_count() > 0:
            self._debug_pub.publish(debug_msg(image, result, self.pipeline.calibration, header))
        c_end = time.thread_time()
        start = self._cpu_start if self._cpu_start is not None else c_pipeline
        self._cpu_start = None
        self.stats.processed(result, {'frame': c_end - start, 'take': c_pipeline - start,
                                      'pipeline': c_messages - c_pipeline, 'messages': c_publish - c_messages,
                                      'publish': c_end - c_publish})

    def _log_events(self, result: FrameResult) -> None:
        """What the frame changed in the calibration, and the markers it could not use."""
        if result.calibration_event:
            event = result.calibration_event
            error = self.calibration.calibrated(event, self.pipeline.calibration)
            if error:
                self.get_logger().error(error)
            if event.startswith('calibrated'):
                self.get_logger().info(event)
            else:
                self.get_logger().warning(event, throttle_duration_sec=5.0)
        if result.unknown_ids:
            self.get_logger().info(f'unknown marker ids ignored: {sorted(set(result.unknown_ids))}',
                                   throttle_duration_sec=10.0)
        if result.duplicate_ids:
            self.get_logger().warning(f'marker ids seen more than once: {result.duplicate_ids}',
                                      throttle_duration_sec=5.0)

    def _calibration_changed(self) -> None:
        """The calibration's verdict changed (a corner marker missing or back, the camera moved, ...): say it now.

        Logged and sent on /diagnostics at once, not at the next diagnostics period (up to 5 s while idle).
        """
        self._health_sent = self.pipeline.health.version
        status = self.pipeline.health.status()
        log = self.get_logger()
        if status.level == 0:  # one call per severity: rclpy refuses two severities from one line
            log.info(f'calibration: {status.message}')
        elif status.level == 1:
            log.warning(f'calibration: {status.message}')
        else:
            log.error(f'calibration: {status.message}')
        self._diag_pub.publish(self._diagnostics_msg())

    # ------------------------------------------------------------ idle
    def _tell_idle(self, idle: bool, why: str = 'something moves') -> None:
        """When the arena's idleness changes: ``on_idle``, and diagnostics every 5 s while idle (1 s else).

        Not from ``/smart/tasks`` too (a task starting before its robot moves): the supervisor
        publishes ~13 task states a second with nine robots walking, and each executor wake-up
        to take one cost camera_vision ~1 ms of CPU (1.6 % of a core); the first frame where
        the robot moves ends the idle pace instead, one idle frame (0.1 s) later at most.
        """
        if idle == self._idle:
            return
        self._idle = idle
        self._diag_timer.timer_period_ns = int(1e9 * (IDLE_DIAGNOSTICS_PERIOD if idle else DIAGNOSTICS_PERIOD))
        if self._on_idle is None:
            return
        self._on_idle(self.staleness.longest_gap() if idle else None)
        self.get_logger().info('the arena is idle: the camera slows down' if idle
                               else f'{why}: the camera at its full rate')

    # ------------------------------------------------------------ staleness
    def _restart_watchdog(self) -> None:
        """A frame came: the verdict is stale_after away again (no timer fires in between)."""
        if not self._stale_timer.is_canceled():
            self._stale_timer.cancel()
        if self._watchdog_period != self.staleness.stale_after:  # changed at run time
            self.destroy_timer(self._watchdog)
            self._watchdog_period = self.staleness.stale_after
            self._watchdog = self.create_timer(self._watchdog_period, self._watchdog_callback)
        else:
            self._watchdog.reset()

    def _watchdog_callback(self) -> None:
        """No frame for stale_after: stale worlds at 20 Hz from now until the next frame."""
        self._watchdog.cancel()
        self._stale_timer.reset()
        self._stale_callback()

    def _stale_callback(self) -> None:
        if self.staleness.stale(time.monotonic()):
            self._world_pub.publish(self.messages.stale_world())
            self._tell_idle(False, 'no camera frames (stale)')  # the status changed

    # ------------------------------------------------------------ services, diagnostics
    def _calibrate_callback(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        with self._lock:
            try:
                note = self.calibration.reload_intrinsics(self.pipeline, intrinsics_path(self.config))
            except VisionError as err:
                response.success, response.message = False, f'the new lens intrinsics cannot be used: {err}'
                return response
            if note:
                self.get_logger().info(note)
            response.success, response.message = self.calibration.recalibrate(self.pipeline, self._last_image)
            if note:
                response.message = f'{note}; {response.message}'
        return response

    def _world_state_callback(self, request, response):
        with self._lock:  # the frame thread (direct mode) must not change the result while it is read
            response.valid = self.messages.valid
            response.world = self.messages.world()
        return response

    def _diagnostics_callback(self) -> None:
        with self._lock:
            arr = self._diagnostics_msg()
            health = self.pipeline.health.status()
        if health.level > 0:  # what is wrong, in the log too (a change is logged at once: _calibration_changed)
            self.get_logger().warning(f'calibration: {health.message}', throttle_duration_sec=10.0)
        self._diag_pub.publish(arr)

    def _diagnostics_msg(self) -> DiagnosticArray:
        health = self.pipeline.health.status()
        status = DiagnosticStatus(name='smart/vision', hardware_id='vision')
        if self.pipeline.calibration is None:
            status.level = DiagnosticStatus.ERROR
            status.message = f'not calibrated: {self.calibration.message}'
        elif health.reason != Reason.OK:
            status.level = DiagnosticStatus.ERROR
            status.message = f'robots not placed: {health.message}'
        elif not self.staleness.has_frame or self.staleness.stale(time.monotonic()):
            status.level = DiagnosticStatus.WARN
            status.message = 'no camera frames (stale)'
        else:
            status.level = DiagnosticStatus.OK
            status.message = 'tracking'
        res = self._last_result
        values = [
            ('frames', str(self.stats.frames)),
            ('calibration', self.calibration.message),
            ('visible_robots', ','.join(str(o.info.id) for o in (res.robots if res else []) if o.visible)),
            ('obstacles', str(len(res.obstacles) if res else 0)),
            ('unknown_markers_seen', str(self.pipeline.unknown_count)),
            ('duplicate_markers_seen', str(self.pipeline.duplicate_count)),
            ('bad_frames', str(self.stats.bad_frames)),
            ('last_error', self.stats.last_error),
            ('last_processing_ms', f'{res.timings["total"] * 1000:.2f}' if res else ''),
            *self.stats.values(),
        ]
        if self._frames is not None:
            values += [('image_source', 'direct'), ('frames_dropped_direct', str(self._frames.slot.dropped))]
        status.values = [KeyValue(key=k, value=v) for k, v in values]
        calibration = DiagnosticStatus(name=CALIBRATION_STATUS, hardware_id='vision', message=health.message)
        calibration.level = (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR)[health.level]
        calibration.values = [KeyValue(key=k, value=v) for k, v in health.values]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [status, calibration]
        return arr

    def destroy_node(self) -> None:
        if self._frames is not None:
            self._frames.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node('vision', VisionNode, (VisionError, ParameterError, ModelError), args=args)


if __name__ == '__main__':
    raise SystemExit(main())
