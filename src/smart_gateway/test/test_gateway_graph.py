"""The real `gateway` and the real `supervisor` as processes: the service contract and refusal mapping.

No world, no links: the supervisor refuses MOVE_TO ('robot not visible: world
stale' or 'link down'), refuses a free ride ('link down'), accepts STOP. The
gateway must turn those into the legacy statuses 5, 5 and 0.
"""

from __future__ import annotations

from pathlib import Path
import socket

import pytest
from smart_harness import free_port, start_pipeline, wait_until, write_robots

from smart_gateway.codec import encode_request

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


def test_legacy_move_to_on_the_simulated_arena_ends_with_done(graph, tmp_path):
    """The whole graph on the simulator: WHERE from vision, MOVE_TO → walk → `1 1 , D , 0 %` to the sender."""
    import json
    import time
    import urllib.request

    robots = write_robots(tmp_path / 'robots.yaml', kinds=['robot4l'])
    arena = graph.start('arena', ['arena', '--scenario', 'empty', '--robots', str(robots), '--http-port', '0'],
                        ready_output='arena ready')
    base = arena.wait_for_output(r'camera: (http://\S+)').group(1).rsplit('/', 1)[0]
    body = json.dumps({'robot': 1, 'x': 0.50, 'y': 0.50, 'theta': 0.0}).encode()
    urllib.request.urlopen(urllib.request.Request(f'{base}/place', data=body,
                                                  headers={'Content-Type': 'application/json'}), timeout=5).read()
    start_pipeline(graph, robots, f'{base}/snapshot.bmp', tmp_path / 'cal.yaml')
    port = free_port()
    graph.start('gateway', ['gateway', '--ros-args', '-p', f'port:={port}', '-p', f'robots_file:={robots}'],
                ready_output='legacy gateway listening on')

    def where() -> tuple[int, int] | None:
        reply = ask(port, encode_request(7, 1))
        return None if reply[3] == 255 else (reply[3], reply[5])

    cell = wait_until(where, 60, 'WHERE robot 1 to report a cell (vision sees it)')
    assert abs(cell[0] - 50) <= 2 and abs(cell[1] - 50) <= 2, cell
    with socket.create_connection(('127.0.0.1', port), timeout=10) as sock:
        bystander = socket.create_connection(('127.0.0.1', port), timeout=10)
        goal = (58, 50)  # 8 cm ahead
        deadline = time.monotonic() + 120  # the planner's first plan may still be compiling
        while True:
            sock.sendall(encode_request(1, 1, *goal))
            reply = sock.recv(7)
            if reply == b'11,0,0%' or time.monotonic() > deadline:
                break
            assert reply in (b'11,5,0%', b'11,4,0%'), reply  # transient while the graph starts up
            time.sleep(0.5)
        assert reply == b'11,0,0%'
        sock.settimeout(120)
        note = b''
        while len(note) < 7:
            note += sock.recv(7 - len(note))
        assert note == b'11,D,0%'
        bystander.settimeout(0.2)
        with pytest.raises(TimeoutError):
            bystander.recv(7)  # the notification went to the sender only
        bystander.close()
    cell = where()
    assert cell is not None and abs(cell[0] - goal[0]) <= 3 and abs(cell[1] - goal[1]) <= 3, cell
