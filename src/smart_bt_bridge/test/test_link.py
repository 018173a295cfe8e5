"""SerialLink core (no ROS): pacing, AT script, refusal, backoff, watchdog."""

from __future__ import annotations

import itertools
import time

from fake_endpoint import RecordingPort
import pytest
import serial

from smart_bt_bridge.link import LinkOptions, Motion, SerialLink
from smart_common import protocols
from smart_common.moves import load_moves_for, to_servo_poses
from smart_common.paths import config_file
from smart_common.robot_config import load_robots


def wait_for(pred, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while True:
        v = pred()
        if v:
            return v
        if time.monotonic() > deadline:
            raise AssertionError(f'timed out waiting for {what}')
        time.sleep(0.01)


@pytest.fixture
def robot():
    return load_robots(config_file('robots.yaml')).require(1)


def poses_for(robot):
    return {n: to_servo_poses(m, robot) for n, m in load_moves_for(robot.kind).items()}


def frame_bytes(robot, name: str) -> list[list[bytes]]:
    """The servo commands of each keyframe of a basic move for ``robot``."""
    return [protocols.encode_pose_commands(robot.protocol, p.values) for p in poses_for(robot)[name]]


def make_link(robot, opener, baud=9600, **opts) -> tuple[SerialLink, list]:
    states = []
    link = SerialLink(robot.id, 'fake://', baud, robot.protocol, poses_for(robot), options=LinkOptions(
        poll_interval=0.02, reconnect_min=0.05, reconnect_max=0.2, **opts), on_change=states.append,
        opener=opener)
    return link, states


def test_pacing_never_exceeds_bytes_in_flight(robot):
    port = RecordingPort()
    link, states = make_link(robot, lambda *a, **k: port, max_in_flight_bytes=20)
    link.start()
    try:
        wait_for(lambda: link.state().connected, 5, 'connect')
        assert link.submit(Motion(1, 1, 7))[0]
        wait_for(lambda: link.state().steps_done == 1 and not link.state().busy, 10, 'one step')
    finally:
        link.close()
    rate = 960.0
    line_free = 0.0
    for t, data in port.writes:
        in_flight = max(0.0, line_free - t) * rate
        assert len(data) % 6 == 0  # runs of whole Pololu commands only
        assert in_flight + len(data) <= 20 + 0.5  # 0.5 byte of timer slack
        line_free = max(line_free, t) + len(data) / rate
    total = sum(len(d) for _t, d in port.writes)
    elapsed = port.writes[-1][0] - port.writes[0][0] + 6 / rate
    assert total / elapsed <= rate * 1.01  # never faster than the line
    assert total == 24 * 72
    assert b''.join(d for _t, d in port.writes) == b''.join(b''.join(f) for f in frame_bytes(robot, 'forward'))
    # runs, not one write per command: 3 + 2 + 2 + 2 + 2 + 1 commands per keyframe with 20 B in flight
    assert len(port.writes) <= 24 * 6
    assert [s.steps_done for s in states if s.sequence == 7][-1] == 1
    assert link.state().bytes_sent == total and link.state().queue_depth == 0


def test_at_script_on_connect_over_loop():
    robot = load_robots(config_file('robots.yaml')).require(2)
    states = []
    link = SerialLink(2, 'loop://', 9600, robot.protocol, poses_for(robot), at_script=('AT', 'AT*AMBR=9600'),
                      options=LinkOptions(at_guard=0.01, poll_interval=0.02), on_change=states.append)
    link.start()
    try:
        # loop:// echoes what we write: the AT lines come back as input.
        wait_for(lambda: link.state().bytes_received >= len('AT\rAT*AMBR=9600\r'), 5, 'AT echo')
        assert link.state().bytes_sent == len('AT\rAT*AMBR=9600\r')
        assert link.submit(Motion(0, 0, 1))[0]
        stand = protocols.encode_pose('mini_ssc', poses_for(robot)['stand'][0].values)
        wait_for(lambda: link.state().bytes_sent == 16 + len(stand), 5, 'stand pose')
    finally:
        link.close()


def test_refuses_while_down_and_backs_off(robot):
    attempts: list[float] = []
    port = RecordingPort()
    failing = {'first': 3}

    def opener(*_a, **_k):
        attempts.append(time.monotonic())
        if len(attempts) <= failing['first'] or port.fail:
            raise serial.SerialException('could not open port')
        return port

    link, states = make_link(robot, opener)
    link.start()
    try:
        wait_for(lambda: len(attempts) >= 1, 5, 'first attempt')
        ok, reason = link.submit(Motion(1, 1, 1))
        assert not ok and 'down' in reason and link.state().refused == 1
        wait_for(lambda: link.state().connected, 5, 'connect after retries')
        gaps = [b - a for a, b in itertools.pairwise(attempts)]
        assert gaps[0] >= 0.04 and gaps[1] >= 0.09 and gaps[2] >= 0.18  # 0.05, 0.1, 0.2 (capped)
        assert link.state().reconnects == 0 and 'could not open' in states[-2].last_error
        # The device vanishes while walking (and cannot be reopened): the move is abandoned.
        assert link.submit(Motion(1, 3, 2))[0]
        wait_for(lambda: link.state().busy, 5, 'walking')
        port.fail = True
        lost = wait_for(lambda: next((s for s in states if not s.connected and s.sequence == 2), None), 5,
                        'link lost')
        assert not lost.busy and ('vanished' in lost.last_error or 'disconnected' in lost.last_error)
        n = len(attempts)
        wait_for(lambda: len(attempts) >= n + 2, 5, 'reopen attempts')
        assert not link.submit(Motion(1, 1, 3))[0]
        port.fail = False
        wait_for(lambda: link.state().connected and link.state().reconnects == 1, 5, 'reconnect')
        assert link.state().refused == 2
    finally:
        link.close()


def test_watchdog_stops_a_move_that_overruns(robot):
    port = RecordingPort()
    # 1200 baud: a 72-byte keyframe needs 0.6 s instead of 0.08 s, so the move overruns.
    link, _states = make_link(robot, lambda *a, **k: port, baud=1200, watchdog_timeout=0.2)
    link.start()
    try:
        wait_for(lambda: link.state().connected, 5, 'connect')
        t0 = time.monotonic()
        link.submit(Motion(1, 1, 3, t0))
        wait_for(lambda: link.state().watchdog_stops == 1, 6, 'watchdog')
        assert time.monotonic() - t0 >= 1.92 + 0.2
        assert 'watchdog' in link.state().last_error and not link.state().busy
    finally:
        link.close()


def test_newest_command_wins(robot):
    port = RecordingPort()
    link, _ = make_link(robot, lambda *a, **k: port, queue_size=2)
    link.start()
    try:
        wait_for(lambda: link.state().connected, 5, 'connect')
        for seq in range(1, 6):
            link.submit(Motion(1, 1, seq))
        wait_for(lambda: link.state().sequence == 5 and link.state().steps_done == 1, 10, 'last command')
        assert link.state().superseded >= 3
    finally:
        link.close()
    assert link.submit(Motion(9, 1, 1)) == (False, 'unknown primitive 9')
