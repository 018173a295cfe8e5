"""Dashboard core without ROS or a browser: geometry, commands, state model, pictures, net layout."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from smart_common.arena import load_arena
from smart_common.exceptions import ConfigError
from smart_common.floor import Homography
from smart_common.paths import config_file, data_dir
from smart_common.records import LinkState, NetListing, Obstacle
from smart_dashboard.commands import FreeRide, MoveTo, RunTask, Stop, describe, parse_command
from smart_dashboard.exceptions import CommandError, DashboardConfigError, ImageError
from smart_dashboard.geometry import corners_homography, overhead_homography
from smart_dashboard.model import CostmapView, DiagView, RobotInfo, RobotPose, StateConfig, TaskView, WorldView
from smart_dashboard.nets import NetGraph, NetLibrary, graph_from_engine, layout, places_layout
from smart_dashboard.render import RawFrame, costmap_png, encode_jpeg, jpeg_size, to_bgr
from smart_dashboard.state import DashboardState, change_key


# ---------------------------------------------------------------------------- geometry
def test_overhead_homography_matches_the_simulated_camera():
    h = overhead_homography(1.0, 0.75, 1280, 720, arena_width=1.5)
    assert h.project(1.0, 0.75) == pytest.approx((640.0, 360.0))
    s = 720 / 1.7  # the band y in [-0.1, 1.6] fills the height
    u, v = h.project(1.5, 1.0)
    assert u == pytest.approx(640 + 0.5 * s)
    assert v == pytest.approx(360 - 0.25 * s)  # +y is up in the image
    assert h.project(0.0, 1.6)[1] == pytest.approx(0.0)
    assert h.project(0.0, -0.1)[1] == pytest.approx(720.0)


def test_homography_from_points_round_trips():
    arena = [(0, 0), (2, 0), (2, 1.5), (0, 1.5)]
    image = [(100, 650), (1180, 690), (1100, 40), (160, 80)]  # a tilted camera
    h = Homography.from_points(arena, image)
    for (x, y), (u, v) in zip(arena, image, strict=True):
        assert h.project(x, y) == pytest.approx((u, v), abs=1e-6)
    for x, y in [(0.3, 0.2), (1.7, 1.1), (1.0, 0.75)]:  # a click is mapped back with the inverse
        assert h.apply_inverse([h.project(x, y)])[0] == pytest.approx((x, y), abs=1e-9)
    assert corners_homography(2, 1.5, [c for p in image for c in p]).project(2, 1.5) == pytest.approx(image[2])


def test_corners_homography_rejects_bad_input():
    with pytest.raises(DashboardConfigError, match='8 numbers'):
        corners_homography(2.0, 1.5, [1, 2, 3])
    with pytest.raises(DashboardConfigError, match=r'degenerate|singular'):
        corners_homography(2.0, 1.5, [0, 0, 1, 1, 2, 2, 3, 3])
    with pytest.raises(DashboardConfigError, match='image size'):
        overhead_homography(1, 1, 0, 720, 1.5)


def test_load_arena_reads_the_shipped_file_and_names_bad_fields(tmp_path):
    info = load_arena(config_file('arena.yaml'))
    assert (info.length, info.width, *info.camera_position[:2]) == (2.0, 1.5, 1.0, 0.75)
    bad = tmp_path / 'arena.yaml'
    bad.write_text('arena: {length: two, width: 1.5}\n')
    with pytest.raises(ConfigError, match=r'arena\.length: must be a number'):
        load_arena(bad)
    with pytest.raises(ConfigError, match='cannot read'):
        load_arena(tmp_path / 'missing.yaml')


# ---------------------------------------------------------------------------- commands
def test_parse_every_command_form():
    assert parse_command({'command': 'move_to', 'robot_id': 1, 'x': 0.5, 'y': 0.25}) == MoveTo(1, 0.5, 0.25)
    assert parse_command({'command': 'stop', 'robot_id': 0}) == Stop(0)
    assert parse_command({'command': 'free_ride', 'robot_id': 2, 'primitive': 'left', 'steps': 3}) == FreeRide(2, 3, 3)
    assert parse_command({'command': 'free_ride', 'robot_id': 2, 'primitive': 1}) == FreeRide(2, 1, 1)
    assert parse_command({'command': 'run_task', 'name': 'clear_path', 'robot_ids': [1, 2], 'x': 1.5, 'y': 0.7}) == \
        RunTask('clear_path', (1, 2), 1.5, 0.7)
    assert parse_command({'command': 'run_task', 'name': 'clear_path', 'blocked': 2, 'helper': 1}) == \
        RunTask('clear_path', (2, 1), 0.0, 0.0)
    assert parse_command({'command': 'move_to', 'robot_id': 3.0, 'x': 1, 'y': 1}).robot_id == 3
    assert describe(Stop(0)) == 'stop all robots'
    assert describe(MoveTo(1, 0.5, 0.25)) == 'move robot 1 to (0.50, 0.25)'
    assert describe(FreeRide(2, 3, 4)) == 'robot 2 turn left x4'


@pytest.mark.parametrize(
    ('body', 'match'),
    [
        ([1, 2], 'must be a JSON object'),
        ({}, 'command: missing'),
        ({'command': 'jump'}, "unknown 'jump'"),
        ({'command': 'move_to', 'x': 1, 'y': 1}, 'robot_id: missing'),
        ({'command': 'move_to', 'robot_id': 0, 'x': 1, 'y': 1}, 'robot ids are 1-45'),
        ({'command': 'move_to', 'robot_id': 46, 'x': 1, 'y': 1}, 'robot ids are 1-45'),
        ({'command': 'move_to', 'robot_id': True, 'x': 1, 'y': 1}, 'integer robot id'),
        ({'command': 'move_to', 'robot_id': 1.5, 'x': 1, 'y': 1}, 'integer robot id'),
        ({'command': 'move_to', 'robot_id': '1', 'x': 1, 'y': 1}, 'integer robot id'),
        ({'command': 'move_to', 'robot_id': 1, 'x': float('nan'), 'y': 1}, 'x: must be finite'),
        ({'command': 'move_to', 'robot_id': 1, 'x': 'a', 'y': 1}, 'x: must be a number'),
        ({'command': 'move_to', 'robot_id': 1, 'x': 1}, 'y: missing'),
        ({'command': 'stop', 'robot_id': -1}, r'0-45 \(0 = all robots\)'),
        ({'command': 'free_ride', 'robot_id': 1, 'primitive': 'fly'}, "unknown 'fly'"),
        ({'command': 'free_ride', 'robot_id': 1, 'primitive': 9}, 'name or 0-4'),
        ({'command': 'free_ride', 'robot_id': 1, 'primitive': 'forward', 'steps': 0}, 'steps: must be 1-255'),
        ({'command': 'free_ride', 'robot_id': 1, 'primitive': 'forward', 'steps': 2.5}, 'steps: must be an integer'),
        ({'command': 'free_ride', 'robot_id': 1, 'primitive': 'forward', 'steps': float('inf')}, 'steps'),
        ({'command': 'run_task', 'name': 'x y', 'robot_ids': [1]}, 'name: must be a task net name'),
        ({'command': 'run_task', 'name': 'clear_path', 'robot_ids': []}, 'non-empty list'),
        ({'command': 'run_task', 'name': 'clear_path', 'robot_ids': [1, 1]}, 'cannot take part twice'),
        ({'command': 'run_task', 'name': 'clear_path'}, 'robot_ids: missing'),
    ],
)
def test_bad_commands_are_refused_with_the_field(body, match):
    with pytest.raises(CommandError, match=match):
        parse_command(body)


# ---------------------------------------------------------------------------- state model
class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def make_state(clock=None, **config):
    robots = [RobotInfo(1, 'robot4l', 1, 0.12), RobotInfo(2, 'robot3l', 2, 0.1)]
    return DashboardState(robots, 2.0, 1.5, StateConfig(**config), clock=clock or FakeClock())


def world(*poses, stale=False, obstacles=()):
    return WorldView(5.0, tuple(poses), tuple(obstacles), stale, 7, 2.0, 1.5)


def test_snapshot_lists_every_configured_robot_before_any_world():
    snap = make_state().snapshot()
    assert [r['id'] for r in snap['robots']] == [1, 2]
    assert snap['robots'][0]['kind'] == 'robot4l' and snap['robots'][0]['x'] is None
    assert 'no world state from vision yet' in snap['alerts']
    assert 'supervisor not available' in snap['alerts']
    json.dumps(snap, allow_nan=False)


def test_world_links_paths_and_alerts():
    clock = FakeClock()
    state = make_state(clock)
    seen = []
    state.add_listener(lambda: seen.append(state.revision))
    outline = ((0.9, 0.65), (1.1, 0.65), (1.0, 0.8))
    state.update_world(world(RobotPose(1, 0.5, 0.4, 1.0, True), RobotPose(2, 1.5, 1.0, float('nan'), False),
                             obstacles=[Obstacle(3, 1.0, 0.7, 0.1, 0.2, 0.1, outline=outline)]))
    state.update_link(LinkState(1, True, busy=True, primitive=1, steps_done=1, steps_total=4))
    state.update_link(LinkState(2, False, last_error='connection refused'))
    state.update_path(1, [(0.5, 0.4), (1.2, 0.3)])
    state.set_services({'move_to': True, 'stop': True, 'free_ride': True, 'run_task': True})
    assert seen == sorted(seen) and len(seen) == 5
    snap = state.snapshot()
    r1, r2 = snap['robots']
    assert (r1['x'], r1['y'], r1['theta'], r1['visible']) == (0.5, 0.4, 1.0, True)
    assert r1['link']['primitive'] == 'FORWARD' and r1['link']['steps_done'] == 1
    assert r1['path'] == [[0.5, 0.4], [1.2, 0.3]]
    assert r2['theta'] is None  # NaN never reaches JSON
    assert snap['obstacles'][0]['outline'][2] == [1.0, 0.8]
    assert 'robot 2 link down' in snap['alerts']
    assert 'robot 2 not visible' in snap['alerts']
    assert 'robot 1 link down' not in snap['alerts']
    assert 'supervisor not available' not in snap['alerts']
    json.dumps(snap, allow_nan=False)


def test_staleness_is_the_worlds_own_and_a_silent_vision_times_out():
    clock = FakeClock()
    state = make_state(clock, world_timeout=1.0)
    assert state.snapshot()['camera']['status'] == 'off'
    state.set_camera_enabled(True, 'topic')
    assert state.snapshot()['camera']['status'] == 'waiting'
    for _ in range(5):
        clock.now += 0.1
        state.note_camera_frame(1280, 720)
    state.update_world(world(RobotPose(1, 0.5, 0.4, 0.0, True)))
    snap = state.snapshot()
    assert snap['camera']['status'] == 'live'
    assert snap['camera']['fps'] == pytest.approx(10.0, abs=0.5)
    assert not any('stale' in a or 'world' in a for a in snap['alerts'])
    assert state.next_deadline() == pytest.approx(clock.now + 1.0)  # the world times out then, by itself
    clock.now += 0.5
    assert state.snapshot()['camera']['status'] == 'live'  # no frame for a while: the camera is not ours to judge
    state.update_world(world(RobotPose(1, 0.5, 0.4, 0.0, True), stale=True))  # vision: no camera frames
    snap = state.snapshot()
    assert snap['world']['stale'] and snap['camera']['status'] == 'stale'
    assert 'world stale (vision gets no camera frames)' in snap['alerts']
    clock.now += 1.5  # and then no world at all: vision cannot say that, the dashboard does
    snap = state.snapshot()
    assert snap['world']['timed_out'] and state.next_deadline() is None
    assert 'no /smart/world for over 1 s (is vision running?)' in snap['alerts']
    state.set_world_followed(False)  # no page: the world is not subscribed, and not judged
    snap = state.snapshot()
    assert not snap['world']['followed'] and not snap['world']['received']
    assert 'world not followed (no page is open)' in snap['alerts']


def test_the_change_key_ignores_what_only_ages_or_counts():
    clock = FakeClock()
    state = make_state(clock)
    state.set_camera_enabled(True, 'topic')
    state.update_link(LinkState(1, True))
    state.update_diagnostics([DiagView('camera', 0, 'ok')])
    state.update_world(WorldView(5.0, (RobotPose(1, 0.5, 0.4, 0.0, True),), (), False, 7, 2.0, 1.5))
    before = change_key(state.snapshot())
    seen = []
    state.add_listener(lambda: seen.append(1))
    clock.now += 0.3
    state.note_camera_frame(1280, 720)  # the first frame: the status changes
    assert seen == [1]
    state.note_camera_frame(1280, 720)  # one more of the same size: not a change
    assert seen == [1]
    after_frames = change_key(state.snapshot())
    state.update_world(WorldView(5.03, (RobotPose(1, 0.5, 0.4, 0.0, True),), (), False, 8, 2.0, 1.5))
    clock.now += 0.5
    assert change_key(state.snapshot()) == after_frames != before  # a new frame number, older ages: the same
    state.update_world(WorldView(5.06, (RobotPose(1, 0.51, 0.4, 0.0, True),), (), False, 9, 2.0, 1.5))
    assert change_key(state.snapshot()) != after_frames  # the robot moved


def test_current_task_and_pruning_of_finished_tasks():
    clock = FakeClock()
    state = make_state(clock, task_keep=10.0)
    state.update_task(TaskView('clear-1', 'clear_path', (2, 1), (('helper_pushing', 1),), 'push', 0))
    state.update_task(TaskView('goto-1', 'goto', (1,), (('stepping', 1), ('zero', 0)), 'step', 0))
    snap = state.snapshot()
    robots = {r['id']: r for r in snap['robots']}
    assert robots[1]['task']['task_id'] == 'goto-1'  # its own task wins over helping
    assert robots[1]['task']['marking'] == {'stepping': 1}
    assert robots[2]['task']['task_id'] == 'clear-1'
    state.update_task(TaskView('goto-1', 'goto', (1,), (('o', 1),), 'arrived', 2))
    robots = {r['id']: r for r in state.snapshot()['robots']}
    assert robots[1]['task']['task_id'] == 'clear-1'
    assert [t['task_id'] for t in state.snapshot()['tasks']] == ['clear-1', 'goto-1']  # active first
    assert state.next_deadline() == pytest.approx(clock.now + 10.0)  # when the finished one leaves the page
    clock.now += 11.0
    assert [t['task_id'] for t in state.snapshot()['tasks']] == ['clear-1']
    assert state.next_deadline() is None


def test_diagnostics_match_the_right_robot():
    state = make_state()
    state.update_diagnostics([DiagView('bt_bridge: robot_12 link', 2, 'closed'),
                              DiagView('bt_bridge: robot_1 link', 0, 'open')])
    snap = state.snapshot()
    assert snap['robots'][0]['diagnostic']['message'] == 'open'
    assert snap['robots'][1]['diagnostic'] is None
    state.update_diagnostics([DiagView('bt_bridge: robot_2 link', 2, 'port closed')])
    assert 'robot 2 link down' in state.snapshot()['alerts']


# ---------------------------------------------------------------------------- pictures
@pytest.mark.parametrize('encoding', ['bgr8', 'rgb8', 'bgra8', 'rgba8', 'mono8'])
def test_to_bgr_converts_each_encoding(encoding):
    ch = {'bgr8': 3, 'rgb8': 3, 'bgra8': 4, 'rgba8': 4, 'mono8': 1}[encoding]
    img = np.zeros((4, 5, ch), np.uint8)
    img[..., 0] = 200
    padded = np.zeros((4, 5 * ch + 3), np.uint8)  # step longer than a row
    padded[:, : 5 * ch] = img.reshape(4, 5 * ch)
    out = to_bgr(RawFrame(5, 4, encoding, 5 * ch + 3, padded.tobytes()))
    assert out.shape == (4, 5, 3)
    expected_blue = 0 if encoding in ('rgb8', 'rgba8') else 200
    assert out[0, 0, 0] == expected_blue


def test_to_bgr_refuses_what_it_cannot_show():
    with pytest.raises(ImageError, match='not supported'):
        to_bgr(RawFrame(2, 2, '16UC1', 4, bytes(8)))
    with pytest.raises(ImageError, match='bytes'):
        to_bgr(RawFrame(4, 4, 'bgr8', 12, bytes(10)))


def test_jpeg_is_shrunk_and_its_size_read_without_decoding():
    img = np.random.default_rng(0).integers(0, 255, (720, 1280, 3), dtype=np.uint8)
    data = encode_jpeg(img, max_width=640, quality=60)
    assert jpeg_size(data) == (640, 360)
    decoded = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    assert decoded.shape == (360, 640, 3)
    assert jpeg_size(b'BM not a jpeg') is None


def test_costmap_overlay_lands_where_the_homography_says():
    h = overhead_homography(1.0, 0.75, 1280, 720, 1.5)
    grid = np.zeros((150, 200), np.int8)
    grid[40:60, 140:160] = 100  # lethal square around x = 1.5, y = 0.5
    png = costmap_png(CostmapView(200, 150, 0.01, 0.0, 0.0, grid.tobytes()), h, 1280, 720, scale=0.5)
    rgba = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
    assert rgba.shape == (360, 640, 4)
    u, v = h.project(1.5, 0.5)
    assert rgba[round(v / 2), round(u / 2), 3] > 100  # opaque there
    u, v = h.project(0.5, 1.0)
    assert rgba[round(v / 2), round(u / 2), 3] == 0  # clear elsewhere
    with pytest.raises(ImageError, match='cells'):
        costmap_png(CostmapView(10, 10, 0.01, 0, 0, bytes(5)), h, 1280, 720)


# ---------------------------------------------------------------------------- nets
def test_layout_puts_a_workflow_in_layers_and_marks_back_arcs():
    g = NetGraph('n', (('i', 'start'), ('p', 'busy'), ('o', 'end')), (('t1', 'go'), ('t2', 'done'), ('t3', 'retry')),
                 (('i', 't1', 1), ('t1', 'p', 1), ('p', 't2', 1), ('t2', 'o', 1), ('p', 't3', 1), ('t3', 'i', 2)))
    out = layout(g)
    x = {n['id']: n['x'] for n in out['places'] + out['transitions']}
    assert x['i'] < x['t1'] < x['p'] < x['t2'] < x['o']
    back = {(a['source'], a['target']) for a in out['arcs'] if a['back']}
    assert back == {('t3', 'i')}
    assert {a['weight'] for a in out['arcs']} == {1, 2}
    assert out['source'] == 'pnml'


def test_shipped_nets_are_drawn_from_pnml_with_the_engine():
    from smart_petri import load_pnml

    nets_dir = data_dir('smart_control', 'nets')
    pnml = sorted(nets_dir.glob('*.pnml'))
    assert pnml
    lib = NetLibrary(nets_dir)
    for path in pnml:
        net = load_pnml(path)
        out = lib.get(path.stem)
        assert out['source'] == 'pnml'
        assert {p['id'] for p in out['places']} == set(net.places)
        assert {t['id'] for t in out['transitions']} == set(net.transitions)
        assert len(out['arcs']) == len(net.arcs)
        assert all(math.isfinite(n['x']) and math.isfinite(n['y']) for n in out['places'] + out['transitions'])


def test_example_task_nets_are_drawn_with_their_labels():
    from smart_common.paths import data_dir

    lib = NetLibrary(data_dir('smart_control', 'nets'))
    out = lib.get('escort')
    assert out['source'] == 'pnml'
    assert {p['id'] for p in out['places']} == {'i', 'a_walks', 'b_follows', 'a_there', 'o'}


def test_fallback_picture_is_the_places_seen():
    lib = NetLibrary(None)
    assert lib.note_places('mystery', ['a', 'b'])
    assert not lib.note_places('mystery', ['a'])
    out = lib.get('mystery')
    assert out['source'] == 'places' and [p['id'] for p in out['places']] == ['a', 'b']
    assert out['places'][0]['x'] < out['places'][1]['x']
    assert places_layout('x', [])['places'] == []


def test_graph_from_engine_reads_pre_and_post_when_there_are_no_arcs():
    class T:
        def __init__(self, tid, pre, post):
            self.id, self.name, self.pre, self.post = tid, tid, pre, post

    class Net:
        def __init__(self) -> None:
            self.places = ['i', 'o']
            self.transitions = [T('t', {'i': 1}, {'o': 3})]

    g = graph_from_engine('n', Net())
    assert set(g.arcs) == {('i', 't', 1), ('t', 'o', 3)}


# ---------------------------------------------------------------------------- corner markers
CORNERS = {46: (0.0, 0.0), 47: (2.0, 0.0), 48: (2.0, 1.5), 49: (0.0, 1.5)}
TILTED = Homography.from_points([(0, 0), (2, 0), (2, 1.5), (0, 1.5)], [(150, 650), (1150, 690), (1080, 90), (200, 50)])


def tilted_arena_image(skip=()) -> np.ndarray:
    """A light floor seen through TILTED, with the corner markers drawn flat at the corners (size 0.10 m)."""
    img = np.full((720, 1280), 215, np.uint8)
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    px, s = 240, 0.10
    for mid, (cx, cy) in CORNERS.items():
        if mid in skip:
            continue
        marker = cv2.aruco.generateImageMarker(d, mid, px)
        # marker pixel (u, v) -> arena: corner 0 (top left) at (cx - s/2, cy + s/2), +u along +x, +v along -y
        local = np.array([[s / px, 0, cx - s / 2], [0, -s / px, cy + s / 2], [0, 0, 1]])
        m = TILTED.matrix @ local
        warped = cv2.warpPerspective(marker, m, (1280, 720), flags=cv2.INTER_LINEAR)
        mask = cv2.warpPerspective(np.full_like(marker, 255), m, (1280, 720), flags=cv2.INTER_NEAREST)
        img[mask > 0] = warped[mask > 0]
    return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)


def test_corner_markers_give_the_floor_homography_of_a_tilted_camera():
    from smart_dashboard.calibration import CornerCalibrator

    cal = CornerCalibrator(CORNERS, 0.10)
    h, ids = cal.detect(tilted_arena_image())
    assert ids == [46, 47, 48, 49]
    for x, y in [(0.0, 0.0), (1.0, 0.75), (1.7, 0.2), (0.3, 1.4)]:
        assert math.dist(h.project(x, y), TILTED.project(x, y)) < 1.5
    h3, ids3 = cal.detect(tilted_arena_image(skip=(48,)))  # one corner hidden (a robot stands on it)
    assert ids3 == [46, 47, 49] and math.dist(h3.project(1.0, 0.75), TILTED.project(1.0, 0.75)) < 2.0
    assert cal.detect(tilted_arena_image(skip=(46, 47, 48)))[0] is None  # one marker is not enough
    assert cal.detect(np.full((100, 100, 3), 200, np.uint8)) == (None, [])


def test_load_arena_reads_the_corner_markers():
    info = load_arena(config_file('arena.yaml'))
    assert info.corner_positions == CORNERS and info.corner_size == 0.10 and info.dictionary == 'DICT_4X4_50'


def test_the_server_view_follows_the_corner_markers_in_the_camera_image():
    import asyncio

    from aiohttp.test_utils import TestClient, TestServer

    from smart_dashboard.calibration import CornerCalibrator
    from smart_dashboard.server import DashboardApp, ServerConfig

    state = DashboardState([RobotInfo(1)])
    app = DashboardApp(ServerConfig(port=0, camera_rate=30.0), state, calibrator=CornerCalibrator(CORNERS, 0.10))
    img = tilted_arena_image()

    def offer() -> None:
        app.offer_frame(RawFrame(1280, 720, 'bgr8', 1280 * 3, img.tobytes()))

    async def next_view(ws, camera=None) -> dict:
        """The next view the page gets; ``camera()`` offers a frame now and then, as a live camera does."""
        import time

        deadline = time.monotonic() + 30.0  # generous: the machine may be loaded by other tests
        while True:
            if time.monotonic() > deadline:
                raise AssertionError('no view message within 30 s')
            if camera is not None:
                camera()
            try:
                msg = await ws.receive(timeout=0.5)
            except asyncio.TimeoutError:
                continue
            if isinstance(msg.data, str) and json.loads(msg.data).get('type') in ('hello', 'view'):
                return json.loads(msg.data)['view']

    async def body():
        async with TestClient(TestServer(app.make_app())) as client:
            ws = await client.ws_connect('/ws')
            assert (await next_view(ws))['source'].startswith('overhead')
            view = await next_view(ws, camera=offer)
            assert view['source'] == 'corner markers 46, 47, 48, 49'
            p = np.array(view['H']) @ np.array([1.0, 0.75, 1.0])
            assert math.dist(p[:2] / p[2], TILTED.project(1.0, 0.75)) < 1.5

    asyncio.run(body())


def test_a_world_given_as_a_function_is_built_only_when_read_and_once():
    clock = FakeClock()
    state = make_state(clock)
    built = []

    def make(frame: int):
        def build():
            built.append(frame)
            return world(RobotPose(1, 0.5, 0.4, 0.0, True), RobotPose(7, 1.0, 1.0, 0.0, True))
        return build

    seen = []
    state.add_listener(lambda: seen.append(state.revision))
    state.update_world(make(1))
    state.update_world(make(2))  # replaces the first unread: it is never built
    assert built == [] and len(seen) == 2  # each still counts as a change
    clock.now += 0.5
    snap = state.snapshot()
    assert built == [2]
    assert [r['id'] for r in snap['robots']] == [1, 2, 7]  # 7 is only in the world
    assert snap['world']['age'] == pytest.approx(0.5)  # from when it arrived, not when it was built
    state.snapshot()
    assert state.robot_ids == [1, 2, 7]
    assert built == [2]


def _user_net(name: str, extra_place: bool = False) -> str:
    halt = '<place id="halt"><name><text>stop(A)</text></name></place>' if extra_place else ''
    return ('<?xml version="1.0"?><pnml xmlns="http://www.pnml.org/version-2009/grammar/pnml">'
            f'<net id="{name}" type="http://www.pnml.org/version-2009/grammar/ptnet"><name><text>{name}</text></name>'
            '<page id="pg"><place id="i"><name><text>start; roles A</text></name>'
            '<initialMarking><text>1</text></initialMarking></place>'
            '<place id="walk"><name><text>goto(A, 0.5, 0.5)</text></name></place>' + halt +
            '<place id="o"><name><text>end</text></name></place>'
            '<transition id="t_go"><name><text>go</text></name></transition>'
            '<transition id="t_end"><name><text>there [done]</text></name></transition>'
            '<arc id="a1" source="i" target="t_go"/><arc id="a2" source="t_go" target="walk"/>'
            '<arc id="a3" source="walk" target="t_end"/><arc id="a4" source="t_end" target="o"/>'
            '</page></net></pnml>')


def test_a_net_loaded_at_run_time_is_listed_and_drawn_from_the_supervisors_pnml():
    lib = NetLibrary(None)  # no folder: only the supervisor's listing has this net
    assert lib.get('lab_walk')['source'] == 'places'  # a task of it seen before the listing came
    entries = [NetListing('goto', 'built-in', 'task net goto: ...', ''),
               NetListing('lab_walk', 'loaded', 'task net lab_walk: sound WF-net', _user_net('lab_walk'))]
    assert lib.set_listing(entries)
    assert not lib.set_listing(list(entries)), 'the same listing is no change'
    assert lib.listing() == [{'name': 'goto', 'origin': 'built-in', 'summary': 'task net goto: ...'},
                             {'name': 'lab_walk', 'origin': 'loaded', 'summary': 'task net lab_walk: sound WF-net'}]
    out = lib.get('lab_walk')
    assert out['source'] == 'pnml' and {p['id'] for p in out['places']} == {'i', 'walk', 'o'}
    # Replaced at run time (load_task of a net of the same name): drawn anew from the new PNML.
    assert lib.set_listing([entries[0], NetListing('lab_walk', 'loaded', 'v2', _user_net('lab_walk', True))])
    assert {p['id'] for p in lib.get('lab_walk')['places']} == {'i', 'walk', 'halt', 'o'}
    # A listed net without PNML text still comes from the folder (here none: the places seen).
    assert lib.get('goto')['source'] == 'places'


def test_the_listing_wins_over_the_folder_and_a_bad_pnml_falls_back():
    nets_dir = data_dir('smart_control', 'nets')
    lib = NetLibrary(nets_dir)
    assert {p['id'] for p in lib.get('patrol')['places']} == {'i', 'walking', 'o'}
    lib.set_listing([NetListing('patrol', 'task_dir', 'mine', _user_net('patrol'))])
    assert {p['id'] for p in lib.get('patrol')['places']} == {'i', 'walk', 'o'}
    lib.set_listing([NetListing('patrol', 'task_dir', 'broken', '<pnml>')])
    lib.note_places('patrol', ['walk'])
    assert lib.get('patrol')['source'] == 'places'
