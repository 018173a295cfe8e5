"""The snapshot client against a scripted server on port 0: framings, kept-alive and closed connections, bad bytes."""

from __future__ import annotations

import socket
import threading

import cv2
import numpy as np
import pytest

from smart_camera.exceptions import ClosedBeforeResponse, HttpError, SourceReadError
from smart_camera.http_snapshot import SnapshotConnection
from smart_camera.sources import HttpSnapshotSource


class ScriptedServer:
    """Answers each request with the next scripted reply; ``(bytes, True)`` closes the connection after it."""

    def __init__(self, replies: list[tuple[bytes, bool]]) -> None:
        self.replies = list(replies)
        self.connections = 0
        self.requests: list[bytes] = []
        self._sock = socket.create_server(('127.0.0.1', 0))
        self.port = self._sock.getsockname()[1]
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self) -> None:
        while True:
            try:
                conn, _ = self._sock.accept()
            except OSError:
                return
            self.connections += 1
            with conn:
                while self.replies:
                    data = b''
                    while b'\r\n\r\n' not in data:
                        chunk = conn.recv(4096)
                        if not chunk:
                            break
                        data += chunk
                    if not data:
                        break
                    self.requests.append(data)
                    reply, close = self.replies.pop(0)
                    conn.sendall(reply)
                    if close:
                        break

    def close(self) -> None:
        self._sock.close()


def ok(body: bytes, *extra: str) -> bytes:
    head = ['HTTP/1.1 200 OK', f'Content-Length: {len(body)}', *extra]
    return ('\r\n'.join(head) + '\r\n\r\n').encode() + body


@pytest.fixture
def serve():
    servers = []

    def make(replies):
        servers.append(ScriptedServer(replies))
        return servers[-1]

    yield make
    for s in servers:
        s.close()


def test_two_snapshots_on_one_connection_and_the_request_sent(serve):
    server = serve([(ok(b'first', 'X-Frame-Index: 7'), False), (ok(b'second!'), False)])
    conn = SnapshotConnection('127.0.0.1', server.port, '/snapshot.bmp?a=1')
    a, b = conn.get(), conn.get()
    assert (a.status, bytes(a.body), a.headers['x-frame-index']) == (200, b'first', '7')
    assert bytes(b.body) == b'second!' and server.connections == 1
    assert server.requests[0].startswith(b'GET /snapshot.bmp?a=1 HTTP/1.1\r\n')
    assert f'Host: 127.0.0.1:{server.port}\r\n'.encode() in server.requests[0]
    conn.close()


def test_chunked_and_close_delimited_bodies_and_connection_close(serve):
    chunked = (b'HTTP/1.1 200 OK\r\nTransfer-Encoding: chunked\r\n\r\n'
               b'5;ext=1\r\nhello\r\n7\r\n, world\r\n0\r\nX-Trailer: t\r\n\r\n')
    server = serve([(chunked, False), (ok(b'bye', 'Connection: close'), True),
                    (b'HTTP/1.0 200 OK\r\n\r\nuntil the end', True), (ok(b'again'), False)])
    conn = SnapshotConnection('127.0.0.1', server.port, '/')
    assert bytes(conn.get().body) == b'hello, world'
    assert bytes(conn.get().body) == b'bye' and not conn.connected  # the server said close
    assert bytes(conn.get().body) == b'until the end' and not conn.connected  # no length: to the close
    assert bytes(conn.get().body) == b'again' and server.connections == 3


@pytest.mark.parametrize(('reply', 'match'), [
    (b'SMTP 220 hello\r\n\r\n', 'status line'),
    (b'HTTP/1.1 200 OK\r\nno colon here\r\n\r\n', 'header line'),
    (b'HTTP/1.1 200 OK\r\nContent-Length: 10\r\n\r\nshort', 'closed after 5 of 10'),
    (b'HTTP/1.1 200 OK\r\nContent-Length: ten\r\n\r\n', 'Content-Length'),
    (b'HTTP/1.1 200 OK\r\nTransfer-Encoding: chunked\r\n\r\nzz\r\n', 'chunk size'),
    (b'HTTP/1.1 200 OK\r\nX-Pad: ' + b'x' * 70000, 'response head'),
])
def test_bad_responses_are_http_errors_and_close_the_connection(serve, reply, match):
    server = serve([(reply, True)])
    conn = SnapshotConnection('127.0.0.1', server.port, '/')
    with pytest.raises(HttpError, match=match):
        conn.get()
    assert not conn.connected


def test_a_kept_alive_connection_the_server_closed_is_opened_again_once(serve):
    _ok, bmp = cv2.imencode('.bmp', np.full((4, 6, 3), 9, np.uint8))
    body = bmp.tobytes()
    server = serve([(ok(body, 'X-Frame-Index: 1'), True), (ok(body, 'X-Frame-Index: 2'), False)])
    source = HttpSnapshotSource(f'http://127.0.0.1:{server.port}/s.bmp')
    assert source.read().shape == (4, 6, 3) and source.frame_index == 1
    # The server closed after the first reply without saying so: the next read reconnects by itself.
    assert int(source.read()[0, 0, 0]) == 9 and source.frame_index == 2 and server.connections == 2
    source.close()


def test_a_server_that_closes_at_once_and_an_http_error_status(serve):
    server = serve([(b'', True), (b'', True), (ok(b'x').replace(b'200 OK', b'503 Busy'), False)])
    conn = SnapshotConnection('127.0.0.1', server.port, '/')
    with pytest.raises(ClosedBeforeResponse):
        conn.get()
    source = HttpSnapshotSource(f'http://127.0.0.1:{server.port}/s.bmp')
    with pytest.raises(SourceReadError, match='HTTP 503 Busy'):
        source.read()  # the second empty reply is retried once, then the 503
    server.close()
    source.close()
    with pytest.raises(SourceReadError, match='ConnectionRefusedError'):
        source.read()  # nobody listens any more
