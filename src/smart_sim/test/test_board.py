"""The ChArUco board the camera can show (``POST /board``): detected by OpenCV where the truth projects it."""

from __future__ import annotations

import json
import math
from pathlib import Path
import time
import urllib.error
import urllib.request

import cv2
import numpy as np
import pytest

from smart_common.arena import ArenaConfig
from smart_sim.board import BACK_BGR, BoardPose, BoardSpec, BoardView, board_spec_of
from smart_sim.camera import CameraOptions, Renderer, SceneView
from smart_sim.runtime import SimConfig, Simulator

SCENARIO = '''name: board
robots:
  - {id: 1, x: 0.35, y: 0.3, theta: 0.5}
  - {id: 2, x: 1.7, y: 1.2, theta: 2.0}
obstacles:
  - {id: 1, x: 1.6, y: 0.35, theta: 0.2, size_x: 0.15, size_y: 0.1, height: 0.06, movable: false}
'''


@pytest.fixture
def arena(tmp_path: Path):
    robots = tmp_path / 'robots.yaml'
    robots.write_text('robots:\n' + ''.join(
        f'  - {{id: {i}, kind: {k}, marker_id: {i}, serial_url: "socket://127.0.0.1:0", baud: 9600, protocol: {p}}}\n'
        for i, k, p in ((1, 'robot4l', 'pololu'), (2, 'robot3l', 'mini_ssc'))))
    scenario = tmp_path / 'board.yaml'
    scenario.write_text(SCENARIO)
    camera = CameraOptions(distortion=(-0.25, 0.05), tilt_x=3.0, tilt_y=2.0, offset=(0.0, 0.0, 0.05), noise=2.0)
    sim = Simulator(SimConfig(scenario=str(scenario), robots_file=str(robots), http_port=0, camera=camera))
    sim.start()
    yield f'http://127.0.0.1:{sim.http_port}'
    sim.stop()


def post(base: str, path: str, body: dict) -> tuple[int, dict]:
    req = urllib.request.Request(base + path, json.dumps(body).encode(), {'Content-Type': 'application/json'})
    try:
        with urllib.request.urlopen(req, timeout=5) as resp:
            return resp.status, json.loads(resp.read())
    except urllib.error.HTTPError as err:
        return err.code, json.loads(err.read())


def state(base: str) -> dict:
    with urllib.request.urlopen(base + '/state', timeout=5) as resp:
        return json.loads(resp.read())


def snapshot_after(base: str, t: float) -> np.ndarray:
    """The first served frame captured after wall time ``t``."""
    deadline = time.monotonic() + 5.0
    while True:
        with urllib.request.urlopen(base + '/snapshot.bmp', timeout=5) as resp:
            data, captured = resp.read(), float(resp.headers['X-Capture-Wall-Time'])
        if captured > t:
            return cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        assert time.monotonic() < deadline, 'no new frame after the request'
        time.sleep(0.01)


def board_truth_px(st: dict, spec: BoardSpec) -> np.ndarray:
    """The board's ChArUco corners projected with the camera truth of ``GET /state`` (cv2.projectPoints)."""
    b, cam = st['board'], st['camera']
    obj = np.asarray(spec.board().getChessboardCorners(), float).reshape(-1, 3)
    w, h = spec.size
    local = np.column_stack([obj[:, 0] - w / 2, h / 2 - obj[:, 1], np.zeros(len(obj))])  # docs/sim.md's frame
    r, p, y = (math.radians(b[k]) for k in ('roll', 'pitch', 'yaw'))
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    world = local @ (rz @ ry @ rx).T + np.array([b['x'], b['y'], b['z']])
    to_cam = np.array(cam['rotation']).T  # the truth is camera -> arena
    rvec, _ = cv2.Rodrigues(to_cam)
    tvec = -to_cam @ np.array(cam['position'])
    uv, _ = cv2.projectPoints(world, rvec, tvec, np.array(cam['K']), np.array(cam['dist']))
    return uv.reshape(-1, 2)


def detect_board(img: np.ndarray, spec: BoardSpec) -> tuple[np.ndarray, np.ndarray]:
    corners, ids, _, _ = cv2.aruco.CharucoDetector(spec.board()).detectBoard(img)
    if ids is None:
        return np.zeros((0, 2)), np.zeros(0, int)
    return corners.reshape(-1, 2), ids.ravel()


def robot_markers(img: np.ndarray) -> set[int]:
    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50),
                                  cv2.aruco.DetectorParameters())
    _, ids, _ = det.detectMarkers(img)
    return set() if ids is None else {int(i) for i in ids.ravel()}


@pytest.mark.parametrize('pose', [
    {'x': 1.0, 'y': 0.75, 'z': 0.7},  # flat, face up, half way up
    {'x': 0.8, 'y': 0.9, 'z': 0.5, 'roll': 35.0, 'pitch': -10.0, 'yaw': 25.0},  # held tilted towards the camera
    {'x': 1.3, 'y': 0.55, 'z': 0.9, 'roll': -25.0, 'pitch': 30.0, 'yaw': -120.0},  # turned about, over the box
])
def test_the_board_is_detected_where_the_truth_projects_it(arena, pose):
    spec = BoardSpec()
    assert state(arena)['board'] is None, 'hidden by default'
    t = time.time()
    status, answer = post(arena, '/board', pose)
    assert status == 200 and answer['visible'] and answer['corners_in_view'] == answer['corners'] == 24, answer
    img = snapshot_after(arena, t)
    corners, ids = detect_board(img, spec)
    st = state(arena)
    assert st['board']['squares'] == [7, 5] and st['board']['dictionary'] == 'DICT_5X5_100'
    assert len(ids) >= 20, f'{len(ids)} of 24 corners found'
    err = np.linalg.norm(corners - board_truth_px(st, spec)[ids], axis=1)
    assert np.median(err) < 0.25 and err.max() < 0.8, np.round(err, 2)
    assert robot_markers(img) >= {1, 2, 46, 47, 48, 49}, 'robots and corner markers still drawn'


def test_the_board_hides_and_refuses_impossible_poses(arena):
    spec = BoardSpec()
    t = time.time()
    assert post(arena, '/board', {'x': 1.0, 'y': 0.75, 'z': 0.8, 'yaw': 10.0})[0] == 200
    assert len(detect_board(snapshot_after(arena, t), spec)[1]) >= 20
    t = time.time()
    assert post(arena, '/board', {'visible': False}) == (200, {'ok': True, 'visible': False})
    assert len(detect_board(snapshot_after(arena, t), spec)[1]) == 0 and state(arena)['board'] is None
    for body, code, words in (({'x': 1.0, 'y': 0.75}, 400, 'field "z"'),
                              ({'x': 1.0, 'y': 0.75, 'z': 0.05, 'roll': 60.0}, 422, 'into the floor'),
                              ({'x': 1.0, 'y': 0.75, 'z': 2.2}, 422, 'in front of the camera'),
                              ({'x': 1.0, 'y': 0.75, 'z': 0.5, 'roll': 95.0}, 400, 'roll'),
                              ({'x': 1.0, 'y': 0.75, 'z': 0.5, 'tilt': 3}, 400, 'unknown field'),
                              ({'visible': False, 'x': 1.0}, 400, 'takes no pose'),
                              ({'x': 'a', 'y': 0.75, 'z': 0.5}, 400, 'metres')):
        status, answer = post(arena, '/board', body)
        assert status == code and words in answer['error'], (body, answer)
    assert state(arena)['board'] is None, 'a refused request changes nothing'


def test_a_board_seen_from_behind_is_a_plain_card():
    r = Renderer(ArenaConfig(), CameraOptions())
    front = r.render(SceneView(0.0, [], [], board=BoardView(BoardSpec(), BoardPose(1.0, 0.75, 0.8))))
    back = r.render(SceneView(0.0, [], [], board=BoardView(BoardSpec(), BoardPose(1.0, 0.75, 0.8, roll=180.0))))
    assert len(detect_board(front, BoardSpec())[1]) == 24 and len(detect_board(back, BoardSpec())[1]) == 0
    u, v = (int(c + 0.5) for c in r.model.project(np.array([[1.0, 0.75, 0.8]]))[0])
    patch = back[v - 20:v + 20, u - 20:u + 20]
    assert (patch == patch[0, 0]).all() and patch[0, 0].tolist() == list(BACK_BGR), 'one flat grey'


def test_the_board_is_the_arena_files_lens_board():
    class Section:  # what smart_common.arena's lens_board section gives (bringup's fields)
        squares, square_size, marker_size, dictionary = (9, 6), 0.03, 0.022, 'DICT_6X6_250'

    class Arena:
        lens_board = Section()

    assert board_spec_of(Arena()) == BoardSpec((9, 6), 0.03, 0.022, 'DICT_6X6_250')
    assert board_spec_of(object()) == BoardSpec((7, 5), 0.04, 0.03, 'DICT_5X5_100'), 'the defaults without one'


def test_redrawing_what_moved_around_a_held_board_gives_the_full_frame(tmp_path):
    """Robots walking under and beside the board, the board moved once: each frame equals a full redraw."""
    from smart_common.robot_config import load_robots
    from smart_sim.drive import move_bytes
    from smart_sim.scenario import scenarios_dir

    robots = scenarios_dir() / 'robots9.yaml'
    camera = CameraOptions(distortion=(-0.25, 0.05), tilt_x=3.0, tilt_y=2.0)
    sim = Simulator(SimConfig(scenario='nine', robots_file=str(robots), camera=camera))  # never started
    for rc in load_robots(robots).robots:
        for _, data in move_bytes(rc, 'turn_left' if rc.id % 2 else 'forward', 2):
            sim.world.robots[rc.id].receive(data)
    sim.world.set_board(BoardView(BoardSpec(), BoardPose(0.6, 0.6, 0.5, 25.0, 0.0, 30.0)))
    for k in range(12):
        for _ in range(3):
            sim.world.step()
        if k == 6:
            sim.world.set_board(BoardView(BoardSpec(), BoardPose(0.65, 0.6, 0.5, 20.0, 5.0, 30.0)))
        s = sim.world.scene()
        img = sim.renderer.render(s)
        full = Renderer(sim.arena, camera).render(s)
        assert np.array_equal(img, full), (k, int((img != full).any(axis=2).sum()))
