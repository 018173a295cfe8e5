"""One HTTP/1.1 connection that GETs the same resource again and again: an IP camera's snapshot.

``http.client`` costs ~0.6 ms of CPU a request here before the body is read (the request
built header by header, the response's headers parsed by the ``email`` package): half the
capture thread's time per frame. This client sends a request prepared once, reads the
response head into one buffer, splits its few lines, and reads the body straight into one
``bytearray`` of its length (``recv_into``: the one copy from the socket), ~0.1 ms before
the body. It reads what snapshot cameras send: a ``Content-Length`` body, a chunked one, or
one that ends when the server closes the connection; ``Connection: close`` is honoured.
Errors are :class:`HttpError` (a malformed response) or ``OSError`` (the socket's), and the
connection is closed after either; the caller reconnects (``connect`` on the next ``get``).
"""

from __future__ import annotations

from dataclasses import dataclass
import socket
import ssl

import numpy as np

from smart_camera.exceptions import ClosedBeforeResponse, HttpError

MAX_HEAD = 65536  # bytes of status line and headers at most
_CRLF2 = b'\r\n\r\n'


@dataclass(frozen=True)
class Response:
    """A response: status, reason, headers (lower-case names), body (bytes-like, read-write)."""

    status: int
    reason: str
    headers: dict[str, str]
    body: memoryview


class SnapshotConnection:
    """``get()`` the resource ``path`` of ``host:port`` over one kept-alive connection (TLS when ``https``)."""

    def __init__(self, host: str, port: int | None, path: str, https: bool = False, timeout: float = 2.0) -> None:
        self.host, self.https, self.timeout = host, https, timeout
        self.port = port if port is not None else (443 if https else 80)
        default = 443 if https else 80
        authority = host if self.port == default else f'{host}:{self.port}'
        if ':' in host and not host.startswith('['):  # an IPv6 literal
            authority = f'[{host}]' if self.port == default else f'[{host}]:{self.port}'
        self._request = (f'GET {path} HTTP/1.1\r\nHost: {authority}\r\nConnection: keep-alive\r\n'
                         'Accept: image/*\r\nUser-Agent: smart-camera\r\n\r\n').encode('latin-1')
        self._sock: socket.socket | None = None
        self._buf = bytearray(MAX_HEAD)
        self._view = memoryview(self._buf)

    @property
    def connected(self) -> bool:
        return self._sock is not None

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def get(self) -> Response:
        """One GET; raises HttpError, ClosedBeforeResponse or OSError (the connection is closed then)."""
        if self._sock is None:
            self._connect()
        try:
            self._sock.sendall(self._request)
            status, reason, headers, rest = self._read_head()
            body = self._read_body(status, headers, rest)
        except BaseException:
            self.close()
            raise
        if headers.get('connection', '').lower() == 'close':
            self.close()
        return Response(status, reason, headers, body)

    def _connect(self) -> None:
        sock = socket.create_connection((self.host, self.port), timeout=self.timeout)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        if self.https:
            sock = ssl.create_default_context().wrap_socket(sock, server_hostname=self.host)
        self._sock = sock

    def _read_head(self) -> tuple[int, str, dict[str, str], bytes]:
        """Status, reason, headers, and the bytes after the head already received (the body's start)."""
        n = 0
        while True:
            got = self._sock.recv_into(self._view[n:])
            if got == 0:
                if n == 0:
                    raise ClosedBeforeResponse('the server closed the connection')
                raise HttpError(f'the connection closed inside the response head ({n} bytes)')
            end = self._buf.find(_CRLF2, max(0, n - 3), n + got)
            n += got
            if end >= 0:
                break
            if n >= MAX_HEAD:
                raise HttpError(f'no end of the response head in its first {MAX_HEAD} bytes')
        lines = bytes(self._buf[:end]).decode('latin-1').split('\r\n')
        version, _, rest = lines[0].partition(' ')
        code, _, reason = rest.partition(' ')
        if not version.startswith('HTTP/1.') or not code.isdigit() or len(code) != 3:
            raise HttpError(f'not an HTTP/1.x status line: {lines[0][:80]!r}')
        headers: dict[str, str] = {}
        for line in lines[1:]:
            name, sep, value = line.partition(':')
            if not sep:
                raise HttpError(f'malformed header line: {line[:80]!r}')
            key = name.strip().lower()
            headers[key] = f'{headers[key]}, {value.strip()}' if key in headers else value.strip()
        if version == 'HTTP/1.0' and headers.get('connection', '').lower() != 'keep-alive':
            headers['connection'] = 'close'  # a 1.0 server closes unless it says otherwise
        return int(code), reason, headers, bytes(self._buf[end + 4:n])

    def _read_body(self, status: int, headers: dict[str, str], start: bytes) -> memoryview:
        if status in (204, 304) or 100 <= status < 200:
            return memoryview(bytearray())
        if 'chunked' in headers.get('transfer-encoding', '').lower():
            return memoryview(self._read_chunked(start))
        length = headers.get('content-length')
        if length is None:  # the body ends where the server closes the connection
            headers['connection'] = 'close'
            return memoryview(self._read_to_close(start))
        if not length.isdigit():
            raise HttpError(f'bad Content-Length {length[:40]!r}')
        return self._read_exactly(int(length), start)

    def _read_exactly(self, length: int, start: bytes) -> memoryview:
        # Not zeroed first, as bytearray(length) would be (0.1-0.2 ms for a 720p frame).
        view = memoryview(np.empty(length, np.uint8)).cast('B')
        have = min(len(start), length)
        view[:have] = start[:have]
        while have < length:
            got = self._sock.recv_into(view[have:])
            if got == 0:
                raise HttpError(f'the connection closed after {have} of {length} body bytes')
            have += got
        return view

    def _read_to_close(self, start: bytes) -> bytearray:
        body = bytearray(start)
        while True:
            chunk = self._sock.recv(1 << 20)
            if not chunk:
                return body
            body += chunk

    def _read_chunked(self, start: bytes) -> bytearray:
        body = bytearray()
        pending = bytearray(start)
        while True:
            line, pending = self._line(pending)
            size_text = line.split(b';', 1)[0].strip()
            try:
                size = int(size_text, 16)
            except ValueError:
                raise HttpError(f'bad chunk size {size_text[:20]!r}') from None
            if size == 0:
                while True:  # trailer lines, up to the empty one
                    line, pending = self._line(pending)
                    if not line:
                        return body
            while len(pending) < size + 2:
                chunk = self._sock.recv(max(65536, size + 2 - len(pending)))
                if not chunk:
                    raise HttpError('the connection closed inside a chunk')
                pending += chunk
            body += pending[:size]
            del pending[:size + 2]

    def _line(self, pending: bytearray) -> tuple[bytes, bytearray]:
        """The next CRLF-terminated line of a chunked body (without it), and what follows."""
        while True:
            end = pending.find(b'\r\n')
            if end >= 0:
                return bytes(pending[:end]), pending[end + 2:]
            if len(pending) > MAX_HEAD:
                raise HttpError('a chunk-size line longer than 64 KiB')
            chunk = self._sock.recv(65536)
            if not chunk:
                raise HttpError('the connection closed inside a chunked body')
            pending += chunk
