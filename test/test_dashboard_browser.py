"""The dashboard page in a real headless Chromium (Debian's /usr/bin/chromium driven by Playwright).

Against stand-ins: the ``dashboard`` executable as a real process, and in
this test process a stand-in supervisor (the four services, recording the
requests) and fake publishers for the world, links, paths, tasks and camera.

Chromium and the ``playwright`` Python package must be installed
(``apt-get install -y chromium``; ``pip install playwright==1.66.0``, no
``playwright install``); when they are missing these tests FAIL with that
message, they do not skip. ``SMART_CHROMIUM`` overrides the browser path.
"""

from __future__ import annotations

from collections.abc import Iterator
import contextlib
import json
import math
import os
from pathlib import Path
import sys
import threading
import time
import urllib.error
import urllib.request

import numpy as np
import pytest
from smart_harness import ARTIFACTS, REPO_ROOT, free_port, start_pipeline, wait_until, write_robots

CHROMIUM = os.environ.get('SMART_CHROMIUM', '/usr/bin/chromium')
CHROMIUM_ARGS = [
    '--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking',
    '--disable-component-update', '--disable-sync',
]
SHOTS = ARTIFACTS / 'dashboard'

pytestmark = pytest.mark.graph


# ---------------------------------------------------------------------------- browser
@pytest.fixture
def browser(tmp_path) -> Iterator:
    """A Playwright persistent context of /usr/bin/chromium with a fresh profile directory."""
    if not Path(CHROMIUM).exists():
        pytest.fail(f'Chromium is not installed at {CHROMIUM}: install it with "apt-get install -y chromium" '
                    '(or point SMART_CHROMIUM at a Chromium binary); the dashboard browser tests need it')
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.fail('the Python package "playwright" is missing: pip install playwright==1.66.0 '
                    '(its browsers are not needed: the tests drive the system Chromium)')
    with sync_playwright() as p:
        context = p.chromium.launch_persistent_context(
            str(tmp_path / 'chromium-profile'), executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS,
            viewport={'width': 1500, 'height': 950})
        try:
            yield context
        finally:
            context.close()


class PageLog:
    """Console errors and uncaught exceptions of a page."""

    def __init__(self, page) -> None:
        self.errors: list[str] = []
        page.on('console', lambda m: self.errors.append(f'console.{m.type}: {m.text}') if m.type == 'error' else None)
        page.on('pageerror', lambda e: self.errors.append(f'uncaught: {e}'))


def arena_click(page, x: float, y: float) -> None:
    """Click the page's arena canvas at the arena point (x, y), using the view homography it was sent."""
    u, v = page.evaluate('([x, y]) => window.smartDashboard.toView(x, y)', [x, y])
    view = page.evaluate('window.smartDashboard.view')
    box = page.locator('#arena').bounding_box()
    page.mouse.click(box['x'] + u * box['width'] / view['width'], box['y'] + v * box['height'] / view['height'])


def python_view_pixel(url: str, x: float, y: float) -> tuple[float, float]:
    """The same pixel computed here from GET /api/view (so the page's projection is checked, not trusted)."""
    with urllib.request.urlopen(url + 'api/view', timeout=5) as r:
        h = np.array(json.load(r)['H'])
    p = h @ np.array([x, y, 1.0])
    return p[0] / p[2], p[1] / p[2]


def results_text(page) -> str:
    return page.inner_text('#results')


# ---------------------------------------------------------------------------- stand-ins
class StandIns:
    """Stand-in supervisor and fake publishers on the ``ros`` fixture's node, spun in a thread."""

    def __init__(self, ros) -> None:
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Path as PathMsg
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
        from sensor_msgs.msg import Image

        from smart_msgs.msg import RobotLink, TaskState, WorldState
        from smart_msgs.srv import FreeRide, MoveTo, RunTask, Stop

        self.ros = ros
        node = ros.node
        self.requests: list[tuple[str, object]] = []
        self._lock = threading.Lock()
        node.create_service(MoveTo, '/smart/move_to', self._move_to)
        node.create_service(Stop, '/smart/stop', self._stop)
        node.create_service(FreeRide, '/smart/free_ride', self._free_ride)
        node.create_service(RunTask, '/smart/run_task', self._run_task)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.pub_world = node.create_publisher(WorldState, '/smart/world',
                                               QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
        self.pub_image = node.create_publisher(Image, '/smart/camera/image_raw', qos_profile_sensor_data)
        self.pub_tasks = node.create_publisher(TaskState, '/smart/tasks', 10)
        links = {i: node.create_publisher(RobotLink, f'/smart/robot_{i}/link', latched) for i in (1, 2)}
        links[1].publish(RobotLink(robot_id=1, connected=True))
        links[2].publish(RobotLink(robot_id=2, connected=False, last_error='connection refused'))
        self._links = links
        path_pub = node.create_publisher(PathMsg, '/smart/robot_1/path', latched)
        path = PathMsg()
        for x, y in ((0.5, 0.4), (0.9, 0.55), (1.4, 0.5)):
            ps = PoseStamped()
            ps.pose.position.x, ps.pose.position.y = x, y
            path.poses.append(ps)
        path_pub.publish(path)
        self._path_pub = path_pub
        self.camera_on = True
        self.poses = {1: (0.5, 0.4, 0.3), 2: (1.5, 1.0, 2.5)}
        img = np.full((720, 1280, 3), (200, 205, 210), np.uint8)
        img[100:620, 200:1080] = (150, 150, 150)
        self._image = Image(width=1280, height=720, encoding='bgr8', step=1280 * 3, data=img.tobytes())
        self._stop_event = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._world_msg_types = (WorldState, TaskState)

    def _record(self, kind, request):
        with self._lock:
            self.requests.append((kind, request))

    def _move_to(self, request, response):
        self._record('move_to', request)
        if request.x > 1.8:
            response.accepted, response.message = False, 'goal outside the arena (stand-in)'
        else:
            response.accepted, response.message, response.task_id = True, 'planned (stand-in)', 'goto-9'
        return response

    def _stop(self, request, response):
        self._record('stop', request)
        response.ok, response.message = True, 'stopped (stand-in)'
        return response

    def _free_ride(self, request, response):
        self._record('free_ride', request)
        response.accepted, response.message, response.task_id = True, 'riding (stand-in)', 'free_ride-9'
        return response

    def _run_task(self, request, response):
        self._record('run_task', request)
        response.accepted, response.message, response.task_id = True, 'clearing (stand-in)', 'clear_path-9'
        return response

    def of(self, kind: str) -> list:
        with self._lock:
            return [r for k, r in self.requests if k == kind]

    def _world(self, frame: int):
        from smart_msgs.msg import RobotState, WorldState

        msg = WorldState()
        msg.header.frame_id = 'arena'
        msg.arena_length, msg.arena_width, msg.frame_number = 2.0, 1.5, frame
        msg.stale = not self.camera_on  # as vision: no camera frames, a stale world
        for rid, kind in ((1, 'robot4l'), (2, 'robot3l')):
            r = RobotState(id=rid, kind=kind, marker_id=rid, visible=True)
            r.pose.x, r.pose.y, r.pose.theta = self.poses[rid]
            msg.robots.append(r)
        return msg

    def _spin(self) -> None:
        from smart_msgs.msg import TaskState

        frame = 0
        next_pub = 0.0
        while not self._stop_event.is_set():
            now = time.monotonic()
            if now >= next_pub:
                frame += 1
                next_pub = now + 0.1
                self.pub_world.publish(self._world(frame))
                if frame % 5 == 0:
                    self.pub_tasks.publish(TaskState(
                        task_id='goto-9', net='goto', robot_ids=[1], places=['stepping'], tokens=[1],
                        last_transition='decide', state=TaskState.RUNNING))
                    if self.camera_on:
                        self.pub_image.publish(self._image)
            self.ros.executor.spin_once(timeout_sec=0.02)

    def __enter__(self) -> StandIns:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop_event.set()
        self._thread.join(5)


def start_dashboard(graph, port: int = 0, name: str = 'dashboard', params: tuple[str, ...] = ()) -> str:
    proc = graph.start(name, [
        'dashboard', '--ros-args', '-p', f'port:={port}',
        '-p', f'robots_file:={REPO_ROOT / "config" / "robots.yaml"}',
        '-p', f'arena_file:={REPO_ROOT / "config" / "arena.yaml"}',
        *(arg for p in params for arg in ('-p', p)),
    ], ready_output=r'dashboard at http://')
    return proc.wait_for_output(r'dashboard at (http://\S+/)').group(1)


# ---------------------------------------------------------------------------- tests
def test_page_against_stand_ins(graph, ros, browser):
    SHOTS.mkdir(parents=True, exist_ok=True)
    url = start_dashboard(graph)
    with StandIns(ros) as sim:
        page = browser.new_page()
        log = PageLog(page)
        page.goto(url)
        page.wait_for_function(
            'window.smartDashboard.state && window.smartDashboard.state.world.received'
            ' && window.smartDashboard.state.services.move_to && window.smartDashboard.stats.frames > 0',
            timeout=20000)
        # the robots the world has, with link status and the current task
        page.wait_for_function(
            "document.querySelector('#robots tbody tr[data-robot=\"1\"]').textContent.includes('goto-9')"
            " && document.querySelector('#robots tbody tr[data-robot=\"2\"]').textContent.includes('down')",
            timeout=10000)
        rows = page.locator('#robots tbody tr')
        assert rows.count() == 2
        assert 'robot4l' in rows.nth(0).inner_text() and 'robot3l' in rows.nth(1).inner_text()
        page.wait_for_function("document.querySelector('#alerts').textContent.includes('robot 2 link down')")
        page.wait_for_function("document.querySelector('#camera-status').textContent.includes('camera live')",
                               timeout=10000)
        page.wait_for_selector('.task[data-task="goto-9"] svg .place.marked', timeout=10000)  # net drawn, marked

        # the page's projection agrees with the homography of /api/view
        u, v = page.evaluate('window.smartDashboard.toView(0.6, 0.45)')
        pu, pv = python_view_pixel(url, 0.6, 0.45)
        assert (u, v) == pytest.approx((pu, pv), abs=1e-6)

        # click on the arena → move_to for the selected robot, at the clicked arena point
        page.click('#robots tbody tr[data-robot="2"] input[type=radio]')
        arena_click(page, 0.6, 0.45)
        wait_until(lambda: sim.of('move_to'), 10, 'move_to at the stand-in supervisor')
        move = sim.of('move_to')[0]
        assert move.robot_id == 2
        assert move.x == pytest.approx(0.6, abs=0.01) and move.y == pytest.approx(0.45, abs=0.01)
        page.wait_for_function("document.querySelector('#results').textContent.includes('accepted')")
        assert 'planned (stand-in)' in results_text(page)

        # a refusal shows its message
        arena_click(page, 1.9, 0.7)
        page.wait_for_function("document.querySelector('#results').textContent.includes('goal outside the arena')")
        assert 'refused' in results_text(page)

        # free ride from the keyboard, with the step count
        page.fill('#steps', '3')
        page.click('#free-ride h2')  # out of the number field (there the arrows change the number)
        page.keyboard.press('ArrowUp')
        page.click('.pad button[data-primitive="left"]')
        wait_until(lambda: len(sim.of('free_ride')) >= 2, 10, 'two free_ride calls')
        rides = sim.of('free_ride')
        assert [(r.robot_id, r.primitive, r.steps) for r in rides] == [(2, 1, 3), (2, 3, 3)]

        # clear_path: blocked robot, helper robot, goal
        page.select_option('#cp-blocked', '1')
        page.select_option('#cp-helper', '2')
        page.fill('#cp-x', '1.6')
        page.fill('#cp-y', '0.5')
        page.click('#cp-start')
        wait_until(lambda: sim.of('run_task'), 10, 'run_task at the stand-in supervisor')
        task = sim.of('run_task')[0]
        assert (task.name, list(task.robot_ids), task.x, task.y) == ('clear_path', [1, 2], 1.6, 0.5)

        # stop one, stop all
        page.click('#robots tbody tr[data-robot="1"] button[data-stop]')
        page.click('#stop-all')
        wait_until(lambda: len(sim.of('stop')) >= 2, 10, 'two stop calls')
        assert [s.robot_id for s in sim.of('stop')] == [1, 0]
        page.wait_for_function("document.querySelector('#results').textContent.includes('stop all robots: accepted')")
        page.screenshot(path=str(SHOTS / 'dashboard_stand_ins.png'), full_page=True)

        # the camera stops: vision says so (a stale world), and the page shows it
        sim.camera_on = False
        page.wait_for_function("document.querySelector('#camera-status').textContent.includes('camera stale')",
                               timeout=10000)
        assert log.errors == [], log.errors


def post_command(url: str, body: dict, headers: dict | None = None) -> tuple[int, dict]:
    req = urllib.request.Request(url + 'api/command', data=json.dumps(body).encode(),
                                 headers={'Content-Type': 'application/json', **(headers or {})})
    try:
        with urllib.request.urlopen(req, timeout=5) as resp:
            return resp.status, json.loads(resp.read())
    except urllib.error.HTTPError as err:
        return err.code, json.loads(err.read())


def test_a_dashboard_on_a_non_loopback_address_needs_its_token(graph, ros, browser):
    """Bound to 127.0.0.2 (not 127.0.0.1: needs a token, touches no real network): no token, no commands."""
    token = 'browser-test-token-0123456789'
    url = start_dashboard(graph, params=('bind_address:=127.0.0.2', f'token:={token}'))
    assert url.startswith('http://127.0.0.2:')
    with StandIns(ros) as sim:
        status, reply = post_command(url, {'command': 'stop', 'robot_id': 0})
        assert status == 401 and reply['error'] == 'unauthorized'
        status, _ = post_command(url, {'command': 'stop', 'robot_id': 0}, {'Authorization': 'Bearer wrong-token'})
        assert status == 403
        page = browser.new_page()
        response = page.goto(url)
        assert response.status == 401 and 'access token' in page.content()
        # a script in a page of the dashboard's origin, without the cookie: refused too
        status = page.evaluate("""async () => (await fetch('/api/command', {method: 'POST',
            headers: {'Content-Type': 'application/json'},
            body: JSON.stringify({command: 'stop', robot_id: 0})})).status""")
        assert status == 401
        assert sim.of('stop') == []

        log = PageLog(page)
        response = page.goto(f'{url}?token={token}')
        assert response.status == 200 and page.url == url  # redirected: the token left the address bar
        cookie = next(c for c in browser.cookies() if c['name'] == 'smart_token')
        assert cookie['httpOnly'] and cookie['sameSite'] == 'Strict'
        page.wait_for_function('window.smartDashboard.stats.connected && window.smartDashboard.state'
                               ' && window.smartDashboard.state.services.stop', timeout=20000)
        page.click('#stop-all')
        wait_until(lambda: sim.of('stop'), 10, 'the stop of the page with the cookie')
        assert [s.robot_id for s in sim.of('stop')] == [0]
        page.wait_for_function("document.querySelector('#results').textContent.includes('stop all robots: accepted')")
        status, reply = post_command(url, {'command': 'stop', 'robot_id': 1}, {'Authorization': f'Bearer {token}'})
        assert status == 200 and reply['accepted'] is True
        assert log.errors == [], log.errors


def test_page_reconnects_when_the_server_restarts(graph, ros, browser):
    port = free_port()
    url = start_dashboard(graph, port)
    with StandIns(ros) as sim:
        page = browser.new_page()
        page.goto(url)
        page.wait_for_function('window.smartDashboard.stats.connected && window.smartDashboard.state', timeout=20000)
        graph.stop('dashboard')
        page.wait_for_function("document.querySelector('#conn').textContent.includes('disconnected')", timeout=10000)
        start_dashboard(graph, port, name='dashboard')
        page.wait_for_function(
            'window.smartDashboard.stats.connects >= 2 && window.smartDashboard.stats.connected', timeout=20000)
        page.wait_for_function('window.smartDashboard.state.world.received', timeout=10000)
        # the restarted server pushes what changes (and nothing while nothing does): a robot moves
        before = page.evaluate('window.smartDashboard.stats.states')
        sim.poses[1] = (0.55, 0.4, 0.3)
        page.wait_for_function(f'window.smartDashboard.stats.states > {before} && window.smartDashboard.state'
                               '.robots.find(r => r.id === 1).x === 0.55', timeout=10000)
        assert page.inner_text('#conn') == 'connected'
        with contextlib.suppress(Exception):
            page.screenshot(path=str(SHOTS / 'dashboard_reconnected.png'))


# ---------------------------------------------------------------------------- the whole graph
def http_json(url: str, body: dict | None = None) -> dict:
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(url, data=data, headers={'Content-Type': 'application/json'})
    with urllib.request.urlopen(req, timeout=5) as resp:
        return json.loads(resp.read())


def warm_up_planner(ros, timeout: float = 90.0) -> None:
    """Wait until the planner plans once (its first plan compiles its kernels)."""
    from smart_msgs.srv import PlanPath

    client = ros.node.create_client(PlanPath, '/smart/plan_path')
    ros.spin_until(client.service_is_ready, 30, 'the /smart/plan_path service')
    deadline = time.monotonic() + timeout
    while True:
        req = PlanPath.Request()
        req.robot_id, req.use_start = 1, True
        req.start.x, req.start.y, req.goal.x, req.goal.y = 0.3, 0.3, 0.5, 0.3
        fut = client.call_async(req)
        ros.spin_until(fut.done, max(1.0, deadline - time.monotonic()), 'a plan')
        if fut.result().success:
            return
        assert time.monotonic() < deadline, f'the planner did not plan: {fut.result().message}'
        pause = time.monotonic() + 0.5
        ros.spin_until(lambda pause=pause: time.monotonic() > pause, 2, 'a short pause')


def page_task(page, rid: int) -> dict | None:
    return page.evaluate(f'(window.smartDashboard.state.robots.find(r => r.id === {rid}) || {{}}).task || null')


def test_whole_graph_click_walks_the_robot_and_stop_all_stops(graph, ros, browser, tmp_path):
    """arena → camera → vision → planner → supervisor → bt_bridge → arena, and the dashboard on top."""
    SHOTS.mkdir(parents=True, exist_ok=True)
    cfg = REPO_ROOT / 'config'
    robots = write_robots(tmp_path / 'robots.yaml')
    arena = graph.start('arena', ['arena', '--scenario', 'empty', '--robots', str(robots), '--http-port', '0'],
                        ready_output='arena ready')
    base = arena.wait_for_output(r'camera: (http://\S+)').group(1).rsplit('/', 1)[0]
    camera_url = f'{base}/snapshot.bmp'
    http_json(f'{base}/place', {'robot': 1, 'x': 0.60, 'y': 0.45, 'theta': 0.0})
    http_json(f'{base}/place', {'robot': 2, 'x': 0.60, 'y': 1.05, 'theta': 0.0})
    start_pipeline(graph, robots, camera_url, tmp_path / 'cal.yaml')
    dash = graph.start('dashboard', ['dashboard', '--ros-args', '--params-file', str(cfg / 'dashboard.yaml'),
                                     '-p', 'port:=0', '-p', f'robots_file:={robots}'],
                       ready_output=r'dashboard at http://')
    url = dash.wait_for_output(r'dashboard at (http://\S+/)').group(1)
    warm_up_planner(ros)

    def truth(rid: int) -> dict:
        return next(r for r in http_json(f'{base}/state')['robots'] if r['id'] == rid)

    page = browser.new_page()
    log = PageLog(page)
    page.goto(url)
    # the robots the simulator has, seen by vision, with their links up, and the camera image
    sim_ids = sorted(r['id'] for r in http_json(f'{base}/state')['robots'])
    page.wait_for_function(
        'window.smartDashboard.state && window.smartDashboard.stats.frames > 0'
        ' && window.smartDashboard.state.services.move_to'
        ' && window.smartDashboard.state.robots.every(r => r.visible && r.link && r.link.connected)',
        timeout=60000)
    shown = page.evaluate('window.smartDashboard.state.robots.map(r => r.id)')
    assert shown == sim_ids
    for rid in sim_ids:
        t = truth(rid)
        r = page.evaluate(f'window.smartDashboard.state.robots.find(r => r.id === {rid})')
        assert math.hypot(r['x'] - t['x'], r['y'] - t['y']) < 0.02, (r, t)

    # click on the arena → robot 1 walks there (simulator truth)
    goal = (0.78, 0.45)
    page.click('#robots tbody tr[data-robot="1"] input[type=radio]')
    t0 = time.monotonic()
    deadline = t0 + 30
    while True:  # vision/links may still be settling: a refusal says so, the operator clicks again
        arena_click(page, *goal)
        page.wait_for_function("document.querySelectorAll('#results li').length > 0")
        first = page.inner_text('#results li:first-child')
        if 'accepted' in first or time.monotonic() > deadline:
            break
        time.sleep(0.5)
    assert 'move robot 1 to (0.78, 0.45): accepted' in first, first
    page.wait_for_function("(() => { const r = window.smartDashboard.state.robots[0];"
                           " return r.task && r.path.length >= 2; })()", timeout=20000)
    page.screenshot(path=str(SHOTS / 'dashboard_graph_walking.png'), full_page=True)

    def arrived() -> bool:
        t = truth(1)
        return math.hypot(t['x'] - goal[0], t['y'] - goal[1]) <= 0.04

    wait_until(arrived, 120, 'robot 1 at the clicked goal (simulator truth)')
    walk_time = time.monotonic() - t0
    page.wait_for_function(
        "window.smartDashboard.state.tasks.some(t => t.robot_ids[0] === 1 && t.state === 'DONE')", timeout=30000)

    # robot 2 sent far away, then STOP ALL: it stops short of its goal, its case is cancelled
    page.click('#robots tbody tr[data-robot="2"] input[type=radio]')
    start2 = truth(2)
    arena_click(page, 1.60, 1.05)
    page.wait_for_function(
        "document.querySelector('#results li:first-child').textContent.includes('move robot 2')", timeout=10000)
    assert 'accepted' in page.inner_text('#results li:first-child')
    wait_until(lambda: math.hypot(truth(2)['x'] - start2['x'], truth(2)['y'] - start2['y']) > 0.02, 60,
               'robot 2 to start walking (simulator truth)')
    page.click('#stop-all')
    page.wait_for_function(
        "document.querySelector('#results li:first-child').textContent.includes('stop all robots: accepted')",
        timeout=10000)
    page.wait_for_function(
        "window.smartDashboard.state.tasks.some(t => t.robot_ids[0] === 2 && t.state === 'CANCELLED')",
        timeout=15000)
    last = [truth(2)]

    def still() -> bool:
        now = truth(2)
        moved = math.hypot(now['x'] - last[0]['x'], now['y'] - last[0]['y'])
        last[0] = now
        return moved < 0.003

    wait_until(lambda: still() and still(), 15, 'robot 2 to stand still after STOP ALL', interval=1.0)
    end2 = truth(2)
    assert math.hypot(end2['x'] - 1.60, end2['y'] - 1.05) > 0.5, 'robot 2 was stopped well short of its goal'
    page.screenshot(path=str(SHOTS / 'dashboard_graph_stopped.png'), full_page=True)
    sys.stderr.write(f'\n[dashboard graph] click → robot 1 within 4 cm of the goal in {walk_time:.1f} s\n')
    assert log.errors == [], log.errors
