"""The dashboard's HTTP and WebSocket server (aiohttp): the parts, composed, on an asyncio loop in a thread.

:class:`DashboardApp` composes one part per job and runs the push loop:

- :mod:`.routes` the HTTP handlers (``GET /``, ``/ws``, ``POST /api/command``, ``/api/…``);
- :mod:`.websocket` the pages and their bounded send queues;
- :mod:`.camera_feed` camera frames (topic or snapshot URL) → JPEG, at most ``camera_rate`` a second;
- :mod:`.viewport` the view's homography (image corners, corner markers, overhead camera);
- :mod:`.costmap_layer` the costmap overlay PNG.

Server → page on ``/ws``: ``hello`` on connect, ``state`` at most
``update_rate`` times a second when something changed and at least once a
second, ``view``, ``costmap`` and ``net`` when they change; binary frames with
one JPEG each, only while a page is connected. :class:`DashboardServer` runs
the app on a private asyncio loop in a daemon thread.
- :mod:`.recording` ``GET|POST /api/recording``, the record button (added through ``route_hooks``).
"""

from __future__ import annotations

import asyncio
import collections
from collections.abc import Callable, Iterable
import contextlib
from dataclasses import dataclass, field
import json
import logging
from pathlib import Path
import threading
import time

from aiohttp import web

from smart_ros.access import is_local_bind, token_problem

from .access import AccessConfig, AccessControl
from .calibration import CornerCalibrator
from .camera_feed import CameraFeed
from .commands import CommandSink
from .costmap_layer import CostmapLayer
from .exceptions import DashboardConfigError, DashboardError
from .geometry import View
from .model import DashboardState
from .nets import NetEntry, NetLibrary
from .render import RawFrame
from .routes import Routes
from .viewport import Viewport
from .websocket import WebSocketHub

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
    access: AccessConfig = field(default_factory=AccessConfig)  # token, public reads, command rate (see .access)


def exposure_problem(config: ServerConfig) -> str | None:
    """Why the server must not start with ``config`` (a bad token, or exposed without one), or None."""
    problem = token_problem(config.access.token)
    if problem is not None:
        return f'token: {problem}'
    if not is_local_bind(config.bind_address) and not config.access.token:
        return (f'bind_address {config.bind_address!r} is reachable from other hosts: set token (scripts/run.sh '
                'generates one), or bind 127.0.0.1')
    return None


class DashboardApp:
    """The parts of the dashboard server, composed; lives in one asyncio loop (:meth:`make_app`)."""

    def __init__(
        self,
        config: ServerConfig,
        state: DashboardState,
        sink: CommandSink | None = None,
        nets: NetLibrary | None = None,
        logger: logging.Logger | None = None,
        calibrator: CornerCalibrator | None = None,
    ) -> None:
        c = config
        self.config = config
        self.state = state
        self.sink = sink
        self.nets = nets or NetLibrary(None)
        self.log = logger or logging.getLogger(__name__)
        self.stats: collections.Counter = collections.Counter()
        self.hub = WebSocketHub(on_count=self._pages_changed, logger=self.log)
        self.viewport = Viewport(
            state.arena_length, state.arena_width, c.view_width, c.view_height, camera_x=c.camera_x,
            camera_y=c.camera_y, pixels_per_metre=c.pixels_per_metre, image_corners=c.image_corners,
            calibrator=calibrator, calibrate_every=c.calibrate_every,
            on_change=lambda text: self.hub.push_control(text, 'view'), logger=self.log)
        self.camera = CameraFeed(
            state, self.viewport, rate=c.camera_rate, max_width=c.camera_max_width, jpeg_quality=c.jpeg_quality,
            snapshot_url=c.snapshot_url, logger=self.log)
        self.costmap = CostmapLayer(state.costmap, c.costmap_scale, self.log)
        self.routes = Routes(self)
        self.access = AccessControl(c.access)
        self.route_hooks: list[Callable[[web.Application], None]] = []  # more routes, e.g. recording.py's
        self._loop: asyncio.AbstractEventLoop | None = None
        self._changed: asyncio.Event | None = None
        state.add_listener(self.notify)

    # ---------------------------------------------------------------- any thread
    def update_nets(self, entries: Iterable[NetEntry]) -> None:
        """The supervisor's listing of the nets it has loaded; pages get it with the next state."""
        if self.nets.set_listing(entries):
            self.notify()

    def snapshot(self) -> dict:
        """The state the page shows, with the loaded nets (``nets``: name, origin, summary)."""
        snap = self.state.snapshot()
        snap['nets'] = self.nets.listing()
        return snap

    def notify(self) -> None:
        """Something changed (any thread): wake the broadcaster, if a page is there to be sent it."""
        loop, event = self._loop, self._changed
        if loop is None or event is None or loop.is_closed() or self.hub.client_count == 0:
            return  # no page: waking the loop 30 times a second would only find no one to send to
        with contextlib.suppress(RuntimeError):  # the loop is closing
            loop.call_soon_threadsafe(event.set)

    def offer_frame(self, frame: RawFrame | Callable[[], RawFrame]) -> None:
        """A camera frame from the topic (any thread): see :meth:`CameraFeed.offer_frame`."""
        self.camera.offer_frame(frame)

    def wants_camera(self) -> bool:
        """True while a page is connected (the node subscribes to the images only then)."""
        return self.hub.client_count > 0

    @property
    def view(self) -> View:
        return self.viewport.view

    def hello(self) -> dict:
        """The first message a page gets."""
        return {
            'type': 'hello',
            'version': PROTOCOL_VERSION,
            'view': self.view.to_json(),
            'robots': [{'id': r.id, 'kind': r.kind, 'footprint': r.footprint_radius}
                       for r in self.state.robot_infos()],
            'update_rate': self.config.update_rate,
            'camera_rate': self.config.camera_rate,
        }

    # ---------------------------------------------------------------- the loop
    def make_app(self) -> web.Application:
        app = web.Application(client_max_size=64 * 1024, middlewares=[self.access.middleware])
        self.routes.add_to(app)
        for add_routes in self.route_hooks:
            add_routes(app)
        app.cleanup_ctx.append(self._background)
        return app

    def _pages_changed(self, count: int) -> None:
        if count == 0:
            self.state.set_camera_enabled(False, self.camera.source)
        elif count == 1:
            self.state.set_camera_enabled(True, self.camera.source)
        self.notify()

    def _deliver_frame(self, jpeg: bytes) -> None:
        self.stats['frames'] += 1
        self.hub.push_frame(jpeg)

    async def _background(self, app: web.Application):
        self._loop = asyncio.get_running_loop()
        self._changed = asyncio.Event()
        tasks = [
            asyncio.create_task(self._broadcast_loop(), name='dashboard-broadcast'),
            asyncio.create_task(self.camera.run(self.wants_camera, self._deliver_frame), name='dashboard-camera'),
        ]
        yield
        for t in tasks:
            t.cancel()
        for t in tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await t
        await self.hub.close_all()

    async def _broadcast_loop(self) -> None:
        changed = self._changed
        if changed is None:
            raise DashboardError('the broadcaster runs only inside make_app()')
        period = 1.0 / max(0.1, self.config.update_rate)
        loop = asyncio.get_running_loop()
        while True:
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(changed.wait(), timeout=1.0)
            changed.clear()
            if not self.hub.clients:
                continue
            t0 = loop.time()
            snap = self.snapshot()
            snap['server_time'] = time.time()
            await self._push_extras(snap)
            self.hub.push_state(json.dumps(snap, separators=(',', ':')))
            self.stats['states'] += 1
            await asyncio.sleep(max(0.0, period - (loop.time() - t0)))

    async def _push_extras(self, snap: dict) -> None:
        """Costmap overlay and net layouts, each sent to a page once per change."""
        text = await self.costmap.message(self.view)
        if text is not None:
            self.hub.push_once('costmap', text)
        names: list[str] = []
        for task in snap['tasks']:
            self.nets.note_places(task['net'], task['marking'])
            if task['net'] not in names:
                names.append(task['net'])
        loop = asyncio.get_running_loop()
        for name in names:
            net = await loop.run_in_executor(None, self.nets.get, name)
            self.hub.push_once(f'net:{name}', json.dumps({'type': 'net', 'name': name, 'layout': net},
                                                         separators=(',', ':')))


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
        """Bind and serve; return once listening.

        Raises :class:`DashboardConfigError` when exposed without a token
        (:func:`exposure_problem`), :class:`DashboardError` if it cannot bind.
        """
        problem = exposure_problem(self.app.config)
        if problem is not None:
            raise DashboardConfigError(problem)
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
