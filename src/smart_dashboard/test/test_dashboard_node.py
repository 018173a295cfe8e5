"""The dashboard node in-process: fake publishers, a stand-in supervisor, HTTP/WebSocket from a thread."""

from __future__ import annotations

import asyncio
import concurrent.futures
import json
import threading
import urllib.error
import urllib.request

import aiohttp
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Point32, PoseStamped
from nav_msgs.msg import OccupancyGrid, Path
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import Image

from smart_dashboard.render import jpeg_size
from smart_msgs.msg import Obstacle, RobotLink, RobotState, TaskState, WorldState
from smart_msgs.srv import FreeRide, MoveTo, RunTask, Stop

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)


class StandInSupervisor:
    """The supervisor's four services on the test node, recording every request."""

    def __init__(self, node) -> None:
        self.requests: list[tuple[str, object]] = []
        node.create_service(MoveTo, '/smart/move_to', self._move_to)
        node.create_service(Stop, '/smart/stop', self._stop)
        node.create_service(FreeRide, '/smart/free_ride', self._free_ride)
        node.create_service(RunTask, '/smart/run_task', self._run_task)

    def _move_to(self, request, response):
        self.requests.append(('move_to', request))
        if request.x > 2.0:
            response.accepted, response.message = False, 'goal outside the arena'
        else:
            response.accepted, response.message, response.task_id = True, 'planned 3 waypoints', 'goto-1'
        return response

    def _stop(self, request, response):
        self.requests.append(('stop', request))
        response.ok, response.message = True, 'stopped'
        return response

    def _free_ride(self, request, response):
        self.requests.append(('free_ride', request))
        response.accepted, response.message, response.task_id = True, 'riding', 'free_ride-1'
        return response

    def _run_task(self, request, response):
        self.requests.append(('run_task', request))
        response.accepted, response.message, response.task_id = True, 'clearing', 'clear_path-1'
        return response


def start_dashboard(ros, **params):
    from smart_dashboard.dashboard_node import DashboardNode

    overrides = [Parameter('port', value=0), Parameter('update_rate', value=50.0),
                 Parameter('camera_rate', value=20.0)]
    overrides += [Parameter(k, value=v) for k, v in params.items()]
    node = DashboardNode(context=ros.context, parameter_overrides=overrides)
    ros.add(node)
    url = node.start()
    return node, url


def in_thread(fn, *args):
    """Run a blocking client call in a thread while the test spins the executor."""
    pool = concurrent.futures.ThreadPoolExecutor(1)
    future = pool.submit(fn, *args)
    pool.shutdown(wait=False)
    return future


def post(url: str, body: dict) -> tuple[int, dict]:
    req = urllib.request.Request(url + 'api/command', data=json.dumps(body).encode(), method='POST',
                                 headers={'Content-Type': 'application/json'})
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            return r.status, json.load(r)
    except urllib.error.HTTPError as err:
        return err.code, json.load(err)


def get_state(url: str) -> dict:
    with urllib.request.urlopen(url + 'api/state', timeout=5) as r:
        return json.load(r)


def world_msg(x: float, y: float, visible: bool = True) -> WorldState:
    msg = WorldState()
    msg.header.frame_id = 'arena'
    msg.arena_length, msg.arena_width = 2.0, 1.5
    msg.frame_number = 42
    for rid, kind in ((1, 'robot4l'), (2, 'robot3l')):
        r = RobotState(id=rid, kind=kind, marker_id=rid, visible=visible if rid == 1 else False)
        r.pose.x, r.pose.y, r.pose.theta = (x, y, 0.5) if rid == 1 else (1.5, 1.0, 0.0)
        msg.robots.append(r)
    o = Obstacle(id=4, size_x=0.2, size_y=0.1, area=0.02)
    o.pose.x, o.pose.y = 1.0, 0.7
    o.outline.points = [Point32(x=0.9, y=0.65), Point32(x=1.1, y=0.65), Point32(x=1.1, y=0.75)]
    msg.obstacles.append(o)
    return msg


def test_node_shows_what_the_topics_say(ros):
    _node, url = start_dashboard(ros)
    pub_world = ros.node.create_publisher(WorldState, '/smart/world', RELIABLE)
    pub_link = ros.node.create_publisher(RobotLink, '/smart/robot_2/link', LATCHED)
    pub_path = ros.node.create_publisher(Path, '/smart/robot_1/path', LATCHED)
    pub_tasks = ros.node.create_publisher(TaskState, '/smart/tasks', 10)
    pub_cost = ros.node.create_publisher(OccupancyGrid, '/smart/costmap', LATCHED)
    pub_diag = ros.node.create_publisher(DiagnosticArray, '/diagnostics', 10)

    pub_link.publish(RobotLink(robot_id=2, connected=False, last_error='connection refused'))
    path = Path()
    for x, y in ((0.4, 0.3), (0.8, 0.5), (1.2, 0.5)):
        ps = PoseStamped()
        ps.pose.position.x, ps.pose.position.y = x, y
        path.poses.append(ps)
    pub_path.publish(path)
    grid = OccupancyGrid()
    grid.info.width, grid.info.height, grid.info.resolution = 20, 15, 0.1
    grid.data = [0] * 300
    grid.data[7 * 20 + 10] = 100
    pub_cost.publish(grid)

    def state_when(pred):
        return ros.spin_until(lambda: (lambda s: s if pred(s) else None)(get_state(url)), timeout=10,
                              what='the dashboard state')

    def published_world():
        pub_world.publish(world_msg(0.4, 0.3))
        pub_tasks.publish(TaskState(task_id='goto-1', net='goto', robot_ids=[1], places=['stepping'], tokens=[1],
                                    last_transition='decide', state=TaskState.RUNNING))
        st = DiagnosticStatus(name='bt_bridge: robot_2 link', level=DiagnosticStatus.ERROR, message='closed')
        pub_diag.publish(DiagnosticArray(status=[st]))
        return get_state(url)

    s = ros.spin_until(
        lambda: (lambda s: s if s['world']['received'] and s['tasks'] and s['diagnostics']
                 and s['robots'][1]['link'] and s['robots'][0]['path'] and s['costmap_revision'] else None)(
            published_world()),
        timeout=15, what='world, tasks, diagnostics, link, path and costmap in the state')
    r1, r2 = s['robots']
    assert (r1['x'], r1['y'], r1['theta'], r1['visible']) == (0.4, 0.3, 0.5, True)
    assert r1['path'] == [[0.4, 0.3], [0.8, 0.5], [1.2, 0.5]]
    assert r1['task']['task_id'] == 'goto-1' and r1['task']['marking'] == {'stepping': 1}
    assert r1['footprint'] > 0  # from the robot description
    assert r2['link']['connected'] is False and r2['link']['last_error'] == 'connection refused'
    assert 'robot 2 link down' in s['alerts'] and 'robot 2 not visible' in s['alerts']
    assert s['obstacles'][0]['outline'][1] == [1.1, 0.65]
    assert s['diagnostics'][0]['level'] == 'ERROR'
    assert s['world']['frame_number'] == 42
    # no supervisor in this test
    s = state_when(lambda s: s['services']['move_to'] is False)
    assert 'supervisor not available' in s['alerts']
    reply = in_thread(post, url, {'command': 'stop', 'robot_id': 0})
    status, body = ros.spin_until(lambda: reply.done() and reply.result(), what='the stop reply')
    assert status == 503 and 'is not available' in body['message']


def test_commands_reach_the_supervisor_and_its_answers_come_back(ros):
    supervisor = StandInSupervisor(ros.node)
    _node, url = start_dashboard(ros)
    ros.spin_until(lambda: get_state(url)['services']['move_to'], what='the dashboard to see the supervisor')

    def call(body):
        reply = in_thread(post, url, body)
        return ros.spin_until(lambda: reply.done() and reply.result(), what=f'the reply to {body}')

    status, body = call({'command': 'move_to', 'robot_id': 1, 'x': 0.75, 'y': 0.5})
    assert status == 200 and body['accepted'] and body['task_id'] == 'goto-1'
    assert body['message'] == 'planned 3 waypoints'
    status, body = call({'command': 'move_to', 'robot_id': 1, 'x': 2.5, 'y': 0.5})
    assert status == 200 and not body['accepted'] and body['message'] == 'goal outside the arena'
    status, body = call({'command': 'free_ride', 'robot_id': 2, 'primitive': 'right', 'steps': 4})
    assert body['accepted'] and body['task_id'] == 'free_ride-1'
    status, body = call({'command': 'run_task', 'name': 'clear_path', 'robot_ids': [1, 2], 'x': 1.5, 'y': 0.6})
    assert body['accepted'] and body['task_id'] == 'clear_path-1'
    status, body = call({'command': 'stop', 'robot_id': 0})
    assert body['accepted'] and body['message'] == 'stopped'
    status, body = call({'command': 'stop', 'robot_id': 46})  # ids are 1-45
    assert status == 400
    kinds = [k for k, _ in supervisor.requests]
    assert kinds == ['move_to', 'move_to', 'free_ride', 'run_task', 'stop']
    move = supervisor.requests[0][1]
    assert (move.robot_id, move.x, move.y) == (1, 0.75, 0.5)
    ride = supervisor.requests[2][1]
    assert (ride.robot_id, ride.primitive, ride.steps) == (2, 4, 4)
    task = supervisor.requests[3][1]
    assert (task.name, list(task.robot_ids), task.x, task.y) == ('clear_path', [1, 2], 1.5, 0.6)
    assert supervisor.requests[4][1].robot_id == 0


def test_camera_subscription_only_while_a_page_is_connected(ros):
    node, url = start_dashboard(ros, camera_max_width=320)
    pub_image = ros.node.create_publisher(Image, '/smart/camera/image_raw', qos_profile_sensor_data)
    img = np.zeros((240, 320, 3), np.uint8)
    img[:, :160] = 255
    msg = Image(width=320, height=240, encoding='bgr8', step=960, data=img.tobytes())
    ros.spin_until(lambda: True)
    assert not node._image_sub.active and not node._world_sub.active  # nobody watching: neither is taken

    frames: list[bytes] = []
    stop = threading.Event()
    connected = threading.Event()

    async def page():
        async with aiohttp.ClientSession() as session, session.ws_connect(url + 'ws') as ws:
            connected.set()
            while not stop.is_set():
                try:
                    m = await ws.receive(timeout=0.1)
                except TimeoutError:
                    continue
                if m.type == aiohttp.WSMsgType.BINARY:
                    frames.append(m.data)
                elif m.type != aiohttp.WSMsgType.TEXT:
                    break

    t = threading.Thread(target=lambda: asyncio.run(page()), daemon=True)
    t.start()
    try:
        assert connected.wait(10)
        ros.spin_until(lambda: node._image_sub.active and node._world_sub.active,
                       what='the image and world subscriptions')

        def got_frame():
            pub_image.publish(msg)
            return frames

        ros.spin_until(got_frame, timeout=10, what='a JPEG frame on the WebSocket')
        assert jpeg_size(frames[-1]) == (320, 240)
        s = get_state(url)
        assert s['camera']['status'] == 'live' and s['camera']['width'] == 320
    finally:
        stop.set()
        t.join(5)
    ros.spin_until(lambda: not node._image_sub.active, what='the image subscription to go away')
    assert node._world_sub.active  # the world lingers a while (a page that reloads finds it)


def test_bad_parameters_are_refused(ros, tmp_path):
    from smart_dashboard.dashboard_node import DashboardNode
    from smart_dashboard.exceptions import DashboardConfigError

    bad = tmp_path / 'robots.yaml'
    bad.write_text('robots: [{id: 12, kind: robot4l}]\n')
    with pytest.raises(DashboardConfigError, match=r'robots\.yaml'):
        DashboardNode(context=ros.context, parameter_overrides=[Parameter('robots_file', value=str(bad))])


@pytest.mark.parametrize(('name', 'value', 'match'), [
    ('port', 70000, 'port must be 0-65535'),
    ('update_rate', 0.0, 'update_rate must be positive'),
    ('jpeg_quality', 0, 'jpeg_quality must be 1-100'),
    ('image_corners', [1.0, 2.0], 'image_corners needs 8 numbers'),
])
def test_out_of_range_parameters_are_refused_at_start(ros, name, value, match):
    from rclpy.exceptions import InvalidParameterValueException

    from smart_dashboard.dashboard_node import DashboardNode

    with pytest.raises(InvalidParameterValueException, match=match):
        DashboardNode(context=ros.context, parameter_overrides=[Parameter(name, value=value)])


def test_token_parameters_exposed_bind_and_weak_token(ros):
    from rclpy.exceptions import InvalidParameterValueException

    from smart_dashboard.dashboard_node import DashboardNode
    from smart_dashboard.exceptions import DashboardConfigError

    with pytest.raises(InvalidParameterValueException, match='token must be at least 16 characters'):
        DashboardNode(context=ros.context, parameter_overrides=[Parameter('token', value='secret')])
    node = DashboardNode(context=ros.context, parameter_overrides=[
        Parameter('port', value=0), Parameter('bind_address', value='127.0.0.2')])
    try:
        with pytest.raises(DashboardConfigError, match=r"bind_address '127\.0\.0\.2' is reachable from other hosts"):
            node.start()
    finally:
        node.destroy_node()
    token = 'lab-token-0123456789abcdef'
    node, url = start_dashboard(ros, bind_address='127.0.0.2', token=token, command_rate=2.0, command_burst=1.0)
    assert url.startswith('http://127.0.0.2:')
    assert node.app.config.access.token == token
    assert (node.app.config.access.rate, node.app.config.access.burst) == (2.0, 1.0)
    with pytest.raises(urllib.error.HTTPError) as info:
        urllib.request.urlopen(url + 'api/state', timeout=5)
    assert info.value.code == 401
    req = urllib.request.Request(url + 'api/state', headers={'Authorization': f'Bearer {token}'})
    with urllib.request.urlopen(req, timeout=5) as r:
        assert r.status == 200


def test_node_lists_the_supervisors_nets_and_draws_one_loaded_at_run_time(ros):
    from smart_msgs.msg import TaskNets

    pnml = ('<?xml version="1.0"?><pnml xmlns="http://www.pnml.org/version-2009/grammar/pnml">'
            '<net id="lab_loop" type="http://www.pnml.org/version-2009/grammar/ptnet"><page id="pg">'
            '<place id="i"><initialMarking><text>1</text></initialMarking></place><place id="busy"/>'
            '<place id="o"/><transition id="go"/><transition id="end"/>'
            '<arc id="a1" source="i" target="go"/><arc id="a2" source="go" target="busy"/>'
            '<arc id="a3" source="busy" target="end"/><arc id="a4" source="end" target="o"/>'
            '</page></net></pnml>')
    pub = ros.node.create_publisher(TaskNets, '/smart/task_nets', LATCHED)
    pub.publish(TaskNets(names=['goto', 'lab_loop'], origins=['built-in', 'loaded'], summaries=['g', 'lab'],
                         pnml=['', pnml]))  # published before the dashboard starts: it must be latched
    _node, url = start_dashboard(ros)
    s = ros.spin_until(lambda: (lambda s: s if s['nets'] else None)(get_state(url)), timeout=10,
                       what='the nets in the state')
    assert [(n['name'], n['origin']) for n in s['nets']] == [('goto', 'built-in'), ('lab_loop', 'loaded')]

    def drawn():
        with urllib.request.urlopen(url + 'api/nets/lab_loop', timeout=5) as r:
            return json.load(r)

    out = ros.spin_until(lambda: (lambda d: d if d["source"] == "pnml" else None)(drawn()),
                         timeout=10, what='the loaded net drawn')
    assert {p['id'] for p in out['places']} == {'i', 'busy', 'o'} and len(out['transitions']) == 2


def test_an_api_read_with_no_page_follows_the_world_and_waits_for_its_first_one(ros):
    node, url = start_dashboard(ros)
    pub_world = ros.node.create_publisher(WorldState, '/smart/world', RELIABLE)
    ros.spin_until(lambda: True)
    assert not node._world_sub.active  # no page: the world is not taken
    reply = in_thread(get_state, url)

    def publishing():  # vision publishes every frame
        pub_world.publish(world_msg(0.4, 0.3))
        return reply.done()

    ros.spin_until(publishing, timeout=15, what='the state')
    s = reply.result()
    assert s['world']['followed'] and s['world']['received'], s['world']  # the first read has the world
    assert s['robots'][0]['x'] == 0.4 and node._world_sub.active


def test_an_api_read_with_no_vision_waits_for_a_first_world_once_at_most(ros):
    import time

    node, url = start_dashboard(ros)
    took = []
    for _ in range(3):
        reply = in_thread(get_state, url)
        t0 = time.monotonic()
        s = ros.spin_until(lambda reply=reply: reply.done() and reply.result(), timeout=10, what='the state')
        took.append(time.monotonic() - t0)
        assert s['world']['received'] is False  # never a world that is not there
    assert s['world']['followed'] and node._world_sub.active and 'no world state from vision yet' in s['alerts']
    assert took[2] < 0.9, took  # the subscription's first second is over: no more waiting for a world
