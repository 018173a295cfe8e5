"""Camera faults for a while: frame drops and latency spikes (smart_sim.camera_faults), alone and over HTTP."""

from __future__ import annotations

import json
from pathlib import Path
import socket
import struct
import time
import urllib.error
import urllib.request

import numpy as np
import pytest
from smart_harness import wait_until

from smart_sim.camera_faults import CameraFaults
from smart_sim.exceptions import RequestError
from smart_sim.frames import Frame
from smart_sim.runtime import SimConfig, Simulator


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def frame(index: int, mono: float) -> Frame:
    return Frame(index, mono, mono, mono, np.zeros((2, 2, 3), np.uint8))


def test_without_a_fault_every_frame_is_served_as_it_comes():
    clock = Clock()
    faults = CameraFaults(clock=clock)
    for i in range(1, 20):
        clock.now += 1 / 30
        f = frame(i, clock.now)
        assert faults.serve(f) is f
    assert faults.stats()['fault_frames_dropped'] == 0 and faults.stats()['fault_frames_held'] == 0


def test_frame_drops_skip_about_p_of_the_new_frames_for_the_given_time_only():
    clock = Clock()
    faults = CameraFaults(seed=3, clock=clock)
    faults.drop(10.0, 0.5)
    served = []
    for i in range(1, 301):  # 10 s at 30 fps
        clock.now += 1 / 30
        served.append(faults.serve(frame(i, clock.now)).index)
    assert served == sorted(served), 'a dropped frame serves the previous one, never an older one'
    new = len(set(served))
    assert 100 < new < 200, f'{new} of 300 frames served with p = 0.5'
    assert faults.stats()['fault_frames_dropped'] == 300 - new
    clock.now += 0.1  # the fault is over
    later = [faults.serve(frame(i, clock.now + i)).index for i in range(301, 311)]
    assert later == list(range(301, 311))
    assert faults.stats()['fault_drop_for'] == 0.0


def test_a_latency_spike_serves_the_newest_frame_at_least_that_old_then_catches_up():
    clock = Clock()
    faults = CameraFaults(clock=clock)
    faults.delay(2.0, 0.3)
    lags = []
    for i in range(1, 60):  # 2 s at 30 fps
        clock.now += 1 / 30
        got = faults.serve(frame(i, clock.now))
        lags.append(clock.now - got.mono_time)
    steady = lags[12:]  # after the first 0.3 s (the spike starts with a gap: the current frame is held)
    assert min(steady) >= 0.3 - 1e-9 and max(steady) < 0.3 + 1 / 30 + 1e-9
    assert faults.stats()['fault_frames_held'] <= 0.3 * 30 + 2, 'only the frames of the last 0.3 s are kept'
    clock.now += 1.0  # over
    f = frame(100, clock.now)
    assert faults.serve(f) is f
    assert faults.stats()['fault_frames_held'] == 0


@pytest.fixture(scope='module')
def unstarted(tmp_path_factory) -> Simulator:
    """A simulator that binds no port: its request methods alone."""
    robots = tmp_path_factory.mktemp('faults') / 'robots.yaml'
    robots.write_text('robots:\n  - {id: 1, kind: robot4l, marker_id: 1, serial_url: "socket://127.0.0.1:0", '
                      'baud: 9600, protocol: pololu}\n')
    return Simulator(SimConfig(scenario='empty', robots_file=str(robots), http_port=0))


@pytest.mark.parametrize(('call', 'body', 'message'), [
    ('fault_frames', {'seconds': 1, 'probability': 0.0}, r'"probability" must be a number in \(0, 1\]'),
    ('fault_frames', {'seconds': 1, 'probability': 1.5}, 'probability'),
    ('fault_frames', {'seconds': 1, 'probability': True}, 'probability'),
    ('fault_frames', {'seconds': 1, 'probability': 'half'}, 'probability'),
    ('fault_frames', {'seconds': 0, 'probability': 0.5}, r'"seconds" must be a number in \(0, 3600\]'),
    ('fault_latency', {'seconds': 1, 'ms': 0.0}, r'"ms" must be a number in \(0, 2000\]'),
    ('fault_latency', {'seconds': 1, 'ms': 2500}, r'not 2500'),
    ('fault_latency', {'seconds': 1, 'ms': float('nan')}, 'ms'),
    ('fault_latency', {'seconds': 1, 'ms': None}, 'ms'),
    ('fault_latency', {'seconds': 1}, r'"ms" \(the added latency in milliseconds\) is missing'),
])
def test_bad_fault_values_are_refused_with_the_field_and_the_range(unstarted, call, body, message):
    with pytest.raises(RequestError, match=message):
        getattr(unstarted, call)(body)
    stats = unstarted.camera_faults.stats()
    assert stats['fault_drop_for'] == 0.0 and stats['fault_delay_for'] == 0.0, 'a refused fault changes nothing'


# ---------------------------------------------------------------- over HTTP
@pytest.fixture
def sim(tmp_path: Path):
    robots = tmp_path / 'robots.yaml'
    robots.write_text('robots:\n  - {id: 1, kind: robot4l, marker_id: 1, serial_url: "socket://127.0.0.1:0", '
                      'baud: 9600, protocol: pololu}\n')
    s = Simulator(SimConfig(scenario='empty', robots_file=str(robots), http_port=0))
    s.start()
    try:
        yield s
    finally:
        s.stop()


def post(sim: Simulator, path: str, body: object) -> tuple[int, dict]:
    req = urllib.request.Request(f'http://127.0.0.1:{sim.http_port}{path}', data=json.dumps(body).encode(),
                                 headers={'Content-Type': 'application/json'})
    try:
        with urllib.request.urlopen(req, timeout=5) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as err:
        return err.code, json.loads(err.read())


def snapshot(sim: Simulator) -> tuple[int, float]:
    with urllib.request.urlopen(f'http://127.0.0.1:{sim.http_port}/snapshot.bmp', timeout=5) as r:
        r.read()
        return int(r.headers['X-Frame-Index']), float(r.headers['X-Capture-Wall-Time'])


def test_latency_fault_over_http_serves_old_frames_and_state_shows_it(sim):
    snapshot(sim)
    assert post(sim, '/faults/latency', {'seconds': 3, 'ms': 400}) == (200, {'ok': True, 'seconds': 3.0, 'ms': 400.0})
    assert sim.state()['camera']['fault_delay_ms'] == 400.0

    def late() -> float | None:
        _, wall = snapshot(sim)
        age = time.time() - wall
        return age if age >= 0.4 else None

    wait_until(late, 5.0, 'a snapshot at least 400 ms old')
    wait_until(lambda: time.time() - snapshot(sim)[1] < 0.3, 10.0, 'fresh snapshots once the spike is over')


def test_frame_drop_fault_over_http_and_bad_bodies(sim):
    assert post(sim, '/faults/frames', {'seconds': 2}) == (200, {'ok': True, 'seconds': 2.0, 'probability': 0.5})
    assert sim.state()['camera']['fault_drop_probability'] == 0.5
    for path, body, field in [
        ('/faults/frames', {'seconds': 2, 'probability': 0}, 'probability'),
        ('/faults/frames', {'seconds': 0}, 'seconds'),
        ('/faults/latency', {'seconds': 2}, '"ms"'),
        ('/faults/latency', {'seconds': 2, 'ms': 5000}, '"ms"'),
        ('/faults/latency', {'seconds': 'x', 'ms': 100}, 'seconds'),
    ]:
        status, reply = post(sim, path, body)
        assert status == 400 and field in reply['error'], (path, body, reply)
    assert snapshot(sim)[0] >= 1  # still serving


def test_a_client_that_resets_its_connection_leaves_no_traceback(sim, capfd):
    # A camera node killed between two requests of a keep-alive connection: the server's next
    # read of a request line gets ECONNRESET (found by bench/soak.py in the arena's log).
    s = socket.create_connection(('127.0.0.1', sim.http_port))
    s.sendall(b'GET /state HTTP/1.1\r\nHost: x\r\n\r\n')
    s.recv(65536)  # the answer; the server now waits for the next request line
    s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack('ii', 1, 0))
    s.close()  # RST
    wait_until(lambda: post(sim, '/faults/camera', {'seconds': 0.1})[0] == 200, 5.0, 'the server to answer again')
    for _ in range(20):  # the handler thread reports its error asynchronously: look a few times
        err = capfd.readouterr().err
        assert 'Traceback' not in err and 'ConnectionResetError' not in err, err
        time.sleep(0.05)
