"""smart_ros.access: the exposure rule, tokens, the token bucket and the per-client limiter (pure)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from smart_ros.access import (
    MIN_TOKEN_LENGTH,
    ClientLimiter,
    TokenBucket,
    generate_token,
    is_local_bind,
    token_matches,
    token_problem,
)


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


@pytest.mark.parametrize('address', ['127.0.0.1', '::1', 'localhost', 'LOCALHOST', ' 127.0.0.1 '])
def test_this_host_only_binds_need_no_credentials(address):
    assert is_local_bind(address)


@pytest.mark.parametrize('address', ['0.0.0.0', '::', '', '127.0.0.2', '127.1.2.3', '192.168.1.20', 'lab-pc'])
def test_every_other_bind_needs_credentials(address):
    assert not is_local_bind(address)


def test_generated_tokens_are_long_random_and_acceptable():
    tokens = {generate_token() for _ in range(50)}
    assert len(tokens) == 50
    for token in tokens:
        assert len(token) >= MIN_TOKEN_LENGTH and token_problem(token) is None


@pytest.mark.parametrize(('token', 'reason'), [
    ('short', 'at least 16 characters, got 5'),
    ('a' * 15, 'got 15'),
    ('abcdefgh ijklmnopq', 'without spaces'),
    ('abcdefghijklmnop;q', 'semicolons'),
    ('abcdefghijklmnop"q', 'quotes'),
    ('abcdefghijklmnop\x00', 'printable'),
])
def test_weak_or_unsendable_tokens_are_refused_with_the_reason(token, reason):
    assert reason in token_problem(token)


def test_no_token_is_a_valid_setting():
    assert token_problem('') is None


def test_token_comparison():
    token = generate_token()
    assert token_matches(token, token)
    assert not token_matches(token[:-1], token)
    assert not token_matches(token + 'x', token)
    assert not token_matches(None, token)
    assert not token_matches('', '')  # no token configured never matches anything
    assert not token_matches('é' * 20, token)  # non-ASCII input compares, never raises


def test_bucket_allows_a_burst_then_the_rate():
    clock = Clock()
    bucket = TokenBucket(2.0, 3, clock)
    assert [bucket.take() for _ in range(4)] == [True, True, True, False]
    assert bucket.retry_after() == pytest.approx(0.5)
    clock.t += 0.5
    assert bucket.take() and not bucket.take()
    clock.t += 100  # refills to the burst, never beyond
    assert sum(bucket.take() for _ in range(10)) == 3


def test_zero_rate_is_no_limit():
    bucket = TokenBucket(0, 1)
    assert all(bucket.take() for _ in range(1000))
    limiter = ClientLimiter(0, 1)
    assert all(limiter.take('a') for _ in range(1000)) and len(limiter) == 0


def test_limiter_keeps_clients_apart_and_counts_refusals():
    clock = Clock()
    limiter = ClientLimiter(1.0, 2, clock=clock)
    assert [limiter.take('a') for _ in range(3)] == [True, True, False]
    assert limiter.take('b') and limiter.take('b')  # b has its own bucket
    assert limiter.refused == 1
    assert limiter.retry_after('a') == pytest.approx(1.0)
    assert limiter.retry_after('unknown') == 0.0


def test_limiter_forgets_the_least_recently_used_client_beyond_its_bound():
    clock = Clock()
    limiter = ClientLimiter(1.0, 1, max_clients=3, clock=clock)
    for key in 'abc':
        assert limiter.take(key)
    assert not limiter.take('a')  # a is now the most recent
    assert limiter.take('d')  # b goes
    assert len(limiter) == 3
    assert limiter.take('b')  # b comes back with a full bucket; c goes
    assert not limiter.take('a')  # a was kept, its bucket still empty
    assert limiter.take('c') and len(limiter) == 3


def test_access_module_imports_without_rclpy():
    code = ('import sys; import smart_ros.access; '
            'sys.exit(1 if any(m == "rclpy" or m.startswith("rclpy.") for m in sys.modules) else 0)')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60,
                            env={'PYTHONPATH': ':'.join(sys.path), 'PATH': '/usr/bin:/bin'})
    assert result.returncode == 0, result.stderr
