"""The robots' serial endpoints: one TCP listening port per robot, served by one thread.

A robot's ``serial_url`` (``socket://HOST:PORT``; port 0 = any free port)
names where its endpoint listens; the bridge opens the same URL with
pyserial. One client at a time per robot, like a serial port: a new
connection replaces the previous one. Bytes go to :meth:`SimRobot.receive`.

Link-drop fault (:meth:`Endpoints.drop`): the endpoint closes the client and
its listening socket for N wall-clock seconds, so connection attempts are
refused meanwhile, then listens again on the same port.
"""

from __future__ import annotations

from collections.abc import Callable
import contextlib
from dataclasses import dataclass
import selectors
import socket
import threading
import time
from urllib.parse import urlparse

from .exceptions import SimError
from .robot import SimRobot


def parse_socket_url(url: str) -> tuple[str, int]:
    """``socket://host:port`` -> (host, port); SimError for anything else."""
    u = urlparse(url)
    if u.scheme != 'socket' or not u.hostname or u.port is None:
        raise SimError(f'serial_url {url!r}: the simulator serves only socket://HOST:PORT urls')
    return u.hostname, u.port


RELISTEN_AFTER = 0.1  # s between tries to listen again on a port that is still taken


@dataclass
class _Link:
    robot: SimRobot
    host: str
    port: int
    listener: socket.socket | None = None
    client: socket.socket | None = None
    closed_until: float = 0.0
    connections: int = 0
    drops: int = 0


class Endpoints:
    """Listening sockets of every robot and the thread that serves them."""

    def __init__(self, robots: list[SimRobot], on_data: Callable[[], None] | None = None,
                 bind_host: str | None = None) -> None:
        """``bind_host``: the address every endpoint listens on instead of its URL's host (the port stays)."""
        self._links: dict[int, _Link] = {}
        for r in robots:
            host, port = parse_socket_url(r.serial_url)
            self._links[r.id] = _Link(r, bind_host or host, port)
        self._sel = selectors.DefaultSelector()
        self._lock = threading.Lock()
        self._on_data = on_data or (lambda: None)
        self._stop = threading.Event()
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._sel.register(self._wake_r, selectors.EVENT_READ, ('wake', None))
        self._thread: threading.Thread | None = None

    # ---------------------------------------------------------- lifecycle
    def open(self) -> None:
        """Bind every robot's port (raises SimError naming the robot when one is taken)."""
        for link in self._links.values():
            self._listen(link, first=True)

    def start(self) -> None:
        """Serve in a background thread."""
        self._thread = threading.Thread(target=self._run, name='serial-endpoints', daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop the thread and close every socket."""
        self._stop.set()
        self._wake()
        if self._thread is not None:
            self._thread.join(2.0)
        with self._lock:
            for link in self._links.values():
                self._close_link(link)
        self._sel.close()
        self._wake_r.close()
        self._wake_w.close()

    def url(self, robot_id: int) -> str:
        """The URL the robot's endpoint really listens on."""
        link = self._links[robot_id]
        return f'socket://{link.host}:{link.port}'

    def drop(self, robot_id: int, seconds: float) -> None:
        """Close the robot's link for ``seconds`` (connections refused meanwhile)."""
        with self._lock:
            link = self._links[robot_id]
            self._close_link(link)
            link.closed_until = time.monotonic() + seconds
            link.drops += 1
        self._wake()

    def status(self, robot_id: int) -> dict:
        """Link state of one robot for ``/state``."""
        link = self._links[robot_id]
        return {
            'link_open': link.listener is not None,
            'connected': link.client is not None,
            'connections': link.connections,
            'link_drops': link.drops,
            'link_closed_for': max(0.0, link.closed_until - time.monotonic()) if link.listener is None else 0.0,
        }

    # ---------------------------------------------------------- internals
    def _wake(self) -> None:
        with contextlib.suppress(OSError):
            self._wake_w.send(b'x')

    def _listen(self, link: _Link, first: bool = False) -> bool:
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((link.host, link.port))
        except OSError as err:
            s.close()
            if first:
                raise SimError(f'robot {link.robot.id}: cannot listen on {link.host}:{link.port} '
                               f'(its serial_url {link.robot.serial_url}): {err.strerror or err}') from err
            return False
        s.listen(2)
        s.setblocking(False)
        link.port = s.getsockname()[1]
        link.listener = s
        link.robot.link_open = True
        self._sel.register(s, selectors.EVENT_READ, ('accept', link))
        return True

    def _close_client(self, link: _Link) -> None:
        if link.client is not None:
            with contextlib.suppress(KeyError, ValueError):
                self._sel.unregister(link.client)
            with contextlib.suppress(OSError):
                link.client.close()
            link.client = None
        link.robot.connected = False

    def _close_link(self, link: _Link) -> None:
        self._close_client(link)
        if link.listener is not None:
            with contextlib.suppress(KeyError, ValueError):
                self._sel.unregister(link.listener)
            with contextlib.suppress(OSError):
                link.listener.close()
            link.listener = None
        link.robot.link_open = False

    def _timeout(self) -> float | None:
        """How long the selector may wait: until the first closed link reopens (None: until something happens)."""
        with self._lock:
            reopen = [link.closed_until for link in self._links.values() if link.listener is None]
        return max(0.0, min(reopen) - time.monotonic()) if reopen else None

    def _run(self) -> None:
        while not self._stop.is_set():
            events = self._sel.select(timeout=self._timeout())  # drop() and close() wake it
            now = time.monotonic()
            with self._lock:
                for key, _ in events:
                    what, link = key.data
                    if what == 'wake':
                        with contextlib.suppress(OSError):
                            self._wake_r.recv(4096)
                    elif what == 'accept':
                        self._accept(link)
                    elif what == 'read':
                        self._read(link, key.fileobj)
                for link in self._links.values():
                    reopen = link.listener is None and now >= link.closed_until and not self._stop.is_set()
                    if reopen and not self._listen(link):
                        link.closed_until = now + RELISTEN_AFTER  # the port is still taken: again soon

    def _accept(self, link: _Link) -> None:
        if link.listener is None:
            return
        try:
            conn, _ = link.listener.accept()
        except (BlockingIOError, OSError):
            return
        self._close_client(link)  # one user at a time, like a serial port: the newest wins
        conn.setblocking(False)
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        link.client = conn
        link.connections += 1
        link.robot.connected = True
        self._sel.register(conn, selectors.EVENT_READ, ('read', link))

    def _read(self, link: _Link, sock: socket.socket) -> None:
        if sock is not link.client:
            return
        try:
            data = sock.recv(65536)
        except BlockingIOError:
            return
        except OSError:
            data = b''
        if not data:
            self._close_client(link)
            return
        link.robot.receive(data)
        self._on_data()
