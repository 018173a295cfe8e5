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

from smart_common.server_thread import ServerThread
from smart_ros.access import is_local_bind

from .dispatch import Backend, Cell, Dispatcher, ServiceOutcome, ServiceRequest, WhereAnswer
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

    def __init__(self, backend: Backend, call_soon: Callable[..., None]) -> None:
        self._backend = backend
        self._call_soon = call_soon  # ServerThread.call_soon: thread-safe, a no-op once the loop is closed

    def where(self, robot_id: int, later: Callable[[Cell | None], None]) -> WhereAnswer:
        call_soon = self._call_soon
        return self._backend.where(robot_id, lambda cell: call_soon(later, cell))

    def call(
        self,
        request: ServiceRequest,
        done: Callable[[ServiceOutcome], None],
        task_ended: Callable[[bool], None] | None,
    ) -> None:
        call_soon = self._call_soon
        ended_ts = None if task_ended is None else (lambda reached: call_soon(task_ended, reached))
        self._backend.call(request, lambda outcome: call_soon(done, outcome), ended_ts)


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
        server.add_connection(self)
        server.count('accepted')

    def data_received(self, data: bytes) -> None:
        if self.session is None:
            return
        self._server.stats_changed()  # frames, framing errors, rate-limited: counted as they are fed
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
            self._server.remove_connection(self)


class GatewayServer:
    """TCP server of the legacy protocol, on an asyncio loop in a daemon thread (:class:`ServerThread`).

    ``on_stats()`` (optional) is called from the I/O thread when a counter of :meth:`stats`
    changed for the first time since the last :meth:`stats` call: a nudge, never a timer, so
    an idle gateway does nothing. ``on_clients(n)`` (optional) is called from the I/O thread
    whenever the number of connected clients changes.
    """

    def __init__(
        self,
        config: ServerConfig,
        backend: Backend,
        robot_ids: frozenset[int],
        grid: Any,
        log: Any = None,
        on_stats: Callable[[], None] | None = None,
        on_clients: Callable[[int], None] | None = None,
    ) -> None:
        self.config = config
        self.log = log if log is not None else logging.getLogger(__name__)
        self._backend = backend
        self._robot_ids = robot_ids
        self._grid = grid
        self._on_stats = on_stats
        self._on_clients = on_clients
        self._io = ServerThread('legacy-gateway-io', self._open, self._close)
        self._server: asyncio.AbstractServer | None = None
        self.dispatcher: Dispatcher | None = None
        self.connections: set[_Connection] = set()
        self._lock = threading.Lock()  # connections and the closed totals, read by stats() from any thread
        self._stats_nudged = False
        self.address: tuple[str, int] | None = None
        self.stats: dict[str, int] = {'accepted': 0, 'refused': 0, 'dropped_slow': 0, 'closed_mid_frame': 0}
        self._closed_totals = {'frames': 0, 'framing_errors': 0, 'rate_limited': 0}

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

    # ------------------------------------------------------------------ counters (I/O thread)
    def count(self, what: str) -> None:
        self.stats[what] = self.stats.get(what, 0) + 1
        self.stats_changed()

    def stats_changed(self) -> None:
        """A counter changed: nudge ``on_stats`` once until the next :meth:`stats` read."""
        if not self._stats_nudged:
            self._stats_nudged = True
            if self._on_stats is not None:
                self._on_stats()

    def add_connection(self, conn: _Connection) -> None:
        with self._lock:
            self.connections.add(conn)
            count = len(self.connections)
        self._clients_changed(count)

    def remove_connection(self, conn: _Connection) -> None:
        with self._lock:
            if conn not in self.connections:
                return
            self.connections.discard(conn)
            count = len(self.connections)
            session = conn.session
            if session is not None:
                totals = self._closed_totals
                totals['frames'] += session.frames
                totals['framing_errors'] += session.framing_errors
                totals['rate_limited'] += session.rate_limited
        self._clients_changed(count)

    def _clients_changed(self, count: int) -> None:
        self.stats_changed()
        if self._on_clients is not None:
            self._on_clients(count)

    def snapshot(self) -> dict[str, int]:
        """Every counter now (clients, accepted, refused, dropped, frames, ...); any thread.

        Reading re-arms the ``on_stats`` nudge.
        """
        self._stats_nudged = False
        with self._lock:
            totals = dict(self._closed_totals)
            sessions = [c.session for c in self.connections if c.session is not None]
            clients = len(self.connections)
        for session in sessions:
            totals['frames'] += session.frames
            totals['framing_errors'] += session.framing_errors
            totals['rate_limited'] += session.rate_limited
        return {'clients': clients, **self.stats, **totals}

    # ------------------------------------------------------------------ lifecycle
    def start(self, timeout: float = 10.0) -> tuple[str, int]:
        """Start the I/O thread; return the (host, port) it listens on.

        Raises :class:`LegacyConfigError` when exposed without an allowlist
        (:func:`exposure_problem`), :class:`LegacyError` when it cannot bind.
        """
        problem = exposure_problem(self.config)
        if problem is not None:
            raise LegacyConfigError(problem)
        try:
            self.address = self._io.start(timeout)
        except TimeoutError as err:
            raise LegacyError(f'the gateway did not start listening within {timeout} s') from err
        except (OSError, ValueError) as err:
            raise LegacyError(f'cannot listen on {self.config.bind_address}:{self.config.port}: {err}') from err
        return self.address

    async def _open(self) -> tuple[str, int]:
        loop = asyncio.get_running_loop()
        self.dispatcher = Dispatcher(_ThreadSafeBackend(self._backend, self._io.call_soon), self._robot_ids,
                                     self._grid)
        self._server = await loop.create_server(
            lambda: _Connection(self), self.config.bind_address, self.config.port, reuse_address=True, backlog=256)
        sockname = self._server.sockets[0].getsockname()
        return (sockname[0], sockname[1])

    async def _close(self) -> None:
        if self._server is not None:
            self._server.close()
        for conn in list(self.connections):
            conn._drop()
        await asyncio.sleep(0)  # let the aborted transports call connection_lost

    def call_soon(self, fn: Callable[..., Any], *args: Any) -> None:
        """Run ``fn(*args)`` on the I/O thread (thread-safe)."""
        self._io.call_soon(fn, *args)

    def stop(self, timeout: float = 5.0) -> None:
        """Close every connection and stop the I/O thread."""
        self._io.stop(timeout)

    @property
    def client_count(self) -> int:
        return len(self.connections)
