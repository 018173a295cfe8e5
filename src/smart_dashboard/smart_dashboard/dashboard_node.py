"""The ``dashboard`` node: the operator's web page (see docs/dashboard.md).

A thin shell around :mod:`smart_dashboard`: it converts ROS messages
into the core's plain types, and turns the page's commands into asynchronous
calls of the supervisor's services. The HTTP server runs on its own asyncio
loop in a thread; its commands reach the executor thread through
:class:`smart_ros.service_bridge.ServiceBridge`, so every ROS call happens
there and none blocks.

Quiet when nobody looks: the world and the images are subscribed only while a
page is open (the world also for a while after a ``GET /api/state``;
:class:`smart_ros.demand.DemandSubscription`), the services are polled only
while a page is open, and no timer runs otherwise.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
from dataclasses import dataclass
import math
from pathlib import Path

import cv2
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import OccupancyGrid
from nav_msgs.msg import Path as PathMsg
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Image
from std_msgs.msg import String
from std_srvs.srv import Trigger

from smart_common import topics
from smart_common.arena import load_arena
from smart_common.exceptions import ConfigError, ModelError
from smart_common.paths import config_file, data_dir
from smart_dashboard.access import AccessConfig
from smart_dashboard.calibration import CornerCalibrator
from smart_dashboard.commands import SERVICE_OF, CommandResult, FreeRide, MoveTo, RunTask, Stop
from smart_dashboard.exceptions import DashboardConfigError, DashboardError
from smart_dashboard.model import CostmapView, DiagView, RobotInfo, RobotPose, StateConfig, TaskView, WorldView
from smart_dashboard.nets import NetLibrary
from smart_dashboard.recording import RecordingControl, add_routes
from smart_dashboard.render import RawFrame, SerializedImage
from smart_dashboard.server import DashboardApp, DashboardServer, ServerConfig
from smart_dashboard.state import DashboardState
from smart_msgs.msg import RobotLink, TaskNets, TaskState, WorldState
from smart_msgs.srv import FreeRide as FreeRideSrv
from smart_msgs.srv import MoveTo as MoveToSrv
from smart_msgs.srv import RunTask as RunTaskSrv
from smart_msgs.srv import Stop as StopSrv
from smart_ros.access import token_problem
from smart_ros.demand import DemandSubscription
from smart_ros.exceptions import ServiceCallError, ServiceTimeoutError, ServiceUnavailableError
from smart_ros.node_main import run_node
from smart_ros.param_spec import param
from smart_ros.params import ParameterError, declare_config
from smart_ros.records import link_from_msg, nets_from_msg, obstacle_from_msg, seconds
from smart_ros.service_bridge import ServiceBridge

_SERVICES = {'move_to': MoveToSrv, 'stop': StopSrv, 'free_ride': FreeRideSrv, 'run_task': RunTaskSrv}
SERVICES_PERIOD = 1.0  # s between looks at the supervisor's services while a page is open
WORLD_LINGER = 10.0  # s the world stays subscribed after the last page closed (a page that reloads finds it)


def _token_reason(value: str) -> str | None:
    return token_problem(value)


def _corners_reason(value: tuple[float, ...]) -> str | None:
    if value and len(value) != 8:
        return f'needs 8 numbers (u, v of four corners), got {len(value)}'
    return None


@dataclass(frozen=True)
class DashboardConfig:
    """The dashboard's parameters, read once at start-up (docs/dashboard.md)."""

    bind_address: str = param('127.0.0.1', 'address to serve the page on; 127.0.0.1 = this host only, 0.0.0.0 = '
                                           'every interface; anything but 127.0.0.1, ::1 or localhost needs a token')
    token: str = param('', 'access token (at least 16 characters): once in the URL (?token=...), then a cookie, '
                           'or an Authorization: Bearer header; empty = none, allowed only when bound to this host '
                           '(scripts/run.sh generates one)', check=_token_reason)
    public_reads: bool = param(False, 'with a token: the page, its state and the camera without the token '
                                      '(commands still need it)')
    command_rate: float = param(10.0, 'commands per second per client on average (token bucket; stops have their '
                                      'own); over it HTTP 429; 0 = no limit', unit='1/s', range=(0.0, None))
    command_burst: float = param(20.0, 'commands a client may send at once above command_rate (bucket size)',
                                 range=(0.0, None), min_exclusive=True)
    port: int = param(8080, 'HTTP port; 0 = any free port (logged: dashboard at http://...)', range=(0, 65535))
    update_rate: float = param(20.0, 'most state pushes per second to each page', unit='1/s', range=(0.0, None),
                               min_exclusive=True)
    camera_rate: float = param(5.0, 'most camera frames per second to each page (JPEG, only while a page is '
                                    'open)', unit='1/s', range=(0.0, None), min_exclusive=True)
    camera_max_width: int = param(960, 'frames wider than this are shrunk before JPEG encoding; 0 = no limit',
                                  unit='px', range=(0, None))
    jpeg_quality: int = param(70, 'JPEG quality of the camera frames', range=(1, 100))
    command_timeout: float = param(5.0, "time to wait for the supervisor's answer", unit='s', range=(0.0, None),
                                   min_exclusive=True)
    snapshot_url: str = param('', "fetch camera frames (JPEG/BMP) from this HTTP URL (e.g. the simulator's "
                                  '/snapshot.jpg) instead of subscribing to image_topic; empty = use the topic')
    image_topic: str = param(topics.IMAGE, 'sensor_msgs/Image topic (sensor-data QoS; bgr8, rgb8, bgra8, rgba8, '
                                           'mono8)')
    image_corners: tuple[float, ...] = param((), 'u, v image pixels of the arena corners (0,0) (L,0) (L,W) (0,W), '
                                                 'for a tilted real camera (overrides the markers); unset = a '
                                                 'camera straight above camera.position of the arena file',
                                             unit='px', check=_corners_reason,
                                             example='[u0, v0, u1, v1, u2, v2, u3, v3]')
    corner_markers: bool = param(True, 'find the arena corner markers of the arena file in the camera image and '
                                       'map the view with them (a tilted camera); until they are found, and when '
                                       'false, the overhead geometry')
    pixels_per_metre: float = param(0.0, 'scale of the overhead view; 0 = the arena width + 0.2 m fills the image '
                                         'height (the simulated camera)', unit='px/m', range=(0.0, None))
    world_timeout: float = param(2.0, 'time without any /smart/world before "no world from vision" (whether the '
                                      'world is stale otherwise is vision\'s own verdict, shown as it says)',
                                 unit='s', range=(0.0, None), min_exclusive=True)
    task_keep: float = param(30.0, 'time a finished task stays on the page (at most 20 finished)', unit='s',
                             range=(0.0, None))
    robots_file: str = param('', 'robots YAML; empty = config/robots.yaml')
    arena_file: str = param('', 'arena YAML; empty = config/arena.yaml')
    nets_dir: str = param('', "folder of the task nets (PNML); empty = the source tree's nets/, else "
                              'share/smart_control/nets')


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

    Parameters (the fields of :class:`DashboardConfig`): bind_address, token, public_reads, command_rate,
    command_burst, port, update_rate, camera_rate, camera_max_width,
    jpeg_quality, command_timeout, snapshot_url, image_topic, image_corners,
    corner_markers, pixels_per_metre, world_timeout, task_keep,
    robots_file, arena_file, nets_dir (see docs/dashboard.md).

    Subscribes: ``/smart/world`` (reliable, depth 1, raw: built only when a page gets it; only while a
    page is open or a ``GET /api/state`` asked, and ``WORLD_LINGER`` s after); ``/smart/costmap``
    (reliable, transient local); ``/smart/robot_<id>/path`` (reliable,
    transient local) and ``/smart/robot_<id>/link`` (RobotLink, reliable,
    transient local) per robot of the robots YAML; ``/smart/tasks`` (reliable,
    depth 10); ``/smart/task_nets`` (TaskNets: the nets the supervisor loaded, with their PNML; reliable,
    transient local); ``/diagnostics``; ``image_topic`` (sensor data, depth 1, raw) only
    while a page is connected and no snapshot_url is set.
    Calls: ``/smart/move_to``, ``/smart/stop``, ``/smart/free_ride``,
    ``/smart/run_task`` (asynchronously).
    Serves: HTTP + WebSocket on bind_address:port once :meth:`start` ran.
    """

    def __init__(self, **kwargs) -> None:
        super().__init__('dashboard', **kwargs)
        self.config: DashboardConfig = declare_config(self, DashboardConfig)
        cfg = self.config

        robots_file = cfg.robots_file or str(config_file('robots.yaml'))
        arena_file = cfg.arena_file or str(config_file('arena.yaml'))
        arena = load_arena(arena_file)
        self.robots = load_robot_infos(robots_file)
        self._files = (robots_file, arena_file)
        self.state = DashboardState(self.robots, arena.length, arena.width,
                                    StateConfig(world_timeout=cfg.world_timeout, task_keep=cfg.task_keep))
        try:
            nets_dir: Path | None = Path(cfg.nets_dir) if cfg.nets_dir else data_dir('smart_control', 'nets')
        except ConfigError as err:
            self.get_logger().warning(f'{err}: nets are drawn from their task states only')
            nets_dir = None
        calibrator = None
        if cfg.corner_markers:
            if not hasattr(cv2.aruco, arena.dictionary):
                raise DashboardConfigError(f'{arena_file}: corner_markers.dictionary: unknown {arena.dictionary!r}')
            calibrator = CornerCalibrator(arena.corner_positions, arena.corner_size, arena.dictionary)
        self.app = DashboardApp(
            ServerConfig(
                bind_address=cfg.bind_address, port=cfg.port, update_rate=cfg.update_rate,
                camera_rate=cfg.camera_rate, camera_max_width=cfg.camera_max_width, jpeg_quality=cfg.jpeg_quality,
                command_timeout=cfg.command_timeout, snapshot_url=cfg.snapshot_url,
                camera_x=arena.camera_position[0], camera_y=arena.camera_position[1],
                pixels_per_metre=cfg.pixels_per_metre,
                image_corners=cfg.image_corners,
                access=AccessConfig(cfg.token, cfg.public_reads, cfg.command_rate, cfg.command_burst)),
            self.state, sink=self, nets=NetLibrary(nets_dir), logger=_LoggerAdapter(self.get_logger()),
            calibrator=calibrator)
        self.server: DashboardServer | None = None
        self._service_clients = {name: self.create_client(srv, SERVICE_OF[name]) for name, srv in _SERVICES.items()}
        self._bridge = ServiceBridge(self)
        self._subscribe()
        self._init_recording()

    def _subscribe(self) -> None:
        """The topics: the world and the images on demand, the rest (rare, or latched) always."""
        reliable = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        # raw: the executor only copies the bytes; a world is built when a page is sent one.
        self.state.set_world_followed(False)
        self._world_sub = DemandSubscription(
            self, WorldState, topics.WORLD, self._world_callback, reliable, raw=True, linger=WORLD_LINGER,
            on_subscribe=lambda: self.state.set_world_followed(True),
            on_drop=lambda: self.state.set_world_followed(False))
        self.app.want_world = self._world_sub.want
        # raw: the executor only copies the serialised bytes; the few frames sent to a page are
        # compared with the last one and decoded in the server's worker thread.
        image_qos = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT,
                               durability=DurabilityPolicy.VOLATILE)
        self._image_sub = DemandSubscription(self, Image, self.config.image_topic, self._image_callback, image_qos,
                                             raw=True)
        self.create_subscription(OccupancyGrid, topics.COSTMAP, self._costmap_callback, latched)
        self.create_subscription(TaskState, topics.TASKS, self._task_callback, 10)
        self.create_subscription(TaskNets, topics.TASK_NETS, self._nets_callback, latched)
        self.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._diagnostics_callback, 10)
        for r in self.robots:
            # No QoS-event handlers on the per-robot topics (waitables rebuilt on every wake-up,
            # see supervisor_node.py).
            self.create_subscription(PathMsg, topics.robot_topic(r.id, topics.PATH),
                                     lambda msg, rid=r.id: self._path_callback(rid, msg), latched,
                                     event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
            self.create_subscription(RobotLink, topics.robot_topic(r.id, topics.LINK), self._link_callback, latched,
                                     event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
        # While a page is open: the images (unless fetched from snapshot_url) and a look at the services
        # once a second; the page count changes in the server's thread, a guard condition brings it here.
        self._services_timer = self.create_timer(SERVICES_PERIOD, self._services_callback)
        self._services_timer.cancel()
        self._pages = self.create_guard_condition(self._pages_callback)
        self.app.on_pages.append(lambda _count: self._pages.trigger())
        self.app.service_status = self._service_status

    # ------------------------------------------------------------------ server
    def start(self) -> str:
        """Start serving the page; return its URL."""
        self.server = DashboardServer(self.app)
        self.server.start()
        robots_file, arena_file = self._files
        source = self.config.snapshot_url or self.config.image_topic
        access = ''
        if self.config.token:
            access = 'token required' + (' for commands' if self.config.public_reads else '') + '; '
        self.get_logger().info(
            f'dashboard at {self.server.url} ({access}robots {[r.id for r in self.robots]} from {robots_file}, '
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
            answer = CommandResult(False, f'{SERVICE_OF[command.service]} failed: {err}', error='failed')
        else:
            if isinstance(command, Stop):
                answer = CommandResult(bool(response.ok), response.message, reason=int(response.reason))
            else:
                answer = CommandResult(bool(response.accepted), response.message, response.task_id,
                                       reason=int(response.reason))
        with contextlib.suppress(concurrent.futures.InvalidStateError):  # cancelled by the page meanwhile
            result.set_result(answer)

    def _pages_callback(self) -> None:
        """The number of open pages changed: the images and the services' poll follow it."""
        pages = self.app.hub.client_count
        self._image_sub.want('pages', pages > 0 and not self.config.snapshot_url)
        if pages and self._services_timer.is_canceled():
            self._services_callback()
            self._services_timer.reset()
        elif not pages:
            self._services_timer.cancel()

    def _services_callback(self) -> None:
        self.state.set_services(self._service_status())

    def _service_status(self) -> dict[str, bool]:
        """Which supervisor services are offered now (any thread: a look at the ROS graph)."""
        return {name: c.service_is_ready() for name, c in self._service_clients.items()}

    # ------------------------------------------------------------------ record button (recording.py)
    def _init_recording(self) -> None:
        self.recording = RecordingControl(self._record_request, timeout=self.config.command_timeout)
        self.app.route_hooks.append(lambda app: add_routes(app, self.recording))
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.create_subscription(String, topics.RECORDER_STATUS, lambda m: self.recording.update(m.data), latched)
        self._record_clients = {'start': self.create_client(Trigger, topics.RECORDER_START),
                                'stop': self.create_client(Trigger, topics.RECORDER_STOP)}

    def _record_request(self, action: str) -> concurrent.futures.Future:
        """Any thread: ask the recorder to start or stop (through the service bridge); the future gets (ok, message)."""
        answer: concurrent.futures.Future = concurrent.futures.Future()

        def done(f: concurrent.futures.Future) -> None:
            try:
                res = f.result()
                answer.set_result((bool(res.success), res.message))
            except ServiceCallError as err:  # not available, timed out, shutting down: the page still gets an answer
                answer.set_result((False, str(err)))

        call = self._bridge.call(self._record_clients[action], Trigger.Request(), self.config.command_timeout)
        call.add_done_callback(done)
        return answer

    # ------------------------------------------------------------------ subscriptions
    def _world_callback(self, data: bytes) -> None:
        self.state.update_world(lambda: _world_view(deserialize_message(data, WorldState)))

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
        self.state.update_link(link_from_msg(msg))

    def _task_callback(self, msg: TaskState) -> None:
        marking = tuple(zip(msg.places, (int(t) for t in msg.tokens), strict=False))
        self.state.update_task(TaskView(
            msg.task_id, msg.net, tuple(int(i) for i in msg.robot_ids), marking, msg.last_transition,
            msg.state, msg.message))

    def _nets_callback(self, msg: TaskNets) -> None:
        self.app.update_nets(nets_from_msg(msg))

    def _diagnostics_callback(self, msg: DiagnosticArray) -> None:
        self.state.update_diagnostics(
            DiagView(s.name, int.from_bytes(s.level, 'little') if isinstance(s.level, bytes) else int(s.level),
                     s.message, s.hardware_id)
            for s in msg.status)

    def _image_callback(self, data: bytes) -> None:
        self.app.offer_frame(SerializedImage(data, _decode_image))


def _world_view(msg: WorldState) -> WorldView:
    """The page's view of one /smart/world message."""
    robots = tuple(RobotPose(r.id, r.pose.x, r.pose.y, r.pose.theta, r.visible, r.kind) for r in msg.robots)
    obstacles = tuple(obstacle_from_msg(o) for o in msg.obstacles)
    return WorldView(seconds(msg.header.stamp), robots, obstacles, msg.stale, msg.frame_number,
                     msg.arena_length, msg.arena_width)


def _decode_image(data: bytes) -> RawFrame:
    """A serialised sensor_msgs/Image as the page's frame (in the server's worker thread)."""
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


def main(args: list[str] | None = None) -> int:
    return run_node('dashboard', DashboardNode, (DashboardError, ParameterError, ModelError), args=args,
                    start=DashboardNode.start)


if __name__ == '__main__':
    raise SystemExit(main())
