"""The dashboard's record button: the recorder's state for the page, and start/stop requests (no ROS).

Routes (added to the dashboard's aiohttp app by :func:`add_routes`):

- ``GET /api/recording`` → the recorder's last status (``/smart/recorder/status``:
  ``state`` idle | recording | stopped | error, ``path``, ``written``,
  ``dropped``, ``error``), or ``{"state": "absent"}`` when no recorder runs.
- ``POST /api/recording`` with ``{"action": "start" | "stop"}`` → the
  recorder's answer ``{"ok", "message"}`` (HTTP 200), 400 for another body,
  503 without a recorder, 504 when it did not answer in time.

The node supplies ``request(action) -> concurrent.futures.Future`` that calls
``/smart/recorder/start`` or ``/smart/recorder/stop`` and resolves to
``(ok, message)``; the status arrives through :meth:`RecordingControl.update`.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
import concurrent.futures
import json
import threading
import time

from aiohttp import web

ACTIONS = ('start', 'stop')


class RecordingControl:
    """The recorder's status as last heard, and the way to ask it to start or stop."""

    def __init__(self, request: Callable[[str], concurrent.futures.Future] | None = None,
                 timeout: float = 5.0, absent_after: float = 3.0) -> None:
        self.request = request
        self.timeout = timeout
        self.absent_after = absent_after  # s without a status (published every second): no recorder
        self._lock = threading.Lock()
        self._status: dict = {}
        self._heard = 0.0

    def update(self, text: str) -> None:
        """One ``/smart/recorder/status`` message (JSON text)."""
        try:
            status = json.loads(text)
        except json.JSONDecodeError:
            return
        if isinstance(status, dict):
            with self._lock:
                self._status, self._heard = status, time.monotonic()

    def status(self) -> dict:
        with self._lock:
            if not self._status or time.monotonic() - self._heard > self.absent_after:
                return {'state': 'absent', 'message': 'no recorder running (scripts/run.sh --record DIR)'}
            keys = ('state', 'path', 'written', 'dropped', 'error', 'images', 'bytes_written')
            return {k: self._status[k] for k in keys if k in self._status}

    async def get_handler(self, request: web.Request) -> web.Response:
        return web.json_response(self.status())

    async def post_handler(self, request: web.Request) -> web.Response:
        try:
            body = await request.json()
        except (json.JSONDecodeError, UnicodeDecodeError):
            body = None
        action = body.get('action') if isinstance(body, dict) else None
        if action not in ACTIONS:
            return web.json_response({'ok': False, 'message': 'body must be {"action": "start" | "stop"}'},
                                     status=400)
        if self.request is None or self.status()['state'] == 'absent':
            return web.json_response({'ok': False, 'message': 'no recorder running'}, status=503)
        future = self.request(action)
        try:
            ok, message = await asyncio.wait_for(asyncio.wrap_future(future), self.timeout)
        except TimeoutError:
            future.cancel()
            return web.json_response({'ok': False, 'message': f'the recorder did not answer within '
                                                              f'{self.timeout:g} s'}, status=504)
        return web.json_response({'ok': bool(ok), 'message': str(message)})


def add_routes(app: web.Application, control: RecordingControl) -> None:
    app.router.add_get('/api/recording', control.get_handler)
    app.router.add_post('/api/recording', control.post_handler)
