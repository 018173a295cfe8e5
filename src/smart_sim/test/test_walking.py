"""Robots walk because their servo bytes move their feet: bytes in over the real TCP endpoint.

The simulator runs in-process in ``fast`` mode (the world steps as fast as the
bytes are processed, at the simulated 9600-baud line rate), and the bytes are
the shipped basic-move files encoded with each robot's protocol, as the bridge
sends them.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
import socket
import time
import urllib.error
import urllib.request

import cv2
import numpy as np
import pytest
from smart_harness import wait_until

from smart_common.robot_config import load_robots
from smart_sim.camera import CameraOptions
from smart_sim.drive import MovePlayer
from smart_sim.physics import Box, circle_box
from smart_sim.runtime import SimConfig, Simulator

TOL = 0.10  # the 10 %


def robots_yaml(tmp_path: Path, n4: int = 1, n3: int = 1) -> Path:
    lines = ['robots:']
    rid = 1
    for kind, proto, count in (('robot4l', 'pololu', n4), ('robot3l', 'mini_ssc', n3)):
        for _ in range(count):
            lines.append(f'  - {{id: {rid}, kind: {kind}, marker_id: {rid}, serial_url: "socket://127.0.0.1:0", '
                         f'baud: 9600, protocol: {proto}}}')
            rid += 1
    p = tmp_path / 'robots.yaml'
    p.write_text('\n'.join(lines) + '\n')
    return p


def scenario_yaml(tmp_path: Path, robots: list[tuple], obstacles: list[tuple] = ()) -> str:
    lines = ['name: test', 'robots:']
    lines += [f'  - {{id: {i}, x: {x}, y: {y}, theta: {t}}}' for i, x, y, t in robots]
    lines.append('obstacles:' if obstacles else 'obstacles: []')
    lines += [f'  - {{id: {i}, x: {x}, y: {y}, theta: 0.0, size_x: {sx}, size_y: {sy}, height: 0.06, '
              f'movable: {str(m).lower()}}}' for i, x, y, sx, sy, m in obstacles]
    p = tmp_path / 'scenario.yaml'
    p.write_text('\n'.join(lines) + '\n')
    return str(p)


@pytest.fixture
def make_sim(tmp_path):
    sims = []

    def make(scenario: str = 'empty', fast: bool = True, **kw) -> tuple[Simulator, object]:
        rfile = robots_yaml(tmp_path)
        sim = Simulator(SimConfig(scenario=scenario, robots_file=str(rfile), http_port=0, fast=fast, **kw))
        sim.start()
        sims.append(sim)
        return sim, load_robots(rfile)

    yield make
    for s in sims:
        s.stop()


def robot_state(sim: Simulator, rid: int) -> dict:
    return next(r for r in sim.state()['robots'] if r['id'] == rid)


def play(sim: Simulator, cfg, rid: int, primitive: str, cycles: int) -> tuple[dict, dict]:
    """Play a basic move over TCP; wait until every byte is processed and the servos rest."""
    before = robot_state(sim, rid)
    with MovePlayer(cfg.require(rid), sim.serial_url(rid)) as p:
        n = p.play(primitive, cycles)
        target = before['bytes_processed'] + n
        wait_until(lambda: (r := robot_state(sim, rid))['bytes_processed'] >= target and not r['moving'],
                   30.0, f'robot {rid} to play {cycles} x {primitive}')
    return before, robot_state(sim, rid)


def advance(before: dict, after: dict) -> tuple[float, float, float]:
    """(forward, left, turn) of a robot between two states, in its starting frame."""
    c, s = math.cos(before['theta']), math.sin(before['theta'])
    dx, dy = after['x'] - before['x'], after['y'] - before['y']
    dth = math.atan2(math.sin(after['theta'] - before['theta']), math.cos(after['theta'] - before['theta']))
    return c * dx + s * dy, -s * dx + c * dy, dth


@pytest.mark.parametrize('cycles', [1, 3])
def test_forward_cycles_move_a_robot4l_by_cycles_times_step_length(make_sim, tmp_path, cycles):
    sim, cfg = make_sim(scenario_yaml(tmp_path, [(1, 0.4, 0.75, 0.0), (2, 0.4, 0.2, 0.0)]))
    step = cfg.require(1).description.gait.step_length
    play(sim, cfg, 1, 'forward', 1)  # lead-in: from the stand pose into the gait
    before, after = play(sim, cfg, 1, 'forward', cycles)
    fwd, left, dth = advance(before, after)
    assert fwd == pytest.approx(cycles * step, rel=TOL)
    assert abs(left) < 0.1 * cycles * step
    assert abs(dth) < 0.02 * cycles
    assert after['decode_errors'] == 0


def test_forward_from_the_stand_pose(make_sim, tmp_path):
    # the first cycle's first keyframe moves every foot from stand to its own gait phase: the feet
    # shuffle (slip), which costs some of the first step; four cycles stay within 10 %
    sim, cfg = make_sim(scenario_yaml(tmp_path, [(1, 0.5, 0.75, 0.0), (2, 0.4, 0.2, 0.0)]))
    step = cfg.require(1).description.gait.step_length
    fwd, _, _ = advance(*play(sim, cfg, 1, 'forward', 4))
    assert fwd == pytest.approx(4 * step, rel=TOL)


def test_backward_walks_back(make_sim, tmp_path):
    sim, cfg = make_sim(scenario_yaml(tmp_path, [(1, 1.0, 0.75, 0.0), (2, 0.4, 0.2, 0.0)]))
    step = cfg.require(1).description.gait.step_length
    play(sim, cfg, 1, 'backward', 1)  # lead-in
    fwd, _, _ = advance(*play(sim, cfg, 1, 'backward', 2))
    assert fwd == pytest.approx(-2 * step, rel=TOL)


@pytest.mark.parametrize('primitive, sign', [('turn_left', 1.0), ('turn_right', -1.0)])
def test_turns_robot4l(make_sim, tmp_path, primitive, sign):
    sim, cfg = make_sim(scenario_yaml(tmp_path, [(1, 1.0, 0.75, 0.0), (2, 0.4, 0.2, 0.0)]))
    angle = cfg.require(1).description.gait.turn_angle
    play(sim, cfg, 1, primitive, 1)  # lead-in
    fwd, left, dth = advance(*play(sim, cfg, 1, primitive, 2))
    assert sign * dth == pytest.approx(2 * angle, rel=TOL)  # TURN_LEFT is counter-clockwise
    assert math.hypot(fwd, left) < 0.02  # on the spot


@pytest.mark.parametrize('primitive', ['forward', 'turn_left'])
def test_robot3l_walks_too(make_sim, tmp_path, primitive):
    sim, cfg = make_sim(scenario_yaml(tmp_path, [(1, 0.4, 0.2, 0.0), (2, 0.5, 0.75, 0.0)]))
    g = cfg.require(2).description.gait
    play(sim, cfg, 2, primitive, 1)  # lead-in
    fwd, _, dth = advance(*play(sim, cfg, 2, primitive, 2))
    if primitive == 'forward':
        assert fwd == pytest.approx(2 * g.step_length, rel=TOL)
    else:
        assert dth == pytest.approx(2 * g.turn_angle, rel=TOL)


def test_no_commands_no_motion(make_sim, tmp_path):
    # real-time clock, 20x: the world runs, nobody sends bytes
    sim, _ = make_sim(scenario_yaml(tmp_path, [(1, 0.5, 0.75, 0.3), (2, 1.5, 0.75, 2.0)]), fast=False,
                      time_scale=20.0)
    start = sim.state()
    wait_until(lambda: sim.state()['time'] > start['time'] + 5.0, 10.0, 'five simulated seconds')
    end = sim.state()
    for a, b in zip(start['robots'], end['robots'], strict=True):
        assert (a['x'], a['y'], a['theta']) == (b['x'], b['y'], b['theta'])
        assert b['bytes_received'] == 0 and not b['moving']


def test_real_time_walk_paced_by_keyframes(make_sim, tmp_path):
    # the bridge's way: one keyframe per duration, wall clock, world at 4x
    sim, cfg = make_sim(scenario_yaml(tmp_path, [(1, 0.5, 0.75, 0.0), (2, 0.4, 0.2, 0.0)]), fast=False,
                        time_scale=4.0)
    step = cfg.require(1).description.gait.step_length
    with MovePlayer(cfg.require(1), sim.serial_url(1)) as p:
        n = p.play('forward', 1, pace=4.0)  # lead-in from the stand pose
        wait_until(lambda: (r := robot_state(sim, 1))['bytes_processed'] >= n and not r['moving'], 10.0,
                   'the lead-in to finish')
        before = robot_state(sim, 1)
        n += p.play('forward', 2, pace=4.0)
    wait_until(lambda: (r := robot_state(sim, 1))['bytes_processed'] >= n and not r['moving'], 10.0,
               'the walk to finish')
    fwd, _, _ = advance(before, robot_state(sim, 1))
    assert fwd == pytest.approx(2 * step, rel=TOL)


def test_a_robot_pushes_a_box(make_sim, tmp_path):
    # box face 1 cm in front of the robot's footprint
    sim, cfg = make_sim(scenario_yaml(tmp_path, [(1, 0.5, 0.75, 0.0), (2, 0.4, 0.2, 0.0)],
                                      [(1, 0.5 + 0.14 + 0.01 + 0.05, 0.75, 0.10, 0.20, True)]))
    box0 = sim.state()['obstacles'][0]
    before, after = play(sim, cfg, 1, 'forward', 4)
    box1 = sim.state()['obstacles'][0]
    fwd, _, _ = advance(before, after)
    assert fwd > 0.15
    assert box1['x'] - box0['x'] > fwd - 0.03  # the box went along, ~ robot advance minus the 1 cm gap
    box = Box(1, box1['x'], box1['y'], box1['theta'], box1['size_x'], box1['size_y'])
    hit = circle_box(after['x'], after['y'], 0.14, box)
    assert hit is None or hit[0] < 1e-6  # and the robot is not inside it
    kinds = {e['kind'] for e in sim.state()['collision_events']}
    assert 'robot-obstacle' in kinds


def test_a_fixed_box_stops_the_robot(make_sim, tmp_path):
    sim, cfg = make_sim(scenario_yaml(tmp_path, [(1, 0.5, 0.75, 0.0), (2, 0.4, 0.2, 0.0)],
                                      [(1, 0.5 + 0.14 + 0.03 + 0.05, 0.75, 0.10, 0.40, False)]))
    _, after = play(sim, cfg, 1, 'forward', 3)
    assert after['x'] <= 0.5 + 0.03 + 1e-3
    assert sim.state()['obstacles'][0]['x'] == pytest.approx(0.72)


def test_a_robot_cannot_walk_through_a_wall(make_sim, tmp_path):
    sim, cfg = make_sim(scenario_yaml(tmp_path, [(1, 2.0 - 0.14 - 0.04, 0.75, 0.0), (2, 0.4, 0.2, 0.0)]))
    _, after = play(sim, cfg, 1, 'forward', 3)
    assert after['x'] <= 2.0 - 0.14 + 1e-9
    assert after['x'] > 2.0 - 0.14 - 0.01  # it got to the wall
    assert sim.state()['collision_counts']['robot-wall'] >= 1


def test_a_robot_cannot_walk_through_another_robot(make_sim, tmp_path):
    sim, cfg = make_sim(scenario_yaml(tmp_path, [(1, 0.6, 0.75, 0.0), (2, 0.6 + 0.28 + 0.04, 0.75, 0.0)]))
    other0 = robot_state(sim, 2)
    _, after = play(sim, cfg, 1, 'forward', 3)
    other1 = robot_state(sim, 2)
    assert (other1['x'], other1['y']) == pytest.approx((other0['x'], other0['y']), abs=1e-9)
    d = math.hypot(other1['x'] - after['x'], other1['y'] - after['y'])
    assert d >= 0.28 - 1e-6
    assert d < 0.29  # it walked up to the other robot
    st = sim.state()
    assert st['collision_counts']['robot-robot'] >= 1
    assert st['min_robot_distance_since_reset'] >= 0.28 - 1e-6


def test_decode_errors_are_counted_and_good_commands_still_work(make_sim, tmp_path):
    sim, cfg = make_sim(scenario_yaml(tmp_path, [(1, 0.5, 0.75, 0.0), (2, 1.0, 0.75, 0.0)]))
    with MovePlayer(cfg.require(1), sim.serial_url(1)) as p:
        # Pololu mode: a stray byte, a wrong device id, an out-of-range absolute position
        p.send(b'\x17' + b'\x80\x02\x04\x00\x17\x38' + b'\x80\x01\x04\x00\x7f\x7f')
    with MovePlayer(cfg.require(2), sim.serial_url(2)) as p:
        p.send(b'\x10\x20' + b'\xff\x08\xff')  # Mini SSC: bytes outside a command, position FF
    wait_until(lambda: robot_state(sim, 1)['decode_errors'] >= 3 and robot_state(sim, 2)['decode_errors'] >= 2,
               10.0, 'decode errors to be counted')
    r1, r2 = robot_state(sim, 1), robot_state(sim, 2)
    assert r1['decode_errors'] == 3 and r2['decode_errors'] == 2
    assert r1['last_decode_error'] and r2['last_decode_error']
    assert r1['bytes_received'] == 13 and r2['bytes_received'] == 5
    step = cfg.require(1).description.gait.step_length
    play(sim, cfg, 1, 'forward', 1)  # lead-in
    fwd, _, _ = advance(*play(sim, cfg, 1, 'forward', 1))
    assert fwd == pytest.approx(step, rel=TOL)


def test_link_drop_refuses_connections_then_reopens(make_sim, tmp_path):
    sim, cfg = make_sim(scenario_yaml(tmp_path, [(1, 0.5, 0.75, 0.0), (2, 1.0, 0.75, 0.0)]))
    url = sim.serial_url(1)
    port = int(url.rsplit(':', 1)[1])
    client = socket.create_connection(('127.0.0.1', port), timeout=2)
    wait_until(lambda: robot_state(sim, 1)['connected'], 5.0, 'the client to be connected')
    post(sim, '/faults/link', {'robot': 1, 'seconds': 1.0})
    assert client.recv(10) == b''  # the connection was closed
    client.close()
    assert robot_state(sim, 1)['link_open'] is False
    with pytest.raises(ConnectionRefusedError):
        socket.create_connection(('127.0.0.1', port), timeout=2).close()
    wait_until(lambda: robot_state(sim, 1)['link_open'], 5.0, 'the endpoint to listen again')
    with MovePlayer(cfg.require(1), url) as p:
        p.send(b'\x80\x01\x04\x00\x17\x38')
    wait_until(lambda: robot_state(sim, 1)['commands'] >= 1, 5.0, 'the command after the drop')
    assert robot_state(sim, 1)['link_drops'] == 1


# ---------------------------------------------------------------- HTTP
def get(sim: Simulator, path: str) -> tuple[int, bytes, dict]:
    try:
        with urllib.request.urlopen(f'http://127.0.0.1:{sim.http_port}{path}', timeout=5) as r:
            return r.status, r.read(), dict(r.headers)
    except urllib.error.HTTPError as err:
        return err.code, err.read(), dict(err.headers)


def post(sim: Simulator, path: str, body, raw: bytes | None = None) -> tuple[int, dict]:
    data = raw if raw is not None else json.dumps(body).encode()
    req = urllib.request.Request(f'http://127.0.0.1:{sim.http_port}{path}', data=data, method='POST',
                                 headers={'Content-Type': 'application/json'})
    try:
        with urllib.request.urlopen(req, timeout=5) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as err:
        return err.code, json.loads(err.read())


def test_snapshots_decode_and_show_every_marker(make_sim):
    sim, _ = make_sim('example2')
    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50),
                                  cv2.aruco.DetectorParameters())
    for path in ('/snapshot.bmp', '/snapshot.jpg'):
        status, body, headers = get(sim, path)
        assert status == 200 and int(headers['X-Frame-Index']) >= 1
        truth = {r[0]: r[1:] for r in json.loads(headers['X-Robots'])}
        assert truth[2] == pytest.approx([0.30, 0.75, 0.0])
        img = cv2.imdecode(np.frombuffer(body, np.uint8), cv2.IMREAD_COLOR)
        assert img.shape == (720, 1280, 3)
        _, ids, _ = det.detectMarkers(img)
        assert set(ids.ravel().tolist()) == {1, 2, 46, 47, 48, 49}


def test_state_place_reset_and_bad_requests(make_sim):
    sim, _ = make_sim('example1')
    status, body, _ = get(sim, '/state')
    st = json.loads(body)
    assert status == 200 and st['scenario'] == 'example1'
    assert {'time', 'robots', 'obstacles', 'collisions', 'min_robot_distance'} <= set(st)
    assert {'id', 'kind', 'x', 'y', 'theta', 'link_open', 'bytes_received', 'decode_errors'} <= set(st['robots'][0])
    assert post(sim, '/place', {'robot': 1, 'x': 1.5, 'y': 1.2, 'theta': 1.0})[0] == 200
    r1 = robot_state(sim, 1)
    assert (r1['x'], r1['y'], r1['theta']) == pytest.approx((1.5, 1.2, 1.0))
    assert post(sim, '/place', {'obstacle': 1, 'x': 0.5, 'y': 1.2})[0] == 200
    assert post(sim, '/reset', {'scenario': 'example2'}) == (200, {'ok': True, 'scenario': 'example2'})
    st = sim.state()
    assert st['scenario'] == 'example2' and len(st['obstacles']) == 3
    for path, body, code in [
        ('/place', {'robot': 7, 'x': 1, 'y': 1}, 404),
        ('/place', {'robot': 1, 'x': 5, 'y': 1}, 422),
        ('/place', {'robot': 1, 'x': 'a', 'y': 1}, 400),
        ('/place', {'robot': 1, 'obstacle': 1, 'x': 1, 'y': 1}, 400),
        ('/place', [1, 2], 400),
        ('/reset', {'scenario': 'nowhere'}, 404),
        ('/faults/link', {'robot': 1, 'seconds': -1}, 400),
        ('/faults/link', {'robot': 9, 'seconds': 1}, 404),
        ('/faults/camera', {}, 400),
        ('/nothing', {}, 404),
    ]:
        status, reply = post(sim, path, body)
        assert status == code, (path, body, reply)
        assert reply['error']
    assert post(sim, '/place', None, raw=b'{not json')[0] == 400
    assert get(sim, '/nothing')[0] == 404
    # the world kept running
    t = sim.state()['time']
    assert get(sim, '/state')[0] == 200 and sim.state()['time'] >= t


def test_camera_freeze_serves_the_same_frame(make_sim):
    sim, _ = make_sim('empty')
    first = int(get(sim, '/snapshot.bmp')[2]['X-Frame-Index'])
    wait_until(lambda: int(get(sim, '/snapshot.bmp')[2]['X-Frame-Index']) > first, 5.0, 'new frames')
    assert post(sim, '/faults/camera', {'seconds': 0.5})[0] == 200
    frozen = int(get(sim, '/snapshot.jpg')[2]['X-Frame-Index'])
    assert int(get(sim, '/snapshot.bmp')[2]['X-Frame-Index']) == frozen
    wait_until(lambda: int(get(sim, '/snapshot.bmp')[2]['X-Frame-Index']) > frozen, 5.0, 'the camera to thaw')


def test_mjpeg_stream_sends_decodable_frames(make_sim):
    sim, _ = make_sim('example1')
    with urllib.request.urlopen(f'http://127.0.0.1:{sim.http_port}/stream.mjpg', timeout=5) as r:
        assert r.headers['Content-Type'].startswith('multipart/x-mixed-replace')
        indices, in_part, n = [], False, 0
        while len(indices) < 2 or in_part:
            line = r.readline()
            if line.startswith(b'--smartframe'):
                in_part = True
            elif line.lower().startswith(b'content-length:'):
                n = int(line.split(b':')[1])
            elif line.lower().startswith(b'x-frame-index:'):
                indices.append(int(line.split(b':')[1]))
            elif line == b'\r\n' and in_part:  # end of this part's headers
                img = cv2.imdecode(np.frombuffer(r.read(n), np.uint8), cv2.IMREAD_COLOR)
                assert img.shape == (720, 1280, 3)
                in_part = False
    assert indices[1] > indices[0]


def test_a_still_world_reuses_its_frame(make_sim):
    sim, _ = make_sim('example1')
    first = get(sim, '/snapshot.bmp')
    wait_until(lambda: int(get(sim, '/snapshot.bmp')[2]['X-Frame-Index']) >= 5, 5.0, 'five frames')
    second = get(sim, '/snapshot.bmp')
    assert int(second[2]['X-Frame-Index']) > int(first[2]['X-Frame-Index'])
    assert second[1] == first[1]
    assert sim.frames.stats()['frames_reused'] >= 3


def test_camera_latency_and_drops(make_sim):
    sim, _ = make_sim('empty', camera=CameraOptions(latency=0.3, fps=30.0))
    get(sim, '/snapshot.bmp')
    wait_until(lambda: sim.frames.stats()['last_frame'] >= 15, 5.0, 'the frame clock to run')
    _, _, headers = get(sim, '/snapshot.bmp')
    age = time.time() - float(headers['X-Capture-Wall-Time'])
    assert 0.29 <= age < 1.0

    def indices(sim, seconds: float) -> list[int]:
        """Frame indices of snapshots polled back to back for ``seconds``."""
        seen, end = [], time.monotonic() + seconds
        while time.monotonic() < end:
            seen.append(int(get(sim, '/snapshot.bmp')[2]['X-Frame-Index']))
        return seen

    every, _ = make_sim('empty', camera=CameraOptions(drop=1.0, fps=60.0))
    seen = indices(every, 0.3)  # 18 frame periods
    assert len(seen) >= 5 and set(seen) == {1}, 'every frame after the first is dropped: the first again'
    half, _ = make_sim('empty', camera=CameraOptions(drop=0.5, fps=60.0))
    seen = indices(half, 0.5)
    assert 1 < len(set(seen)) < len(seen), 'some new frames, some requests get the previous frame again'


def test_http_survives_odd_requests(make_sim):
    sim, _ = make_sim('empty')
    import http.client

    conn = http.client.HTTPConnection('127.0.0.1', sim.http_port, timeout=5)
    conn.request('POST', '/place', body=b'x' * (70 * 1024))
    r = conn.getresponse()
    assert r.status == 413 and 'at most' in json.loads(r.read())['error']
    conn.close()
    conn = http.client.HTTPConnection('127.0.0.1', sim.http_port, timeout=5)
    conn.putrequest('POST', '/reset')
    conn.putheader('Content-Length', 'many')
    conn.endheaders()
    r = conn.getresponse()
    assert r.status == 400 and json.loads(r.read())['error']
    conn.close()
    conn = http.client.HTTPConnection('127.0.0.1', sim.http_port, timeout=5)
    conn.request('HEAD', '/snapshot.jpg')
    r = conn.getresponse()
    assert r.status == 200 and int(r.headers['Content-Length']) > 1000 and r.read() == b''
    conn.close()
    assert get(sim, '/state')[0] == 200


def test_serial_host_moves_every_endpoint_to_that_address_with_the_urls_port(make_sim):
    # 127.0.0.2 is loopback too on Linux, but a socket bound there does not answer on 127.0.0.1.
    sim, _ = make_sim(serial_host='127.0.0.2')
    for rid in sorted(sim.world.robots):
        url = sim.serial_url(rid)
        assert url.startswith('socket://127.0.0.2:'), url
        port = int(url.rsplit(':', 1)[1])
        with socket.create_connection(('127.0.0.2', port), timeout=2):
            pass
        with socket.socket() as s:
            assert s.connect_ex(('127.0.0.1', port)) != 0, f'robot {rid} also answers on 127.0.0.1:{port}'
