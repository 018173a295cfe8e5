"""The real `gateway` and the real `supervisor` as processes: the service contract and refusal mapping.

No world, no links: the supervisor refuses MOVE_TO ('robot not visible: world
stale' or 'link down'), refuses a free ride ('link down'), accepts STOP. The
gateway must turn those into the legacy statuses 5, 5 and 0.
"""

from __future__ import annotations

from pathlib import Path
import socket

import pytest
from smart_harness import free_port, wait_until

from smart_control.legacy.codec import encode_request

pytestmark = pytest.mark.graph
ROOT = Path(__file__).resolve().parents[3]


def ask(port: int, frame: bytes) -> bytes:
    with socket.create_connection(('127.0.0.1', port), timeout=10) as sock:
        sock.sendall(frame)
        data = b''
        while len(data) < 7:
            chunk = sock.recv(7 - len(data))
            if not chunk:
                raise AssertionError(f'gateway closed the connection after {data!r}')
            data += chunk
        return data


def test_gateway_with_the_real_supervisor(graph):
    graph.start('supervisor', ['supervisor', '--ros-args', '--params-file', str(ROOT / 'config' / 'supervisor.yaml')],
                services=['/smart/move_to', '/smart/stop', '/smart/free_ride'])
    port = free_port()
    gateway = graph.start('gateway', ['gateway', '--ros-args', '--params-file', str(ROOT / 'config' / 'gateway.yaml'),
                                      '-p', f'port:={port}'], ready_output='legacy gateway listening on')
    # the gateway may need a moment to discover the supervisor's services (status 5 until then)
    wait_until(lambda: ask(port, encode_request(2, 0)) == b'20,0,0%', 20, 'STOP all to be accepted')
    assert ask(port, encode_request(2, 1)) == b'21,0,0%'
    assert ask(port, encode_request(1, 1, 50, 50)) == b'11,5,0%'  # not visible / link down → 5
    assert ask(port, encode_request(3, 1, 2, 0)) == b'31,5,0%'  # link down → 5
    assert ask(port, encode_request(1, 1, 250, 50)) == b'11,3,0%'  # outside: the gateway's own check
    assert ask(port, encode_request(7, 1)) == b'71,\xff,\xff%'  # no world
    assert 'no answer within' not in gateway.output()  # the 5s are the supervisor's refusals, not timeouts
    assert graph.stop('gateway') == 0
