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


def test_arena_runs_the_lab_the_product_is_not_told_about(graph, tmp_path):
    robots = write_robots(tmp_path / 'robots.yaml', [0, 0])
    proc = graph.start('arena', ['arena', '--scenario', 'empty', '--robots', str(robots), '--http-port', '0',
                                 '--distortion', '-0.25,0.05', '--tilt', '3,2', '--camera-offset', '0,0,0.05',
                                 '--servo-errors', '6', '--seed', '2'], ready_output=r'^arena ready$')
    base = re.search(r'^camera: (http://127\.0\.0\.1:\d+)/snapshot\.bmp$', proc.output(), re.M).group(1)
    with urllib.request.urlopen(base + '/state', timeout=5) as r:
        st = json.loads(r.read())
    cam = st['camera']
    assert cam['dist'] == [-0.25, 0.05, 0.0, 0.0, 0.0] and cam['configured_position'] == [1.0, 0.75, 2.0]
    assert cam['position'] == pytest.approx([1.0, 0.75, 2.05]) and cam['tilt_deg']['pitch'] == pytest.approx(3.0)
    errors = st['robots'][0]['servo_errors_deg']
    assert len(errors) == 12 and 0 < max(abs(v) for v in errors.values()) <= 6.0
    req = urllib.request.Request(base + '/board', json.dumps({'x': 1.0, 'y': 0.75, 'z': 0.7}).encode(),
                                 {'Content-Type': 'application/json'})
    with urllib.request.urlopen(req, timeout=5) as r:
        assert json.loads(r.read())['corners_in_view'] == 24
    assert graph.stop('arena') == 0


def test_arena_refuses_a_lens_that_is_not_one(graph, tmp_path):
    robots = write_robots(tmp_path / 'robots.yaml', [0, 0])
    proc = graph.start('arena', ['arena', '--robots', str(robots), '--http-port', '0', '--distortion', '-0.2,0.1,3'])
    wait_until(lambda: not proc.alive, 20.0, 'arena to exit')
    assert proc.popen.returncode == 2 and 'k1[,k2[,p1,p2[,k3]]]' in proc.output()
