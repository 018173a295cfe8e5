"""Bad input to the dashboard (docs/reliability.md, bad-input table): HTTP, WebSocket floods, arena file."""

from __future__ import annotations

import asyncio
import concurrent.futures
import json
import time

from aiohttp import WSMsgType
from aiohttp.test_utils import TestClient, TestServer
import pytest

from smart_common.arena import load_arena
from smart_common.exceptions import ConfigError
from smart_dashboard.access import AccessConfig
from smart_dashboard.commands import CommandResult
from smart_dashboard.model import RobotInfo, RobotPose, WorldView
from smart_dashboard.nets import NetLibrary
from smart_dashboard.server import DashboardApp, ServerConfig
from smart_dashboard.state import DashboardState

JSON = {'Content-Type': 'application/json'}


class Sink:
    def __init__(self) -> None:
        self.commands = []

    def submit(self, command):
        self.commands.append(command)
        future = concurrent.futures.Future()
        future.set_result(CommandResult(True, 'ok', 't-1'))
        return future


def make_app(sink):
    state = DashboardState([RobotInfo(1, 'robot4l', 1, 0.12)])
    return DashboardApp(ServerConfig(port=0, access=AccessConfig(rate=0)), state, sink, NetLibrary(None))


def run(body, app):
    async def main():
        async with TestClient(TestServer(app.make_app())) as client:
            return await body(client)

    return asyncio.run(main())


@pytest.mark.parametrize(('body', 'status', 'reason'), [
    (b'{not json', 400, 'not JSON'),
    (b'\xff\xfe\x00', 400, 'not JSON'),
    (b'', 400, 'not JSON'),
    (b'[1, 2]', 400, 'must be a JSON object, got list'),
    (b'"move_to"', 400, 'must be a JSON object, got str'),
    (b'{}', 400, 'command: missing'),
    (b'{"command": "fly"}', 400, "command: unknown 'fly'"),
    (b'{"command": "move_to", "robot_id": 1, "x": NaN, "y": 0.4}', 400, 'x: must be finite'),
    (b'{"command": "move_to", "robot_id": 1, "x": Infinity, "y": 0.4}', 400, 'x: must be finite'),
    (b'{"command": "move_to", "robot_id": 1, "x": "0.5", "y": 0.4}', 400, 'x: must be a number'),
    (b'{"command": "move_to", "robot_id": 0, "x": 0.5, "y": 0.4}', 400, 'robot_id: robot ids are 1-45'),
    (b'{"command": "move_to", "robot_id": 1e300, "x": 0.5, "y": 0.4}', 400, 'robot_id: robot ids are 1-45'),
    (b'{"command": "move_to", "robot_id": true, "x": 0.5, "y": 0.4}', 400, 'robot_id: must be an integer'),
    (b'{"command": "free_ride", "robot_id": 1, "primitive": "fly"}', 400, "primitive: unknown 'fly'"),
    (b'{"command": "free_ride", "robot_id": 1, "primitive": 1, "steps": 0}', 400, 'steps: must be 1-255'),
    (b'{"command": "free_ride", "robot_id": 1, "primitive": 1, "steps": 1e9}', 400, 'steps: must be 1-255'),
    (b'{"command": "run_task", "name": "", "robot_ids": [1, 2]}', 400, 'name: must be a task net name'),
    (b'{"command": "run_task", "name": "clear_path", "robot_ids": []}', 400, 'robot_ids: must be a non-empty'),
    (b'{"command": "run_task", "name": "clear_path", "robot_ids": [1, 1]}', 400, 'cannot take part twice'),
    (b'{"command": "stop", "robot_id": -1}', 400, 'robot_id: robot ids are 0-45'),
])
def test_a_bad_command_is_refused_with_the_field_and_reason_and_never_reaches_the_supervisor(body, status, reason):
    sink = Sink()

    async def check(client):
        r = await client.post('/api/command', data=body, headers=JSON)
        assert r.status == status
        reply = await r.json()
        assert reply['accepted'] is False and reason in reply['message'], reply
        assert (await client.get('/api/health')).status == 200  # still serving

    run(check, make_app(sink))
    assert sink.commands == []


BIG = b'1' + b'0' * 400  # 10^400: a JSON integer beyond any float


@pytest.mark.parametrize(('body', 'message'), [
    (b'{"command": "move_to", "robot_id": 1e308, "x": 0.5, "y": 0.4}', 'robot_id: robot ids are 1-45, got 1e+308'),
    (b'{"command": "move_to", "robot_id": ' + BIG + b', "x": 0.5, "y": 0.4}',
     'robot_id: robot ids are 1-45, got ~1e+400'),
    (b'{"command": "free_ride", "robot_id": 1, "primitive": 1, "steps": 1e308}', 'steps: must be 1-255, got 1e+308'),
    (b'{"command": "free_ride", "robot_id": 1, "primitive": 1, "steps": -' + BIG + b'}',
     'steps: must be 1-255, got -~1e+400'),
    (b'{"command": "move_to", "robot_id": 1, "x": "' + b'9' * 10_000 + b'", "y": 0.4}',
     "x: must be a number (metres), got '99999999"),
    (b'{"command": "stop", "robot_id": 1' + b'0' * 5000 + b'}', 'not JSON'),  # beyond int-to-str's limit
])
def test_a_huge_number_or_text_in_a_command_is_quoted_compactly(body, message):
    sink = Sink()

    async def check(client):
        r = await client.post('/api/command', data=body, headers=JSON)
        assert r.status == 400
        reply = await r.json()
        assert reply['accepted'] is False and message in reply['message'], reply
        assert len(reply['message']) < 200, reply  # not the 300 digits of 1e308 in fixed notation

    run(check, make_app(sink))
    assert sink.commands == []


def test_a_huge_body_is_refused_with_413_and_the_server_goes_on():
    sink = Sink()

    async def check(client):
        huge = b'{"command": "stop", "robot_id": 0, "pad": "' + b'x' * (1 << 20) + b'"}'
        r = await client.post('/api/command', data=huge, headers=JSON)
        assert r.status == 413
        r = await client.post('/api/command', json={'command': 'stop', 'robot_id': 0})
        assert r.status == 200

    run(check, make_app(sink))
    assert len(sink.commands) == 1


@pytest.mark.parametrize(('method', 'path', 'status'), [
    ('GET', '/nope', 404), ('GET', '/api/../etc/passwd', 404), ('GET', '/static/../server.py', 404),
    ('PUT', '/api/command', 405), ('DELETE', '/', 405), ('GET', '/api/nets/' + 'x' * 5000, 200),
])
def test_unknown_routes_and_methods_are_answered_not_crashed(method, path, status):
    async def check(client):
        r = await client.request(method, path, headers=JSON)
        assert r.status == status, (method, path, r.status)
        assert (await client.get('/api/health')).status == 200

    run(check, make_app(Sink()))


def test_a_websocket_flood_neither_stalls_the_server_nor_other_pages():
    app = make_app(Sink())

    async def check(client):
        quiet = await client.ws_connect('/ws')
        flooder = await client.ws_connect('/ws')
        payload = json.dumps({'command': 'stop', 'robot_id': 0})
        for _ in range(5000):
            await flooder.send_str(payload)
        await flooder.send_bytes(b'\x00' * 1000)
        # the other page still gets each new state
        app.state.update_world(WorldView(1.0, (RobotPose(1, 0.3, 0.2, 0.5, True),), (), False, 1, 2.0, 1.5))
        deadline = time.monotonic() + 10
        while True:
            msg = await quiet.receive(timeout=max(0.1, deadline - time.monotonic()))
            assert msg.type == WSMsgType.TEXT
            m = json.loads(msg.data)
            if m.get('type') == 'state' and m['robots'][0]['x'] == 0.3:
                break
        r = await client.get('/api/health')
        assert r.status == 200
        # an oversized message closes only the page that sent it
        await flooder.send_str('x' * (65 * 1024))
        closed = await flooder.receive(timeout=10)
        while closed.type == WSMsgType.TEXT:
            closed = await flooder.receive(timeout=10)
        assert closed.type in (WSMsgType.CLOSE, WSMsgType.CLOSED, WSMsgType.CLOSING)
        app.state.update_world(WorldView(2.0, (RobotPose(1, 0.4, 0.2, 0.5, True),), (), False, 2, 2.0, 1.5))
        while True:
            m = json.loads((await quiet.receive(timeout=10)).data)
            if m.get('type') == 'state' and m['robots'][0]['x'] == 0.4:
                break
        await quiet.close()

    run(check, app)
    assert app.sink.commands == []  # the WebSocket carries no commands


@pytest.mark.parametrize(('text', 'reason'), [
    ('arena: {length: 2.0, width:', 'not valid YAML'),
    ('', 'the file is empty'),
    ('arena: {length: two, width: 1.5}', 'arena.length: must be a number'),
    ('arena: {length: .nan, width: 1.5}', 'arena.length: must be a number'),
    ('arena: {length: -2.0, width: 1.5}', 'arena.length: must be > 0'),
    ('arena: {length: 2.0, width: 1.5}\ncamera: {position: north}', 'camera.position: expected a list of 3 numbers'),
])
def test_a_bad_arena_file_is_refused_naming_the_field(tmp_path, text, reason):
    path = tmp_path / 'arena.yaml'
    path.write_text(text)
    with pytest.raises(ConfigError, match=r'arena\.yaml') as info:
        load_arena(path)
    assert reason in str(info.value)
