"""Fakes for tests and benchmarks: a TCP serial endpoint that records what a link writes, and a recording port."""

from __future__ import annotations

from collections.abc import Callable
import socket
import threading
import time

import serial


class FakeEndpoint:
    """Accepts one connection at a time on 127.0.0.1 (port 0 = any free port), records every byte with its time.

    ``close()`` drops the connection and stops listening (a vanished port);
    ``reopen()`` listens again on the same port.
    """

    def __init__(self, port: int = 0) -> None:
        self.port = port
        self.data = bytearray()
        self.chunks: list[tuple[float, int]] = []  # (arrival time, offset of the chunk's first byte)
        self.connections = 0
        self._lock = threading.Lock()
        self._server: socket.socket | None = None
        self._conn: socket.socket | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.reopen()

    @property
    def url(self) -> str:
        return f'socket://127.0.0.1:{self.port}'

    def reopen(self) -> None:
        srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        srv.bind(('127.0.0.1', self.port))
        srv.listen(1)
        srv.settimeout(0.05)
        self.port = srv.getsockname()[1]
        self._server = srv
        self._stop.clear()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self._server.accept()
            except (TimeoutError, OSError):
                continue
            conn.settimeout(0.05)
            with self._lock:
                self._conn = conn
                self.connections += 1
            while not self._stop.is_set():
                try:
                    buf = conn.recv(65536)
                except TimeoutError:
                    continue
                except OSError:
                    break
                if not buf:
                    break
                now = time.monotonic()
                with self._lock:
                    self.chunks.append((now, len(self.data)))
                    self.data += buf
            conn.close()
            with self._lock:
                self._conn = None

    @property
    def connected(self) -> bool:
        with self._lock:
            return self._conn is not None

    def received(self) -> bytes:
        with self._lock:
            return bytes(self.data)

    def arrival_of(self, offset: int) -> float | None:
        """Arrival time of the byte at ``offset`` (None if not yet received)."""
        with self._lock:
            best = None
            for t, off in self.chunks:
                if off <= offset:
                    best = t
                else:
                    break
            return best if offset < len(self.data) else None

    def clear(self) -> None:
        with self._lock:
            self.data.clear()
            self.chunks.clear()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        if self._server is not None:
            self._server.close()
            self._server = None


class RecordingPort:
    """A port stand-in that records (clock time, bytes) per write and can fail on demand."""

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self.clock = clock
        self.writes: list[tuple[float, bytes]] = []
        self.fail = False
        self.closed = False

    def write(self, data: bytes) -> int:
        if self.fail:
            raise serial.SerialException('device vanished')
        self.writes.append((self.clock(), bytes(data)))
        return len(data)

    def read(self, _n: int) -> bytes:
        if self.fail:
            raise serial.SerialException('socket disconnected')
        return b''

    def close(self) -> None:
        self.closed = True
