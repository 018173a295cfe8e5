"""The dashboard's aiohttp server without ROS: routes, WebSocket pushes, commands, camera frames."""

from __future__ import annotations

import asyncio
import concurrent.futures
import json
import socket
import time
import urllib.request

from aiohttp import WSMsgType
from aiohttp.test_utils import TestClient, TestServer
import numpy as np
import pytest

from smart_common.reasons import Reason
from smart_common.records import LinkState
from smart_dashboard.commands import CommandResult, MoveTo, Stop
from smart_dashboard.exceptions import DashboardError
from smart_dashboard.model import RobotInfo, RobotPose, StateConfig, TaskView, WorldView
from smart_dashboard.nets import NetLibrary
from smart_dashboard.render import RawFrame, jpeg_size
from smart_dashboard.server import DashboardApp, DashboardServer, ServerConfig
from smart_dashboard.state import DashboardState


class FakeSink:
    """Stands in for the node: answers at once, later, or never."""

    def __init__(self, mode: str = 'accept') -> None:
        self.mode = mode
        self.commands = []

    def submit(self, command):
        self.commands.append(command)
        future = concurrent.futures.Future()
        if self.mode == 'accept':
            future.set_result(CommandResult(True, 'walking', 'goto-7'))
        elif self.mode == 'refuse':
            future.set_result(CommandResult(False, 'goal inside an obstacle', reason=int(Reason.GOAL_IN_OBSTACLE)))
        return future  # mode 'never': no answer


def make_app(sink=None, **config):
    state = DashboardState([RobotInfo(1, 'robot4l', 1, 0.12), RobotInfo(2, 'robot3l', 2, 0.1)])
    cfg = ServerConfig(port=0, **config)
    return DashboardApp(cfg, state, sink, NetLibrary(None))


def run(coro_fn, app):
    async def main():
        async with TestClient(TestServer(app.make_app())) as client:
            return await coro_fn(client)

    return asyncio.run(main())


async def receive_until(ws, predicate, timeout=5.0):
    """Messages of the WebSocket until one satisfies ``predicate``; that one (JSON dict or bytes)."""
    deadline = time.monotonic() + timeout
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            raise AssertionError('timed out waiting for a WebSocket message')
        msg = await ws.receive(timeout=left)
        if msg.type == WSMsgType.TEXT:
            value = json.loads(msg.data)
        elif msg.type == WSMsgType.BINARY:
            value = msg.data
        else:
            raise AssertionError(f'WebSocket closed: {msg}')
        if predicate(value):
            return value


def is_state(m):
    return isinstance(m, dict) and m.get('type') == 'state'


def test_page_and_static_files_are_served():
    async def body(client):
        r = await client.get('/')
        assert r.status == 200 and 'text/html' in r.headers['Content-Type']
        text = await r.text()
        assert '/static/app.js' in text and 'stop-all' in text
        assert 'http://' not in text and 'https://' not in text  # works offline: nothing from elsewhere
        for name in ('app.js', 'style.css'):
            r = await client.get(f'/static/{name}')
            assert r.status == 200
            assert 'https://' not in await r.text()
        r = await client.get('/api/view')
        view = await r.json()
        assert (view['width'], view['height']) == (1280, 720)

    run(body, make_app())


def test_websocket_says_hello_then_pushes_each_change():
    app = make_app()

    async def body(client):
        ws = await client.ws_connect('/ws')
        hello = await receive_until(ws, lambda m: isinstance(m, dict))
        assert hello['type'] == 'hello' and [r['id'] for r in hello['robots']] == [1, 2]
        assert len(hello['view']['H']) == 3
        first = await receive_until(ws, is_state)
        assert first['camera']['status'] == 'waiting'  # a page is connected: the camera is wanted
        assert app.wants_camera()
        app.state.update_world(WorldView(1.0, (RobotPose(1, 0.3, 0.2, 0.5, True),), (), False, 1, 2.0, 1.5))
        s = await receive_until(ws, lambda m: is_state(m) and m['robots'][0]['x'] == 0.3)
        assert s['robots'][0]['visible'] is True
        app.state.update_link(LinkState(2, False))
        s = await receive_until(ws, lambda m: is_state(m) and 'robot 2 link down' in m['alerts'])
        await ws.close()
        await asyncio.sleep(0)
        deadline = time.monotonic() + 2
        while app.wants_camera() and time.monotonic() < deadline:
            await asyncio.sleep(0.01)
        assert not app.wants_camera()

    run(body, app)


def test_pushes_are_rate_limited_and_a_burst_ends_in_the_last_state():
    app = make_app(update_rate=10.0)

    async def body(client):
        ws = await client.ws_connect('/ws')
        await receive_until(ws, is_state)
        t0 = time.monotonic()
        for i in range(200):
            app.state.update_world(WorldView(1.0, (RobotPose(1, i / 1000, 0.2, 0.0, True),), (), False, i, 2.0, 1.5))
            await asyncio.sleep(0.002)
        elapsed = time.monotonic() - t0
        last = await receive_until(ws, lambda m: is_state(m) and m['world']['frame_number'] == 199)
        assert last['robots'][0]['x'] == 0.199
        states = app.stats['states']
        # at most one push per 1/update_rate, plus the first and the last
        assert states <= elapsed * 10.0 + 3, (states, elapsed)

    run(body, app)


def test_a_connected_page_gets_nothing_while_nothing_changes_and_a_silent_vision_in_time():
    state = DashboardState([RobotInfo(1, 'robot4l', 1, 0.12)], config=StateConfig(world_timeout=0.5))
    app = DashboardApp(ServerConfig(port=0, update_rate=50.0), state, None, NetLibrary(None))

    def still(frame: int) -> WorldView:  # the same arena, a new frame: what vision sends when nothing moves
        return WorldView(frame / 30, (RobotPose(1, 0.3, 0.2, 0.5, True),), (), False, frame, 2.0, 1.5)

    async def body(client):
        ws = await client.ws_connect('/ws')
        state.update_world(still(1))
        first = await receive_until(ws, lambda m: is_state(m) and m['world']['received'])
        pushed = app.stats['states']
        for frame in range(2, 12):
            state.update_world(still(frame))
            await asyncio.sleep(0.04)
        assert app.stats['unchanged'] >= 3  # the broadcaster looked, and found nothing to send
        assert app.stats['states'] == pushed
        # vision stops: with nothing arriving the page still learns it, at world_timeout
        s = await receive_until(ws, lambda m: is_state(m) and m['world']['timed_out'], timeout=5.0)
        assert s['world']['frame_number'] == 11 and first['world']['frame_number'] == 1
        assert 'no /smart/world for over 0.5 s (is vision running?)' in s['alerts']
        assert app.stats['states'] == pushed + 1

    run(body, app)


def test_no_page_no_wake():
    app = make_app()

    async def body(client):
        await client.get('/api/health')  # the app runs
        for frame in range(50):
            app.state.update_world(WorldView(1.0, (RobotPose(1, frame / 100, 0.2, 0.5, True),), (), False, frame,
                                             2.0, 1.5))
        await client.get('/api/health')  # a round trip through the loop: a wake would have run before it
        assert app.stats['wakes'] == 0 and app.stats['states'] == 0

    run(body, app)


def test_camera_frames_go_only_to_connected_pages():
    app = make_app(camera_rate=50.0, camera_max_width=640)
    img = np.full((720, 1280, 3), 90, np.uint8)

    async def body(client):
        app.offer_frame(RawFrame(1280, 720, 'bgr8', 1280 * 3, img.tobytes()))
        await asyncio.sleep(0.1)
        assert app.stats['frames'] == 0  # nobody watching: nothing encoded
        ws = await client.ws_connect('/ws')
        app.offer_frame(RawFrame(1280, 720, 'bgr8', 1280 * 3, img.tobytes()))
        frame = await receive_until(ws, lambda m: isinstance(m, bytes))
        assert jpeg_size(frame) == (640, 360)  # shrunk for the page; the view keeps the camera's size
        r = await client.get('/api/camera.jpg')
        assert r.status == 200 and r.headers['Content-Type'] == 'image/jpeg'
        view = await (await client.get('/api/view')).json()
        assert (view['width'], view['height']) == (1280, 720)
        # a different camera size changes the view and tells the page
        small = np.full((480, 640, 3), 90, np.uint8)
        app.offer_frame(RawFrame(640, 480, 'bgr8', 640 * 3, small.tobytes()))
        msg = await receive_until(ws, lambda m: isinstance(m, dict) and m.get('type') == 'view')
        assert (msg['view']['width'], msg['view']['height']) == (640, 480)

    run(body, app)


def test_commands_get_the_supervisors_answer():
    sink = FakeSink('accept')

    async def body(client):
        r = await client.post('/api/command', json={'command': 'move_to', 'robot_id': 1, 'x': 0.5, 'y': 0.4})
        assert r.status == 200
        reply = await r.json()
        assert reply == {'accepted': True, 'message': 'walking', 'task_id': 'goto-7', 'error': '',
                         'reason': 0, 'reason_name': 'ok', 'command': 'move robot 1 to (0.50, 0.40)'}
        r = await client.post('/api/command', json={'command': 'stop', 'robot_id': 0})
        assert (await r.json())['accepted'] is True
        r = await client.post('/api/command', json={'command': 'move_to', 'robot_id': 46, 'x': 0.5, 'y': 0.4})
        assert r.status == 400
        assert 'robot ids are 1-45' in (await r.json())['message']
        r = await client.post('/api/command', data=b'{not json', headers={'Content-Type': 'application/json'})
        assert r.status == 400 and 'not JSON' in (await r.json())['message']

    run(body, make_app(sink))
    assert sink.commands == [MoveTo(1, 0.5, 0.4), Stop(0)]


def test_refusal_timeout_and_no_supervisor_are_reported():
    async def refused(client):
        r = await client.post('/api/command', json={'command': 'move_to', 'robot_id': 1, 'x': 0.5, 'y': 0.4})
        assert r.status == 200
        reply = await r.json()
        assert reply['accepted'] is False and reply['message'] == 'goal inside an obstacle'
        assert (reply['reason'], reply['reason_name']) == (Reason.GOAL_IN_OBSTACLE, 'goal_in_obstacle')

    async def timeout(client):
        r = await client.post('/api/command', json={'command': 'stop', 'robot_id': 1})
        assert r.status == 504
        assert 'no answer from /smart/stop within 0.2 s' in (await r.json())['message']

    async def unavailable(client):
        r = await client.post('/api/command', json={'command': 'stop', 'robot_id': 1})
        assert r.status == 503 and (await r.json())['error'] == 'unavailable'

    run(refused, make_app(FakeSink('refuse')))
    run(timeout, make_app(FakeSink('never'), command_timeout=0.2))
    run(unavailable, make_app(None))


def test_net_layouts_are_sent_for_running_tasks():
    app = make_app()

    async def body(client):
        ws = await client.ws_connect('/ws')
        await receive_until(ws, is_state)
        app.state.update_task(TaskView('goto-1', 'goto', (1,), (('planning', 1),), '', 0))
        net = await receive_until(ws, lambda m: isinstance(m, dict) and m.get('type') == 'net')
        assert net['name'] == 'goto' and [p['id'] for p in net['layout']['places']] == ['planning']
        r = await client.get('/api/nets/goto')
        assert (await r.json())['name'] == 'goto'

    run(body, app)


def test_threaded_server_starts_stops_and_reports_a_busy_port():
    app = make_app()
    server = DashboardServer(app)
    server.start()
    try:
        with urllib.request.urlopen(server.url + 'api/health', timeout=5) as r:
            assert json.load(r)['ok'] is True
        app.state.update_link(LinkState(1, True))  # from another thread: must not break anything
        with urllib.request.urlopen(server.url + 'api/state', timeout=5) as r:
            assert json.load(r)['robots'][0]['link']['connected'] is True
        busy = make_app()
        busy.config.port = server.port
        with pytest.raises(DashboardError, match=f'cannot serve on 127.0.0.1:{server.port}'):
            DashboardServer(busy).start()
    finally:
        server.stop()
    with socket.socket() as s:
        assert s.connect_ex(('127.0.0.1', server.port)) != 0  # closed


def test_snapshot_url_frames_are_forwarded_once_and_the_world_says_when_the_camera_is_stale():
    """snapshot_url mode: JPEGs are passed on as they are, BMPs re-encoded, the same bytes again are not sent."""
    from aiohttp import web
    import cv2

    img = np.zeros((360, 640, 3), np.uint8)
    frames = {'body': cv2.imencode('.jpg', img)[1].tobytes(), 'type': 'image/jpeg'}

    async def snapshot(request):
        return web.Response(body=frames['body'], content_type=frames['type'])

    async def body():
        camera_app = web.Application()
        camera_app.router.add_get('/snapshot', snapshot)
        async with TestServer(camera_app) as camera:
            state = DashboardState([RobotInfo(1)])
            app = DashboardApp(ServerConfig(port=0, camera_rate=30.0, camera_max_width=800,
                                            snapshot_url=str(camera.make_url('/snapshot'))), state)
            async with TestClient(TestServer(app.make_app())) as client:
                ws = await client.ws_connect('/ws')
                first = await receive_until(ws, lambda m: isinstance(m, bytes))
                assert first == frames['body']  # forwarded untouched
                await receive_until(ws, lambda m: is_state(m) and m['camera']['status'] == 'live')
                # the camera serves the same bytes again and again (a still arena, or frozen): fetched, not sent
                deadline = time.monotonic() + 5
                while app.camera.unchanged < 5 and time.monotonic() < deadline:
                    await asyncio.sleep(0.05)
                assert app.camera.unchanged >= 5 and app.stats['frames'] == 1
                # vision says it gets no frames: the page's camera is stale by its verdict
                state.update_world(WorldView(1.0, (), (), True, 3, 2.0, 1.5))
                s = await receive_until(ws, lambda m: is_state(m) and m['camera']['status'] == 'stale')
                assert s['camera']['width'] == 640 and 'world stale (vision gets no camera frames)' in s['alerts']
                # a new frame, as BMP and wider than camera_max_width: re-encoded and shrunk
                big = np.full((600, 1000, 3), 77, np.uint8)
                frames['body'], frames['type'] = cv2.imencode('.bmp', big)[1].tobytes(), 'image/bmp'
                # the new size's view comes first, then the frame
                view = await receive_until(ws, lambda m: isinstance(m, dict) and m.get('type') == 'view')
                assert (view['view']['width'], view['view']['height']) == (1000, 600)
                jpeg = await receive_until(ws, lambda m: isinstance(m, bytes))
                assert jpeg_size(jpeg) == (800, 480)
                # a second page gets the last picture at once, though nothing changed
                other = await client.ws_connect('/ws')
                assert jpeg_size(await receive_until(other, lambda m: isinstance(m, bytes))) == (800, 480)

    asyncio.run(body())


def test_the_loaded_nets_are_listed_on_the_state_and_api_nets():
    from smart_common.records import NetListing

    app = make_app()
    pnml = ('<?xml version="1.0"?><pnml xmlns="http://www.pnml.org/version-2009/grammar/pnml">'
             '<net id="lab" type="http://www.pnml.org/version-2009/grammar/ptnet"><page id="pg">'
             '<place id="i"><initialMarking><text>1</text></initialMarking></place><place id="o"/>'
             '<transition id="t"/><arc id="a1" source="i" target="t"/><arc id="a2" source="t" target="o"/>'
             '</page></net></pnml>')

    async def body(client):
        ws = await client.ws_connect('/ws')
        first = await receive_until(ws, is_state)
        assert first['nets'] == []
        app.update_nets([NetListing('goto', 'built-in', 'g', ''), NetListing('lab', 'loaded', 'a lab net', pnml)])
        listed = await receive_until(ws, lambda m: is_state(m) and m['nets'])
        assert [(n['name'], n['origin']) for n in listed['nets']] == [('goto', 'built-in'), ('lab', 'loaded')]
        r = await client.get('/api/nets')
        assert [n['name'] for n in await r.json()] == ['goto', 'lab']
        r = await client.get('/api/state')
        assert (await r.json())['nets'][1]['summary'] == 'a lab net'
        r = await client.get('/api/nets/lab')
        drawn = await r.json()
        assert drawn['source'] == 'pnml' and {p['id'] for p in drawn['places']} == {'i', 'o'}

    run(body, app)


def test_the_page_has_the_net_list():
    async def body(client):
        r = await client.get('/')
        page = await r.text()
        assert 'id="nets"' in page and 'id="net-preview"' in page
        r = await client.get('/static/app.js')
        script = await r.text()
        assert 'renderNets' in script and '/api/nets/' in script

    run(body, make_app())
