"""Gateway exposure: loopback by default; any other bind needs an allowlist; refused clients logged and closed."""

from __future__ import annotations

import re
import socket

import pytest
from smart_harness import wait_until

from smart_gateway.codec import encode_request
from smart_gateway.config import parse_allowlist
from smart_gateway.dispatch import Grid, ServiceOutcome, Status
from smart_gateway.exceptions import LegacyConfigError
from smart_gateway.gateway_node import GatewayConfig
from smart_gateway.server import GatewayServer, ServerConfig, exposure_problem


class Backend:
    def __init__(self) -> None:
        self.calls = []

    def where(self, robot_id, later):
        return (robot_id, robot_id)

    def call(self, request, done, task_ended):
        self.calls.append(request)
        done(ServiceOutcome(Status.ACCEPTED, 'task'))


class Log:
    def __init__(self) -> None:
        self.warnings: list[str] = []

    def warning(self, text: str) -> None:
        self.warnings.append(text)


def test_defaults_bind_this_host_only():
    assert ServerConfig().bind_address == '127.0.0.1'
    assert GatewayConfig().bind_address == '127.0.0.1'
    assert exposure_problem(ServerConfig()) is None


@pytest.mark.parametrize('bind', ['0.0.0.0', '127.0.0.2', '::'])
def test_an_exposed_bind_without_an_allowlist_does_not_start(bind):
    config = ServerConfig(bind_address=bind, port=0)
    assert 'set allowlist' in exposure_problem(config)
    server = GatewayServer(config, Backend(), frozenset({1}), Grid())
    with pytest.raises(LegacyConfigError, match=re.escape(f"bind_address '{bind}' is reachable from other hosts")):
        server.start()
    assert server.address is None


def read_reply(sock: socket.socket) -> bytes:
    data = b''
    while len(data) < 7:
        chunk = sock.recv(7 - len(data))
        if not chunk:
            break
        data += chunk
    return data


def test_on_127_0_0_2_clients_outside_the_allowlist_are_logged_and_closed():
    log = Log()
    backend = Backend()
    refusing = GatewayServer(ServerConfig(bind_address='127.0.0.2', port=0, allowlist=parse_allowlist(['10.0.0.0/8'])),
                             backend, frozenset({1}), Grid(), log=log)
    allowing = GatewayServer(ServerConfig(bind_address='127.0.0.2', port=0,
                                          allowlist=parse_allowlist(['127.0.0.0/8'])),
                             backend, frozenset({1}), Grid(), log=Log())
    refusing.start()
    allowing.start()
    try:
        with socket.create_connection(refusing.address, timeout=5) as sock:
            sock.sendall(encode_request(2, 0))
            try:
                got = read_reply(sock)
            except ConnectionResetError:
                got = b''
            assert got == b''  # closed without a reply
        wait_until(lambda: refusing.stats['refused'] == 1, 5, 'the refusal counted')
        assert any('refused' in w and 'not in the allowlist' in w for w in log.warnings), log.warnings
        assert backend.calls == []  # its STOP never reached the supervisor
        with socket.create_connection(allowing.address, timeout=5) as sock:
            sock.sendall(encode_request(2, 0))
            assert read_reply(sock) == b'20,0,0%'
        assert len(backend.calls) == 1
    finally:
        refusing.stop()
        allowing.stop()
