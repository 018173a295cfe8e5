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

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from smart_common.enums import FINAL_STATES
from smart_common.exceptions import ModelError
from smart_common.paths import config_file
from smart_gateway.config import load_grid, load_robot_ids, parse_allowlist
from smart_gateway.dispatch import Grid, ServiceOutcome, ServiceRequest, Status, status_from_refusal
from smart_gateway.exceptions import LegacyConfigError, LegacyError
from smart_gateway.server import GatewayServer, ServerConfig
from smart_msgs.msg import TaskState, WorldState
from smart_msgs.srv import FreeRide, MoveTo, Stop
from smart_ros.exceptions import ServiceCallError, ServiceTimeoutError, ServiceUnavailableError
from smart_ros.latest import LatestMessage
from smart_ros.node_main import run_node
from smart_ros.param_spec import param
from smart_ros.params import ParameterError, declare_config
from smart_ros.service_bridge import ServiceBridge

_TERMINAL = FINAL_STATES


def _allowlist_reason(value: tuple[str, ...]) -> str | None:
    try:
        parse_allowlist(list(value))
    except LegacyConfigError as err:
        return f'is not valid: {err}'
    return None


@dataclass(frozen=True)
class GatewayConfig:
    """The gateway's parameters, read once at start-up (docs/gateway.md)."""

    bind_address: str = param('127.0.0.1', 'address to listen on; 127.0.0.1 = this host only, 0.0.0.0 = every '
                                           'interface (opens it to the network); anything but 127.0.0.1, ::1 or '
                                           'localhost needs an allowlist')
    port: int = param(5555, 'TCP port; 0 = any free port (logged at start-up)', range=(0, 65535))
    max_clients: int = param(64, 'connections over this number are closed at once', range=(1, None))
    rate_limit: float = param(200.0, 'frames per second per client on average (token bucket); frames over it get '
                                     'status 8; 0 = no limit', unit='1/s', range=(0.0, None))
    rate_burst: float = param(100.0, 'frames a client may send at once above rate_limit (bucket size)',
                              range=(0.0, None), min_exclusive=True)
    allowlist: tuple[str, ...] = param((), 'client IP addresses or CIDR networks allowed to connect (others are '
                                           'logged and closed); unset or empty = everyone, allowed only when '
                                           'bound to this host', check=_allowlist_reason,
                                       example='["127.0.0.1", "192.168.1.0/24"]')
    max_send_buffer: int = param(65536, 'bytes of unsent replies after which a client that does not read is '
                                        'dropped', unit='B', range=(1, None))
    socket_send_buffer: int = param(0, 'SO_SNDBUF of client sockets; 0 = kernel default (autotuned)', unit='B',
                                    range=(0, None))
    service_timeout: float = param(5.0, 'time to wait for the supervisor before answering status 5', unit='s',
                                   range=(0.0, None), min_exclusive=True)
    max_inflight: int = param(8, "calls to one supervisor service outstanding at once; more wait in the gateway "
                                 "(the service's request queue, depth 10 by default, would drop them)",
                              range=(1, None))
    where_max_age: float = param(2.0, 'WHERE reports a robot not visible in the latest world at its last pose if '
                                      'it was seen at most this long before that world; older: 255, 255',
                                 unit='s', range=(0.0, None))
    robots_file: str = param('', 'robots YAML (robot ids); empty = config/robots.yaml ($SMART_ROOT, the checkout, '
                                 'or share/)')
    arena_file: str = param('', 'arena YAML (grid cell size); empty = config/arena.yaml')


class GatewayNode(Node):
    """Legacy 7-byte TCP gateway (node name ``gateway``).

    Parameters (the fields of :class:`GatewayConfig`): bind_address, port, max_clients, rate_limit, rate_burst,
    allowlist, max_send_buffer, socket_send_buffer, service_timeout,
    max_inflight, where_max_age, robots_file, arena_file (see docs/gateway.md).

    Subscribes: ``/smart/world`` (WorldState, reliable depth 1, raw: decoded only when WHERE reads it);
    ``/smart/tasks`` (TaskState, reliable depth 10) for MOVE_TO's end.
    Calls: ``/smart/move_to``, ``/smart/stop``, ``/smart/free_ride``.
    Publishes: ``/diagnostics`` once a second (status ``smart/gateway``: clients, frames,
    framing errors, rate-limited, refused, dropped, calls in flight/waiting, timeouts).
    Serves: TCP (the legacy protocol) on bind_address:port once :meth:`start` ran.
    """

    def __init__(self, **kwargs) -> None:
        super().__init__('gateway', **kwargs)
        self.config: GatewayConfig = declare_config(self, GatewayConfig)

        robots_file = self.config.robots_file or str(config_file('robots.yaml'))
        arena_file = self.config.arena_file or str(config_file('arena.yaml'))
        self.robot_ids = load_robot_ids(robots_file)
        self.grid: Grid = load_grid(arena_file)
        self._robots_file, self._arena_file = robots_file, arena_file

        # The newest world kept serialised: WHERE (the I/O thread) decodes it when it asks, so the
        # 30 worlds a second cost the executor a byte copy each, not a message build.
        self._world: LatestMessage[dict[int, tuple[int, int]]] = LatestMessage(WorldState, self._cells_of)
        self._watch: dict[str, Callable[[bool], None]] = {}
        self._ended: OrderedDict[str, bool] = OrderedDict()  # task ends seen before their MoveTo response

        self._service_clients = {
            'move_to': self.create_client(MoveTo, '/smart/move_to'),
            'stop': self.create_client(Stop, '/smart/stop'),
            'free_ride': self.create_client(FreeRide, '/smart/free_ride'),
        }
        reliable = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
        self.create_subscription(WorldState, '/smart/world', self._world.callback, reliable, raw=True)
        self.create_subscription(TaskState, '/smart/tasks', self._task_callback, 10)
        # A service's request queue is only as deep as its QoS (10 by default): more outstanding
        # requests than that would be dropped unanswered, so the bridge holds the rest back.
        self._bridge = ServiceBridge(self, max_inflight=self.config.max_inflight)
        self._diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_timer(1.0, self._diagnostics_callback)
        self.server: GatewayServer | None = None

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
        return (self._world.get() or {}).get(robot_id)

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

    def _cells_of(self, msg: WorldState) -> dict[int, tuple[int, int]]:
        """The cells of the robots seen in ``msg`` (or seen lately enough: where_max_age)."""
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        cells: dict[int, tuple[int, int]] = {}
        for robot in msg.robots:
            seen = robot.last_seen.sec + robot.last_seen.nanosec * 1e-9
            if robot.visible or (seen > 0 and stamp - seen <= self.config.where_max_age):
                cells[robot.id] = self.grid.cell_of(robot.pose.x, robot.pose.y)
        return cells


def main(args: list[str] | None = None) -> int:
    """Run the gateway until Ctrl-C; exit 2 with a clear message on bad configuration."""
    return run_node('gateway', GatewayNode, (LegacyError, ParameterError, ModelError), args=args,
                    start=GatewayNode.start)
