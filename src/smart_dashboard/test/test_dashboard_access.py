"""Dashboard access control: token in the URL once then a cookie, Bearer header, public reads, rate limit."""

from __future__ import annotations

import asyncio
import concurrent.futures
import json
import urllib.error
import urllib.request

from aiohttp import WSServerHandshakeError
from aiohttp.test_utils import TestClient, TestServer
import pytest

from smart_dashboard.access import COOKIE, AccessConfig
from smart_dashboard.commands import CommandResult, MoveTo, Stop
from smart_dashboard.exceptions import DashboardConfigError
from smart_dashboard.model import RobotInfo
from smart_dashboard.nets import NetLibrary
from smart_dashboard.server import DashboardApp, DashboardServer, ServerConfig, exposure_problem
from smart_dashboard.state import DashboardState

TOKEN = 'k3y-0f-the-lab-room-2026'
MOVE = {'command': 'move_to', 'robot_id': 1, 'x': 0.5, 'y': 0.4}


class FakeSink:
    """Stands in for the node: records each command and accepts it at once."""

    def __init__(self) -> None:
        self.commands = []

    def submit(self, command):
        self.commands.append(command)
        future = concurrent.futures.Future()
        future.set_result(CommandResult(True, 'walking', 'goto-7'))
        return future


def make_app(sink=None, bind='127.0.0.1', **access):
    state = DashboardState([RobotInfo(1, 'robot4l', 1, 0.12)])
    return DashboardApp(ServerConfig(bind_address=bind, port=0, access=AccessConfig(**access)), state, sink,
                        NetLibrary(None))


def run(body, app):
    async def main():
        async with TestClient(TestServer(app.make_app())) as client:
            return await body(client)

    return asyncio.run(main())


def test_without_a_token_loopback_commands_and_reads_are_open():
    sink = FakeSink()

    async def body(client):
        assert (await client.get('/')).status == 200
        assert (await client.post('/api/command', json=MOVE)).status == 200

    run(body, make_app(sink))
    assert sink.commands == [MoveTo(1, 0.5, 0.4)]


@pytest.mark.parametrize('content_type', ['text/plain', 'application/x-www-form-urlencoded', 'multipart/form-data'])
def test_commands_that_a_cross_site_form_could_send_are_refused(content_type):
    sink = FakeSink()

    async def body(client):
        r = await client.post('/api/command', data=json.dumps(MOVE), headers={'Content-Type': content_type})
        assert r.status == 415
        reply = await r.json()
        assert reply['accepted'] is False and 'application/json' in reply['message']

    run(body, make_app(sink))
    assert sink.commands == []


def test_with_a_token_commands_without_it_get_401_and_with_a_wrong_one_403():
    sink = FakeSink()

    async def body(client):
        r = await client.post('/api/command', json=MOVE)
        assert r.status == 401
        reply = await r.json()
        assert reply['error'] == 'unauthorized' and 'access token' in reply['message']
        r = await client.post('/api/command', json=MOVE, headers={'Authorization': 'Bearer not-the-token'})
        assert r.status == 403 and (await r.json())['error'] == 'forbidden'
        r = await client.post('/api/command?token=wrong', json=MOVE)
        assert r.status == 403
        client.session.cookie_jar.update_cookies({COOKIE: 'stale-cookie-value'})
        r = await client.post('/api/command', json=MOVE)
        assert r.status == 403
        assert (await client.get('/api/health')).status == 403  # reads too (no public_reads)

    run(body, make_app(sink, token=TOKEN))
    assert sink.commands == []


def test_a_bearer_header_carries_the_token():
    sink = FakeSink()

    async def body(client):
        r = await client.post('/api/command', json=MOVE, headers={'Authorization': f'Bearer {TOKEN}'})
        assert r.status == 200 and (await r.json())['accepted'] is True

    run(body, make_app(sink, token=TOKEN))
    assert sink.commands == [MoveTo(1, 0.5, 0.4)]


def test_the_token_in_the_url_once_becomes_an_httponly_strict_cookie():
    sink = FakeSink()

    async def body(client):
        assert (await client.get('/')).status == 401
        r = await client.get(f'/?token={TOKEN}&view=big', allow_redirects=False)
        assert r.status == 303
        assert r.headers['Location'] == '/?view=big'  # the token leaves the address bar
        cookie = r.headers['Set-Cookie']
        assert f'{COOKIE}={TOKEN}' in cookie and 'HttpOnly' in cookie and 'SameSite=Strict' in cookie
        r = await client.get('/')  # the client keeps the cookie, as a browser does
        assert r.status == 200 and 'stop-all' in await r.text()
        ws = await client.ws_connect('/ws')
        hello = json.loads((await ws.receive(timeout=5)).data)
        assert hello['type'] == 'hello'
        await ws.close()
        r = await client.post('/api/command', json={'command': 'stop', 'robot_id': 0})
        assert r.status == 200

    run(body, make_app(sink, token=TOKEN))
    assert sink.commands == [Stop(0)]


def test_the_websocket_needs_the_token_unless_reads_are_public():
    async def closed(client):
        with pytest.raises(WSServerHandshakeError) as info:
            await client.ws_connect('/ws')
        assert info.value.status == 401
        ws = await client.ws_connect(f'/ws?token={TOKEN}')  # a script may put it in the URL
        assert json.loads((await ws.receive(timeout=5)).data)['type'] == 'hello'
        await ws.close()

    async def public(client):
        ws = await client.ws_connect('/ws')
        assert json.loads((await ws.receive(timeout=5)).data)['type'] == 'hello'
        await ws.close()
        assert (await client.get('/api/state')).status == 200
        assert (await client.get('/')).status == 200
        r = await client.post('/api/command', json=MOVE)  # commands still need it
        assert r.status == 401

    run(closed, make_app(token=TOKEN))
    sink = FakeSink()
    run(public, make_app(sink, token=TOKEN, public_reads=True))
    assert sink.commands == []


def test_commands_are_rate_limited_per_client_and_stops_have_their_own_budget():
    sink = FakeSink()

    async def body(client):
        codes = [(await client.post('/api/command', json=MOVE)).status for _ in range(5)]
        assert codes == [200, 200, 200, 429, 429]
        r = await client.post('/api/command', json=MOVE)
        reply = await r.json()
        assert r.status == 429 and reply['error'] == 'rate_limited' and 'at most 0.5 a second' in reply['message']
        assert int(r.headers['Retry-After']) >= 1
        r = await client.post('/api/command', json={'command': 'stop', 'robot_id': 0})
        assert r.status == 200  # a client over its move budget can still stop
        health = await (await client.get('/api/health')).json()
        assert health['stats']['rate_limited'] == 3

    run(body, make_app(sink, rate=0.5, burst=3))
    assert len(sink.commands) == 4


@pytest.mark.parametrize('bind', ['0.0.0.0', '127.0.0.2', '::', ''])
def test_an_exposed_bind_without_a_token_is_refused(bind):
    problem = exposure_problem(ServerConfig(bind_address=bind))
    assert problem is not None and 'set token' in problem and repr(bind) in problem
    server = DashboardServer(make_app(bind=bind))
    with pytest.raises(DashboardConfigError, match='reachable from other hosts'):
        server.start()


def test_a_weak_token_is_refused_even_on_loopback():
    with pytest.raises(DashboardConfigError, match='token: must be at least 16 characters'):
        DashboardServer(make_app(token='abc')).start()


def post(url: str, body: dict, headers: dict | None = None) -> tuple[int, dict]:
    req = urllib.request.Request(url, data=json.dumps(body).encode(),
                                 headers={'Content-Type': 'application/json', **(headers or {})})
    try:
        with urllib.request.urlopen(req, timeout=5) as r:
            return r.status, json.load(r)
    except urllib.error.HTTPError as err:
        return err.code, json.load(err)


def test_a_server_bound_to_127_0_0_2_serves_commands_with_the_token_only():
    sink = FakeSink()
    server = DashboardServer(make_app(sink, bind='127.0.0.2', token=TOKEN))
    server.start()
    try:
        assert server.url.startswith('http://127.0.0.2:')
        status, reply = post(server.url + 'api/command', MOVE)
        assert status == 401 and reply['accepted'] is False
        assert sink.commands == []
        status, reply = post(server.url + 'api/command', MOVE, {'Authorization': f'Bearer {TOKEN}'})
        assert status == 200 and reply['accepted'] is True
        assert sink.commands == [MoveTo(1, 0.5, 0.4)]
    finally:
        server.stop()
