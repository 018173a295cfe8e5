"""The legacy TCP gateway node: old GUI clients' 7-byte frames → the supervisor's services.

The protocol and the TCP server live in :mod:`smart_gateway` (no ROS);
this node is the backend they call: it answers WHERE from the latest
``/smart/world`` (followed only while a legacy client is connected) and turns
MOVE_TO, STOP and the free-ride commands into asynchronous service calls
through :class:`smart_ros.service_bridge.ServiceBridge` (the I/O thread hands
them to the executor; none blocks it). With no client and nothing changing,
no timer runs and no message is taken but the rare ``/smart/tasks``.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
import concurrent.futures
from dataclasses import dataclass
import math
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from smart_common import topics
from smart_common.enums import FINAL_STATES
from smart_common.exceptions import ModelError
from smart_common.paths import config_file
from smart_gateway.config import load_grid, load_robot_ids, parse_allowlist
from smart_gateway.dispatch import (
    LATER,
    Cell,
    Grid,
    ServiceOutcome,
    ServiceRequest,
    Status,
    WhereAnswer,
    status_from_refusal,
)
from smart_gateway.exceptions import LegacyConfigError, LegacyError
from smart_gateway.server import GatewayServer, ServerConfig
from smart_msgs.msg import TaskState, WorldState
from smart_msgs.srv import FreeRide, MoveTo, Stop
from smart_ros.demand import DemandSubscription
from smart_ros.exceptions import ServiceCallError, ServiceTimeoutError, ServiceUnavailableError
from smart_ros.latest import LatestMessage
from smart_ros.node_main import run_node
from smart_ros.param_spec import param
from smart_ros.params import ParameterError, declare_config
from smart_ros.records import seconds
from smart_ros.service_bridge import ServiceBridge

_TERMINAL = FINAL_STATES
DIAGNOSTICS_PERIOD = 1.0  # s: at most one /diagnostics report a second (one at once after a quiet second)
FIRST_WORLD_WAIT = 1.0  # s: a WHERE right after the world subscription starts waits this long for its first world
WORLD_LINGER = 10.0  # s the world stays followed after the last client left (a client that reconnects)
_SERVICES = {'move_to': (MoveTo, topics.MOVE_TO), 'stop': (Stop, topics.STOP),
             'free_ride': (FreeRide, topics.FREE_RIDE)}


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
    world_timeout: float = param(2.0, 'time without any /smart/world after which WHERE reports no robot (255, 255: '
                                      'vision is not running); a stale world (no camera frames) reports none at once',
                                 unit='s', range=(0.0, None), min_exclusive=True)
    robots_file: str = param('', 'robots YAML (robot ids); empty = config/robots.yaml ($SMART_ROOT, the checkout, '
                                 'or share/)')
    arena_file: str = param('', 'arena YAML (grid cell size); empty = config/arena.yaml')


class WorldCells:
    """The robots' legacy cells in the newest ``/smart/world``, followed only while a client is connected.

    WHERE reads it from the I/O thread. The world is taken raw and decoded only when WHERE asks
    (30 worlds a second cost the executor a byte copy each); the subscription exists only while a
    client is connected and ``WORLD_LINGER`` s after (:class:`~smart_ros.demand.DemandSubscription`),
    so an idle gateway takes no world at all; a WHERE that comes before the first world of a new
    subscription waits for it, up to ``FIRST_WORLD_WAIT`` s. The answers claim no more than the
    world says: a stale world (vision's own verdict: no camera frames) gives no position, nor a
    world older than ``world_timeout`` (what vision cannot say: it is not running).
    """

    def __init__(self, node: Node, grid: Grid, where_max_age: float, world_timeout: float) -> None:
        self._grid = grid
        self._where_max_age = where_max_age
        self._world_timeout = world_timeout
        self._world: LatestMessage[dict[int, Cell]] = LatestMessage(WorldState, self._cells_of)
        self._lock = threading.Lock()
        self._waiting: list[tuple[int, Callable[[Cell | None], None]]] = []
        self._first_wait_over = False  # the first world of the current subscription came, or FIRST_WORLD_WAIT passed
        self._wait_timer = node.create_timer(FIRST_WORLD_WAIT, self._answer_waiting)
        self._wait_timer.cancel()
        self.subscription = DemandSubscription(
            node, WorldState, topics.WORLD, self._world_callback,
            QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE), raw=True, linger=WORLD_LINGER,
            on_subscribe=self._subscribed, on_drop=self._dropped)

    def follow(self, clients: int) -> None:
        """The number of connected clients changed (I/O thread): follow the world while there is one."""
        self.subscription.want('clients', clients > 0)

    def where(self, robot_id: int, later: Callable[[Cell | None], None]) -> WhereAnswer:
        """The robot's cell now, or LATER (the first world of a new subscription is on its way)."""
        if not self._world.received:
            with self._lock:
                if not self._world.received and not self._first_wait_over:
                    self._waiting.append((robot_id, later))
                    return LATER
        return self.cell(robot_id)

    def cell(self, robot_id: int) -> Cell | None:
        """The robot's cell in the newest world, or None (not seen, stale, no world for world_timeout)."""
        age = self._world.age()
        if age is None or age > self._world_timeout:
            return None
        return (self._world.get() or {}).get(robot_id)

    # ------------------------------------------------------------------ executor thread
    def _subscribed(self) -> None:
        """A new subscription: WHEREs wait for its first world, FIRST_WORLD_WAIT s at most."""
        with self._lock:
            self._first_wait_over = False
        self._wait_timer.reset()

    def _dropped(self) -> None:
        """No client for WORLD_LINGER s: the world is forgotten (it would only grow old); the next one is waited for."""
        self._world.clear()
        with self._lock:
            self._first_wait_over = False

    def _world_callback(self, data: bytes) -> None:
        self._world.callback(data)
        if self._waiting or not self._first_wait_over:
            self._answer_waiting()

    def _answer_waiting(self) -> None:
        """The first world came, or FIRST_WORLD_WAIT is over: every waiting WHERE gets its answer."""
        self._wait_timer.cancel()
        with self._lock:
            waiting, self._waiting = self._waiting, []
            self._first_wait_over = True
        for robot_id, later in waiting:
            later(self.cell(robot_id))

    def _cells_of(self, msg: WorldState) -> dict[int, Cell]:
        """The cells of the robots seen in ``msg`` (or seen lately enough: where_max_age); none if stale."""
        if msg.stale:
            return {}
        stamp = seconds(msg.header.stamp)
        cells: dict[int, Cell] = {}
        for robot in msg.robots:
            seen = seconds(robot.last_seen)
            if robot.visible or (seen > 0 and stamp - seen <= self._where_max_age):
                cells[robot.id] = self._grid.cell_of(robot.pose.x, robot.pose.y)
        return cells


class GatewayNode(Node):
    """Legacy 7-byte TCP gateway (node name ``gateway``).

    Parameters (the fields of :class:`GatewayConfig`): bind_address, port, max_clients, rate_limit, rate_burst,
    allowlist, max_send_buffer, socket_send_buffer, service_timeout,
    max_inflight, where_max_age, world_timeout, robots_file, arena_file (see docs/gateway.md).

    Subscribes: ``/smart/world`` (WorldState, reliable depth 1, raw: decoded only when WHERE reads it;
    only while a client is connected, see :class:`WorldCells`);
    ``/smart/tasks`` (TaskState, reliable depth 10) for MOVE_TO's end.
    Calls: ``/smart/move_to``, ``/smart/stop``, ``/smart/free_ride``.
    Publishes: ``/diagnostics`` when a counter changed, at most once a second, and once at start (status
    ``smart/gateway``: clients, frames, framing errors, rate-limited, refused, dropped, calls in
    flight/waiting, timeouts).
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

        self._cells = WorldCells(self, self.grid, self.config.where_max_age, self.config.world_timeout)
        self._watch: dict[str, Callable[[bool], None]] = {}
        self._ended: OrderedDict[str, bool] = OrderedDict()  # task ends seen before their MoveTo response

        self._service_clients = {name: self.create_client(srv, service) for name, (srv, service) in _SERVICES.items()}
        self.create_subscription(TaskState, topics.TASKS, self._task_callback, 10)
        # A service's request queue is only as deep as its QoS (10 by default): more outstanding
        # requests than that would be dropped unanswered, so the bridge holds the rest back.
        self._bridge = ServiceBridge(self, max_inflight=self.config.max_inflight)
        self._diagnostics = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        # /diagnostics on change, at most once a second: the server nudges a guard condition when a
        # counter changes; a one-shot timer holds back a second report within the same second.
        self._stats_changed = self.create_guard_condition(self._stats_callback)
        self._diagnostics_timer = self.create_timer(DIAGNOSTICS_PERIOD, self._diagnostics_callback)
        self._diagnostics_timer.cancel()
        self._last_report = -math.inf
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
        self.server = GatewayServer(server_config, self, self.robot_ids, self.grid, log=self.get_logger(),
                                    on_stats=self._stats_changed.trigger, on_clients=self._cells.follow)
        host, port = self.server.start()
        self._diagnostics_callback()  # the first report: the gateway is there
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
    def where(self, robot_id: int, later: Callable[[Cell | None], None]) -> WhereAnswer:
        """The robot's cell from the latest world (never blocks; see :meth:`WorldCells.where`)."""
        return self._cells.where(robot_id, later)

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
        self._stats_callback()  # calls in flight, timeouts: the report changes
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

    def _stats_callback(self) -> None:
        """A counter changed (the server's nudge, or a call ended): report now, or once the second is over."""
        if not self._diagnostics_timer.is_canceled():
            return  # a report is already due
        if time.monotonic() - self._last_report >= DIAGNOSTICS_PERIOD:
            self._diagnostics_callback()
        else:
            self._diagnostics_timer.reset()

    def _diagnostics_callback(self) -> None:
        self._diagnostics_timer.cancel()
        if self.server is None or self.server.address is None:
            return
        self._last_report = time.monotonic()
        snap = self.server.snapshot()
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


def main(args: list[str] | None = None) -> int:
    """Run the gateway until Ctrl-C; exit 2 with a clear message on bad configuration."""
    return run_node('gateway', GatewayNode, (LegacyError, ParameterError, ModelError), args=args,
                    start=GatewayNode.start)
