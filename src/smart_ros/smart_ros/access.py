"""Access control shared by the network servers (dashboard, legacy gateway); pure Python, no rclpy.

The rule for "exposed": a server bound to anything but ``127.0.0.1``, ``::1``
or ``localhost`` is reachable by someone other than this host's user, so it
needs credentials (the dashboard a token, the gateway an allowlist). That
includes ``0.0.0.0``, ``::``, an empty address and the rest of 127.0.0.0/8
(``127.0.0.2`` is loopback to the kernel, but binding it is a deliberate
choice to tell apart from the default; the tests use it to exercise the
exposed path without touching a real network).

:class:`TokenBucket` is the per-client rate limit of both servers;
:class:`ClientLimiter` keeps one bucket per client key, bounded in number.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Hashable
import hmac
import secrets
import time

#: Bind addresses that keep a server on this host (anything else needs credentials).
LOCAL_BIND_ADDRESSES = frozenset({'127.0.0.1', '::1', 'localhost'})
#: Fewest characters of an access token (``secrets.token_urlsafe(24)`` gives 32).
MIN_TOKEN_LENGTH = 16


def is_local_bind(address: str) -> bool:
    """True when a server bound to ``address`` is reachable from this host only (see the module doc)."""
    return address.strip().lower() in LOCAL_BIND_ADDRESSES


def generate_token() -> str:
    """A fresh random access token (URL-safe, 32 characters)."""
    return secrets.token_urlsafe(24)


def token_problem(token: str) -> str | None:
    """Why ``token`` cannot be an access token, or None ('' = no token, allowed)."""
    if token == '':
        return None
    if len(token) < MIN_TOKEN_LENGTH:
        return f'must be at least {MIN_TOKEN_LENGTH} characters, got {len(token)}'
    if any(c.isspace() or not c.isprintable() or c in ';,"\\' for c in token):
        return 'must be printable, without spaces, quotes, commas, semicolons or backslashes'
    return None


def token_matches(given: str | None, expected: str) -> bool:
    """Constant-time comparison of a presented token with the expected one (never true for '')."""
    if not given or not expected:
        return False
    return hmac.compare_digest(given.encode('utf-8', 'replace'), expected.encode('utf-8'))


class TokenBucket:
    """Rate limit: ``rate`` events per second on average, bursts of up to ``burst``; rate <= 0 = no limit."""

    __slots__ = ('_clock', '_last', '_tokens', 'burst', 'rate')

    def __init__(self, rate: float, burst: float, clock: Callable[[], float] = time.monotonic) -> None:
        self.rate = float(rate)
        self.burst = max(float(burst), 1.0)
        self._clock = clock
        self._tokens = self.burst
        self._last = clock()

    def take(self) -> bool:
        """Spend one token; False when the client is over its rate."""
        if self.rate <= 0:
            return True
        now = self._clock()
        tokens = self._tokens + (now - self._last) * self.rate
        self._last = now
        if tokens > self.burst:
            tokens = self.burst
        if tokens >= 1.0:
            self._tokens = tokens - 1.0
            return True
        self._tokens = tokens
        return False

    def retry_after(self) -> float:
        """Seconds until the next token (0 when one is there)."""
        if self.rate <= 0:
            return 0.0
        missing = 1.0 - min(self.burst, self._tokens + (self._clock() - self._last) * self.rate)
        return max(0.0, missing / self.rate)


class ClientLimiter:
    """One :class:`TokenBucket` per client key, at most ``max_clients`` of them (least recently used go first).

    A forgotten client starts again with a full bucket, so ``max_clients``
    must be well above the number of clients that send at once.
    """

    def __init__(self, rate: float, burst: float, max_clients: int = 1024,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.rate = float(rate)
        self.burst = float(burst)
        self.max_clients = max(1, int(max_clients))
        self._clock = clock
        self._buckets: OrderedDict[Hashable, TokenBucket] = OrderedDict()
        self.refused = 0

    def _bucket(self, key: Hashable) -> TokenBucket:
        bucket = self._buckets.get(key)
        if bucket is None:
            bucket = TokenBucket(self.rate, self.burst, self._clock)
            self._buckets[key] = bucket
            while len(self._buckets) > self.max_clients:
                self._buckets.popitem(last=False)
        else:
            self._buckets.move_to_end(key)
        return bucket

    def take(self, key: Hashable) -> bool:
        """Spend one of ``key``'s tokens; False (and counted) when it is over its rate."""
        if self.rate <= 0:
            return True
        if self._bucket(key).take():
            return True
        self.refused += 1
        return False

    def retry_after(self, key: Hashable) -> float:
        bucket = self._buckets.get(key)
        return 0.0 if bucket is None else bucket.retry_after()

    def __len__(self) -> int:
        return len(self._buckets)
