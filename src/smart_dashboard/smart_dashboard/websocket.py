"""WebSocket fan-out: the connected pages, each with a bounded send queue that skips what is superseded.

Per page, a writer task sends, in this order: control messages (``hello``,
``view``, ``costmap``, ``net``), then the newest state, then the newest camera
frame. States and frames have one slot each: a slow page skips the ones it
had no time for and never queues them up. Control messages are keyed: a newer
message with the same key replaces the queued one, so the queue holds at most
one per key; a page that still lets ``max_control`` of them pile up is closed
(it reconnects and gets everything afresh in its ``hello``).
"""

from __future__ import annotations

import asyncio
from collections import OrderedDict
from collections.abc import Callable
import contextlib
import itertools
import logging

from aiohttp import WSMsgType, web

MAX_CONTROL = 64


class PageClient:
    """One connected page and its writer."""

    def __init__(self, ws: web.WebSocketResponse, max_control: int = MAX_CONTROL) -> None:
        self.ws = ws
        self.max_control = max_control
        self.control: OrderedDict[str, str] = OrderedDict()
        self.state: str | None = None
        self.frame: bytes | None = None
        self.sent: dict[str, str] = {}  # key → the last text of that key queued (push_once)
        self.overflowed = False
        self.wake = asyncio.Event()
        self.states_sent = 0
        self.frames_sent = 0
        self._anonymous = itertools.count()

    def push_control(self, text: str, key: str | None = None) -> None:
        """Queue a control message; one with the same ``key`` still queued is replaced (dropped)."""
        key = key if key is not None else f'#{next(self._anonymous)}'
        self.control.pop(key, None)
        if len(self.control) >= self.max_control:
            self.overflowed = True  # the writer closes the connection
        else:
            self.control[key] = text
        self.wake.set()

    def push_once(self, key: str, text: str) -> None:
        """Queue ``text`` unless it is what this page last got for ``key``."""
        if self.sent.get(key) != text:
            self.sent[key] = text
            self.push_control(text, key)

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
            if self.overflowed:
                await self.ws.close(code=1013, message=b'too slow: reconnect')
                return
            while self.control:
                _key, text = self.control.popitem(last=False)
                await self.ws.send_str(text)
            if self.state is not None:
                text, self.state = self.state, None
                await self.ws.send_str(text)
                self.states_sent += 1
            if self.frame is not None:
                data, self.frame = self.frame, None
                await self.ws.send_bytes(data)
                self.frames_sent += 1


class WebSocketHub:
    """Every connected page; pushes to all of them. Lives in the server's asyncio loop.

    ``on_count(n)`` is called (in the loop) whenever the number of pages changes.
    """

    def __init__(self, on_count: Callable[[int], None] | None = None, logger: logging.Logger | None = None,
                 max_control: int = MAX_CONTROL) -> None:
        self.clients: set[PageClient] = set()
        self.client_count = 0  # read from other threads
        self._on_count = on_count
        self._max_control = max_control
        self.log = logger or logging.getLogger(__name__)

    async def serve(self, request: web.Request, hello: str) -> web.WebSocketResponse:
        """Run one page's connection: ``hello`` first, then whatever is pushed, until it closes."""
        ws = web.WebSocketResponse(heartbeat=10.0, max_msg_size=64 * 1024)
        await ws.prepare(request)
        client = PageClient(ws, self._max_control)
        client.push_control(hello, 'hello')
        self._add(client)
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
            self._remove(client)
        return ws

    def push_control(self, text: str, key: str | None = None) -> None:
        for c in self.clients:
            c.push_control(text, key)

    def push_once(self, key: str, text: str) -> None:
        for c in self.clients:
            c.push_once(key, text)

    def push_state(self, text: str) -> None:
        for c in list(self.clients):
            c.push_state(text)

    def push_frame(self, data: bytes) -> None:
        for c in list(self.clients):
            c.push_frame(data)

    async def close_all(self, timeout: float = 2.0) -> None:
        for c in list(self.clients):
            with contextlib.suppress(TimeoutError, ConnectionError):
                await asyncio.wait_for(c.ws.close(code=1001, message=b'server shutting down'), timeout)

    def _add(self, client: PageClient) -> None:
        self.clients.add(client)
        self._count_changed()

    def _remove(self, client: PageClient) -> None:
        self.clients.discard(client)
        self._count_changed()

    def _count_changed(self) -> None:
        self.client_count = len(self.clients)
        if self._on_count is not None:
            self._on_count(self.client_count)
