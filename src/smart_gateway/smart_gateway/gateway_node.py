"""The legacy TCP gateway node: old GUI clients' 7-byte frames → the supervisor's services.

The protocol and the TCP server live in :mod:`smart_gateway` (no ROS);
this node is the backend they call: it answers WHERE from the latest
``/smart/world`` and turns MOVE_TO, STOP and the free-ride commands into
asynchronous service calls through :class:`smart_ros.service_bridge.ServiceBridge`
(the I/O thread hands them to the executor; none blocks it).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
import concurrent.futures
from dataclasses import dataclass
import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor, ParameterType, SetParametersResult
import rclpy
from rclpy.exceptions import ParameterUninitializedException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy

from smart_gateway.config import default_file, load_grid, load_robot_ids, parse_allowlist
from smart_gateway.dispatch import Grid, ServiceOutcome, ServiceRequest, Status, status_from_refusal
from smart_gateway.exceptions import LegacyConfigError, LegacyError
from smart_gateway.server import GatewayServer, ServerConfig
from smart_msgs.msg import TaskState, WorldState
from smart_msgs.srv import FreeRide, MoveTo, Stop
from smart_ros.exceptions import ServiceCallError, ServiceTimeoutError, ServiceUnavailableError
from smart_ros.service_bridge import ServiceBridge

_TERMINAL = {TaskState.DONE, TaskState.FAILED, TaskState.CANCELLED}


@dataclass(frozen=True)
class GatewayConfig:
    """The gateway's parameters, read once at start-up."""

    bind_address: str = '127.0.0.1'
    port: int = 5555
    max_clients: int = 64
    rate_limit: float = 200.0
    rate_burst: float = 100.0
    allowlist: tuple[str, ...] = ()
    max_send_buffer: int = 65536
    socket_send_buffer: int = 0
    service_timeout: float = 5.0
    max_inflight: int = 8
    where_max_age: float = 2.0
    robots_file: str = ''
    arena_file: str = ''


_PARAMS: dict[str, tuple[int, str]] = {
    'bind_address': (ParameterType.PARAMETER_STRING,
                     'Address to listen on; 127.0.0.1 = this host only, 0.0.0.0 = every interface.'),
    'port': (ParameterType.PARAMETER_INTEGER, 'TCP port; 0 = any free port (printed at start-up).'),
    'max_clients': (ParameterType.PARAMETER_INTEGER, 'Connections over this number are closed at once.'),
    'rate_limit': (ParameterType.PARAMETER_DOUBLE,
                   'Frames per second per client on average; frames over it get status 8. 0 = no limit.'),
    'rate_burst': (ParameterType.PARAMETER_DOUBLE, 'Frames a client may send at once above rate_limit.'),
    'allowlist': (ParameterType.PARAMETER_STRING_ARRAY,
                  'Client IP addresses or CIDR networks allowed to connect; unset or empty = everyone.'),
    'max_send_buffer': (ParameterType.PARAMETER_INTEGER,
                        'Bytes of unsent replies after which a client that does not read is dropped.'),
    'socket_send_buffer': (ParameterType.PARAMETER_INTEGER,
                           'SO_SNDBUF of client sockets in bytes; 0 = kernel default (autotuned).'),
    'service_timeout': (ParameterType.PARAMETER_DOUBLE,
                        'Seconds to wait for the supervisor before answering status 5.'),
    'max_inflight': (ParameterType.PARAMETER_INTEGER,
                     'Calls to one supervisor service outstanding at once; more wait in the gateway (the '
                     "service's request queue, depth 10 by default, would drop them)."),
    'where_max_age': (ParameterType.PARAMETER_DOUBLE,
                      'WHERE reports a robot not visible in the latest world at its last pose if it was seen '
                      'at most this many seconds before that world; older → 255, 255.'),
    'robots_file': (ParameterType.PARAMETER_STRING, 'Robots YAML (robot ids); empty = config/robots.yaml.'),
    'arena_file': (ParameterType.PARAMETER_STRING, 'Arena YAML (grid cell size); empty = config/arena.yaml.'),
}


def _validate(name: str, value) -> str | None:
    if _PARAMS[name][0] == ParameterType.PARAMETER_DOUBLE and (isinstance(value, bool)
                                                                 or not isinstance(value, int | float)):
        return f'{name} must be a number, not {value!r}'
    if name == 'port' and not 0 <= value <= 65535:
        return f'port must be 0-65535, not {value}'
    if name in ('max_clients', 'max_send_buffer', 'max_inflight') and value < 1:
        return f'{name} must be at least 1, not {value}'
    if name == 'socket_send_buffer' and value < 0:
        return f'socket_send_buffer must be 0 or more bytes, not {value}'
    if name in ('rate_limit', 'where_max_age') and value < 0:
        return f'{name} must be 0 or more, not {value}'
    if name in ('rate_burst', 'service_timeout') and not value > 0:
        return f'{name} must be positive, not {value}'
    if name == 'allowlist':
        try:
            parse_allowlist(list(value or ()))
        except LegacyConfigError as err:
            return str(err)
    return None


class GatewayNode(Node):
    """Legacy 7-byte TCP gateway (node name ``gateway``).

    Parameters: bind_address, port, max_clients, rate_limit, rate_burst,
    allowlist, max_send_buffer, socket_send_buffer, service_timeout,
    max_inflight, where_max_age, robots_file, arena_file (see docs/gateway.md).

    Subscribes: ``/smart/world`` (WorldState, reliable depth 1) for WHERE;
    ``/smart/tasks`` (TaskState, reliable depth 10) for MOVE_TO's end.
    Calls: ``/smart/move_to``, ``/smart/stop``, ``/smart/free_ride``.
    Publishes: ``/diagnostics`` once a second (status ``smart/gateway``: clients, frames,
    framing errors, rate-limited, refused, dropped, calls in flight/waiting, timeouts).
    Serves: TCP (the legacy protocol) on bind_address:port once :meth:`start` ran.
    """

    def __init__(self, **kwargs) -> None:
        super().__init__('gateway', **kwargs)
        self.add_on_set_parameters_callback(self._parameters_callback)
        values = {}
        for name, (ptype, description) in _PARAMS.items():
            if ptype == ParameterType.PARAMETER_DOUBLE:  # accept `rate_limit: 0` as well as 0.0
                descriptor = ParameterDescriptor(description=description, read_only=True, dynamic_typing=True)
            else:
                descriptor = ParameterDescriptor(type=ptype, description=description, read_only=True)
            default = getattr(GatewayConfig, name)
            if name == 'allowlist':
                try:  # a string array cannot default to [] (no type to infer): declared typed, unset
                    value = self.declare_parameter(name, Parameter.Type.STRING_ARRAY, descriptor).value
                except ParameterUninitializedException:
                    value = None
                values[name] = tuple(value or ())
            else:
                values[name] = self.declare_parameter(name, default, descriptor).value
                if ptype == ParameterType.PARAMETER_DOUBLE:
                    values[name] = float(values[name])
        self.config = GatewayConfig(**values)

        robots_file = self.config.robots_file or default_file('robots.yaml')
        arena_file = self.config.arena_file or default_file('arena.yaml')
        self.robot_ids = load_robot_ids(robots_file)
        self.grid: Grid = load_grid(arena_file)
        self._robots_file, self._arena_file = robots_file, arena_file

        self._cells: dict[int, tuple[int, int]] = {}  # replaced whole on every world: read by the I/O thread
        self._watch: dict[str, Callable[[bool], None]] = {}
        self._ended: OrderedDict[str, bool] = OrderedDict()  # task ends seen before their MoveTo response

        self._service_clients = {
            'move_to': self.create_client(MoveTo, '/smart/move_to'),
            'stop': self.create_client(Stop, '/smart/stop'),
            'free_ride': self.create_client(FreeRide, '/smart/free_ride'),
        }
        reliable = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
        self.create_subscription(WorldState, '/smart/world', self._world_callback, reliable)
        self.create_subscription(TaskState, '/smart/tasks', self._task_callback, 10)
        # A service's request queue is only as deep as its QoS (10 by default): more outstanding
        # requests than that would be dropped unanswered, so the bridge holds the rest back.
        self._bridge = ServiceBridge(self, max_inflight=self.config.max_inflight)
        self._diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_timer(1.0, self._diagnostics_callback)
        self.server: GatewayServer | None = None

    def _parameters_callback(self, params: list[Parameter]) -> SetParametersResult:
        for param in params:
            if param.name in _PARAMS:
                reason = _validate(param.name, param.value)
                if reason is not None:
                    return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ server
    def start(self) -> tuple[str, int]:
        """Open the TCP server; return the address it listens on."""
        cfg = self.config
        server_config = ServerConfig(
            bind_address=cfg.bind_address,
            port=cfg.port,
            max_clients=cfg.max_clients,
            rate_limit=cfg.rate_limit,
            rate_burst=cfg.rate_burst,
            allowlist=parse_allowlist(list(cfg.allowlist)),
            max_send_buffer=cfg.max_send_buffer,
            socket_send_buffer=cfg.socket_send_buffer,
        )
        self.server = GatewayServer(server_config, self, self.robot_ids, self.grid, log=self.get_logger())
        host, port = self.server.start()
        self.get_logger().info(
            f'legacy gateway listening on {host}:{port} (robots {sorted(self.robot_ids)} from {self._robots_file}; '
            f'cells of {self.grid.cell} m, {self.grid.nx}x{self.grid.ny}, from {self._arena_file})'
        )
        return host, port

    def destroy_node(self) -> None:
        if self.server is not None:
            self.server.stop()
            self.server = None
        self._bridge.close()
        super().destroy_node()

    # ------------------------------------------------------------------ backend (I/O thread)
    def where(self, robot_id: int) -> tuple[int, int] | None:
        """The robot's cell from the latest world (a dict read; never blocks)."""
        return self._cells.get(robot_id)

    def call(
        self,
        request: ServiceRequest,
        done: Callable[[ServiceOutcome], None],
        task_ended: Callable[[bool], None] | None,
    ) -> None:
        """Call the supervisor for a legacy frame (any thread may call this; it never blocks)."""
        if request.service == 'move_to':
            msg = MoveTo.Request(robot_id=request.robot_id, x=request.x, y=request.y)
        elif request.service == 'stop':
            msg = Stop.Request(robot_id=request.robot_id)
        else:
            msg = FreeRide.Request(robot_id=request.robot_id, primitive=request.primitive, steps=request.steps)
        self._bridge.call(
            self._service_clients[request.service], msg, self.config.service_timeout,
            done=lambda future: self._response_callback(request, future, done, task_ended))

    # ------------------------------------------------------------------ executor thread
    def _response_callback(
        self,
        request: ServiceRequest,
        future: concurrent.futures.Future,
        done: Callable[[ServiceOutcome], None],
        task_ended: Callable[[bool], None] | None,
    ) -> None:
        service = request.service
        try:
            response = future.result()
        except ServiceUnavailableError as err:
            self.get_logger().warning(f'{err}: answering status 5', throttle_duration_sec=5.0)
            done(ServiceOutcome(Status.UNAVAILABLE))
            return
        except ServiceTimeoutError:
            self.get_logger().warning(
                f'{service} for robot {request.robot_id}: no answer within {self.config.service_timeout} s, '
                'answering status 5',
                throttle_duration_sec=1.0,
            )
            done(ServiceOutcome(Status.UNAVAILABLE))
            return
        except ServiceCallError as err:  # the call itself failed (e.g. shutdown): the client still gets an answer
            self.get_logger().warning(f'{service} failed: {err}')
            done(ServiceOutcome(Status.UNAVAILABLE))
            return
        if service == 'stop':
            ok, task_id = response.ok, ''
        else:
            ok = response.accepted
            task_id = response.task_id if service == 'move_to' else ''
        if not ok:
            done(ServiceOutcome(status_from_refusal(response.reason)))
            return
        done(ServiceOutcome(Status.ACCEPTED, task_id))
        if task_ended is not None:
            if not task_id:
                self.get_logger().warning('move_to accepted without a task_id: no done/failed notification')
            elif task_id in self._ended:
                task_ended(self._ended.pop(task_id))
            else:
                self._watch[task_id] = task_ended

    def _diagnostics_callback(self) -> None:
        if self.server is None or self.server.address is None:
            return
        snap = self.server.snapshot
        host, port = self.server.address
        status = DiagnosticStatus(
            level=DiagnosticStatus.OK,
            name='smart/gateway',
            hardware_id=f'tcp {host}:{port}',
            message=f'{snap["clients"]} legacy client(s)',
        )
        values = {**snap, 'calls_in_flight': self._bridge.in_flight(), 'calls_waiting': self._bridge.waiting(),
                  'call_timeouts': self._bridge.timeouts}
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics.publish(array)

    def _task_callback(self, msg: TaskState) -> None:
        if msg.state not in _TERMINAL:
            return
        reached = msg.state == TaskState.DONE
        callback = self._watch.pop(msg.task_id, None)
        if callback is not None:
            callback(reached)
            return
        move_to = self._service_clients['move_to']
        if self._bridge.in_flight(move_to) or self._bridge.waiting(move_to):
            self._ended[msg.task_id] = reached  # its MoveTo response may still be on the way
            while len(self._ended) > 256:
                self._ended.popitem(last=False)

    def _world_callback(self, msg: WorldState) -> None:
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        cells: dict[int, tuple[int, int]] = {}
        for robot in msg.robots:
            seen = robot.last_seen.sec + robot.last_seen.nanosec * 1e-9
            if robot.visible or (seen > 0 and stamp - seen <= self.config.where_max_age):
                cells[robot.id] = self.grid.cell_of(robot.pose.x, robot.pose.y)
        self._cells = cells


def main(args: list[str] | None = None) -> None:
    """Run the gateway until Ctrl-C; exit 1 with a clear message on bad configuration."""
    rclpy.init(args=args)
    node = None
    failed = False
    try:
        node = GatewayNode()
        node.start()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except LegacyError as err:
        rclpy.logging.get_logger('gateway').fatal(str(err))
        failed = True
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    if failed:
        sys.exit(1)
