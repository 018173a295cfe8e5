"""The dashboard's HTTP routes: thin handlers over the parts the app composes (:class:`DashboardParts`).

This module knows the app only through :class:`DashboardParts` (what the
handlers read), so it imports nothing of :mod:`.server`, which imports it.

- ``GET /`` the page; ``GET /static/…`` its script and style.
- ``GET /ws`` the WebSocket (:mod:`.websocket`).
- ``POST /api/command`` one command (:mod:`.commands`) → the supervisor's
  answer ``{"accepted", "message", "task_id", "error", "command"}``; HTTP 200
  when the supervisor answered (accepted or not), 400 for a malformed command,
  503 when the service is not available, 504 when it did not answer in time;
  401/403/415/429 from :mod:`.access` (no or wrong token, not JSON, too many).
- ``GET /api/state`` (a fresh snapshot: when no page keeps the world followed, the read starts
  following it and waits for the first world, up to a second), ``GET /api/view``, ``GET /api/nets``
  (the nets the supervisor has loaded),
  ``GET /api/nets/{name}`` (a net's layout),
  ``GET /api/camera.jpg`` (the last JPEG sent), ``GET /api/health``.
"""

from __future__ import annotations

import asyncio
from collections import Counter
import json
import logging
from pathlib import Path
from typing import Protocol

from aiohttp import web

from .access import AccessControl
from .camera_feed import CameraFeed
from .commands import CommandResult, CommandSink, Stop, describe, http_status, parse_command, relay
from .exceptions import CommandError
from .geometry import View
from .nets import NetLibrary
from .websocket import WebSocketHub


class RouteConfig(Protocol):
    static_dir: Path
    command_timeout: float


class DashboardParts(Protocol):
    """What the handlers read of the app (:class:`~.server.DashboardApp` is one)."""

    config: RouteConfig
    hub: WebSocketHub
    stats: Counter
    access: AccessControl
    nets: NetLibrary
    camera: CameraFeed
    sink: CommandSink | None
    log: logging.Logger

    @property
    def view(self) -> View: ...

    def hello(self) -> dict: ...

    async def read_snapshot(self) -> dict: ...


class Routes:
    """The request handlers of one app."""

    def __init__(self, app: DashboardParts) -> None:
        self.app = app

    def add_to(self, web_app: web.Application) -> None:
        router = web_app.router
        router.add_get('/', self.index)
        router.add_get('/ws', self.websocket)
        router.add_post('/api/command', self.command)
        router.add_get('/api/state', self.state)
        router.add_get('/api/view', self.view)
        router.add_get('/api/nets', self.net_list)
        router.add_get('/api/nets/{name}', self.net)
        router.add_get('/api/camera.jpg', self.camera)
        router.add_get('/api/health', self.health)
        router.add_static('/static/', self.app.config.static_dir, append_version=False)

    async def index(self, request: web.Request) -> web.StreamResponse:
        return web.FileResponse(self.app.config.static_dir / 'index.html', headers={'Cache-Control': 'no-cache'})

    async def websocket(self, request: web.Request) -> web.WebSocketResponse:
        return await self.app.hub.serve(request, json.dumps(self.app.hello()))

    async def state(self, request: web.Request) -> web.Response:
        return web.json_response(await self.app.read_snapshot())

    async def view(self, request: web.Request) -> web.Response:
        return web.json_response(self.app.view.to_json())

    async def health(self, request: web.Request) -> web.Response:
        stats = {**self.app.stats, 'refused': self.app.access.refused}
        return web.json_response({'ok': True, 'clients': self.app.hub.client_count, 'stats': stats})

    async def net_list(self, request: web.Request) -> web.Response:
        return web.json_response(self.app.nets.listing())

    async def net(self, request: web.Request) -> web.Response:
        loop = asyncio.get_running_loop()
        return web.json_response(await loop.run_in_executor(None, self.app.nets.get, request.match_info['name']))

    async def camera(self, request: web.Request) -> web.Response:
        jpeg = self.app.camera.last_jpeg
        if jpeg is None:
            return web.json_response({'error': 'no camera frame yet'}, status=404)
        return web.Response(body=jpeg, content_type='image/jpeg', headers={'Cache-Control': 'no-store'})

    async def command(self, request: web.Request) -> web.Response:
        try:
            command = parse_command(await request.json())
        # JSONDecodeError, UnicodeDecodeError, and the plain ValueError of an integer beyond int-to-str's
        # digit limit (a 5000-digit robot id), which json raises as it is.
        except ValueError as err:
            result = CommandResult(False, f'the request body is not JSON: {err}', error='invalid')
            return web.json_response(result.to_json(), status=400)
        except CommandError as err:
            return web.json_response(CommandResult(False, str(err), error='invalid').to_json(), status=400)
        limited = self.app.access.allow_command(request, isinstance(command, Stop))
        if limited is not None:
            self.app.stats['rate_limited'] += 1
            return limited
        text = describe(command)
        self.app.stats[f'command_{command.service}'] += 1
        result = await relay(self.app.sink, command, self.app.config.command_timeout)
        if self.app.sink is not None:
            self.app.log.info('%s: %s (%s)', text, 'accepted' if result.accepted else 'refused', result.message)
        return web.json_response({**result.to_json(), 'command': text}, status=http_status(result))
