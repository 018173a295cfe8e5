"""The gateway's TCP server: an asyncio loop in its own thread, one :class:`LegacySession` per client.

No ROS here. The backend (the ROS node) is called from the I/O thread and must
not block; the callbacks it gets (``done``, ``task_ended``) may be called from
any thread: they hop back onto the I/O loop with ``call_soon_threadsafe``.

Isolation between clients:

- a client whose replies pile up beyond ``max_send_buffer`` bytes (it does not
  read) is dropped at once: ``transport.abort()``, never a blocking write;
- garbage, a stalled partial frame or a disconnect mid-frame only touch that
  client's session;
- connections over ``max_clients`` or from outside the allowlist are closed
  right after accept (and logged).

Exposure: bound to anything but 127.0.0.1, ::1 or localhost
(:func:`smart_ros.access.is_local_bind`), the server refuses to start without
an allowlist: an open legacy port would let anyone on the network drive the
robots.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
import contextlib
from dataclasses import dataclass
import ipaddress
import logging
import socket
import threading
from typing import Any

from smart_ros.access import is_local_bind

from .dispatch import Backend, Dispatcher, ServiceOutcome, ServiceRequest
from .exceptions import LegacyConfigError, LegacyError
from .session import LegacySession


@dataclass(frozen=True)
class ServerConfig:
    """Transport settings of the gateway (see docs/gateway.md for each one)."""

    bind_address: str = '127.0.0.1'
    port: int = 5555
    max_clients: int = 64
    rate_limit: float = 200.0
    rate_burst: float = 100.0
    allowlist: tuple[Any, ...] = ()  # ipaddress networks; empty = anyone (only when bound to this host)
    max_send_buffer: int = 65536
    socket_send_buffer: int = 0  # SO_SNDBUF of accepted sockets; 0 = kernel default


def exposure_problem(config: ServerConfig) -> str | None:
    """Why the server must not start with ``config`` (exposed without an allowlist), or None."""
    if not is_local_bind(config.bind_address) and not config.allowlist:
        return (f'bind_address {config.bind_address!r} is reachable from other hosts: set allowlist to the '
                'client networks allowed to connect (e.g. ["192.168.1.0/24"]), or bind 127.0.0.1')
    return None


_SLICE = 7 * 256  # bytes of one client processed per turn of the I/O loop


class _ThreadSafeBackend:
    """Wraps the backend's callbacks so they run on the I/O loop, whichever thread calls them."""

    def __init__(self, backend: Backend, loop: asyncio.AbstractEventLoop) -> None:
        self._backend = backend
        self._loop = loop

    def where(self, robot_id: int) -> tuple[int, int] | None:
        return self._backend.where(robot_id)

    def call(
        self,
        request: ServiceRequest,
        done: Callable[[ServiceOutcome], None],
        task_ended: Callable[[bool], None] | None,
    ) -> None:
        loop = self._loop

        def done_ts(outcome: ServiceOutcome) -> None:
            with contextlib.suppress(RuntimeError):  # loop closed: the gateway is shutting down
                loop.call_soon_threadsafe(done, outcome)

        ended_ts = None
        if task_ended is not None:
            def ended_ts(reached: bool) -> None:
                with contextlib.suppress(RuntimeError):
                    loop.call_soon_threadsafe(task_ended, reached)

        self._backend.call(request, done_ts, ended_ts)


class _Connection(asyncio.Protocol):
    def __init__(self, server: GatewayServer) -> None:
        self._server = server
        self._transport: asyncio.Transport | None = None
        self.session: LegacySession | None = None
        self.peer = '?'
        self._half_closed = False
        self._rest: memoryview | None = None  # bytes of a big read not yet processed
        self._paused = False

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self._transport = transport  # type: ignore[assignment]
        server = self._server
        peer = transport.get_extra_info('peername')
        self.peer = f'{peer[0]}:{peer[1]}' if peer else '?'
        reason = server.admission_refusal(peer[0] if peer else '')
        if reason is not None:
            server.count('refused')
            server.log.warning(f'legacy client {self.peer} refused: {reason}')
            transport.abort()
            return
        sock = transport.get_extra_info('socket')
        if sock is not None and server.config.socket_send_buffer > 0:
            with contextlib.suppress(OSError):
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, server.config.socket_send_buffer)
        self.session = LegacySession(
            server.dispatcher,
            self._send,
            rate_limit=server.config.rate_limit,
            rate_burst=server.config.rate_burst,
        )
        server.connections.add(self)
        server.count('accepted')

    def data_received(self, data: bytes) -> None:
        if self.session is None:
            return
        if self._rest is not None:  # still working through an earlier big read
            self._rest = memoryview(bytes(self._rest) + data)
            return
        self._feed(memoryview(data))

    def _feed(self, data: memoryview) -> None:
        # Take at most _SLICE bytes per turn of the loop, so one client that
        # floods (a 256 KiB read is ~37,000 frames, ~80 ms of work) cannot hold
        # up the others; its socket is not read meanwhile (TCP backpressure).
        session, transport = self.session, self._transport
        if session is None or transport is None or session.closed:
            self._rest = None
            return
        if len(data) > _SLICE:
            self._rest = data[_SLICE:]  # set first: a reply sent meanwhile must see work is left
            if not self._paused and not transport.is_closing():
                transport.pause_reading()
                self._paused = True
            asyncio.get_running_loop().call_soon(self._continue)
            session.incoming(data[:_SLICE])
            return
        self._rest = None
        session.incoming(data)
        if self._paused and not transport.is_closing():
            transport.resume_reading()
            self._paused = False
        self._finish_if_half_closed()

    def _continue(self) -> None:
        if self._rest is not None:
            self._feed(self._rest)

    def eof_received(self) -> bool:
        # The client shut down its sending side (``nc -N``): answer what it
        # sent, then close. Later MOVE_TO notifications are not waited for.
        if self.session is not None and (self.session.pending or self._rest is not None):
            self._half_closed = True
            return True
        return False

    def _finish_if_half_closed(self) -> None:
        transport = self._transport
        if (self._half_closed and self._rest is None and self.session is not None and not self.session.pending
                and transport is not None and not transport.is_closing()):
            transport.close()

    def _send(self, data: bytes) -> None:
        transport = self._transport
        if transport is None or transport.is_closing():
            return
        transport.write(data)
        if self._half_closed:
            self._finish_if_half_closed()
            if transport.is_closing():
                return
        if transport.get_write_buffer_size() > self._server.config.max_send_buffer:
            self._server.count('dropped_slow')
            self._server.log.warning(
                f'legacy client {self.peer} dropped: it does not read its replies '
                f'(more than {self._server.config.max_send_buffer} bytes waiting)'
            )
            self._drop()

    def _drop(self) -> None:
        if self.session is not None:
            self.session.close()
        if self._transport is not None:
            self._transport.abort()

    def connection_lost(self, exc: Exception | None) -> None:
        if self.session is not None:
            if self.session.mid_frame:
                self._server.count('closed_mid_frame')
            self.session.close()
            if self in self._server.connections:
                self._server.connections.discard(self)
                self._server.session_closed(self.session)


class GatewayServer:
    """TCP server of the legacy protocol running an asyncio loop in a daemon thread."""

    def __init__(
        self,
        config: ServerConfig,
        backend: Backend,
        robot_ids: frozenset[int],
        grid: Any,
        log: Any = None,
    ) -> None:
        self.config = config
        self.log = log if log is not None else logging.getLogger(__name__)
        self._backend = backend
        self._robot_ids = robot_ids
        self._grid = grid
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._server: asyncio.AbstractServer | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self.dispatcher: Dispatcher | None = None
        self.connections: set[_Connection] = set()
        self.address: tuple[str, int] | None = None
        self.stats: dict[str, int] = {'accepted': 0, 'refused': 0, 'dropped_slow': 0, 'closed_mid_frame': 0}
        self._closed_totals = {'frames': 0, 'framing_errors': 0, 'rate_limited': 0}
        #: Counters for monitoring, replaced whole once a second by the I/O thread (safe to read anywhere).
        self.snapshot: dict[str, int] = {'clients': 0, **self.stats, **self._closed_totals}

    # ------------------------------------------------------------------ admission
    def admission_refusal(self, host: str) -> str | None:
        """Why a new client from ``host`` must be refused, or None."""
        if self.config.allowlist:
            try:
                address = ipaddress.ip_address(host.split('%')[0])
            except ValueError:
                return f'address {host!r} is not an IP address'
            if not any(address in net for net in self.config.allowlist):
                return f'{host} is not in the allowlist'
        if len(self.connections) >= self.config.max_clients:
            return f'already {len(self.connections)} clients (max_clients)'
        return None

    def count(self, what: str) -> None:
        self.stats[what] = self.stats.get(what, 0) + 1

    def session_closed(self, session: LegacySession) -> None:
        totals = self._closed_totals
        totals['frames'] += session.frames
        totals['framing_errors'] += session.framing_errors
        totals['rate_limited'] += session.rate_limited

    def _take_snapshot(self) -> None:
        totals = dict(self._closed_totals)
        for conn in self.connections:
            if conn.session is not None:
                totals['frames'] += conn.session.frames
                totals['framing_errors'] += conn.session.framing_errors
                totals['rate_limited'] += conn.session.rate_limited
        self.snapshot = {'clients': len(self.connections), **self.stats, **totals}
        if self._loop is not None:
            self._loop.call_later(1.0, self._take_snapshot)

    # ------------------------------------------------------------------ lifecycle
    def start(self, timeout: float = 10.0) -> tuple[str, int]:
        """Start the I/O thread; return the (host, port) it listens on.

        Raises :class:`LegacyConfigError` when exposed without an allowlist
        (:func:`exposure_problem`), :class:`LegacyError` when it cannot bind.
        """
        problem = exposure_problem(self.config)
        if problem is not None:
            raise LegacyConfigError(problem)
        self._thread = threading.Thread(target=self._run, name='legacy-gateway-io', daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout):
            raise LegacyError(f'the gateway did not start listening within {timeout} s')
        if self._error is not None:
            raise LegacyError(
                f'cannot listen on {self.config.bind_address}:{self.config.port}: {self._error}'
            ) from self._error
        if self.address is None:
            raise LegacyError('the gateway stopped before it was listening')
        return self.address

    def _run(self) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        asyncio.set_event_loop(loop)
        self.dispatcher = Dispatcher(_ThreadSafeBackend(self._backend, loop), self._robot_ids, self._grid)
        try:
            self._server = loop.run_until_complete(
                loop.create_server(
                    lambda: _Connection(self),
                    self.config.bind_address,
                    self.config.port,
                    reuse_address=True,
                    backlog=256,
                )
            )
            sockname = self._server.sockets[0].getsockname()
            self.address = (sockname[0], sockname[1])
        except (OSError, ValueError) as err:
            self._error = err
            self._ready.set()
            loop.close()
            return
        self._ready.set()
        loop.call_soon(self._take_snapshot)
        try:
            loop.run_forever()
        finally:
            self._server.close()
            for conn in list(self.connections):
                conn._drop()
            with contextlib.suppress(Exception):
                loop.run_until_complete(asyncio.sleep(0))
            loop.close()

    def call_soon(self, fn: Callable[..., Any], *args: Any) -> None:
        """Run ``fn(*args)`` on the I/O thread (thread-safe)."""
        if self._loop is not None and not self._loop.is_closed():
            with contextlib.suppress(RuntimeError):
                self._loop.call_soon_threadsafe(fn, *args)

    def stop(self, timeout: float = 5.0) -> None:
        """Close every connection and stop the I/O thread."""
        loop = self._loop
        if loop is not None and not loop.is_closed():
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(loop.stop)
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None

    @property
    def client_count(self) -> int:
        return len(self.connections)
