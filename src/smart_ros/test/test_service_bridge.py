"""ServiceBridge in-process: a real service server, calls from threads and asyncio loops."""

from __future__ import annotations

import asyncio
import contextlib
import threading
import time

import pytest

from smart_ros.exceptions import ServiceTimeoutError, ServiceUnavailableError
from smart_ros.service_bridge import ServiceBridge


class EchoServer:
    """``/bridge_test/echo`` (MoveTo) on its own node and executor thread: message = the request's robot id.

    While ``hold`` is clear, requests with robot_id 99 wait for it (at most 10 s) before answering.
    """

    def __init__(self, context, name: str = '/bridge_test/echo') -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        from smart_msgs.srv import MoveTo

        self.node = rclpy.create_node('bridge_test_server', context=context)
        self.node.create_service(MoveTo, name, self._echo)
        self.hold = threading.Event()
        self.received: list[int] = []
        self._executor = SingleThreadedExecutor(context=context)
        self._executor.add_node(self.node)
        self._running = True
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        from rclpy.executors import ExternalShutdownException

        with contextlib.suppress(ExternalShutdownException):
            while self._running:
                self._executor.spin_once(timeout_sec=0.02)

    def _echo(self, request, response):
        self.received.append(request.robot_id)
        if request.robot_id == 99:
            self.hold.wait(10.0)
        response.accepted, response.message = True, str(request.robot_id)
        return response

    def close(self) -> None:
        self.hold.set()
        self._running = False
        self._thread.join(5)
        self._executor.remove_node(self.node)
        self.node.destroy_node()
        self._executor.shutdown()


@pytest.fixture
def server(ros):
    s = EchoServer(ros.context)
    yield s
    s.close()


def echo_client(ros, name: str = '/bridge_test/echo', ready: bool = True):
    from smart_msgs.srv import MoveTo

    client = ros.node.create_client(MoveTo, name)
    if ready:
        ros.spin_until(client.service_is_ready, what=f'{name} to be discovered')
    return client


def request(robot_id: int):
    from smart_msgs.srv import MoveTo

    return MoveTo.Request(robot_id=robot_id, x=0.5, y=0.25)


def test_call_from_a_thread(ros, server):
    bridge = ServiceBridge(ros.node)
    client = echo_client(ros)
    executor_thread = threading.get_ident()  # the test spins the executor in this thread
    done_in: list[int] = []
    answers: list[str] = []

    def caller():
        future = bridge.call(client, request(7), timeout=5.0, done=lambda f: done_in.append(threading.get_ident()))
        answers.append(future.result(timeout=10).message)

    t = threading.Thread(target=caller)
    t.start()
    ros.spin_until(lambda: answers, what='the answer in the calling thread')
    t.join(5)
    assert answers == ['7'] and server.received == [7]
    assert done_in == [executor_thread]
    assert bridge.in_flight() == 0 and bridge.waiting() == 0 and bridge.timeouts == 0


def test_call_from_an_asyncio_loop(ros, server):
    bridge = ServiceBridge(ros.node)
    client = echo_client(ros)
    out: dict = {}

    async def page():
        out['loop_thread'] = threading.get_ident()
        answers = await asyncio.gather(*(bridge.call_async(client, request(i), timeout=5.0) for i in range(1, 6)))
        out['resumed_in'] = threading.get_ident()  # the awaiting coroutine resumes on its own loop
        out['answers'] = [a.message for a in answers]

    t = threading.Thread(target=lambda: asyncio.run(page()))
    t.start()
    ros.spin_until(lambda: 'answers' in out, what='the answers in the asyncio loop')
    t.join(5)
    assert out['answers'] == ['1', '2', '3', '4', '5']
    assert out['resumed_in'] == out['loop_thread'] != threading.get_ident()


def test_timeout_does_not_block_the_executor_and_drops_the_late_answer(ros, server):
    bridge = ServiceBridge(ros.node)
    client = echo_client(ros)
    ticks: list[float] = []
    ros.node.create_timer(0.02, lambda: ticks.append(time.monotonic()))
    t0 = time.monotonic()
    slow = bridge.call(client, request(99), timeout=0.3)
    ros.spin_until(slow.done, what='the slow call to time out')
    elapsed = time.monotonic() - t0
    with pytest.raises(ServiceTimeoutError, match=r'no answer from /bridge_test/echo within 0\.3 s'):
        slow.result()
    assert 0.25 <= elapsed < 2.0, elapsed
    # the executor kept running timers while the call was open
    assert sum(1 for t in ticks if t0 <= t <= t0 + 0.25) >= 3
    assert bridge.timeouts == 1 and bridge.in_flight() == 0
    server.hold.set()  # the server answers 99 now, late: nobody gets that answer
    after = bridge.call(client, request(3), timeout=5.0)
    ros.spin_until(after.done, what='the next call')
    assert after.result().message == '3'
    assert server.received == [99, 3]


def test_missing_service_fails_at_once(ros):
    bridge = ServiceBridge(ros.node)
    client = echo_client(ros, '/bridge_test/nobody', ready=False)
    t0 = time.monotonic()
    future = bridge.call(client, request(1), timeout=5.0)
    ros.spin_until(future.done, what='the refusal')
    with pytest.raises(ServiceUnavailableError, match='/bridge_test/nobody is not available'):
        future.result()
    assert time.monotonic() - t0 < 2.0  # not after the 5 s timeout
    assert bridge.timeouts == 0


def test_many_concurrent_calls_with_max_inflight(ros, server):
    bridge = ServiceBridge(ros.node, max_inflight=4)
    client = echo_client(ros)
    results: dict[int, str] = {}
    lock = threading.Lock()

    def caller(first: int):
        futures = {i: bridge.call(client, request(i), timeout=30.0) for i in range(first, first + 25)}
        for i, f in futures.items():
            message = f.result(timeout=60).message
            with lock:
                results[i] = message

    threads = [threading.Thread(target=caller, args=(1 + 25 * k,)) for k in range(8)]
    for t in threads:
        t.start()
    most = [0]

    def all_answered():
        most[0] = max(most[0], bridge.in_flight(client))
        with lock:
            return len(results) == 200

    ros.spin_until(all_answered, timeout=60, what='200 answers')
    for t in threads:
        t.join(5)
    assert results == {i: str(i) for i in range(1, 201)}
    assert sorted(server.received) == list(range(1, 201))
    assert 1 <= most[0] <= 4
    assert bridge.in_flight() == 0 and bridge.waiting() == 0 and bridge.timeouts == 0


def test_close_fails_open_calls_and_refuses_new_ones(ros, server):
    from smart_ros.exceptions import ServiceCallError

    bridge = ServiceBridge(ros.node)
    client = echo_client(ros)
    held = bridge.call(client, request(99), timeout=10.0)
    ros.spin_until(lambda: bridge.in_flight(client) == 1, what='the call to be sent')
    bridge.close()
    with pytest.raises(ServiceCallError, match='shutting down'):
        held.result(timeout=1)
    with pytest.raises(ServiceCallError, match='shutting down'):
        bridge.call(client, request(1), timeout=1.0).result(timeout=1)
