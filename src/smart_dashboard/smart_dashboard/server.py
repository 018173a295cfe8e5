"""The dashboard's HTTP and WebSocket server (aiohttp), on its own asyncio loop in a thread.

Routes:

- ``GET /`` the page; ``GET /static/…`` its script and style.
- ``GET /ws`` WebSocket. Server → page: text frames with one JSON object each
  (``hello`` on connect, ``state`` at most ``update_rate`` times a second when
  something changed and at least once a second, ``view``, ``costmap``,
  ``net``), binary frames with one JPEG camera image each (at most
  ``camera_rate`` a second, and only while a page is connected). A slow page
  skips states and frames; it never queues them up.
- ``POST /api/command`` one command (see :mod:`.commands`) → the supervisor's
  answer ``{"accepted", "message", "task_id", "error", "command"}``; HTTP 200
  when the supervisor answered (accepted or not), 400 for a malformed command,
  503 when the service is not available, 504 when it did not answer in time.
- ``GET /api/state``, ``GET /api/view``, ``GET /api/nets/{name}``,
  ``GET /api/camera.jpg`` (the last JPEG sent), ``GET /api/health``.
- ``GET|POST /api/recording``: the record button (:mod:`.recording`, added through ``route_hooks``).
"""

from __future__ import annotations

import asyncio
import base64
import collections
from collections.abc import Callable
import concurrent.futures
import contextlib
from dataclasses import dataclass, field
import hashlib
import json
import logging
import math
from pathlib import Path
import threading
import time

from aiohttp import ClientSession, ClientTimeout, WSMsgType, web
import cv2
import numpy as np

from .calibration import CornerCalibrator
from .commands import CommandResult, CommandSink, describe, parse_command
from .exceptions import CommandError, DashboardError, ImageError
from .geometry import Homography, View, corners_homography, overhead_homography
from .model import DashboardState
from .nets import NetLibrary
from .render import RawFrame, costmap_png, decode_to_jpeg, encode_jpeg, jpeg_size, to_bgr

STATIC_DIR = Path(__file__).resolve().parent / 'static'
PROTOCOL_VERSION = 1


@dataclass
class ServerConfig:
    """How the server binds, how often it pushes, and how it maps the arena onto the image."""

    bind_address: str = '127.0.0.1'
    port: int = 8080  # 0 = any free port (see DashboardServer.port)
    update_rate: float = 20.0  # max state pushes per second
    camera_rate: float = 5.0  # max camera frames per second to each page
    camera_max_width: int = 960  # px; wider frames are shrunk before JPEG encoding
    jpeg_quality: int = 70
    command_timeout: float = 5.0  # s to wait for a supervisor answer
    snapshot_url: str = ''  # fetch frames from here (e.g. the simulator's /snapshot.jpg) instead of the topic
    view_width: int = 1280  # view size until the first frame tells the real one
    view_height: int = 720
    camera_x: float = 1.0  # arena point straight below the camera (camera.position of arena.yaml)
    camera_y: float = 0.75
    pixels_per_metre: float = 0.0  # 0 = fit the arena width + 0.2 m into the image height
    image_corners: tuple[float, ...] = ()  # u,v of arena corners (0,0) (L,0) (L,W) (0,W); overrides the above
    costmap_scale: float = 0.5  # costmap overlay resolution relative to the view
    calibrate_every: float = 10.0  # s between corner-marker detections once found (1 s until then)
    static_dir: Path = field(default_factory=lambda: STATIC_DIR)


class _Client:
    """One connected page: a writer task that sends the newest state and frame, never a backlog."""

    def __init__(self, ws: web.WebSocketResponse) -> None:
        self.ws = ws
        self.control: collections.deque[str] = collections.deque()
        self.state: str | None = None
        self.frame: bytes | None = None
        self.nets_sent: dict[str, str] = {}
        self.costmap_sent = -1
        self.wake = asyncio.Event()
        self.states_sent = 0
        self.frames_sent = 0

    def push_control(self, text: str) -> None:
        self.control.append(text)
        self.wake.set()

    def push_state(self, text: str) -> None:
        self.state = text
        self.wake.set()

    def push_frame(self, data: bytes) -> None:
        self.frame = data
        self.wake.set()

    async def run_writer(self) -> None:
        while not self.ws.closed:
            await self.wake.wait()
            self.wake.clear()
            while self.control:
                await self.ws.send_str(self.control.popleft())
            if self.state is not None:
                text, self.state = self.state, None
                await self.ws.send_str(text)
                self.states_sent += 1
            if self.frame is not None:
                data, self.frame = self.frame, None
                await self.ws.send_bytes(data)
                self.frames_sent += 1


class DashboardApp:
    """The aiohttp application and its push loops; lives in one asyncio loop."""

    def __init__(
        self,
        config: ServerConfig,
        state: DashboardState,
        sink: CommandSink | None = None,
        nets: NetLibrary | None = None,
        logger: logging.Logger | None = None,
        calibrator: CornerCalibrator | None = None,
    ) -> None:
        self.config = config
        # image_corners, when given, win over the markers
        self.calibrator = None if config.image_corners else calibrator
        self._detected: Homography | None = None
        self._detected_ids: list[int] = []
        self._next_detect = 0.0
        self.state = state
        self.sink = sink
        self.nets = nets or NetLibrary(None)
        self.log = logger or logging.getLogger(__name__)
        self.clients: set[_Client] = set()
        self.route_hooks: list[Callable[[web.Application], None]] = []  # more routes, e.g. recording.py's
        self.client_count = 0  # read from other threads
        self._loop: asyncio.AbstractEventLoop | None = None
        self._changed: asyncio.Event | None = None
        self._raw_lock = threading.Lock()
        self._raw: RawFrame | Callable[[], RawFrame] | None = None
        self._raw_seq = 0
        self._raw_done = 0
        self._last_jpeg: bytes | None = None
        self._last_digest = b''
        self._view = self._make_view(config.view_width, config.view_height)
        self._view_text = self._view_message()
        self._costmap_text: str | None = None
        self._costmap_rev = -1
        self._last_warning = 0.0
        self.stats = collections.Counter()
        state.add_listener(self.notify)

    # ---------------------------------------------------------------- threads
    def notify(self) -> None:
        """Something changed (any thread): wake the broadcaster."""
        loop, event = self._loop, self._changed
        if loop is None or event is None or loop.is_closed():
            return
        with contextlib.suppress(RuntimeError):  # the loop is closing
            loop.call_soon_threadsafe(event.set)

    def offer_frame(self, frame: RawFrame | Callable[[], RawFrame]) -> None:
        """A camera frame from the topic (any thread); only the newest is kept.

        ``frame`` may be a callable that makes the :class:`RawFrame` (e.g. deserialises the message):
        it is called in a worker thread, and only for the frames that are sent to a page.
        """
        with self._raw_lock:
            self._raw = frame
            self._raw_seq += 1
        if isinstance(frame, RawFrame):
            self.state.note_camera_frame(frame.width, frame.height)
        else:
            self.state.note_camera_frame()

    def wants_camera(self) -> bool:
        """True while a page is connected (the node subscribes to the images only then)."""
        return self.client_count > 0

    # ---------------------------------------------------------------- view
    def _make_view(self, width: int, height: int) -> View:
        c = self.config
        if c.image_corners:
            h = corners_homography(self.state.arena_length, self.state.arena_width, c.image_corners)
            return View(width, height, h, 'image_corners parameter')
        if self._detected is not None:
            ids = ', '.join(str(i) for i in self._detected_ids)
            return View(width, height, self._detected, f'corner markers {ids}')
        h = overhead_homography(c.camera_x, c.camera_y, width, height, self.state.arena_width, c.pixels_per_metre)
        return View(width, height, h, 'overhead camera (camera.position)')

    def _view_message(self) -> str:
        return json.dumps({'type': 'view', 'view': self._view.to_json()})

    @property
    def view(self) -> View:
        return self._view

    def _set_image_size(self, width: int, height: int, force: bool = False) -> None:
        if (width, height) == (self._view.width, self._view.height) and not force:
            return
        self._view = self._make_view(width, height)
        self._view_text = self._view_message()
        self._costmap_rev = -1  # re-render for the new view
        for c in self.clients:
            c.push_control(self._view_text)

    # ---------------------------------------------------------------- app
    def make_app(self) -> web.Application:
        app = web.Application(client_max_size=64 * 1024)
        app.router.add_get('/', self._index)
        app.router.add_get('/ws', self._websocket)
        app.router.add_post('/api/command', self._command)
        app.router.add_get('/api/state', self._api_state)
        app.router.add_get('/api/view', self._api_view)
        app.router.add_get('/api/nets/{name}', self._api_net)
        app.router.add_get('/api/camera.jpg', self._api_camera)
        app.router.add_get('/api/health', self._api_health)
        app.router.add_static('/static/', self.config.static_dir, append_version=False)
        for add_routes in self.route_hooks:
            add_routes(app)
        app.cleanup_ctx.append(self._background)
        return app

    async def _background(self, app: web.Application):
        self._loop = asyncio.get_running_loop()
        self._changed = asyncio.Event()
        self._session = ClientSession(timeout=ClientTimeout(total=2.0)) if self.config.snapshot_url else None
        tasks = [
            asyncio.create_task(self._broadcast_loop(), name='dashboard-broadcast'),
            asyncio.create_task(self._camera_loop(), name='dashboard-camera'),
        ]
        yield
        for t in tasks:
            t.cancel()
        for t in tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await t
        for c in list(self.clients):
            with contextlib.suppress(TimeoutError, ConnectionError):
                await asyncio.wait_for(c.ws.close(code=1001, message=b'server shutting down'), 2.0)
        if self._session is not None:
            await self._session.close()

    async def _index(self, request: web.Request) -> web.StreamResponse:
        return web.FileResponse(self.config.static_dir / 'index.html', headers={'Cache-Control': 'no-cache'})

    async def _api_state(self, request: web.Request) -> web.Response:
        return web.json_response(self.state.snapshot())

    async def _api_view(self, request: web.Request) -> web.Response:
        return web.json_response(self._view.to_json())

    async def _api_health(self, request: web.Request) -> web.Response:
        return web.json_response({'ok': True, 'clients': self.client_count, 'stats': dict(self.stats)})

    async def _api_net(self, request: web.Request) -> web.Response:
        name = request.match_info['name']
        loop = asyncio.get_running_loop()
        return web.json_response(await loop.run_in_executor(None, self.nets.get, name))

    async def _api_camera(self, request: web.Request) -> web.Response:
        if self._last_jpeg is None:
            return web.json_response({'error': 'no camera frame yet'}, status=404)
        return web.Response(body=self._last_jpeg, content_type='image/jpeg', headers={'Cache-Control': 'no-store'})

    # ---------------------------------------------------------------- websocket
    async def _websocket(self, request: web.Request) -> web.WebSocketResponse:
        ws = web.WebSocketResponse(heartbeat=10.0, max_msg_size=64 * 1024)
        await ws.prepare(request)
        client = _Client(ws)
        hello = {
            'type': 'hello',
            'version': PROTOCOL_VERSION,
            'view': self._view.to_json(),
            'robots': [{'id': r.id, 'kind': r.kind, 'footprint': r.footprint_radius}
                       for r in self.state.robot_infos()],
            'update_rate': self.config.update_rate,
            'camera_rate': self.config.camera_rate,
        }
        client.push_control(json.dumps(hello))
        self.clients.add(client)
        self.client_count = len(self.clients)
        self.state.set_camera_enabled(True, self._camera_source())
        self.notify()
        writer = asyncio.create_task(client.run_writer())
        try:
            async for msg in ws:
                if msg.type == WSMsgType.ERROR:
                    break
                # The page sends nothing the server needs; commands go through POST /api/command.
        finally:
            writer.cancel()
            try:
                await writer
            except (asyncio.CancelledError, ConnectionError):
                pass
            except Exception as err:
                self.log.debug('websocket writer ended: %s', err)
            self.clients.discard(client)
            self.client_count = len(self.clients)
            if not self.clients:
                self.state.set_camera_enabled(False, self._camera_source())
        return ws

    def _camera_source(self) -> str:
        return self.config.snapshot_url or 'topic'

    # ---------------------------------------------------------------- commands
    async def _command(self, request: web.Request) -> web.Response:
        try:
            body = await request.json()
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            return web.json_response(
                CommandResult(False, f'the request body is not JSON: {err}', error='invalid').to_json(), status=400
            )
        try:
            command = parse_command(body)
        except CommandError as err:
            return web.json_response(CommandResult(False, str(err), error='invalid').to_json(), status=400)
        text = describe(command)
        self.stats[f'command_{command.service}'] += 1
        if self.sink is None:
            result = CommandResult(False, 'no supervisor connection in this dashboard', error='unavailable')
            return web.json_response({**result.to_json(), 'command': text}, status=503)
        try:
            future: concurrent.futures.Future = self.sink.submit(command)
            result = await asyncio.wait_for(asyncio.wrap_future(future), self.config.command_timeout)
        except TimeoutError:
            future.cancel()
            result = CommandResult(
                False, f'no answer from /smart/{command.service} within {self.config.command_timeout:g} s',
                error='timeout')
        except Exception as err:
            result = CommandResult(False, f'/smart/{command.service} failed: {err}', error='failed')
        status = {'': 200, 'unavailable': 503, 'timeout': 504}.get(result.error, 500)
        self.log.info('%s: %s (%s)', text, 'accepted' if result.accepted else 'refused', result.message)
        return web.json_response({**result.to_json(), 'command': text}, status=status)

    # ---------------------------------------------------------------- push loops
    async def _broadcast_loop(self) -> None:
        assert self._changed is not None
        period = 1.0 / max(0.1, self.config.update_rate)
        loop = asyncio.get_running_loop()
        while True:
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._changed.wait(), timeout=1.0)
            self._changed.clear()
            if not self.clients:
                continue
            t0 = loop.time()
            snap = self.state.snapshot()
            snap['server_time'] = time.time()
            await self._push_extras(snap)
            text = json.dumps(snap, separators=(',', ':'))
            for c in list(self.clients):
                c.push_state(text)
            self.stats['states'] += 1
            await asyncio.sleep(max(0.0, period - (loop.time() - t0)))

    async def _push_extras(self, snap: dict) -> None:
        """Costmap overlay and net layouts, each sent to a page once per change."""
        loop = asyncio.get_running_loop()
        rev, costmap = self.state.costmap()
        if rev != self._costmap_rev:
            self._costmap_rev = rev
            png = None
            if costmap is not None:
                try:
                    png = await loop.run_in_executor(
                        None, costmap_png, costmap, self._view.homography, self._view.width, self._view.height,
                        self.config.costmap_scale)
                except ImageError as err:
                    self.log.warning('cannot draw the costmap: %s', err)
            self._costmap_text = json.dumps({
                'type': 'costmap',
                'revision': rev,
                'png': base64.b64encode(png).decode('ascii') if png else None,
            })
        for c in self.clients:
            if self._costmap_text is not None and c.costmap_sent != self._costmap_rev:
                c.costmap_sent = self._costmap_rev
                c.push_control(self._costmap_text)
        names = []
        for task in snap['tasks']:
            self.nets.note_places(task['net'], task['marking'])
            if task['net'] not in names:
                names.append(task['net'])
        for name in names:
            net = await loop.run_in_executor(None, self.nets.get, name)
            text = json.dumps({'type': 'net', 'name': name, 'layout': net}, separators=(',', ':'))
            for c in self.clients:
                if c.nets_sent.get(name) != text:
                    c.nets_sent[name] = text
                    c.push_control(text)

    async def _camera_loop(self) -> None:
        period = 1.0 / max(0.1, self.config.camera_rate)
        loop = asyncio.get_running_loop()
        while True:
            t0 = loop.time()
            if self.clients:
                try:
                    jpeg = await (self._fetch_snapshot() if self.config.snapshot_url else self._encode_raw())
                except (ImageError, DashboardError) as err:
                    jpeg = None
                    self._warn(f'camera frame dropped: {err}')
                if jpeg is not None:
                    self._last_jpeg = jpeg
                    self.stats['frames'] += 1
                    for c in list(self.clients):
                        c.push_frame(jpeg)
            await asyncio.sleep(max(0.0, period - (loop.time() - t0)))

    async def _encode_raw(self) -> bytes | None:
        with self._raw_lock:
            if self._raw is None or self._raw_seq == self._raw_done:
                return None
            frame, self._raw_done = self._raw, self._raw_seq
        loop = asyncio.get_running_loop()
        c = self.config

        calibrator = self._calibrator_due()

        def work() -> tuple[bytes, int, int, tuple | None]:
            raw = frame if isinstance(frame, RawFrame) else frame()
            bgr = to_bgr(raw)
            found = calibrator.detect(bgr) if calibrator is not None else None
            return encode_jpeg(bgr, c.camera_max_width, c.jpeg_quality), raw.width, raw.height, found

        jpeg, width, height, found = await loop.run_in_executor(None, work)
        self._apply_detection(found, width, height)
        self._set_image_size(width, height)
        self.state.set_camera_size(width, height)
        return jpeg

    def _calibrator_due(self) -> CornerCalibrator | None:
        """The calibrator, when a corner-marker detection is due on this frame."""
        if self.calibrator is None or time.monotonic() < self._next_detect:
            return None
        return self.calibrator

    def _apply_detection(self, found: tuple | None, width: int, height: int) -> None:
        if found is None:
            return
        h, ids = found
        now = time.monotonic()
        if h is None:
            self._next_detect = now + 1.0
            return
        self._next_detect = now + self.config.calibrate_every
        corners = [(0.0, 0.0), (self.state.arena_length, 0.0), (self.state.arena_length, self.state.arena_width),
                   (0.0, self.state.arena_width)]
        if self._detected is not None:
            moved = max(math.dist(self._detected.project(*p), h.project(*p)) for p in corners)
            if moved < 1.0 and ids == self._detected_ids:
                return  # the same calibration: no new view for the pages
        if self._detected is None:
            self.log.info('view from corner markers %s', ', '.join(str(i) for i in ids))
        self._detected, self._detected_ids = h, ids
        self._set_image_size(width, height, force=True)

    async def _fetch_snapshot(self) -> bytes | None:
        assert self._session is not None
        try:
            async with self._session.get(self.config.snapshot_url) as resp:
                if resp.status != 200:
                    self._warn(f'{self.config.snapshot_url} answered HTTP {resp.status}')
                    return None
                data = await resp.read()
        except (OSError, TimeoutError, asyncio.TimeoutError) as err:
            self._warn(f'cannot fetch {self.config.snapshot_url}: {err}')
            return None
        except Exception as err:
            self._warn(f'cannot fetch {self.config.snapshot_url}: {err}')
            return None
        digest = hashlib.blake2b(data, digest_size=16).digest()
        if digest == self._last_digest:
            return None  # a frozen camera serves the same frame: not a new one
        self._last_digest = digest
        size = jpeg_size(data)
        c = self.config
        loop = asyncio.get_running_loop()
        calibrator = self._calibrator_due()
        if size is not None and size[0] <= c.camera_max_width:
            w, h = size
            jpeg = data
            if calibrator is not None:
                found = await loop.run_in_executor(None, _detect_in_file, calibrator, data)
                self._apply_detection(found, w, h)
        else:
            jpeg, w, h, found = await loop.run_in_executor(
                None, decode_to_jpeg, data, c.camera_max_width, c.jpeg_quality, calibrator)
            self._apply_detection(found, w, h)
        self._set_image_size(w, h)
        self.state.note_camera_frame(w, h)
        return jpeg

    def _warn(self, text: str) -> None:
        now = time.monotonic()
        if now - self._last_warning > 10.0:
            self._last_warning = now
            self.log.warning(text)


def _detect_in_file(calibrator: CornerCalibrator, data: bytes) -> tuple | None:
    img = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_GRAYSCALE)
    return None if img is None else calibrator.detect(img)


class DashboardServer:
    """Runs a :class:`DashboardApp` on a private asyncio loop in a daemon thread."""

    def __init__(self, app: DashboardApp) -> None:
        self.app = app
        self.port = 0
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop: asyncio.Event | None = None

    def start(self, timeout: float = 10.0) -> None:
        """Bind and serve; return once listening. Raises :class:`DashboardError` if it cannot bind."""
        self._thread = threading.Thread(target=self._run, name='dashboard-http', daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout):
            raise DashboardError(f'the dashboard server did not start within {timeout:g} s')
        if self._error is not None:
            c = self.app.config
            raise DashboardError(f'cannot serve on {c.bind_address}:{c.port}: {self._error}') from self._error

    @property
    def url(self) -> str:
        host = self.app.config.bind_address
        host = '127.0.0.1' if host in ('', '0.0.0.0') else host
        host = f'[{host}]' if ':' in host else host
        return f'http://{host}:{self.port}/'

    def _run(self) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        asyncio.set_event_loop(loop)
        try:
            loop.run_until_complete(self._serve())
        except BaseException as err:
            self._error = err
            self._ready.set()
        finally:
            loop.close()

    async def _serve(self) -> None:
        self._stop = asyncio.Event()
        c = self.app.config
        runner = web.AppRunner(self.app.make_app(), access_log=None, handle_signals=False)
        await runner.setup()
        try:
            site = web.TCPSite(runner, c.bind_address, c.port, reuse_address=True)
            await site.start()
            addresses = runner.addresses
            self.port = int(addresses[0][1]) if addresses else c.port
            self._ready.set()
            await self._stop.wait()
        finally:
            await runner.cleanup()

    def stop(self, timeout: float = 5.0) -> None:
        """Close every page's connection and stop serving."""
        loop, stop = self._loop, self._stop
        if loop is not None and stop is not None and not loop.is_closed():
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(stop.set)
        if self._thread is not None:
            self._thread.join(timeout)
