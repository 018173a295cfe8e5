"""The dashboard's HTTP and WebSocket server (aiohttp): the parts, composed, on an asyncio loop in a thread.

:class:`DashboardApp` composes one part per job and runs the push loop:

- :mod:`.routes` the HTTP handlers (``GET /``, ``/ws``, ``POST /api/command``, ``/api/…``);
- :mod:`.websocket` the pages and their bounded send queues;
- :mod:`.camera_feed` camera frames (topic or snapshot URL) → JPEG, at most ``camera_rate`` a second;
- :mod:`.viewport` the view's homography (image corners, corner markers, overhead camera);
- :mod:`.costmap_layer` the costmap overlay PNG.

- :mod:`.recording` ``GET|POST /api/recording``, the record button (added through ``route_hooks``).

Server → page on ``/ws``: ``hello`` on connect, ``state`` at most
``update_rate`` times a second and only when what it shows changed
(:func:`~.state.change_key`: not for a new frame number or an older age), ``view``,
``costmap`` and ``net`` when they change; binary frames with one JPEG each, only
while a page is connected and only for a new picture. With nothing arriving the
broadcaster sleeps until the state's next deadline (a world timing out, a
finished task leaving the page); with no page it sleeps for good.
:class:`DashboardServer` runs the app on :class:`smart_common.server_thread.ServerThread`.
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
import time

from aiohttp import web

from smart_common.records import NetListing
from smart_common.server_thread import ServerThread
from smart_ros.access import is_local_bind, token_problem

from .access import AccessConfig, AccessControl
from .calibration import CornerCalibrator
from .camera_feed import CameraFeed, Frame
from .commands import CommandSink
from .costmap_layer import CostmapLayer
from .exceptions import DashboardConfigError, DashboardError
from .geometry import View
from .nets import NetLibrary
from .routes import Routes
from .state import DashboardState, change_key
from .viewport import Viewport
from .websocket import WebSocketHub

STATIC_DIR = Path(__file__).resolve().parent / 'static'
PROTOCOL_VERSION = 1
FIRST_WORLD_WAIT = 1.0  # s a GET /api/state that started following the world waits for its first world
READ_HOLD = 5.0  # s the world stays wanted after a GET /api/state (then it lingers in the node)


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
    """The parts of the dashboard server, composed; lives in one asyncio loop (:meth:`make_app`).

    The node hooks in through ``on_pages`` (called in the loop with the number of pages whenever it
    changes: it subscribes to the images, polls the services only while a page is open),
    ``want_world(reason, wanted)`` (the world is followed only while a page is open or an API read
    asked for it: ``'pages'``, ``'api'``) and ``service_status()`` (for an API read with no page open).
    """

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
            on_change=self._view_changed, logger=self.log)
        self.camera = CameraFeed(
            state, self.viewport, rate=c.camera_rate, max_width=c.camera_max_width, jpeg_quality=c.jpeg_quality,
            snapshot_url=c.snapshot_url, logger=self.log)
        self.costmap = CostmapLayer(state.costmap, c.costmap_scale, self.log)
        self.routes = Routes(self)
        self.access = AccessControl(c.access)
        self.route_hooks: list[Callable[[web.Application], None]] = []  # more routes, e.g. recording.py's
        self.on_pages: list[Callable[[int], None]] = []
        self.want_world: Callable[[str, bool], None] | None = None
        self.service_status: Callable[[], dict[str, bool]] | None = None  # a look at the services now
        self._loop: asyncio.AbstractEventLoop | None = None
        self._changed: asyncio.Event | None = None
        self._pages_open: asyncio.Event | None = None
        self._pushed_key: str | None = None  # change_key of the last state pushed
        self._world_readers: list[asyncio.Future] = []
        self._read_hold: asyncio.TimerHandle | None = None
        state.add_listener(self.notify)

    # ---------------------------------------------------------------- any thread
    def update_nets(self, entries: Iterable[NetListing]) -> None:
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
        if loop is None or event is None or loop.is_closed():
            return
        if self.hub.client_count == 0 and not self._world_readers:
            return  # no page: waking the loop 30 times a second would only find no one to send to
        with contextlib.suppress(RuntimeError):  # the loop is closing
            loop.call_soon_threadsafe(self._wake)

    def offer_frame(self, frame: Frame) -> None:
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

    async def read_snapshot(self) -> dict:
        """A snapshot for GET /api/state: the world is followed for a while, and its first world waited for
        when it was not followed (at most FIRST_WORLD_WAIT s; not again while vision sends none).

        With no page open nothing keeps the services' availability fresh: it is looked at now.
        """
        if self.service_status is not None and not self.hub.client_count:
            self.state.set_services(self.service_status())
        if self.want_world is not None:
            self.want_world('api', True)
            if self._read_hold is not None:
                self._read_hold.cancel()
            self._read_hold = asyncio.get_running_loop().call_later(READ_HOLD, self.want_world, 'api', False)
            wait = self.state.first_world_wait(FIRST_WORLD_WAIT)
            if wait > 0:
                future = asyncio.get_running_loop().create_future()
                self._world_readers.append(future)
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(future, wait)
                with contextlib.suppress(ValueError):
                    self._world_readers.remove(future)
        return self.snapshot()

    def _wake(self) -> None:
        """In the loop, after a change: the broadcaster, and the readers waiting for a world."""
        if self._changed is not None:
            self._changed.set()
        if self._world_readers and self.state.has_world():
            for future in self._world_readers:
                if not future.done():
                    future.set_result(None)

    def _pages_changed(self, count: int) -> None:
        pages_open = self._pages_open
        if pages_open is not None:
            (pages_open.set if count else pages_open.clear)()
        self.state.set_camera_enabled(count > 0, self.camera.source)
        if count:
            self._pushed_key = None  # the new page gets a state even if nothing changed
            if self.camera.last_jpeg is not None:
                self.hub.push_frame(self.camera.last_jpeg)  # and the last picture, which may not change for long
        if self.want_world is not None:
            self.want_world('pages', count > 0)
        for hook in self.on_pages:
            hook(count)
        self.notify()

    def _view_changed(self, text: str) -> None:
        """A new view (image size, corner markers): the pages get it, and the costmap drawn into it."""
        self.hub.push_control(text, 'view')
        self.notify()

    def _deliver_frame(self, jpeg: bytes) -> None:
        self.stats['frames'] += 1
        self.hub.push_frame(jpeg)

    async def _background(self, app: web.Application):
        self._loop = asyncio.get_running_loop()
        self._changed = asyncio.Event()
        self._pages_open = asyncio.Event()
        if self.hub.client_count:
            self._pages_open.set()
        tasks = [
            asyncio.create_task(self._broadcast_loop(), name='dashboard-broadcast'),
            asyncio.create_task(self.camera.run(self._pages_open, self._deliver_frame), name='dashboard-camera'),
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
                await asyncio.wait_for(changed.wait(), timeout=self._until_deadline())
            changed.clear()
            self.stats['wakes'] += 1
            if not self.hub.clients:
                continue
            t0 = loop.time()
            snap = self.snapshot()
            await self._push_extras(snap)
            key = change_key(snap)
            if key == self._pushed_key:
                self.stats['unchanged'] += 1  # a new frame number, an older age: nothing the page shows
            else:
                self._pushed_key = key
                snap['server_time'] = time.time()
                self.hub.push_state(json.dumps(snap, separators=(',', ':')))
                self.stats['states'] += 1
            await asyncio.sleep(max(0.0, period - (loop.time() - t0)))

    def _until_deadline(self) -> float | None:
        """Seconds until the state changes by itself (None: it never does, or no page is there to see it)."""
        if not self.hub.clients:
            return None
        deadline = self.state.next_deadline()
        return None if deadline is None else max(0.0, deadline - self.state.now()) + 0.01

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
    """Runs a :class:`DashboardApp` on :class:`ServerThread` (a private asyncio loop in a daemon thread)."""

    def __init__(self, app: DashboardApp) -> None:
        self.app = app
        self.port = 0
        self._runner: web.AppRunner | None = None
        self._thread = ServerThread('dashboard-http', self._open, self._close)

    def start(self, timeout: float = 10.0) -> None:
        """Bind and serve; return once listening.

        Raises :class:`DashboardConfigError` when exposed without a token
        (:func:`exposure_problem`), :class:`DashboardError` if it cannot bind.
        """
        problem = exposure_problem(self.app.config)
        if problem is not None:
            raise DashboardConfigError(problem)
        c = self.app.config
        try:
            self.port = self._thread.start(timeout)
        except TimeoutError as err:
            raise DashboardError(f'the dashboard server did not start within {timeout:g} s') from err
        except Exception as err:  # OSError (a busy port), a bad address: the caller gets our error
            raise DashboardError(f'cannot serve on {c.bind_address}:{c.port}: {err}') from err

    @property
    def url(self) -> str:
        host = self.app.config.bind_address
        host = '127.0.0.1' if host in ('', '0.0.0.0') else host
        host = f'[{host}]' if ':' in host else host
        return f'http://{host}:{self.port}/'

    async def _open(self) -> int:
        c = self.app.config
        runner = web.AppRunner(self.app.make_app(), access_log=None, handle_signals=False)
        await runner.setup()
        try:
            site = web.TCPSite(runner, c.bind_address, c.port, reuse_address=True)
            await site.start()
        except BaseException:
            await runner.cleanup()
            raise
        self._runner = runner
        addresses = runner.addresses
        return int(addresses[0][1]) if addresses else c.port

    async def _close(self) -> None:
        if self._runner is not None:
            await self._runner.cleanup()  # closes every page (the app's cleanup context)
            self._runner = None

    def stop(self, timeout: float = 5.0) -> None:
        """Close every page's connection and stop serving."""
        self._thread.stop(timeout)
