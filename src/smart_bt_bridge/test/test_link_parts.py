"""The parts a SerialLink is made of, alone: its command queue and waits, its state and counters, its backoff."""

from __future__ import annotations

import threading
import time

import pytest

from smart_bt_bridge.command_queue import CommandQueue
from smart_bt_bridge.link import Backoff
from smart_bt_bridge.player import Motion, Preempted
from smart_bt_bridge.port import LinkDown
from smart_bt_bridge.status import LinkStatus
from smart_common.motion import Verdict


def command(_queued):
    return Verdict.COMMAND


def test_the_newest_command_wins_and_the_older_ones_are_counted():
    q = CommandQueue(2, time.monotonic)
    assert q.offer(Motion(1, 1, 1), command) == (Verdict.COMMAND, False)
    assert q.offer(Motion(1, 1, 2), command) == (Verdict.COMMAND, False)
    assert q.offer(Motion(1, 1, 3), command) == (Verdict.COMMAND, True)  # full: the oldest is pushed out
    assert len(q) == 2
    motion, older = q.take(0.01)
    assert motion.sequence == 3 and older == 1 and len(q) == 0
    assert q.take(0.01) == (None, 0)


def test_a_keep_alive_is_classified_against_the_newest_waiting_command_and_not_queued():
    q = CommandQueue(4, time.monotonic)
    seen = []

    def keep_alive(queued):
        seen.append(queued)
        return Verdict.KEEPALIVE_QUEUED if queued == 5 else Verdict.COMMAND

    q.offer(Motion(1, 3, 5), keep_alive)
    assert q.offer(Motion(1, 3, 5), keep_alive) == (Verdict.KEEPALIVE_QUEUED, False)
    assert seen == [None, 5] and len(q) == 1


def test_waits_end_with_preempted_when_a_command_comes_and_with_link_down_on_close():
    q = CommandQueue(4, time.monotonic)
    polls = []
    threading.Timer(0.05, lambda: q.offer(Motion(0, 0, 9), command)).start()
    t0 = time.monotonic()
    with pytest.raises(Preempted):
        q.wait_until(t0 + 5.0, 0.02, lambda: polls.append(time.monotonic()))
    assert time.monotonic() - t0 < 2.0 and len(polls) >= 1  # cut short, and the input was read meanwhile
    q.wait_until(time.monotonic() + 0.01, 0.02, lambda: None, preempt=False)  # the AT script's guard: no cut
    t0 = time.monotonic()
    q.pause(0.01)  # a pacing wait returns (the caller checks what came)
    threading.Timer(0.05, q.close).start()
    q.rest(5.0)  # the backoff ends at close
    assert time.monotonic() - t0 < 2.0 and q.closing
    for wait in (lambda: q.pause(1.0), lambda: q.wait_until(time.monotonic() + 1.0, 0.1, lambda: None),
                 q.check):
        with pytest.raises(LinkDown, match='closing'):
            wait()
    assert q.drop_all() == 1 and q.take(5.0) == (None, 0)  # closed: no wait


def test_link_status_folds_the_plain_counters_in_when_read_or_published():
    sent = [0]
    published = []
    status = LinkStatus(3, bytes_sent=lambda: sent[0], clamped=2, on_change=published.append)
    assert status.snapshot().robot_id == 3 and status.snapshot().clamped == 2 and not status.connected
    status.change(connected=True, busy=True, queue_depth=24)
    assert status.connected and published[-1].queue_depth == 24
    sent[0] = 144
    status.keyframes_left(22)  # the writer's per-keyframe update: nothing is published
    assert len(published) == 1
    s = status.snapshot()
    assert (s.bytes_sent, s.queue_depth, s.busy) == (144, 22, True)
    status.add('keepalives')
    status.add('superseded', 3)
    status.change(count='preempted', busy=False, queue_depth=0)
    s = published[-1]
    assert (s.keepalives, s.superseded, s.preempted, s.queue_depth, s.busy) == (1, 3, 1, 0, False)
    status.change(publish=False, last_error='x')
    assert len(published) == 2 and status.snapshot().last_error == 'x'


def test_backoff_doubles_to_the_limit_and_starts_afresh_after_a_long_uptime():
    now = [0.0]
    b = Backoff(0.5, 2.0, lambda: now[0])
    assert [b.failed() for _ in range(4)] == [0.5, 1.0, 2.0, 2.0]
    b.opened()
    now[0] = 1.0  # failed right after opening: keeps backing off, no busy loop
    assert b.lost() == 2.0
    b.opened()
    now[0] = 10.0  # up for 9 s >= 2 x 2 s: from the first wait again
    assert b.lost() == 0.5 and b.failed() == 1.0
