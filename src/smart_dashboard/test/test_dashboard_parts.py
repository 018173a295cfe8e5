"""The dashboard server's parts one by one: WebSocket fan-out, viewport, costmap layer, camera feed, relay."""

from __future__ import annotations

import asyncio
import concurrent.futures
import json

import numpy as np
import pytest

from smart_common.floor import Homography
from smart_dashboard.commands import CommandResult, Stop, http_status, relay
from smart_dashboard.costmap_layer import CostmapLayer
from smart_dashboard.geometry import overhead_homography
from smart_dashboard.model import CostmapView, RobotInfo
from smart_dashboard.render import RawFrame, jpeg_size
from smart_dashboard.state import DashboardState
from smart_dashboard.viewport import Viewport
from smart_dashboard.websocket import PageClient, WebSocketHub


class FakeWebSocket:
    """What PageClient needs of aiohttp's WebSocketResponse; ``gate`` holds every send until it is set."""

    def __init__(self) -> None:
        self.closed = False
        self.sent: list[str | bytes] = []
        self.close_code: int | None = None
        self.gate = asyncio.Event()
        self.gate.set()

    async def send_str(self, text: str) -> None:
        await self.gate.wait()
        self.sent.append(text)

    async def send_bytes(self, data: bytes) -> None:
        await self.gate.wait()
        self.sent.append(data)

    async def close(self, code: int = 1000, message: bytes = b'') -> None:
        self.closed, self.close_code = True, code


async def until(predicate, timeout: float = 5.0):
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout
    while not predicate():
        if loop.time() > deadline:
            raise AssertionError('condition not met in time')
        await asyncio.sleep(0.005)


# ------------------------------------------------------------------ websocket fan-out
def test_a_slow_page_gets_the_newest_state_and_frame_and_each_control_key_once():
    async def body():
        ws = FakeWebSocket()
        client = PageClient(ws)
        ws.gate.clear()  # the page does not read for a while
        writer = asyncio.create_task(client.run_writer())
        client.push_control('hello', 'hello')
        await asyncio.sleep(0.01)  # the writer is stuck sending hello
        for i in range(100):
            client.push_state(f'state {i}')
            client.push_frame(bytes([i]))
            client.push_control(f'view {i}', 'view')
        client.push_control('net a', 'net:a')
        assert len(client.control) == 2  # view (the newest) and net:a: superseded views were dropped
        ws.gate.set()
        await until(lambda: len(ws.sent) == 5)
        assert ws.sent == ['hello', 'view 99', 'net a', 'state 99', bytes([99])]
        assert (client.states_sent, client.frames_sent) == (1, 1)
        writer.cancel()

    asyncio.run(body())


def test_push_once_skips_what_the_page_has_and_an_overflowing_page_is_closed():
    async def body():
        ws = FakeWebSocket()
        client = PageClient(ws, max_control=3)
        client.push_once('costmap', 'c1')
        client.push_once('costmap', 'c1')
        client.push_once('costmap', 'c2')
        assert list(client.control.items()) == [('costmap', 'c2')]
        ws.gate.clear()
        writer = asyncio.create_task(client.run_writer())
        await asyncio.sleep(0.01)  # stuck sending c2
        for i in range(3):
            client.push_control(f'x{i}')  # anonymous: never replaced
        assert not client.overflowed  # three queued: full
        client.push_control('x3')
        assert client.overflowed
        ws.gate.set()
        await asyncio.wait_for(writer, 5)
        assert ws.closed and ws.close_code == 1013

    asyncio.run(body())


def test_the_hub_reports_the_page_count_and_fans_out():
    from aiohttp import web
    from aiohttp.test_utils import TestClient, TestServer

    counts: list[int] = []
    hub = WebSocketHub(on_count=counts.append)

    async def ws_route(request):
        return await hub.serve(request, json.dumps({'type': 'hello'}))

    async def body():
        app = web.Application()
        app.router.add_get('/ws', ws_route)
        async with TestClient(TestServer(app)) as client:
            a = await client.ws_connect('/ws')
            b = await client.ws_connect('/ws')
            assert json.loads((await a.receive(timeout=5)).data)['type'] == 'hello'
            assert json.loads((await b.receive(timeout=5)).data)['type'] == 'hello'
            await until(lambda: hub.client_count == 2)
            hub.push_state('{"type":"state"}')
            hub.push_frame(b'jpeg')
            for ws in (a, b):
                assert (await ws.receive(timeout=5)).data == '{"type":"state"}'
                assert (await ws.receive(timeout=5)).data == b'jpeg'
            await a.close()
            await until(lambda: hub.client_count == 1)
            await b.close()
            await until(lambda: hub.client_count == 0)
        assert counts == [1, 2, 1, 0]

    asyncio.run(body())


# ------------------------------------------------------------------ viewport
class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def shifted(h: Homography, du: float) -> Homography:
    return Homography(np.array([[1.0, 0.0, du], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]) @ h.matrix)


def test_viewport_detection_schedule_and_new_views_only_when_they_change():
    clock = FakeClock()
    changes: list[dict] = []
    calibrator = object()  # only handed back by detector_due; the feed runs it
    vp = Viewport(2.0, 1.5, 1280, 720, calibrator=calibrator, calibrate_every=10.0,
                  on_change=lambda text: changes.append(json.loads(text)['view']), clock=clock)
    assert vp.view.source.startswith('overhead') and vp.detector_due() is calibrator
    vp.frame_seen(1280, 720, (None, []))  # looked, found nothing: again in 1 s
    assert changes == [] and vp.detector_due() is None
    clock.t += 1.0
    assert vp.detector_due() is calibrator
    found = overhead_homography(1.0, 0.75, 1280, 720, 1.5, 300.0)
    vp.frame_seen(1280, 720, (found, [46, 47, 48, 49]))
    assert [c['source'] for c in changes] == ['corner markers 46, 47, 48, 49']
    clock.t += 9.9
    assert vp.detector_due() is None  # found: every 10 s now
    clock.t += 0.1
    vp.frame_seen(1280, 720, (shifted(found, 0.5), [46, 47, 48, 49]))  # moved < 1 px: the same view
    assert len(changes) == 1
    clock.t += 10.0
    vp.frame_seen(1280, 720, (shifted(found, 5.0), [46, 47, 48, 49]))  # the camera was bumped
    assert len(changes) == 2
    vp.frame_seen(640, 360)  # a new image size: a new view, same homography source
    assert (changes[-1]['width'], changes[-1]['height'], changes[-1]['source']) == (
        640, 360, 'corner markers 46, 47, 48, 49')
    vp.frame_seen(640, 360)
    assert len(changes) == 3


def test_viewport_image_corners_win_over_the_markers():
    vp = Viewport(2.0, 1.5, 1280, 720, image_corners=(100, 600, 1100, 600, 1100, 100, 100, 100),
                  calibrator=object())
    assert vp.view.source == 'image_corners parameter' and vp.detector_due() is None
    assert np.allclose(vp.view.homography.project(2.0, 0.0), (1100, 600))


# ------------------------------------------------------------------ costmap layer
def test_costmap_layer_draws_once_per_revision_and_view():
    grid = CostmapView(20, 15, 0.1, 0.0, 0.0, bytes([0] * 299 + [100]))
    source = {'value': (0, None)}
    layer = CostmapLayer(lambda: source['value'])
    vp = Viewport(2.0, 1.5, 1280, 720)

    async def body():
        empty = json.loads(await layer.message(vp.view))
        assert empty == {'type': 'costmap', 'revision': 0, 'png': None} and layer.renders == 0
        source['value'] = (1, grid)
        first = await layer.message(vp.view)
        assert json.loads(first)['png'] and layer.renders == 1
        assert await layer.message(vp.view) is first and layer.renders == 1  # nothing changed
        vp.frame_seen(640, 360)  # a new view: drawn again, same revision
        again = await layer.message(vp.view)
        assert layer.renders == 2 and again != first and json.loads(again)['revision'] == 1
        source['value'] = (2, CostmapView(20, 15, 0.1, 0.0, 0.0, b'\x00' * 7))  # broken grid
        broken = json.loads(await layer.message(vp.view))
        assert broken == {'type': 'costmap', 'revision': 2, 'png': None}

    asyncio.run(body())


# ------------------------------------------------------------------ camera feed
class CountingCalibrator:
    def __init__(self) -> None:
        self.calls = 0

    def detect(self, image):
        self.calls += 1
        return None, []


def test_camera_feed_encodes_only_new_pictures_and_detects_when_due():
    from smart_dashboard.camera_feed import CameraFeed

    state = DashboardState([RobotInfo(1)])
    calibrator = CountingCalibrator()
    clock = FakeClock()
    vp = Viewport(2.0, 1.5, 1280, 720, calibrator=calibrator, clock=clock)
    feed = CameraFeed(state, vp, max_width=320)
    made: list[int] = []

    def lazy(level: int):
        def make() -> RawFrame:
            made.append(level)
            return RawFrame(640, 480, 'bgr8', 640 * 3, np.full((480, 640, 3), level, np.uint8).tobytes())
        return make

    async def body():
        assert await feed.next_jpeg() is None  # no frame yet
        feed.offer_frame(lazy(50))
        feed.offer_frame(lazy(51))  # replaces the first: only one is made and encoded
        jpeg = await feed.next_jpeg()
        assert jpeg_size(jpeg) == (320, 240) and made == [51]
        assert (vp.view.width, vp.view.height) == (640, 480)  # the view has the camera's size
        assert await feed.next_jpeg() is None  # the same frame is not sent twice
        assert calibrator.calls == 1
        feed.offer_frame(lazy(51))  # a new frame, the same picture (a still arena): not encoded, not sent
        assert await feed.next_jpeg() is None and feed.unchanged == 1 and calibrator.calls == 1
        feed.offer_frame(lazy(52))
        assert await feed.next_jpeg() is not None
        assert calibrator.calls == 1  # nothing found: next look after 1 s
        clock.t += 1.0
        feed.offer_frame(lazy(53))
        await feed.next_jpeg()
        assert calibrator.calls == 2

    asyncio.run(body())


def test_a_serialised_image_is_compared_before_it_is_decoded():
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Image

    from smart_dashboard.camera_feed import CameraFeed
    from smart_dashboard.render import SerializedImage, same_picture

    def image(level: int, sec: int) -> bytes:
        msg = Image(width=4, height=2, encoding='mono8', step=4, data=bytes([level] * 8))
        msg.header.stamp.sec = sec
        return serialize_message(msg)

    decoded: list[int] = []

    def decode(data: bytes) -> RawFrame:
        from rclpy.serialization import deserialize_message

        msg = deserialize_message(data, Image)
        decoded.append(msg.header.stamp.sec)
        return RawFrame(msg.width, msg.height, msg.encoding, msg.step, bytes(msg.data))

    a, b, c = SerializedImage(image(9, 1), decode), SerializedImage(image(9, 2), decode), SerializedImage(
        image(10, 3), decode)
    assert same_picture(b, a) and not same_picture(c, a) and not same_picture(a, None)
    feed = CameraFeed(DashboardState([RobotInfo(1)]), Viewport(2.0, 1.5, 4, 2))

    async def body():
        feed.offer_frame(a)
        assert await feed.next_jpeg() is not None
        feed.offer_frame(b)  # a later stamp, the same picture: never decoded
        assert await feed.next_jpeg() is None
        feed.offer_frame(c)
        assert await feed.next_jpeg() is not None

    asyncio.run(body())
    assert decoded == [1, 3]


# ------------------------------------------------------------------ command relay
class Sink:
    def __init__(self, outcome) -> None:
        self.outcome = outcome
        self.futures: list[concurrent.futures.Future] = []

    def submit(self, command):
        future: concurrent.futures.Future = concurrent.futures.Future()
        self.futures.append(future)
        if isinstance(self.outcome, BaseException):
            future.set_exception(self.outcome)
        elif self.outcome is not None:
            future.set_result(self.outcome)
        return future


@pytest.mark.parametrize(('sink', 'status', 'error'), [
    (Sink(CommandResult(True, 'stopped')), 200, ''),
    (Sink(CommandResult(False, 'robot 3: unknown robot')), 200, ''),
    (Sink(CommandResult(False, '/smart/stop is not available', error='unavailable')), 503, 'unavailable'),
    (Sink(None), 504, 'timeout'),
    (Sink(RuntimeError('shutdown')), 500, 'failed'),
    (None, 503, 'unavailable'),
])
def test_relay_answers_every_way(sink, status, error):
    result = asyncio.run(relay(sink, Stop(1), 0.1))
    assert (http_status(result), result.error) == (status, error)
    if error == 'timeout':
        assert result.message == 'no answer from /smart/stop within 0.1 s'
        assert sink.futures[0].cancelled()  # the node may drop the call


def test_a_connected_page_gets_the_costmap_again_for_a_new_view():
    from aiohttp.test_utils import TestClient, TestServer

    from smart_dashboard.server import DashboardApp, ServerConfig

    state = DashboardState([RobotInfo(1)])
    state.update_costmap(CostmapView(20, 15, 0.1, 0.0, 0.0, bytes([0] * 299 + [100])))
    app = DashboardApp(ServerConfig(port=0, camera_rate=30.0), state)

    async def next_of(ws, kind):
        loop = asyncio.get_running_loop()
        deadline = loop.time() + 10.0  # states keep coming: a bound on the whole wait, not per message
        while True:
            if loop.time() > deadline:
                raise AssertionError(f'no {kind} message within 10 s')
            msg = await ws.receive(timeout=10)
            if isinstance(msg.data, str) and json.loads(msg.data).get('type') == kind:
                return json.loads(msg.data)

    async def body():
        async with TestClient(TestServer(app.make_app())) as client:
            ws = await client.ws_connect('/ws')
            first = await next_of(ws, 'costmap')
            small = np.full((360, 640, 3), 90, np.uint8)
            app.offer_frame(RawFrame(640, 360, 'bgr8', 640 * 3, small.tobytes()))
            view = await next_of(ws, 'view')
            assert (view['view']['width'], view['view']['height']) == (640, 360)
            again = await next_of(ws, 'costmap')
            assert again['revision'] == first['revision'] and again['png'] != first['png']

    asyncio.run(body())
