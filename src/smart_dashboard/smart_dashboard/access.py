"""Who may read and who may command the dashboard: the token, the cookie, the per-client command rate.

A dashboard bound to this host only (:func:`smart_ros.access.is_local_bind`)
needs no token; bound to anything else it does (:class:`DashboardServer`
refuses to start without one). With a token:

- a page opened once as ``/?token=TOKEN`` is redirected to the same URL
  without the token and gets it as a cookie (``HttpOnly; SameSite=Strict``),
  which the browser sends with every later request, the WebSocket included;
- a script sends ``Authorization: Bearer TOKEN`` instead;
- commands (every method but GET/HEAD) without it get HTTP 401, with a wrong
  one 403, both ``{"accepted": false, "error": "unauthorized" | "forbidden",
  "message": ...}``;
- reads (the page, its files, the WebSocket, ``/api/state`` …) need it too,
  unless ``public_reads`` is set.

Commands need ``Content-Type: application/json`` in every case: a cross-site
form cannot send that without a CORS preflight, which this server never
grants, so another web site open in the operator's browser cannot drive the
robots through a loopback dashboard either.

Each client (its address) may send ``rate`` commands a second on average,
bursts of ``burst``; stops have a bucket of their own, so a client that used
up its budget can still stop. Over it: HTTP 429 with ``Retry-After``.
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable
from dataclasses import dataclass
import math

from aiohttp import hdrs, web

from smart_ros.access import ClientLimiter, token_matches

COOKIE = 'smart_token'
READ_METHODS = frozenset({'GET', 'HEAD'})


@dataclass(frozen=True)
class AccessConfig:
    """The dashboard's access settings (a part of :class:`~.server.ServerConfig`)."""

    token: str = ''  # '' = none (allowed only when bound to this host)
    public_reads: bool = False  # with a token: reads without it
    rate: float = 10.0  # commands per second per client; 0 = no limit
    burst: float = 20.0


def _refusal(status: int, error: str, message: str) -> web.Response:
    return web.json_response({'accepted': False, 'error': error, 'message': message}, status=status)


class AccessControl:
    """The aiohttp middleware of the rules above, and the per-client command limiter."""

    def __init__(self, config: AccessConfig) -> None:
        self.config = config
        self.limiter = ClientLimiter(config.rate, config.burst)
        self.refused = 0

    @staticmethod
    def client_key(request: web.Request) -> str:
        return request.remote or '?'

    def _presented(self, request: web.Request) -> str | None:
        header = request.headers.get(hdrs.AUTHORIZATION, '')
        if header[:7].lower() == 'bearer ':
            return header[7:].strip()
        return request.cookies.get(COOKIE)

    def allow_command(self, request: web.Request, is_stop: bool) -> web.Response | None:
        """None when the client may send one more command now; else the 429 answer."""
        key = (self.client_key(request), 'stop' if is_stop else 'command')
        if self.limiter.take(key):
            return None
        wait = self.limiter.retry_after(key)
        response = _refusal(429, 'rate_limited',
                            f'too many commands from {key[0]}: at most {self.config.rate:g} a second '
                            f'(bursts of {self.config.burst:g}); retry in {wait:.1f} s')
        response.headers[hdrs.RETRY_AFTER] = str(max(1, math.ceil(wait)))
        return response

    @web.middleware
    async def middleware(self, request: web.Request,
                         handler: Callable[[web.Request], Awaitable[web.StreamResponse]]) -> web.StreamResponse:
        is_command = request.method not in READ_METHODS
        if is_command and request.content_type != 'application/json':
            self.refused += 1
            return _refusal(415, 'invalid',
                            f'commands must be sent as Content-Type: application/json, got {request.content_type!r}')
        token = self.config.token
        if not token:
            return await handler(request)
        in_url = request.query.get('token')
        if in_url is not None:
            if not token_matches(in_url, token):
                self.refused += 1
                return _refusal(403, 'forbidden', 'the token in the URL is wrong')
            if not is_command and request.headers.get(hdrs.UPGRADE, '').lower() != 'websocket':
                # Once in the URL, then a cookie: the token leaves the address bar and the history.
                query = request.rel_url.query.copy()
                query.popall('token')
                redirect = web.HTTPSeeOther(request.rel_url.with_query(query))
                redirect.set_cookie(COOKIE, token, httponly=True, samesite='Strict', path='/')
                raise redirect
            return await handler(request)
        presented = self._presented(request)
        if token_matches(presented, token):
            return await handler(request)
        if not is_command and self.config.public_reads:
            return await handler(request)
        self.refused += 1
        what = 'commands need' if is_command else 'this dashboard needs'
        if presented:
            return _refusal(403, 'forbidden', 'the access token presented is wrong')
        return _refusal(401, 'unauthorized',
                        f'{what} the access token: open the URL printed at start-up (…/?token=…) once, '
                        'or send Authorization: Bearer <token>')
