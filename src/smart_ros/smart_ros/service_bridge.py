"""Call ROS services from threads that are not the executor's (an asyncio server, an I/O thread).

A TCP or HTTP server runs its own loop in its own thread; the node's
clients belong to the executor thread, and a blocking ``client.call()`` there
would deadlock it (ros2/examples ``client_async_callback.py``). The bridge
hands each call over through a queue and a guard condition; the executor
thread sends it with ``call_async`` and resolves a
:class:`concurrent.futures.Future` the caller holds, which any thread may
wait on and an asyncio loop may await (:meth:`ServiceBridge.call_async`).

- Every call has a timeout, counted from :meth:`~ServiceBridge.call`; an
  expired call ends with :class:`~smart_ros.exceptions.ServiceTimeoutError`
  and its request is dropped from the client, so a late answer is ignored.
- A service no server offers ends the call at once with
  :class:`~smart_ros.exceptions.ServiceUnavailableError`; nothing is sent.
- ``max_inflight`` bounds the calls outstanding per client; the others wait
  in the bridge, in order (a service's request queue is only as deep as its
  QoS, 10 by default, and drops what does not fit).
- Nothing in the executor thread blocks: it only queues, sends and resolves.
"""

from __future__ import annotations

import asyncio
from collections import deque
from collections.abc import Callable
import concurrent.futures
from dataclasses import dataclass, field
import itertools
import queue
import time
from typing import Any

from rclpy.client import Client
from rclpy.node import Node

from .exceptions import ServiceCallError, ServiceTimeoutError, ServiceUnavailableError

DoneCallback = Callable[[concurrent.futures.Future], None]


@dataclass
class _Call:
    client: Client
    request: Any
    timeout: float
    deadline: float
    future: concurrent.futures.Future
    done: DoneCallback | None
    ros_future: Any = None


@dataclass
class _Lane:
    """The calls of one client: waiting to be sent, and sent but not answered (by call id)."""

    waiting: deque[_Call] = field(default_factory=deque)
    in_flight: dict[int, _Call] = field(default_factory=dict)


class ServiceBridge:
    """Service calls for foreign threads, sent and answered in ``node``'s executor thread.

    ``max_inflight``: calls outstanding per client at once (0 = no bound).
    ``timer_period``: s between deadline checks while calls are open (the
    timeout's resolution); the timer is off when nothing is open.
    """

    def __init__(self, node: Node, *, max_inflight: int = 0, timer_period: float = 0.05) -> None:
        if max_inflight < 0:
            raise ValueError(f'max_inflight must be 0 (no bound) or more, not {max_inflight}')
        self._node = node
        self._max_inflight = max_inflight
        self._inbox: queue.SimpleQueue[_Call] = queue.SimpleQueue()
        self._lanes: dict[Client, _Lane] = {}
        self._ids = itertools.count(1)
        self._timeouts = 0
        self._closed = False
        self._wakeup = node.create_guard_condition(self._inbox_callback)
        self._timer = node.create_timer(timer_period, self._deadline_callback)
        self._timer.cancel()  # started by the first call

    # ------------------------------------------------------------------ any thread
    def call(self, client: Client, request: Any, timeout: float,
             done: DoneCallback | None = None) -> concurrent.futures.Future:
        """Send ``request`` through ``client``; the returned future gets the response or a ServiceCallError.

        ``done`` (optional) is called with that future in the executor thread once it is resolved,
        before any thread waiting on it can see a cancellation: use it for work that belongs to the
        executor thread (e.g. touching the node's own state).
        """
        if not timeout > 0:
            raise ValueError(f'timeout must be positive, not {timeout}')
        future: concurrent.futures.Future = concurrent.futures.Future()
        if self._closed:
            future.set_exception(ServiceCallError(f'{client.srv_name}: the node is shutting down'))
            return future
        self._inbox.put(_Call(client, request, timeout, time.monotonic() + timeout, future, done))
        self._wakeup.trigger()
        return future

    async def call_async(self, client: Client, request: Any, timeout: float) -> Any:
        """:meth:`call` for an asyncio loop (any loop, any thread): the response, or a ServiceCallError raised."""
        return await asyncio.wrap_future(self.call(client, request, timeout))

    # ------------------------------------------------------------------ counters (executor thread)
    def in_flight(self, client: Client | None = None) -> int:
        """Calls sent and not answered yet (of ``client``, or of all clients)."""
        lanes = self._lanes.values() if client is None else [self._lanes.get(client, _Lane())]
        return sum(len(lane.in_flight) for lane in lanes)

    def waiting(self, client: Client | None = None) -> int:
        """Calls waiting in the bridge for a free slot under ``max_inflight``."""
        lanes = self._lanes.values() if client is None else [self._lanes.get(client, _Lane())]
        return sum(len(lane.waiting) for lane in lanes)

    @property
    def timeouts(self) -> int:
        """Calls ended by their timeout so far."""
        return self._timeouts

    def close(self) -> None:
        """Fail every open call (ServiceCallError) and refuse new ones; call before destroying the node."""
        self._closed = True
        calls: list[_Call] = []
        while True:
            try:
                calls.append(self._inbox.get_nowait())
            except queue.Empty:
                break
        for lane in self._lanes.values():
            calls.extend(lane.waiting)
            calls.extend(lane.in_flight.values())
            lane.waiting.clear()
            lane.in_flight.clear()
        for c in calls:
            if c.ros_future is not None:
                c.client.remove_pending_request(c.ros_future)
            self._resolve(c, error=ServiceCallError(f'{c.client.srv_name}: the node is shutting down'))

    # ------------------------------------------------------------------ executor thread
    def _inbox_callback(self) -> None:
        touched: list[_Lane] = []
        while True:
            try:
                c = self._inbox.get_nowait()
            except queue.Empty:
                break
            if not c.future.set_running_or_notify_cancel():
                continue  # the caller gave up before it was sent
            if c.done is not None:
                # Attached here, while only this thread can resolve the future: it runs in this thread.
                c.future.add_done_callback(c.done)
            lane = self._lanes.setdefault(c.client, _Lane())
            lane.waiting.append(c)
            if lane not in touched:
                touched.append(lane)
        for lane in touched:
            self._pump(lane)
        if self._open() and self._timer.is_canceled():
            self._timer.reset()

    def _pump(self, lane: _Lane) -> None:
        while lane.waiting and (not self._max_inflight or len(lane.in_flight) < self._max_inflight):
            c = lane.waiting.popleft()
            if not c.client.service_is_ready():
                self._resolve(c, error=ServiceUnavailableError(f'{c.client.srv_name} is not available'))
                continue
            call_id = next(self._ids)
            lane.in_flight[call_id] = c
            c.ros_future = c.client.call_async(c.request)
            c.ros_future.add_done_callback(lambda f, lane=lane, call_id=call_id: self._response(lane, call_id, f))

    def _response(self, lane: _Lane, call_id: int, ros_future) -> None:
        c = lane.in_flight.pop(call_id, None)
        if c is None:
            return  # timed out (or closed) already
        self._pump(lane)
        try:
            response = ros_future.result()
        except Exception as err:  # the call itself failed (e.g. shutdown): the caller still gets an answer
            self._resolve(c, error=ServiceCallError(f'{c.client.srv_name} failed: {err}'))
            return
        if response is None:
            self._resolve(c, error=ServiceCallError(f'{c.client.srv_name} gave no response'))
        else:
            self._resolve(c, response=response)

    def _deadline_callback(self) -> None:
        now = time.monotonic()
        for lane in self._lanes.values():
            expired = [call_id for call_id, c in lane.in_flight.items() if c.deadline <= now]
            for call_id in expired:
                c = lane.in_flight.pop(call_id)
                c.client.remove_pending_request(c.ros_future)
                self._expire(c)
            if any(c.deadline <= now for c in lane.waiting):
                keep = deque()
                for c in lane.waiting:
                    if c.deadline <= now:
                        self._expire(c)
                    else:
                        keep.append(c)
                lane.waiting = keep
            if expired:
                self._pump(lane)
        if not self._open():
            self._timer.cancel()

    def _expire(self, c: _Call) -> None:
        self._timeouts += 1
        self._resolve(c, error=ServiceTimeoutError(f'no answer from {c.client.srv_name} within {c.timeout:g} s'))

    def _open(self) -> bool:
        return any(lane.waiting or lane.in_flight for lane in self._lanes.values())

    @staticmethod
    def _resolve(c: _Call, response: Any = None, error: BaseException | None = None) -> None:
        if c.future.done():
            return
        if error is not None:
            c.future.set_exception(error)
        else:
            c.future.set_result(response)
