"""The camera as the lab has it: a bump at run time, a covered corner marker, the true camera from a scenario."""

from __future__ import annotations

import json
from pathlib import Path
import time
import urllib.error
import urllib.request

import cv2
import numpy as np
import pytest

from smart_sim.arena import config_from_args, parse_args
from smart_sim.camera import CameraOptions
from smart_sim.exceptions import ScenarioError, SimError
from smart_sim.runtime import SimConfig, Simulator
from smart_sim.scenario import load_scenario

ROBOTS = 'robots:\n  - {id: 1, kind: robot4l, marker_id: 1, serial_url: "socket://127.0.0.1:0", baud: 9600, ' \
         'protocol: pololu}\n'
CAMERA = '''camera:
  distortion: [-0.2, 0.03]
  tilt: [1.0, -2.0, 0.5]
  offset: [0.01, 0.0, 0.05]
'''


def files(tmp_path: Path, camera: str = '') -> tuple[str, str]:
    robots = tmp_path / 'robots.yaml'
    robots.write_text(ROBOTS)
    scenario = tmp_path / 'lab.yaml'
    scenario.write_text('name: lab\nrobots:\n  - {id: 1, x: 1.0, y: 0.75, theta: 0.0}\nobstacles: []\n' + camera)
    return str(robots), str(scenario)


@pytest.fixture
def sim(tmp_path):
    robots, scenario = files(tmp_path)
    s = Simulator(SimConfig(scenario=scenario, robots_file=robots, http_port=0,
                            camera=CameraOptions(distortion=(-0.25, 0.05))))
    s.start()
    yield s
    s.stop()


def post(sim: Simulator, path: str, body: dict) -> tuple[int, dict]:
    req = urllib.request.Request(f'http://127.0.0.1:{sim.http_port}{path}', json.dumps(body).encode(),
                                 {'Content-Type': 'application/json'})
    try:
        with urllib.request.urlopen(req, timeout=5) as resp:
            return resp.status, json.loads(resp.read())
    except urllib.error.HTTPError as err:
        return err.code, json.loads(err.read())


def frame_after(sim: Simulator, t: float) -> np.ndarray:
    deadline = time.monotonic() + 5.0
    while True:
        with urllib.request.urlopen(f'http://127.0.0.1:{sim.http_port}/snapshot.bmp', timeout=5) as resp:
            data, captured = resp.read(), float(resp.headers['X-Capture-Wall-Time'])
        if captured > t:
            return cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        assert time.monotonic() < deadline
        time.sleep(0.01)


def markers(img: np.ndarray) -> dict[int, np.ndarray]:
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50), params)
    corners, ids, _ = det.detectMarkers(img)
    return {} if ids is None else {int(i): c.reshape(4, 2) for i, c in zip(ids.ravel(), corners, strict=True)}


def corner_centres(sim: Simulator) -> dict[int, np.ndarray]:
    """Where the true camera records the corner markers' centres now."""
    model = sim.renderer.model
    return {m: model.image_points(np.array([[x, y, 0.0]]))[0] for m, (x, y) in sim.arena.corner_positions.items()}


def test_a_bumped_camera_sees_the_arena_move_and_says_where_it_is(sim):
    t = time.time()
    before = markers(frame_after(sim, t))
    status, truth = post(sim, '/camera', {'dx': 0.03, 'dy': -0.02, 'dz': 0.0, 'pitch': 0.8, 'roll': -0.5, 'yaw': 1.0})
    assert status == 200 and truth['bump'] == {'dx': 0.03, 'dy': -0.02, 'dz': 0.0, 'pitch': 0.8, 'roll': -0.5,
                                               'yaw': 1.0}
    assert truth['position'] == pytest.approx([1.03, 0.73, 2.0]) and truth['configured_position'] == [1.0, 0.75, 2.0]
    assert truth['tilt_deg'] == pytest.approx({'pitch': 0.8, 'roll': -0.5, 'yaw': 1.0}, abs=1e-9)
    after = markers(frame_after(sim, time.time()))
    expect = corner_centres(sim)
    for m in (46, 47, 48, 49):
        moved = np.linalg.norm(after[m].mean(axis=0) - before[m].mean(axis=0))
        assert moved > 5.0, f'marker {m} moved {moved:.1f} px'
        assert np.linalg.norm(after[m].mean(axis=0) - expect[m]) < 0.5
    st = sim.state()['camera']
    assert st['bump']['yaw'] == 1.0 and st['dist'] == [-0.25, 0.05, 0.0, 0.0, 0.0]
    # a bump is from where the camera started, not from the last one
    status, truth = post(sim, '/camera', {})
    assert status == 200 and truth['position'] == pytest.approx([1.0, 0.75, 2.0])
    assert np.allclose(truth['rotation'], np.diag([1.0, -1.0, -1.0]), atol=1e-12)
    for body, code, words in (({'dx': 2.0}, 400, 'within +-1'), ({'pitch': 50.0}, 400, 'within +-45'),
                              ({'dz': -1.0, 'dx': 0.0}, 200, ''), ({'tilt': 1.0}, 400, 'unknown field'),
                              ({'dx': 'far'}, 400, 'metres')):
        status, answer = post(sim, '/camera', body)
        assert status == code and words in answer.get('error', ''), (body, answer)


def test_a_covered_corner_marker_is_gone_from_the_image_until_uncovered(sim):
    t = time.time()
    status, answer = post(sim, '/cover', {'marker_id': 47})
    assert status == 200 and answer == {'ok': True, 'covered': [47]}
    seen = markers(frame_after(sim, t))
    assert set(seen) == {1, 46, 48, 49} and sim.state()['camera']['covered'] == [47]
    t = time.time()
    assert post(sim, '/cover', {'marker_id': 47, 'covered': False})[1]['covered'] == []
    assert set(markers(frame_after(sim, t))) == {1, 46, 47, 48, 49}
    for body, code, words in (({'marker_id': 3}, 404, 'not a corner marker'), ({}, 400, 'marker_id'),
                              ({'marker_id': 46, 'covered': 'yes'}, 400, 'true or false')):
        status, answer = post(sim, '/cover', body)
        assert status == code and words in answer['error'], (body, answer)


def test_a_reset_puts_the_camera_back_as_the_scenario_starts(sim):
    post(sim, '/camera', {'dx': 0.05})
    post(sim, '/cover', {'marker_id': 46})
    post(sim, '/board', {'x': 1.0, 'y': 0.75, 'z': 0.8})
    sim.reset(None)
    st = sim.state()
    assert st['camera']['position'] == pytest.approx([1.0, 0.75, 2.0]) and st['camera']['covered'] == []
    assert st['board'] is None
    assert set(markers(frame_after(sim, time.time()))) == {1, 46, 47, 48, 49}


def test_the_scenario_gives_the_true_camera_and_the_command_line_wins(tmp_path):
    robots, scenario = files(tmp_path, CAMERA)
    sc = load_scenario(scenario)
    assert sc.camera == {'distortion': (-0.2, 0.03), 'tilt_x': 1.0, 'tilt_y': -2.0, 'tilt_z': 0.5,
                         'offset': (0.01, 0.0, 0.05)}
    cam = Simulator(SimConfig(scenario=scenario, robots_file=robots)).state()['camera']
    assert cam['dist'] == [-0.2, 0.03, 0.0, 0.0, 0.0] and cam['position'] == pytest.approx([1.01, 0.75, 2.05])
    assert cam['tilt_deg'] == pytest.approx({'pitch': 1.0, 'roll': -2.0, 'yaw': 0.5})
    args = parse_args(['--scenario', scenario, '--robots', robots, '--tilt', '-3', '--distortion', '0'])
    cam = Simulator(config_from_args(args)).state()['camera']
    assert cam['dist'] == [0.0] * 5 and cam['tilt_deg'] == pytest.approx({'pitch': -3.0, 'roll': 0.0, 'yaw': 0.0})
    assert cam['position'] == pytest.approx([1.01, 0.75, 2.05]), 'the offset the command line left alone'


@pytest.mark.parametrize('camera, words', [
    ('camera: {distortion: [1, 2, 3]}', 'camera.distortion'),
    ('camera: {tilt: [50]}', 'tilt_x'),
    ('camera: {offset: [0, 0]}', 'camera.offset'),
    ('camera: {lens: wide}', "field 'lens'"),
    ('camera: {focal: -5}', 'focal'),
])
def test_a_bad_camera_section_names_the_field(tmp_path, camera, words):
    _, scenario = files(tmp_path, camera + '\n')
    with pytest.raises(ScenarioError) as err:
        load_scenario(scenario)
    assert words in str(err.value) and scenario in str(err.value)


def test_a_camera_offset_into_the_floor_is_refused(tmp_path):
    robots, scenario = files(tmp_path)
    low = tmp_path / 'arena.yaml'
    low.write_text('camera: {position: [1.0, 0.75, 1.0]}\n')
    with pytest.raises(SimError, match='above the floor'):
        Simulator(SimConfig(scenario=scenario, robots_file=robots, arena_file=str(low),
                            camera=CameraOptions(offset=(0.0, 0.0, -0.9))))


def test_the_bringup_scenario_keeps_every_marker_in_view_through_its_lens():
    from smart_sim.scenario import scenarios_dir

    sim = Simulator(SimConfig(scenario='bringup', robots_file=str(scenarios_dir() / 'robots9.yaml')))
    cam = sim.state()['camera']
    assert cam['dist'] == [-0.25, 0.05, 0.0, 0.0, 0.0] and cam['position'] == pytest.approx([1.0, 0.75, 2.05])
    assert cam['tilt_deg'] == pytest.approx({'pitch': 3.0, 'roll': 2.0, 'yaw': 0.0})
    seen = markers(sim.renderer.render(sim.world.scene()))
    assert set(seen) == set(range(1, 10)) | {46, 47, 48, 49}
    margin = min(min(c[:, 0].min(), c[:, 1].min(), 1279 - c[:, 0].max(), 719 - c[:, 1].max()) for c in seen.values())
    assert margin > 5.0, f'a marker within {margin:.1f} px of the image edge'
