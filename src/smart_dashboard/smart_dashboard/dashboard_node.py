"""The ``dashboard`` node: the operator's web page (see docs/dashboard.md).

A thin shell around :mod:`smart_dashboard`: it converts ROS messages
into the core's plain types, and turns the page's commands into asynchronous
calls of the supervisor's services. The HTTP server runs on its own asyncio
loop in a thread; its commands reach the executor thread through
:class:`smart_ros.service_bridge.ServiceBridge`, so every ROS call happens
there and none blocks.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
from dataclasses import dataclass, fields
import math
from pathlib import Path
import sys

import cv2
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import OccupancyGrid
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.msg import ParameterDescriptor, ParameterType, SetParametersResult
import rclpy
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import ParameterUninitializedException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Image

from smart_dashboard.calibration import CornerCalibrator
from smart_dashboard.commands import CommandResult, FreeRide, MoveTo, RunTask, Stop
from smart_dashboard.config import default_config_file, default_nets_dir, load_arena
from smart_dashboard.exceptions import DashboardConfigError, DashboardError
from smart_dashboard.model import (
    CostmapView,
    DashboardState,
    DiagView,
    LinkView,
    ObstacleView,
    RobotInfo,
    RobotPose,
    StateConfig,
    TaskView,
    WorldView,
)
from smart_dashboard.nets import NetLibrary
from smart_dashboard.render import RawFrame
from smart_dashboard.server import DashboardApp, DashboardServer, ServerConfig
from smart_msgs.msg import RobotLink, TaskState, WorldState
from smart_msgs.srv import FreeRide as FreeRideSrv
from smart_msgs.srv import MoveTo as MoveToSrv
from smart_msgs.srv import RunTask as RunTaskSrv
from smart_msgs.srv import Stop as StopSrv
from smart_ros.exceptions import ServiceCallError, ServiceTimeoutError, ServiceUnavailableError
from smart_ros.service_bridge import ServiceBridge

_SERVICES = {
    'move_to': (MoveToSrv, '/smart/move_to'),
    'stop': (StopSrv, '/smart/stop'),
    'free_ride': (FreeRideSrv, '/smart/free_ride'),
    'run_task': (RunTaskSrv, '/smart/run_task'),
}


@dataclass(frozen=True)
class DashboardConfig:
    """The dashboard's parameters, read once at start-up."""

    bind_address: str = '127.0.0.1'
    port: int = 8080
    update_rate: float = 20.0
    camera_rate: float = 5.0
    camera_max_width: int = 960
    jpeg_quality: int = 70
    command_timeout: float = 5.0
    snapshot_url: str = ''
    image_topic: str = '/smart/camera/image_raw'
    image_corners: tuple[float, ...] = ()
    corner_markers: bool = True
    pixels_per_metre: float = 0.0
    camera_stale_after: float = 2.0
    world_stale_after: float = 2.0
    task_keep: float = 30.0
    robots_file: str = ''
    arena_file: str = ''
    nets_dir: str = ''


_PARAMS: dict[str, tuple[int, str]] = {
    'bind_address': (ParameterType.PARAMETER_STRING,
                     'Address to serve the page on; 127.0.0.1 = this host only, 0.0.0.0 = every interface.'),
    'port': (ParameterType.PARAMETER_INTEGER, 'HTTP port; 0 = any free port (logged at start-up).'),
    'update_rate': (ParameterType.PARAMETER_DOUBLE, 'Most state pushes per second to each page.'),
    'camera_rate': (ParameterType.PARAMETER_DOUBLE, 'Most camera frames per second to each page.'),
    'camera_max_width': (ParameterType.PARAMETER_INTEGER, 'Frames wider than this (px) are shrunk first.'),
    'jpeg_quality': (ParameterType.PARAMETER_INTEGER, 'JPEG quality of the camera frames, 1-100.'),
    'command_timeout': (ParameterType.PARAMETER_DOUBLE, 'Seconds to wait for a supervisor answer.'),
    'snapshot_url': (ParameterType.PARAMETER_STRING,
                     'Fetch camera frames from this HTTP URL (e.g. the simulator\'s /snapshot.jpg) '
                     'instead of subscribing to image_topic; empty = use the topic.'),
    'image_topic': (ParameterType.PARAMETER_STRING, 'sensor_msgs/Image topic (sensor-data QoS).'),
    'image_corners': (ParameterType.PARAMETER_DOUBLE_ARRAY,
                      'u, v image pixels of the arena corners (0,0) (L,0) (L,W) (0,W); empty = a camera '
                      'straight above camera.position of the arena file.'),
    'corner_markers': (ParameterType.PARAMETER_BOOL,
                       'Find the arena corner markers of the arena file in the camera image and map the view '
                       'with them (a tilted camera); until they are found, and when false, the overhead geometry.'),
    'pixels_per_metre': (ParameterType.PARAMETER_DOUBLE,
                         'Scale of the overhead view; 0 = the arena width + 0.2 m fills the image height.'),
    'camera_stale_after': (ParameterType.PARAMETER_DOUBLE, 'Seconds without a frame before "camera stale".'),
    'world_stale_after': (ParameterType.PARAMETER_DOUBLE, 'Seconds without /smart/world before "world stale".'),
    'task_keep': (ParameterType.PARAMETER_DOUBLE, 'Seconds a finished task stays on the page.'),
    'robots_file': (ParameterType.PARAMETER_STRING, 'Robots YAML; empty = config/robots.yaml.'),
    'arena_file': (ParameterType.PARAMETER_STRING, 'Arena YAML; empty = config/arena.yaml.'),
    'nets_dir': (ParameterType.PARAMETER_STRING, 'Folder of the task nets (PNML); empty = share/smart_control/nets.'),
}


def _validate(name: str, value) -> str | None:
    if name == 'port' and not 0 <= value <= 65535:
        return f'port must be 0-65535, not {value}'
    if name in ('update_rate', 'camera_rate', 'command_timeout', 'camera_stale_after', 'world_stale_after') \
            and not value > 0:
        return f'{name} must be positive, not {value}'
    if name == 'jpeg_quality' and not 1 <= value <= 100:
        return f'jpeg_quality must be 1-100, not {value}'
    if name == 'camera_max_width' and value < 0:
        return f'camera_max_width must be 0 (no limit) or more, not {value}'
    if name in ('pixels_per_metre', 'task_keep') and value < 0:
        return f'{name} must be 0 or more, not {value}'
    if name == 'image_corners' and value and len(value) != 8:
        return f'image_corners needs 8 numbers (u, v of four corners), got {len(value)}'
    return None


def _time(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def load_robot_infos(path: str) -> list[RobotInfo]:
    """Ids, kinds, marker ids and footprints of the robots YAML (via smart_common's loader)."""
    from smart_common.exceptions import ConfigError
    from smart_common.robot_config import load_robots

    try:
        cfg = load_robots(path)
    except ConfigError as err:
        raise DashboardConfigError(str(err)) from err
    return [RobotInfo(r.id, r.kind, r.marker_id, float(r.description.footprint_radius)) for r in cfg.robots]


class DashboardNode(Node):
    """The operator's web page (node name ``dashboard``).

    Parameters: bind_address, port, update_rate, camera_rate, camera_max_width,
    jpeg_quality, command_timeout, snapshot_url, image_topic, image_corners,
    corner_markers, pixels_per_metre, camera_stale_after, world_stale_after, task_keep,
    robots_file, arena_file, nets_dir (see docs/dashboard.md).

    Subscribes: ``/smart/world`` (reliable, depth 1); ``/smart/costmap``
    (reliable, transient local); ``/smart/robot_<id>/path`` (reliable,
    transient local) and ``/smart/robot_<id>/link`` (RobotLink, reliable,
    transient local) per robot of the robots YAML; ``/smart/tasks`` (reliable,
    depth 10); ``/diagnostics``; ``image_topic`` (sensor data, depth 1) only
    while a page is connected and no snapshot_url is set.
    Calls: ``/smart/move_to``, ``/smart/stop``, ``/smart/free_ride``,
    ``/smart/run_task`` (asynchronously).
    Serves: HTTP + WebSocket on bind_address:port once :meth:`start` ran.
    """

    def __init__(self, **kwargs) -> None:
        super().__init__('dashboard', **kwargs)
        self.add_on_set_parameters_callback(self._parameters_callback)
        values = {}
        for f in fields(DashboardConfig):
            ptype, description = _PARAMS[f.name]
            descriptor = ParameterDescriptor(type=ptype, description=description, read_only=True)
            if f.name == 'image_corners':
                try:
                    value = self.declare_parameter(f.name, Parameter.Type.DOUBLE_ARRAY, descriptor).value
                except ParameterUninitializedException:
                    value = None
                values[f.name] = tuple(float(v) for v in (value or ()))
            else:
                values[f.name] = self.declare_parameter(f.name, f.default, descriptor).value
        self.config = DashboardConfig(**values)
        cfg = self.config

        robots_file = cfg.robots_file or str(default_config_file('robots.yaml'))
        arena_file = cfg.arena_file or str(default_config_file('arena.yaml'))
        arena = load_arena(arena_file)
        self.robots = load_robot_infos(robots_file)
        self._files = (robots_file, arena_file)
        self.state = DashboardState(
            self.robots, arena.length, arena.width,
            StateConfig(camera_stale_after=cfg.camera_stale_after, world_stale_after=cfg.world_stale_after,
                        task_keep=cfg.task_keep))
        nets_dir = Path(cfg.nets_dir) if cfg.nets_dir else default_nets_dir()
        calibrator = None
        if cfg.corner_markers and arena.corner_markers and arena.corner_marker_size > 0:
            if not hasattr(cv2.aruco, arena.dictionary):
                raise DashboardConfigError(f'{arena_file}: corner_markers.dictionary: unknown {arena.dictionary!r}')
            calibrator = CornerCalibrator(arena.corner_markers, arena.corner_marker_size, arena.dictionary)
        self.app = DashboardApp(
            ServerConfig(
                bind_address=cfg.bind_address, port=cfg.port, update_rate=cfg.update_rate,
                camera_rate=cfg.camera_rate, camera_max_width=cfg.camera_max_width, jpeg_quality=cfg.jpeg_quality,
                command_timeout=cfg.command_timeout, snapshot_url=cfg.snapshot_url,
                camera_x=arena.camera_x, camera_y=arena.camera_y, pixels_per_metre=cfg.pixels_per_metre,
                image_corners=cfg.image_corners),
            self.state, sink=self, nets=NetLibrary(nets_dir), logger=_LoggerAdapter(self.get_logger()),
            calibrator=calibrator)
        self.server: DashboardServer | None = None

        reliable = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.create_subscription(WorldState, '/smart/world', self._world_callback, reliable)
        self.create_subscription(OccupancyGrid, '/smart/costmap', self._costmap_callback, latched)
        self.create_subscription(TaskState, '/smart/tasks', self._task_callback, 10)
        self.create_subscription(DiagnosticArray, '/diagnostics', self._diagnostics_callback, 10)
        for r in self.robots:
            # No QoS-event handlers on the per-robot topics (waitables rebuilt on every wake-up,
            # see supervisor_node.py).
            self.create_subscription(PathMsg, f'/smart/robot_{r.id}/path',
                                     lambda msg, rid=r.id: self._path_callback(rid, msg), latched,
                                     event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
            self.create_subscription(RobotLink, f'/smart/robot_{r.id}/link', self._link_callback, latched,
                                     event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
        self._image_qos = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                                     reliability=ReliabilityPolicy.BEST_EFFORT,
                                     durability=DurabilityPolicy.VOLATILE)
        self._image_sub = None

        self._service_clients = {name: self.create_client(srv, topic) for name, (srv, topic) in _SERVICES.items()}
        self._bridge = ServiceBridge(self)
        self.create_timer(0.5, self._housekeeping_callback)

    def _parameters_callback(self, params: list[Parameter]) -> SetParametersResult:
        for param in params:
            if param.name in _PARAMS:
                reason = _validate(param.name, param.value)
                if reason is not None:
                    return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ server
    def start(self) -> str:
        """Start serving the page; return its URL."""
        self.server = DashboardServer(self.app)
        self.server.start()
        robots_file, arena_file = self._files
        source = self.config.snapshot_url or self.config.image_topic
        self.get_logger().info(
            f'dashboard at {self.server.url} (robots {[r.id for r in self.robots]} from {robots_file}, '
            f'arena from {arena_file}, camera from {source})')
        return self.server.url

    def destroy_node(self) -> None:
        if self.server is not None:
            self.server.stop()
            self.server = None
        self._bridge.close()
        super().destroy_node()

    # ------------------------------------------------------------------ commands (any thread)
    def submit(self, command) -> concurrent.futures.Future:
        """Call the command's service (never blocks); the future gets its :class:`CommandResult`."""
        result: concurrent.futures.Future = concurrent.futures.Future()
        call = self._bridge.call(
            self._service_clients[command.service], self._request(command), self.config.command_timeout,
            done=lambda done: self._response_callback(command, done, result))
        # The page gave up (its own timeout): a call still waiting in the bridge is not sent.
        result.add_done_callback(lambda f: f.cancelled() and call.cancel())
        return result

    @staticmethod
    def _request(command):
        if isinstance(command, MoveTo):
            return MoveToSrv.Request(robot_id=command.robot_id, x=command.x, y=command.y)
        if isinstance(command, Stop):
            return StopSrv.Request(robot_id=command.robot_id)
        if isinstance(command, FreeRide):
            return FreeRideSrv.Request(robot_id=command.robot_id, primitive=command.primitive, steps=command.steps)
        if isinstance(command, RunTask):
            return RunTaskSrv.Request(name=command.name, robot_ids=list(command.robot_ids), x=command.x, y=command.y)
        raise DashboardError(f'unknown command {command!r}')

    # ------------------------------------------------------------------ executor thread
    @staticmethod
    def _response_callback(command, done: concurrent.futures.Future, result: concurrent.futures.Future) -> None:
        if result.done():
            return
        try:
            response = done.result()
        except ServiceUnavailableError as err:
            answer = CommandResult(False, f'{err} (is the supervisor running?)', error='unavailable')
        except ServiceTimeoutError as err:
            answer = CommandResult(False, str(err), error='timeout')
        except ServiceCallError as err:  # the call failed (shutdown): the page still gets an answer
            answer = CommandResult(False, f'/smart/{command.service} failed: {err}', error='failed')
        else:
            if isinstance(command, Stop):
                answer = CommandResult(bool(response.ok), response.message, reason=int(response.reason))
            else:
                answer = CommandResult(bool(response.accepted), response.message, response.task_id,
                                       reason=int(response.reason))
        with contextlib.suppress(concurrent.futures.InvalidStateError):  # cancelled by the page meanwhile
            result.set_result(answer)

    def _housekeeping_callback(self) -> None:
        self.state.set_services({name: c.service_is_ready() for name, c in self._service_clients.items()})
        want = self.app.wants_camera() and not self.config.snapshot_url
        if want and self._image_sub is None:
            # raw: the executor only copies the serialised bytes; the few frames sent to a page
            # are deserialised in the server's worker thread.
            self._image_sub = self.create_subscription(
                Image, self.config.image_topic, self._image_callback, self._image_qos, raw=True)
        elif not want and self._image_sub is not None:
            self.destroy_subscription(self._image_sub)
            self._image_sub = None

    # ------------------------------------------------------------------ subscriptions
    def _world_callback(self, msg: WorldState) -> None:
        robots = tuple(
            RobotPose(r.id, r.pose.x, r.pose.y, r.pose.theta, r.visible, r.kind, _time(r.last_seen))
            for r in msg.robots)
        obstacles = tuple(
            ObstacleView(o.id, o.pose.x, o.pose.y, o.pose.theta, o.size_x, o.size_y,
                         tuple((p.x, p.y) for p in o.outline.points))
            for o in msg.obstacles)
        self.state.update_world(WorldView(
            _time(msg.header.stamp), robots, obstacles, msg.stale, msg.frame_number,
            msg.arena_length, msg.arena_width))

    def _costmap_callback(self, msg: OccupancyGrid) -> None:
        info = msg.info
        data = bytes(memoryview(_int8_buffer(msg.data)))
        self.state.update_costmap(CostmapView(
            info.width, info.height, info.resolution, info.origin.position.x, info.origin.position.y, data))

    def _path_callback(self, robot_id: int, msg: PathMsg) -> None:
        points = [(p.pose.position.x, p.pose.position.y) for p in msg.poses
                  if math.isfinite(p.pose.position.x) and math.isfinite(p.pose.position.y)]
        self.state.update_path(robot_id, points)

    def _link_callback(self, msg: RobotLink) -> None:
        self.state.update_link(LinkView(
            msg.robot_id, msg.connected, msg.busy, msg.primitive, msg.steps_done, msg.steps_total, msg.sequence,
            msg.queue_depth, msg.bytes_sent, msg.reconnects, msg.refused, msg.last_error))

    def _task_callback(self, msg: TaskState) -> None:
        marking = tuple(zip(msg.places, (int(t) for t in msg.tokens), strict=False))
        self.state.update_task(TaskView(
            msg.task_id, msg.net, tuple(int(i) for i in msg.robot_ids), marking, msg.last_transition,
            msg.state, msg.message))

    def _diagnostics_callback(self, msg: DiagnosticArray) -> None:
        self.state.update_diagnostics(
            DiagView(s.name, int.from_bytes(s.level, 'little') if isinstance(s.level, bytes) else int(s.level),
                     s.message, s.hardware_id)
            for s in msg.status)

    def _image_callback(self, data: bytes) -> None:
        self.app.offer_frame(lambda: _decode_image(data))


def _decode_image(data: bytes) -> RawFrame:
    msg = deserialize_message(data, Image)
    return RawFrame(msg.width, msg.height, msg.encoding, msg.step, msg.data)


def _int8_buffer(data):
    """OccupancyGrid.data (array('b') or a list) as something with the buffer protocol."""
    if isinstance(data, list | tuple):
        import array

        return array.array('b', data)
    return data


class _LoggerAdapter:
    """The node's logger behind the logging.Logger methods the core calls (with %-style arguments)."""

    def __init__(self, logger) -> None:
        self._logger = logger

    def _fmt(self, msg: str, args: tuple) -> str:
        return msg % args if args else msg

    def debug(self, msg: str, *args) -> None:
        self._logger.debug(self._fmt(msg, args))

    def info(self, msg: str, *args) -> None:
        self._logger.info(self._fmt(msg, args))

    def warning(self, msg: str, *args) -> None:
        self._logger.warning(self._fmt(msg, args))

    def error(self, msg: str, *args) -> None:
        self._logger.error(self._fmt(msg, args))


def main(args: list[str] | None = None) -> None:
    rclpy.init(args=args)
    node = None
    try:
        node = DashboardNode()
        node.start()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except DashboardError as err:
        sys.stderr.write(f'dashboard: {err}\n')
        sys.exit(2)
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
