"""The `arena` executable as a process: printed lines, HTTP, serial endpoints, clean Ctrl-C."""

from __future__ import annotations

import json
import re
import socket
import urllib.request

import cv2
import numpy as np
import pytest
from smart_harness import free_port, wait_until, write_robots

pytestmark = pytest.mark.graph


def test_arena_prints_its_urls_serves_and_stops_cleanly(graph, tmp_path):
    ports = [free_port(), 0]  # a fixed port as the bridge's YAML would have, and "any"
    robots = write_robots(tmp_path / 'robots.yaml', ports)
    proc = graph.start('arena', ['arena', '--scenario', 'example2', '--robots', str(robots), '--http-port', '0',
                                 '--time-scale', '2'], ready_output=r'^arena ready$')
    out = proc.output()
    cam = re.search(r'^camera: (http://127\.0\.0\.1:(\d+)/snapshot\.bmp)$', out, re.M)
    assert cam, out
    serial = dict(re.findall(r'^robot (\d) serial: (socket://127\.0\.0\.1:\d+)$', out, re.M))
    assert serial['1'] == f'socket://127.0.0.1:{ports[0]}'
    assert serial['2'] != 'socket://127.0.0.1:0'
    lines = out.splitlines()
    assert lines.index('arena ready') > max(i for i, line in enumerate(lines) if line.startswith('robot '))

    base = f'http://127.0.0.1:{cam.group(2)}'
    with urllib.request.urlopen(cam.group(1), timeout=5) as r:
        img = cv2.imdecode(np.frombuffer(r.read(), np.uint8), cv2.IMREAD_COLOR)
    assert img.shape == (720, 1280, 3)

    # bytes into robot 2's endpoint show up in the truth
    port2 = int(serial['2'].rsplit(':', 1)[1])
    with socket.create_connection(('127.0.0.1', port2), timeout=5) as s:
        s.sendall(bytes([0xFF, 0x08, 0x7F, 0x42]))  # one good Mini SSC command, one stray byte

        def robot2():
            with urllib.request.urlopen(base + '/state', timeout=5) as r:
                return next(x for x in json.loads(r.read())['robots'] if x['id'] == 2)

        st = wait_until(lambda: (r := robot2())['bytes_processed'] == 4 and r, 10.0, 'robot 2 to take 4 bytes')
    assert st['commands'] == 1 and st['decode_errors'] == 1 and st['kind'] == 'robot3l'

    assert graph.stop('arena') == 0
    with pytest.raises(OSError):
        socket.create_connection(('127.0.0.1', ports[0]), timeout=2).close()


def test_arena_fails_clearly_on_a_bad_scenario(graph, tmp_path):
    robots = write_robots(tmp_path / 'robots.yaml', [0, 0])
    proc = graph.start('arena', ['arena', '--scenario', 'no_such_place', '--robots', str(robots),
                                 '--http-port', '0'])
    wait_until(lambda: not proc.alive, 20.0, 'arena to exit')
    assert proc.popen.returncode == 2
    assert 'unknown scenario' in proc.output() and 'example1' in proc.output()
