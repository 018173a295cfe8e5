"""The gateway node against a stand-in supervisor (in-process rclpy) over real TCP sockets."""

from __future__ import annotations

import contextlib
import socket
import threading
import time

import pytest
from smart_harness import wait_until

from smart_gateway.codec import encode_request


def _stamp(t: float):
    from builtin_interfaces.msg import Time

    return Time(sec=int(t), nanosec=int((t % 1) * 1e9))


class StandInSupervisor:
    """Offers /smart/move_to, /smart/stop, /smart/free_ride like the supervisor, in its own executor thread.

    MOVE_TO: x > 1.9 m → reason NO_PATH; robot 3+ → UNKNOWN_ROBOT; else accepted, task 'goto-N'.
    STOP: robot 1 takes ``stop_delay`` s to answer (to test the gateway's timeout).
    FREE_RIDE: robot 2 → LINK_DOWN. The refusal messages say nothing the gateway could read a
    status from (it maps the reason constant, never the text).
    """

    def __init__(self, context, services=('move_to', 'stop', 'free_ride')) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        from smart_msgs.srv import FreeRide, MoveTo, Stop

        self.node = rclpy.create_node('standin_supervisor', context=context)
        self.requests: list[tuple[str, object]] = []
        self.tasks: dict[int, str] = {}  # robot → its latest task id
        self.stop_delay = 0.0
        self._n = 0
        if 'move_to' in services:
            self.node.create_service(MoveTo, '/smart/move_to', self._move_to)
        if 'stop' in services:
            self.node.create_service(Stop, '/smart/stop', self._stop)
        if 'free_ride' in services:
            self.node.create_service(FreeRide, '/smart/free_ride', self._free_ride)
        self._executor = SingleThreadedExecutor(context=context)
        self._executor.add_node(self.node)
        self._running = True
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        from rclpy.executors import ExternalShutdownException

        with contextlib.suppress(ExternalShutdownException):
            while self._running:
                self._executor.spin_once(timeout_sec=0.02)

    def _move_to(self, request, response):
        self.requests.append(('move_to', (request.robot_id, request.x, request.y)))
        from smart_msgs.msg import Reason

        if request.robot_id not in (1, 2):
            response.accepted, response.reason, response.message = False, Reason.UNKNOWN_ROBOT, 'nope'
        elif request.x > 1.9:
            response.accepted, response.reason, response.message = False, Reason.NO_PATH, 'link down (not really)'
        else:
            self._n += 1
            response.accepted, response.message, response.task_id = True, 'walking', f'goto-{self._n}'
            self.tasks[request.robot_id] = response.task_id
        return response

    def _stop(self, request, response):
        self.requests.append(('stop', request.robot_id))
        if request.robot_id == 1 and self.stop_delay:
            time.sleep(self.stop_delay)
        response.ok, response.message = True, 'stopped'
        return response

    def _free_ride(self, request, response):
        self.requests.append(('free_ride', (request.robot_id, request.primitive, request.steps)))
        if request.robot_id == 2:
            from smart_msgs.msg import Reason

            response.accepted, response.reason, response.message = False, Reason.LINK_DOWN, 'no path (not really)'
        else:
            response.accepted, response.message, response.task_id = True, 'ok', 'ride-1'
        return response

    def close(self):
        self._running = False
        self._thread.join(5)
        self._executor.remove_node(self.node)
        self.node.destroy_node()
        self._executor.shutdown()


class Harness:
    def __init__(self, ros, supervisor, **params) -> None:
        from rclpy.parameter import Parameter

        from smart_gateway.gateway_node import GatewayNode
        from smart_msgs.msg import TaskState, WorldState

        self.ros = ros
        self.supervisor = supervisor
        overrides = [Parameter('port', value=0), Parameter('rate_limit', value=0.0)]
        overrides += [Parameter(k, value=v) for k, v in params.items()]
        self.node = GatewayNode(context=ros.context, parameter_overrides=overrides)
        ros.add(self.node)
        self.address = self.node.start()
        self.world_pub = ros.node.create_publisher(WorldState, '/smart/world', 1)
        self.task_pub = ros.node.create_publisher(TaskState, '/smart/tasks', 10)
        self._world = None  # published every 50 ms once set, as vision publishes every frame
        self._running = True
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        from rclpy.executors import ExternalShutdownException

        next_world = time.monotonic()
        with contextlib.suppress(ExternalShutdownException):
            while self._running:
                self.ros.executor.spin_once(timeout_sec=0.02)
                if self._world is not None and time.monotonic() >= next_world:
                    next_world = time.monotonic() + 0.05
                    self.world_pub.publish(self._world)

    def close(self):
        self._running = False
        self._thread.join(5)

    def connect(self) -> socket.socket:
        sock = socket.create_connection(self.address, timeout=10)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        return sock

    def ask(self, sock, frame: bytes, n: int = 1) -> list[bytes]:
        sock.sendall(frame)
        return read_replies(sock, n)

    def publish_world(self, robots, stale: bool = False):
        """From now on the world is this one (published every 50 ms; ``seen_ago`` is relative to now)."""
        from smart_msgs.msg import RobotState, WorldState

        now = time.time()
        msg = WorldState()
        msg.header.stamp = _stamp(now)
        msg.header.frame_id = 'arena'
        for rid, x, y, visible, seen_ago in robots:
            state = RobotState(id=rid, visible=visible)
            state.pose.x, state.pose.y = x, y
            if seen_ago is not None:
                state.last_seen = _stamp(now - seen_ago)
            msg.robots.append(state)
        msg.stale = stale
        self._world = msg

    def stop_world(self):
        """No more worlds (vision stopped)."""
        self._world = None

    def publish_task(self, task_id, state, robot):
        from smart_msgs.msg import TaskState

        self.task_pub.publish(TaskState(task_id=task_id, net='goto', robot_ids=[robot], state=state))


def read_replies(sock, n: int) -> list[bytes]:
    data = b''
    while len(data) < 7 * n:
        chunk = sock.recv(7 * n - len(data))
        if not chunk:
            raise AssertionError(f'gateway closed the connection after {data!r}')
        data += chunk
    return [data[i:i + 7] for i in range(0, len(data), 7)]


@pytest.fixture
def gateway(ros):
    made = []

    def make(services=('move_to', 'stop', 'free_ride'), **params):
        supervisor = StandInSupervisor(ros.context, services)
        harness = Harness(ros, supervisor, **params)
        made.append(harness)
        if services:
            wait_until(lambda: all(c.service_is_ready() for name, c in harness.node._service_clients.items()
                                   if name in services), 10, 'the gateway to see the stand-in services')
        return harness

    yield make
    for harness in made:
        harness.close()
        harness.supervisor.close()


def test_every_command_id(gateway):
    g = gateway()
    sock = g.connect()
    # MOVE_TO: cell (120, 80) is the centre (1.205, 0.805) m
    assert g.ask(sock, encode_request(1, 1, 120, 80)) == [b'11,0,0%']
    assert g.supervisor.requests[-1][0] == 'move_to'
    rid, x, y = g.supervisor.requests[-1][1]
    assert (rid, round(x, 4), round(y, 4)) == (1, 1.205, 0.805)
    assert g.ask(sock, encode_request(1, 2, 195, 10)) == [b'12,4,0%']  # NO_PATH → 4
    assert g.ask(sock, encode_request(2, 1)) == [b'21,0,0%']
    assert g.ask(sock, encode_request(2, 0)) == [b'20,0,0%']
    assert g.supervisor.requests[-1] == ('stop', 0)
    for command, primitive in ((3, 1), (4, 2), (5, 3), (6, 4)):
        assert g.ask(sock, encode_request(command, 1, 4, 0)) == [bytes([48 + command]) + b'1,0,0%']
        assert g.supervisor.requests[-1] == ('free_ride', (1, primitive, 4))
    assert g.ask(sock, encode_request(3, 2, 4, 0)) == [b'32,5,0%']  # LINK_DOWN → 5
    # WHERE from the latest world, no service involved
    n = len(g.supervisor.requests)
    assert g.ask(sock, encode_request(7, 1)) == [b'71,\xff,\xff%']  # no world yet
    g.publish_world([(1, 1.205, 0.805, True, 0.0), (2, 0.5, 0.5, False, None)])
    wait_until(lambda: g.ask(sock, encode_request(7, 1)) == [b'71,\x78,\x50%'], 10, 'WHERE 1 to be (120, 80)')
    assert g.ask(sock, encode_request(7, 2)) == [b'72,\xff,\xff%']  # never seen
    g.publish_world([(1, 1.0, 0.5, False, 1.0), (2, 0.5, 0.5, False, 10.0)])
    wait_until(lambda: g.ask(sock, encode_request(7, 1)) == [b'71,\x64,\x32%'], 10, 'WHERE 1 at its last pose')
    assert g.ask(sock, encode_request(7, 2)) == [b'72,\xff,\xff%']  # seen too long ago
    assert len(g.supervisor.requests) == n
    sock.close()


def world_subscribers(g) -> int:
    return g.ros.node.count_subscribers('/smart/world')


def quiet_window(seconds: float) -> None:
    """A check that nothing happens needs a window of time in which it could have happened."""
    time.sleep(seconds)


def test_the_world_is_followed_only_while_a_client_is_connected(gateway):
    from smart_msgs.msg import WorldState

    g = gateway()
    probe: list[object] = []
    g.ros.node.create_subscription(WorldState, '/smart/world', probe.append, 1)
    g.publish_world([(1, 1.205, 0.805, True, 0.0)])
    wait_until(lambda: len(probe) >= 5, 10, 'worlds going out (taken by this test only)')
    assert world_subscribers(g) == 1 and not g.node._cells.subscription.active  # the probe's alone
    sock = g.connect()
    # the very first WHERE waits for the first world of the new subscription instead of answering 255
    assert g.ask(sock, encode_request(7, 1)) == [b'71,\x78,\x50%']
    assert world_subscribers(g) == 2
    sock.close()
    wait_until(lambda: not g.node._cells.subscription.wanted, 5, 'the last client gone')
    assert g.node._cells.subscription.active  # it lingers (a client that reconnects finds it)
    again = g.connect()
    assert g.ask(again, encode_request(7, 1)) == [b'71,\x78,\x50%']
    again.close()


def test_where_is_answered_with_no_world_at_all_also_on_a_reconnect(gateway):
    g = gateway()
    for _ in range(2):  # the second client finds the subscription lingering, still without a world
        sock = g.connect()
        t0 = time.monotonic()
        assert g.ask(sock, encode_request(7, 1)) == [b'71,\xff,\xff%']
        assert time.monotonic() - t0 < 5.0  # FIRST_WORLD_WAIT at most, plus a loaded machine
        sock.close()
        wait_until(lambda: not g.node._cells.subscription.wanted, 5, 'the client gone')
    assert g.node._cells.subscription.active


def test_a_stale_world_and_a_silent_vision_report_no_position(gateway):
    g = gateway(world_timeout=0.5)
    sock = g.connect()
    g.publish_world([(1, 1.205, 0.805, True, 0.0)])
    wait_until(lambda: g.ask(sock, encode_request(7, 1)) == [b'71,\x78,\x50%'], 10, 'WHERE 1 to be (120, 80)')
    g.publish_world([(1, 1.205, 0.805, True, 0.0)], stale=True)  # vision: no camera frames
    wait_until(lambda: g.ask(sock, encode_request(7, 1)) == [b'71,\xff,\xff%'], 10, 'no position from a stale world')
    g.publish_world([(1, 1.205, 0.805, True, 0.0)])
    wait_until(lambda: g.ask(sock, encode_request(7, 1)) == [b'71,\x78,\x50%'], 10, 'the position again')
    g.stop_world()  # vision stopped: no world at all
    t0 = time.monotonic()
    wait_until(lambda: g.ask(sock, encode_request(7, 1)) == [b'71,\xff,\xff%'], 10, 'no position after world_timeout')
    assert time.monotonic() - t0 >= 0.3
    sock.close()


def test_diagnostics_are_sent_when_something_changed_and_not_otherwise(gateway):
    from diagnostic_msgs.msg import DiagnosticArray

    g = gateway()
    reports: list[dict[str, int]] = []

    def seen(array):
        reports.extend({kv.key: int(kv.value) for kv in s.values} for s in array.status if s.name == 'smart/gateway')

    g.ros.node.create_subscription(DiagnosticArray, '/diagnostics', seen, 10)
    quiet_window(1.5)  # nothing happens: the gateway reports nothing
    assert reports == []
    sock = g.connect()
    wait_until(lambda: reports and reports[-1]['clients'] == 1, 5, 'a report of the new client')
    for _ in range(5):
        g.ask(sock, encode_request(2, 1))
    wait_until(lambda: reports[-1]['frames'] == 5, 5, 'a report of the five frames')
    stamps = len(reports)
    quiet_window(1.5)  # nothing more happens
    assert len(reports) == stamps
    sock.close()


def test_unknown_command_robot_and_out_of_range(gateway):
    g = gateway()
    sock = g.connect()
    assert g.ask(sock, encode_request(0, 1) + encode_request(8, 1) + encode_request(9, 2), 3) == [
        b'01,1,0%', b'81,1,0%', b'92,1,0%']
    assert g.ask(sock, encode_request(1, 5, 1, 1) + encode_request(3, 0, 1, 0) + encode_request(2, 9), 3) == [
        b'15,2,0%', b'30,2,0%', b'29,2,0%']
    assert g.ask(sock, encode_request(7, 9)) == [b'79,\xff,\xff%']
    assert g.ask(sock, encode_request(1, 1, 200, 0) + encode_request(1, 1, 0, 150) + encode_request(4, 1, 0, 0), 3) \
        == [b'11,3,0%', b'11,3,0%', b'41,3,0%']
    assert g.supervisor.requests == []  # none of these reached the supervisor
    sock.close()


def test_split_concatenated_and_garbage(gateway):
    g = gateway()
    sock = g.connect()
    stream = encode_request(2, 1) + b'\r\nhello%' + encode_request(3, 1, 2, 0) + b'%' + encode_request(2, 2)
    for b in stream:
        sock.sendall(bytes([b]))
    assert read_replies(sock, 5) == [b'21,0,0%', b'00,9,0%', b'31,0,0%', b'00,9,0%', b'22,0,0%']
    sock.sendall(stream * 10)
    assert read_replies(sock, 50) == [b'21,0,0%', b'00,9,0%', b'31,0,0%', b'00,9,0%', b'22,0,0%'] * 10
    sock.close()


def test_move_to_notification_goes_to_the_client_that_sent_it(gateway):
    from smart_msgs.msg import TaskState

    g = gateway()
    a, b, idle = g.connect(), g.connect(), g.connect()
    assert g.ask(a, encode_request(1, 1, 50, 50)) == [b'11,0,0%']
    task_a = g.supervisor.tasks[1]
    assert g.ask(b, encode_request(1, 2, 60, 60)) == [b'12,0,0%']
    task_b = g.supervisor.tasks[2]
    g.publish_task('someone-else', TaskState.DONE, 1)
    g.publish_task(task_b, TaskState.RUNNING, 2)
    g.publish_task(task_b, TaskState.CANCELLED, 2)
    assert read_replies(b, 1) == [b'12,F,0%']
    g.publish_task(task_a, TaskState.DONE, 1)
    assert read_replies(a, 1) == [b'11,D,0%']
    # nothing else arrived anywhere: the next reply on each socket is the reply to a WHERE
    for sock, robot in ((a, 1), (b, 2), (idle, 1)):
        assert g.ask(sock, encode_request(7, robot))[0][:2] == bytes([0x37, 0x30 + robot])
    # FAILED → F as well, and a second end of the same task is not sent twice
    assert g.ask(a, encode_request(1, 1, 70, 70)) == [b'11,0,0%']
    g.publish_task(g.supervisor.tasks[1], TaskState.FAILED, 1)
    g.publish_task(g.supervisor.tasks[1], TaskState.FAILED, 1)
    assert read_replies(a, 1) == [b'11,F,0%']
    assert g.ask(a, encode_request(7, 1))[0][:2] == b'71'
    for s in (a, b, idle):
        s.close()


def test_missing_supervisor_service_is_status_5(gateway):
    g = gateway(services=('move_to',), service_timeout=0.5)
    sock = g.connect()
    assert g.ask(sock, encode_request(2, 1)) == [b'21,5,0%']  # no /smart/stop at all
    assert g.ask(sock, encode_request(3, 1, 1, 0)) == [b'31,5,0%']
    assert g.ask(sock, encode_request(1, 1, 1, 1)) == [b'11,0,0%']  # the one that is there still works
    sock.close()


def test_slow_supervisor_times_out(gateway):
    g = gateway(service_timeout=0.5)
    g.supervisor.stop_delay = 3.0
    slow, other = g.connect(), g.connect()
    slow.sendall(encode_request(2, 1) + encode_request(7, 1))
    t0 = time.monotonic()
    assert g.ask(other, encode_request(7, 2)) == [b'72,\xff,\xff%']  # not held up by the slow call
    assert read_replies(slow, 2) == [b'21,5,0%', b'71,\xff,\xff%']  # in order, after the timeout
    assert 0.4 < time.monotonic() - t0 < 2.5  # the real answer would take 3 s
    slow.close()
    other.close()


def test_100_clients_and_a_client_that_never_reads(gateway):
    g = gateway(max_clients=150, max_send_buffer=4096, socket_send_buffer=4096)
    g.publish_world([(1, 0.105, 0.205, True, 0.0), (2, 0.5, 0.5, True, 0.0)])
    probe = g.connect()
    wait_until(lambda: g.ask(probe, encode_request(7, 1)) == [b'71,\x0a,\x14%'], 10, 'the world to arrive')
    lazy = socket.socket()
    lazy.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    lazy.connect(g.address)
    lazy.settimeout(0.2)
    socks = [g.connect() for _ in range(100)]
    for i, sock in enumerate(socks):
        sock.sendall(encode_request(7, 1 + i % 2) * 10 + encode_request(2, 1 + i % 2))
    deadline = time.monotonic() + 20
    while g.node.server.stats['dropped_slow'] == 0 and time.monotonic() < deadline:
        with contextlib.suppress(OSError, TimeoutError):
            lazy.sendall(encode_request(7, 1) * 1000)
    assert g.node.server.stats['dropped_slow'] == 1
    for i, sock in enumerate(socks):
        r = 1 + i % 2
        cell = b'\x0a,\x14' if r == 1 else b'\x32,\x32'
        assert read_replies(sock, 11) == [bytes([0x37, 0x30 + r]) + b',' + cell + b'%'] * 10 + [
            bytes([0x32, 0x30 + r]) + b',0,0%']
    # disconnect mid-frame: nobody else notices
    half = g.connect()
    half.sendall(b'11,\x05')
    half.close()
    wait_until(lambda: g.node.server.stats['closed_mid_frame'] >= 1, 5, 'the mid-frame disconnect')
    assert g.ask(socks[0], encode_request(7, 1)) == [b'71,\x0a,\x14%']
    # the counters reach /diagnostics
    from diagnostic_msgs.msg import DiagnosticArray

    seen = []
    g.ros.node.create_subscription(DiagnosticArray, '/diagnostics', seen.append, 10)

    def counters():
        for array in seen[::-1]:
            for status in array.status:
                if status.name == 'smart/gateway':
                    values = {kv.key: int(kv.value) for kv in status.values}
                    if values['frames'] >= 100 * 11 and values['dropped_slow'] == 1:
                        return values
        return None

    values = wait_until(counters, 10, 'gateway counters on /diagnostics')
    assert values['clients'] >= 100 and values['closed_mid_frame'] >= 1
    for sock in [*socks, probe, lazy]:
        sock.close()


def test_bad_parameters_are_refused(ros):
    from rclpy.parameter import Parameter

    from smart_gateway.exceptions import LegacyConfigError
    from smart_gateway.gateway_node import GatewayNode

    with pytest.raises(Exception, match='port must be 0-65535'):
        GatewayNode(context=ros.context, parameter_overrides=[Parameter('port', value=70000)])
    with pytest.raises(Exception, match='rate_limit must be a number'):
        GatewayNode(context=ros.context, parameter_overrides=[Parameter('rate_limit', value='fast')])
    node = GatewayNode(context=ros.context, parameter_overrides=[Parameter('rate_limit', value=50)])
    assert node.config.rate_limit == 50.0 and isinstance(node.config.rate_limit, float)
    node.destroy_node()
    with pytest.raises(Exception, match='allowlist'):
        GatewayNode(context=ros.context, parameter_overrides=[Parameter('allowlist', value=['nope'])])
    with pytest.raises(LegacyConfigError, match='nonexistent'):
        GatewayNode(context=ros.context, parameter_overrides=[Parameter('robots_file', value='/nonexistent.yaml')])


@pytest.mark.graph
def test_installed_gateway_and_smart_legacy_client(graph):
    """The `gateway` executable as a process, a stand-in supervisor here, and the `smart-legacy` CLI."""
    import subprocess

    import rclpy
    from rclpy.context import Context
    from smart_harness import free_port

    port = free_port()
    context = Context()
    rclpy.init(context=context)
    supervisor = StandInSupervisor(context)
    try:
        graph.start('gateway', ['gateway', '--ros-args', '-p', f'port:={port}', '-p', 'service_timeout:=3.0'],
                    ready_output='legacy gateway listening on')
        probe = rclpy.create_node('gateway_probe', context=context)
        wait_until(lambda: probe.count_subscribers('/smart/tasks') > 0, 10, 'the gateway to subscribe')
        assert probe.count_subscribers('/smart/world') == 0  # no client yet: the world is not taken
        probe.destroy_node()

        def cli(*args):
            return subprocess.run(['smart-legacy', f'127.0.0.1:{port}', *args], capture_output=True, text=True,
                                  timeout=30)

        wait_until(lambda: supervisor.node.count_clients('/smart/move_to') > 0, 10, 'the gateway client')
        done = wait_until(lambda: (r := cli('1', '1', '120', '80')).returncode == 0 and r, 15,
                          'MOVE_TO to be accepted (the gateway may not have discovered the services yet)')
        assert '1 1 , 0 , 0 %' in done.stdout and 'accepted' in done.stdout
        assert supervisor.requests[-1][0] == 'move_to'
        where = cli('7', '2')
        assert where.returncode == 0 and 'not seen' in where.stdout
        refused = cli('1', '2', '195', '0')
        assert refused.returncode == 1 and 'status 4' in refused.stdout
        bad = cli('x', '1')
        assert bad.returncode == 2 and 'one digit' in bad.stderr
        # --wait-done: the CLI waits for the notification the gateway relays from /smart/tasks
        from smart_msgs.msg import TaskState

        tasks = supervisor.node.create_publisher(TaskState, '/smart/tasks', 10)
        wait_until(lambda: tasks.get_subscription_count() > 0, 10, 'the gateway to subscribe to /smart/tasks')
        before = supervisor.tasks.get(2)
        waiting = subprocess.Popen(['smart-legacy', f'127.0.0.1:{port}', '1', '2', '30', '40', '--wait-done', '20'],
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        task = wait_until(lambda: supervisor.tasks.get(2) != before and supervisor.tasks.get(2), 10, 'the MOVE_TO')
        tasks.publish(TaskState(task_id=task, net='goto', robot_ids=[2], state=TaskState.DONE))
        out, err = waiting.communicate(timeout=30)
        assert waiting.returncode == 0, (out, err)
        assert '1 2 , D , 0 %' in out and 'reached its goal' in out
        assert graph.stop('gateway') == 0
    finally:
        supervisor.close()
        rclpy.try_shutdown(context=context)


def test_gateway_node_exposed_without_an_allowlist_does_not_start(ros):
    from rclpy.parameter import Parameter

    from smart_gateway.exceptions import LegacyConfigError
    from smart_gateway.gateway_node import GatewayNode

    node = GatewayNode(context=ros.context, parameter_overrides=[
        Parameter('port', value=0), Parameter('bind_address', value='0.0.0.0')])
    try:
        with pytest.raises(LegacyConfigError, match='set allowlist'):
            node.start()
    finally:
        node.destroy_node()
    node = GatewayNode(context=ros.context, parameter_overrides=[
        Parameter('port', value=0), Parameter('bind_address', value='127.0.0.2'),
        Parameter('allowlist', value=['127.0.0.0/8'])])
    try:
        host, _port = node.start()
        assert host == '127.0.0.2'
    finally:
        node.destroy_node()
