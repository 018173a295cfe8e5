"""Dispatch table, validation, reply order and rate limit of one legacy session (no sockets, no ROS)."""

from __future__ import annotations

from pathlib import Path

import pytest

from smart_common.reasons import Reason
from smart_gateway.codec import encode_request
from smart_gateway.config import load_grid, load_robot_ids, parse_allowlist
from smart_gateway.dispatch import (
    LATER,
    STATUS_OF_REASON,
    Dispatcher,
    Grid,
    ServiceOutcome,
    Status,
    status_from_refusal,
)
from smart_gateway.exceptions import LegacyConfigError
from smart_gateway.session import LegacySession, TokenBucket

REPO = Path(__file__).resolve().parents[3]


class FakeBackend:
    """Records calls; the test answers them when it wants (out of order if it likes)."""

    def __init__(self) -> None:
        self.calls = []
        self.cells = {1: (120, 80)}
        self.later = None  # a list: WHERE answers LATER and keeps the callbacks here

    def where(self, robot_id, later):
        if self.later is not None:
            self.later.append((robot_id, later))
            return LATER
        return self.cells.get(robot_id)

    def call(self, request, done, task_ended):
        self.calls.append((request, done, task_ended))


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def make(rate: float = 0.0, burst: float = 1.0, clock=None):
    backend = FakeBackend()
    sent: list[bytes] = []
    dispatcher = Dispatcher(backend, {1, 2}, Grid())
    session = LegacySession(dispatcher, sent.append, rate_limit=rate, rate_burst=burst,
                            **({'clock': clock} if clock else {}))
    return session, backend, sent


def out(sent: list[bytes]) -> bytes:
    return b''.join(sent)


def test_where_answers_at_once_from_the_backend():
    session, backend, sent = make()
    session.incoming(encode_request(7, 1) + encode_request(7, 2) + encode_request(7, 5) + encode_request(7, 0))
    assert out(sent) == b'71,\x78,\x50%' + b'72,\xff,\xff%' + b'75,\xff,\xff%' + b'70,\xff,\xff%'
    assert len(sent) == 1  # one write per incoming chunk
    assert backend.calls == []


def test_a_where_answered_later_keeps_its_place_in_the_reply_order():
    session, backend, sent = make()
    backend.later = []
    session.incoming(encode_request(7, 1) + encode_request(2, 1) + encode_request(7, 5))
    assert sent == [] and session.pending == 3  # robot 5 is unknown: answered at once, but after the others
    backend.calls[0][1](ServiceOutcome(Status.ACCEPTED))  # the STOP is answered first ...
    assert sent == []  # ... and still waits behind the WHERE
    (robot, later), = backend.later
    later(backend.cells[robot])
    assert out(sent) == b'71,\x78,\x50%' + b'21,0,0%' + b'75,\xff,\xff%'
    later((1, 1))  # a second answer is ignored
    assert session.pending == 0 and out(sent).count(b'71') == 1
    backend.later = []
    session.incoming(encode_request(7, 1))
    backend.later[0][1](None)  # no world came: not seen
    assert out(sent).endswith(b'71,\xff,\xff%')


@pytest.mark.parametrize('command', [0, 8, 9])
def test_unknown_command(command):
    session, backend, sent = make()
    session.incoming(encode_request(command, 1, 3, 4))
    assert out(sent) == bytes([48 + command]) + b'1,1,0%'
    assert backend.calls == []


@pytest.mark.parametrize('command', [1, 3, 4, 5, 6])
def test_unknown_robot(command):
    session, backend, sent = make()
    session.incoming(encode_request(command, 7, 10, 10) + encode_request(command, 0, 10, 10))
    assert out(sent) == bytes([48 + command]) + b'7,2,0%' + bytes([48 + command]) + b'0,2,0%'
    assert backend.calls == []


def test_stop_robot_zero_means_all_and_unknown_robot_is_refused():
    session, backend, sent = make()
    session.incoming(encode_request(2, 0) + encode_request(2, 9))
    assert [c[0].robot_id for c in backend.calls] == [0]
    assert backend.calls[0][0].service == 'stop'
    assert out(sent) == b''  # the STOP 0 reply holds back the later one: order is kept
    backend.calls[0][1](ServiceOutcome(Status.ACCEPTED))
    assert out(sent) == b'20,0,0%' + b'29,2,0%'


@pytest.mark.parametrize(('x', 'y', 'status'), [(0, 0, 0), (199, 149, 0), (200, 0, 3), (0, 150, 3), (255, 255, 3)])
def test_move_to_range_and_cell_centre(x, y, status):
    session, backend, sent = make()
    session.incoming(encode_request(1, 1, x, y))
    if status == 0:
        request = backend.calls[0][0]
        assert request.service == 'move_to'
        assert request.x == pytest.approx((x + 0.5) * 0.01)
        assert request.y == pytest.approx((y + 0.5) * 0.01)
        backend.calls[0][1](ServiceOutcome(Status.ACCEPTED, 'goto-1'))
    assert out(sent) == b'11,' + bytes([48 + status]) + b',0%'


def test_free_ride_primitives_and_zero_steps():
    session, backend, sent = make()
    for command in (3, 4, 5, 6):
        session.incoming(encode_request(command, 2, 5, 77))
    assert [(c[0].service, c[0].primitive, c[0].steps) for c in backend.calls] == [
        ('free_ride', 1, 5), ('free_ride', 2, 5), ('free_ride', 3, 5), ('free_ride', 4, 5)]
    session.incoming(encode_request(3, 2, 0, 0))
    assert len(backend.calls) == 4
    for _, done, _ in backend.calls:
        done(ServiceOutcome(Status.ACCEPTED))
    assert out(sent) == b'32,0,0%42,0,0%52,0,0%62,0,0%32,3,0%'


def test_replies_keep_request_order_when_answers_come_back_out_of_order():
    session, backend, sent = make()
    session.incoming(encode_request(1, 1, 10, 10) + encode_request(3, 1, 2, 0) + encode_request(7, 1))
    session.incoming(b'junk%')
    assert out(sent) == b''
    assert session.pending == 4
    backend.calls[1][1](ServiceOutcome(Status.UNAVAILABLE))  # the free ride answers first
    assert out(sent) == b''
    backend.calls[0][1](ServiceOutcome(Status.NO_PATH))
    assert out(sent) == b'11,4,0%' + b'31,5,0%' + b'71,\x78,\x50%' + b'00,9,0%'
    assert session.pending == 0


def test_move_to_notification_follows_its_reply():
    session, backend, sent = make()
    session.incoming(encode_request(1, 2, 10, 10))
    _request, done, ended = backend.calls[0]
    done(ServiceOutcome(Status.ACCEPTED, 'goto-7'))
    ended(True)
    session.incoming(encode_request(1, 2, 11, 11))
    backend.calls[1][1](ServiceOutcome(Status.ACCEPTED, 'goto-8'))
    backend.calls[1][2](False)
    assert out(sent) == b'12,0,0%' + b'12,D,0%' + b'12,0,0%' + b'12,F,0%'


def test_closed_session_sends_nothing_more():
    session, backend, sent = make()
    session.incoming(encode_request(1, 1, 10, 10))
    session.close()
    backend.calls[0][1](ServiceOutcome(Status.ACCEPTED, 'x'))
    backend.calls[0][2](True)
    session.incoming(encode_request(7, 1))
    assert sent == []


def test_rate_limit_answers_status_8_and_where_not_seen():
    clock = Clock()
    session, _backend, sent = make(rate=10.0, burst=2.0, clock=clock)
    session.incoming(encode_request(7, 1) * 3 + encode_request(2, 1))
    assert out(sent) == b'71,\x78,\x50%' * 2 + b'71,\xff,\xff%' + b'21,8,0%'
    assert session.rate_limited == 2
    sent.clear()
    clock.t += 0.1  # one token back
    session.incoming(encode_request(7, 1) * 2)
    assert out(sent) == b'71,\x78,\x50%' + b'71,\xff,\xff%'


def test_token_bucket_without_limit():
    bucket = TokenBucket(0, 1)
    assert all(bucket.take() for _ in range(10_000))


#: The table of docs/gateway.md, row by row: every Reason constant and its status digit.
REASON_DIGITS = [
    (Reason.UNKNOWN_ROBOT, 2), (Reason.OUT_OF_ARENA, 3), (Reason.BAD_ARGUMENT, 3), (Reason.GOAL_IN_OBSTACLE, 4),
    (Reason.NO_PATH, 4), (Reason.NOT_VISIBLE, 5), (Reason.LINK_DOWN, 5), (Reason.WORLD_STALE, 5),
    (Reason.BUSY, 5), (Reason.NOT_READY, 5), (Reason.UNKNOWN_TASK, 5), (Reason.INVALID_NET, 5),
    (Reason.PREEMPTED, 5), (Reason.CANCELLED, 5), (Reason.TASK_FAILED, 5), (Reason.CAMERA_NOT_CALIBRATED, 5),
]


@pytest.mark.parametrize(('reason', 'digit'), REASON_DIGITS, ids=lambda v: getattr(v, 'name', str(v)))
def test_refusal_reason_to_status_digit(reason, digit):
    assert status_from_refusal(int(reason)) == digit
    assert STATUS_OF_REASON[reason] == digit


def test_the_table_covers_every_reason_and_odd_values_are_5():
    assert set(STATUS_OF_REASON) == set(Reason)
    assert {r for r, _ in REASON_DIGITS} == set(Reason) - {Reason.OK}
    assert status_from_refusal(int(Reason.OK)) == Status.UNAVAILABLE  # a refusal without a reason
    assert status_from_refusal(200) == Status.UNAVAILABLE  # a reason newer than the table


def test_the_mapping_reads_no_text():
    import inspect

    from smart_gateway import dispatch, gateway_node

    assert 'message' not in inspect.signature(status_from_refusal).parameters
    source = inspect.getsource(gateway_node.GatewayNode._response_callback)
    assert 'status_from_refusal(response.reason)' in source and '.message' not in source
    assert not hasattr(dispatch, 'REFUSAL_KEYWORDS')


def test_grid_cells():
    grid = Grid(cell=0.01, length=2.0, width=1.5)
    assert (grid.nx, grid.ny) == (200, 150)
    assert grid.cell_of(1.205, 0.805) == (120, 80)
    assert grid.cell_of(-0.02, 3.0) == (0, 254)
    assert grid.cell_of(float('nan'), 0.0) == (255, 255)


def test_config_files(tmp_path):
    assert load_robot_ids(str(REPO / 'config' / 'robots.yaml')) >= {1, 2}
    grid = load_grid(str(REPO / 'config' / 'arena.yaml'))
    assert grid.cell == pytest.approx(0.01)
    bad = tmp_path / 'robots.yaml'
    bad.write_text('robots:\n  - id: 46\n')
    with pytest.raises(LegacyConfigError, match=r'robots\.yaml.*id'):
        load_robot_ids(str(bad))
    bad_arena = tmp_path / 'arena.yaml'
    bad_arena.write_text('arena:\n  cell: -1\n')
    with pytest.raises(LegacyConfigError, match=r'arena\.cell'):
        load_grid(str(bad_arena))
    with pytest.raises(LegacyConfigError, match='cannot read'):
        load_grid(str(tmp_path / 'missing.yaml'))
    assert len(parse_allowlist(['127.0.0.1', '10.0.0.0/8', ''])) == 2
    with pytest.raises(LegacyConfigError, match='allowlist'):
        parse_allowlist(['not-an-ip'])
