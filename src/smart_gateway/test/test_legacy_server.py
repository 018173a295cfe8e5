"""The legacy TCP server with a fake backend (real sockets, no ROS): isolation between clients."""

from __future__ import annotations

import contextlib
import queue
import random
import socket
import threading
import time

import pytest
from smart_harness import wait_until

from smart_gateway.codec import encode_request
from smart_gateway.config import parse_allowlist
from smart_gateway.dispatch import Grid, ServiceOutcome, Status
from smart_gateway.server import GatewayServer, ServerConfig


class ThreadedBackend:
    """Answers every call from its own thread after a random delay (like the node's executor)."""

    def __init__(self, delay: float = 0.01) -> None:
        self.delay = delay
        self.calls = 0
        self._jobs: queue.Queue = queue.Queue()
        self._stop = False
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def where(self, robot_id, later):
        return (10 * robot_id, 20 * robot_id)

    def call(self, request, done, task_ended):
        self.calls += 1
        self._jobs.put((time.monotonic() + random.uniform(0, self.delay), request, done, task_ended))

    def _run(self):
        held = []
        while not self._stop:
            with contextlib.suppress(queue.Empty):
                held.append(self._jobs.get(timeout=0.005))
            now = time.monotonic()
            random.shuffle(held)  # answer in any order
            for job in [j for j in held if j[0] <= now]:
                held.remove(job)
                _, request, done, task_ended = job
                done(ServiceOutcome(Status.ACCEPTED, f'task-{request.robot_id}'))
                if task_ended is not None:
                    task_ended(True)

    def close(self):
        self._stop = True
        self._thread.join(2)


@pytest.fixture
def server_factory():
    made = []

    def make(backend=None, **overrides):
        backend = backend or ThreadedBackend()
        params = {'bind_address': '127.0.0.1', 'port': 0, 'rate_limit': 0.0, **overrides}
        server = GatewayServer(ServerConfig(**params), backend, frozenset({1, 2, 3}), Grid())
        server.start()
        made.append((server, backend))
        return server

    yield make
    for server, backend in made:
        server.stop()
        if hasattr(backend, 'close'):
            backend.close()


def connect(server, rcvbuf: int | None = None) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    if rcvbuf:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
    sock.settimeout(10)
    sock.connect(server.address)
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return sock


def read_exact(sock: socket.socket, n: int) -> bytes:
    data = b''
    while len(data) < n:
        chunk = sock.recv(n - len(data))
        if not chunk:
            raise AssertionError(f'connection closed after {len(data)} of {n} bytes: {data!r}')
        data += chunk
    return data


def where(robot):
    return bytes([0x37, 0x30 + robot, 0x2C, 10 * robot, 0x2C, 20 * robot, 0x25])


def test_split_and_concatenated_frames_and_garbage(server_factory):
    server = server_factory()
    sock = connect(server)
    stream = encode_request(7, 1) + b'garbage,%' + encode_request(2, 2) + encode_request(7, 3)
    for i in range(len(stream)):  # one byte per send, with TCP_NODELAY: many small reads
        sock.sendall(stream[i:i + 1])
    expected = where(1) + b'00,9,0%' + b'22,0,0%' + where(3)
    assert read_exact(sock, len(expected)) == expected
    sock.sendall(stream * 20)
    assert read_exact(sock, len(expected) * 20) == expected * 20
    sock.close()


def test_100_clients_at_once_each_in_its_own_order(server_factory):
    server = server_factory(max_clients=200)
    socks = [connect(server) for _ in range(100)]
    plans = []
    for sock in socks:
        frames = [random.choice([(1, 1, 5, 5), (3, 2, 3, 0), (7, 3, 0, 0), (2, 0, 0, 0), (9, 1, 0, 0)])
                  for _ in range(20)]
        plans.append(frames)
        sock.sendall(b''.join(encode_request(*f) for f in frames))
    for sock, frames in zip(socks, plans, strict=True):
        got = read_exact(sock, 7 * len(frames) + 7 * sum(f[0] == 1 for f in frames))
        replies = [got[i:i + 7] for i in range(0, len(got), 7)]
        # every MOVE_TO is followed, some time later, by its D notification; the
        # replies proper (without the notifications) come in request order
        proper = [r for r in replies if r[3:4] != b'D']
        expected = []
        for c, r, _, _ in frames:
            if c == 7:
                expected.append(where(r))
            elif c == 9:
                expected.append(b'91,1,0%')
            else:
                expected.append(bytes([0x30 + c, 0x30 + r]) + b',0,0%')
        assert proper == expected
        assert sum(r == b'11,D,0%' for r in replies) == sum(f[0] == 1 for f in frames)
        # a notification never comes before the reply to its own request
        first_reply = replies.index(b'11,0,0%') if b'11,0,0%' in replies else None
        if first_reply is not None:
            assert replies.index(b'11,D,0%') > first_reply
    wait_until(lambda: server.client_count == 100, 5, '100 clients connected')
    for sock in socks:
        sock.close()
    wait_until(lambda: server.client_count == 0, 10, 'all clients gone')


def test_a_client_that_never_reads_is_dropped_and_others_go_on(server_factory):
    server = server_factory(max_send_buffer=4096, socket_send_buffer=4096)
    good = connect(server)
    lazy = connect(server, rcvbuf=4096)
    chunk = encode_request(7, 1) * 2000
    dropped = False
    deadline = time.monotonic() + 20
    lazy.settimeout(0.5)
    while time.monotonic() < deadline and not dropped:
        try:
            lazy.sendall(chunk)
        except (ConnectionResetError, BrokenPipeError, TimeoutError):
            dropped = True
        if server.stats['dropped_slow'] >= 1:
            dropped = True
        good.sendall(encode_request(7, 2))
        assert read_exact(good, 7) == where(2)
    assert dropped and server.stats['dropped_slow'] == 1
    wait_until(lambda: server.client_count == 1, 5, 'the lazy client to be gone')
    good.sendall(encode_request(7, 3))
    assert read_exact(good, 7) == where(3)
    lazy.close()
    good.close()


def test_disconnect_mid_frame_and_stalled_partial_frame(server_factory):
    server = server_factory()
    stalled = connect(server)
    stalled.sendall(b'71,')  # and then nothing
    for _ in range(5):
        gone = connect(server)
        gone.sendall(b'11,\x05')
        gone.close()
    wait_until(lambda: server.stats['closed_mid_frame'] == 5, 5, 'five mid-frame disconnects seen')
    other = connect(server)
    other.sendall(encode_request(7, 1))
    assert read_exact(other, 7) == where(1)
    stalled.sendall(b'\x00,\x00%')  # the stalled client's frame completes later, intact
    assert read_exact(stalled, 7) == b'71,\x0a,\x14%'
    stalled.close()
    other.close()


def test_a_flooding_client_gets_every_reply_and_others_are_served_meanwhile(server_factory):
    server = server_factory()
    flood, probe = connect(server), connect(server)
    n = 150_000  # ~1 MB: several full 256 KiB reads
    frames = (encode_request(7, 1) + encode_request(7, 2)) * (n // 2)
    got = bytearray()

    def reader():
        while len(got) < len(frames):
            chunk = flood.recv(1 << 16)
            if not chunk:
                return
            got.extend(chunk)

    t = threading.Thread(target=reader, daemon=True)
    t.start()
    flood.sendall(frames)
    probe.sendall(encode_request(7, 3))
    assert read_exact(probe, 7) == where(3)
    t.join(30)
    assert bytes(got) == (where(1) + where(2)) * (n // 2)
    flood.close()
    probe.close()


def test_half_closed_client_still_gets_its_replies(server_factory):
    server = server_factory(backend=ThreadedBackend(delay=0.2))
    sock = connect(server)
    sock.sendall(encode_request(2, 1) + encode_request(7, 2) + encode_request(2, 3))
    sock.shutdown(socket.SHUT_WR)
    data = b''
    while chunk := sock.recv(100):
        data += chunk
    assert data == b'21,0,0%' + where(2) + b'23,0,0%'
    sock.close()
    # a big burst then EOF: every frame is still answered
    sock = connect(server)
    sock.sendall(encode_request(7, 1) * 5000)
    sock.shutdown(socket.SHUT_WR)
    data = b''
    while chunk := sock.recv(1 << 16):
        data += chunk
    assert data == where(1) * 5000
    sock.close()


def test_max_clients_and_allowlist(server_factory):
    server = server_factory(max_clients=2)
    a, b = connect(server), connect(server)
    wait_until(lambda: server.client_count == 2, 5, 'two clients')
    c = connect(server)
    c.settimeout(5)
    with pytest.raises((ConnectionResetError, AssertionError)):
        read_exact(c, 1)
    assert server.stats['refused'] == 1
    a.sendall(encode_request(7, 1))
    assert read_exact(a, 7) == where(1)
    for s in (a, b, c):
        s.close()

    closed = server_factory(allowlist=parse_allowlist(['10.0.0.0/8']))
    d = connect(closed)
    with pytest.raises((ConnectionResetError, AssertionError)):
        read_exact(d, 1)
    d.close()
    opened = server_factory(allowlist=parse_allowlist(['127.0.0.0/8']))
    e = connect(opened)
    e.sendall(encode_request(7, 2))
    assert read_exact(e, 7) == where(2)
    e.close()


def test_rate_limit_over_tcp(server_factory):
    server = server_factory(rate_limit=5.0, rate_burst=3.0)
    sock = connect(server)
    sock.sendall(encode_request(3, 1, 2, 0) * 6)
    got = read_exact(sock, 42)
    replies = [got[i:i + 7] for i in range(0, 42, 7)]
    assert replies.count(b'31,0,0%') == 3
    assert replies.count(b'31,8,0%') == 3
    sock.close()


def test_port_in_use_is_a_clear_error():
    from smart_gateway.exceptions import LegacyError

    backend = ThreadedBackend()
    with socket.socket() as blocker:
        blocker.bind(('127.0.0.1', 0))
        blocker.listen()
        port = blocker.getsockname()[1]
        server = GatewayServer(ServerConfig(bind_address='127.0.0.1', port=port), backend, frozenset({1}), Grid())
        with pytest.raises(LegacyError, match=f'cannot listen on 127.0.0.1:{port}'):
            server.start()
    backend.close()
