"""In-process bt_bridge node tests against a fake serial endpoint (a TCP server on port 0)."""

from __future__ import annotations

from pathlib import Path
import sys
import time

import pytest
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fake_endpoint import FakeEndpoint

from smart_common import protocols, topics
from smart_common.moves import load_moves_for, to_servo_poses
from smart_common.robot_config import load_robots

LINK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def move_bytes(robot, name: str) -> list[bytes]:
    """The wire bytes of each keyframe of a basic move for ``robot``."""
    mv = load_moves_for(robot.kind)[name]
    return [protocols.encode_pose(robot.protocol, p.values) for p in to_servo_poses(mv, robot)]


class Harness:
    def __init__(self, ros, tmp_path: Path, endpoints: dict[int, FakeEndpoint], **params) -> None:
        from smart_bt_bridge.bridge_node import BridgeNode
        from smart_msgs.msg import MotionCommand, RobotLink

        self.ros = ros
        self.MotionCommand = MotionCommand
        robots = []
        kinds = {1: ('robot4l', 'pololu'), 2: ('robot3l', 'mini_ssc')}
        for rid, ep in endpoints.items():
            kind, proto = kinds[rid]
            robots.append({'id': rid, 'kind': kind, 'marker_id': rid, 'serial_url': ep.url, 'baud': 9600,
                           'protocol': proto})
        path = tmp_path / 'robots.yaml'
        path.write_text(yaml.safe_dump({'robots': robots}))
        self.robots = load_robots(path)
        overrides = [Parameter('robots_file', value=str(path)), Parameter('reconnect_backoff_min', value=0.1),
                     Parameter('reconnect_backoff_max', value=0.2), Parameter('poll_interval', value=0.05)]
        overrides += [Parameter(k, value=v) for k, v in params.items()]
        self.node = BridgeNode(context=ros.context, parameter_overrides=overrides)
        ros.add(self.node)
        self.links: dict[int, list] = {rid: [] for rid in endpoints}
        self.pubs = {}
        for rid in endpoints:
            ros.node.create_subscription(RobotLink, topics.robot_topic(rid, topics.LINK),
                                         lambda m, rid=rid: self.links[rid].append(m), LINK_QOS)
            self.pubs[rid] = ros.node.create_publisher(MotionCommand, topics.robot_topic(rid, topics.MOTION), 10)
        self.seq = 0

    def last(self, rid: int):
        return self.links[rid][-1] if self.links[rid] else None

    def send(self, rid: int, primitive: int, steps: int) -> int:
        self.seq += 1
        m = self.MotionCommand()
        m.robot_id, m.primitive, m.steps, m.sequence = rid, primitive, steps, self.seq
        self.ros.spin_until(lambda: self.pubs[rid].get_subscription_count() > 0, 10, 'bridge subscription')
        self.pubs[rid].publish(m)
        return self.seq

    def wait_connected(self, rid: int, value: bool = True, timeout: float = 10.0):
        return self.ros.spin_until(lambda: (s := self.last(rid)) is not None and s.connected == value and s,
                                   timeout, f'robot {rid} connected == {value}')


@pytest.fixture
def endpoints():
    eps = {1: FakeEndpoint(), 2: FakeEndpoint()}
    yield eps
    for ep in eps.values():
        ep.close()


def test_forward_step_exact_bytes(ros, tmp_path, endpoints):
    h = Harness(ros, tmp_path, endpoints)
    h.wait_connected(1)
    h.wait_connected(2)
    robot = h.robots.require(1)
    want = b''.join(move_bytes(robot, 'forward'))
    seq = h.send(1, 1, 1)  # FORWARD, one step
    ros.spin_until(lambda: (s := h.last(1)) and s.sequence == seq and s.steps_done == 1 and not s.busy,
                   10, 'robot 1 to finish its step')
    ros.spin_until(lambda: len(endpoints[1].received()) >= len(want), 5, 'bytes at the endpoint')
    assert endpoints[1].received() == want
    # Paced: 72 bytes per 80 ms keyframe at 960 B/s: the step took the cycle time, not less.
    t0 = endpoints[1].arrival_of(0)
    t1 = endpoints[1].arrival_of(len(want) - 1)
    assert t1 - t0 >= 1.92 - 0.08 - 0.02
    assert h.last(1).bytes_sent == len(want) and h.last(1).steps_total == 1
    # The other robot's link saw nothing.
    assert endpoints[2].received() == b''
    # A second robot (Mini SSC) plays its own bytes.
    r2 = h.robots.require(2)
    want2 = b''.join(move_bytes(r2, 'turn_left'))
    seq2 = h.send(2, 3, 1)
    ros.spin_until(lambda: (s := h.last(2)) and s.sequence == seq2 and s.steps_done == 1 and not s.busy,
                   10, 'robot 2 to finish its step')
    ros.spin_until(lambda: len(endpoints[2].received()) >= len(want2), 5, 'robot 2 bytes')
    assert endpoints[2].received() == want2


def test_preempting_stop(ros, tmp_path, endpoints):
    h = Harness(ros, tmp_path, {1: endpoints[1]})
    h.wait_connected(1)
    robot = h.robots.require(1)
    frames = move_bytes(robot, 'forward')
    stand = move_bytes(robot, 'stand')[0]
    stream = b''.join(frames) * 5
    h.send(1, 1, 5)
    ros.spin_until(lambda: len(endpoints[1].received()) >= 3 * len(frames[0]), 10, 'three keyframes')
    at_stop = len(endpoints[1].received())
    seq = h.send(1, 0, 0)
    ros.spin_until(lambda: (s := h.last(1)) and s.sequence == seq and not s.busy, 5, 'STOP state')
    ros.spin_until(lambda: endpoints[1].received().endswith(stand), 5, 'stand pose at the endpoint')
    got = endpoints[1].received()
    walked = got[:-len(stand)]
    assert stream.startswith(walked)  # the move was cut, never garbled
    assert len(walked) % 6 == 0  # ... between two whole Pololu commands
    # Within one keyframe: after the STOP arrived at most one keyframe of walking bytes followed.
    assert len(walked) - at_stop <= len(frames[0])
    s = h.last(1)
    assert s.primitive == 0 and s.steps_done == 0
    dec = protocols.make_decoder('pololu')
    dec.feed(got)
    assert dec.errors == 0


def test_new_motion_preempts_and_steps_are_reported(ros, tmp_path, endpoints):
    h = Harness(ros, tmp_path, {1: endpoints[1]})
    h.wait_connected(1)
    robot = h.robots.require(1)
    h.send(1, 1, 3)
    ros.spin_until(lambda: len(endpoints[1].received()) >= 72, 10, 'walking')
    seq = h.send(1, 4, 1)  # TURN_RIGHT preempts FORWARD
    ros.spin_until(lambda: (s := h.last(1)) and s.sequence == seq and s.steps_done == 1 and not s.busy,
                   10, 'turn done')
    turn = b''.join(move_bytes(robot, 'turn_right'))
    assert endpoints[1].received().endswith(turn)
    seen = [(m.sequence, m.busy, m.steps_done) for m in h.links[1]]
    # The FORWARD never finished a step; the topic is depth 1, so the link's counter tells the preemption.
    assert not any(sq == seq - 1 and done > 0 for sq, _b, done in seen)
    assert (seq, False, 1) in seen
    assert h.node.links[1].state().preempted == 1


def test_reconnect_after_endpoint_closes_and_reopens(ros, tmp_path, endpoints):
    ep = endpoints[1]
    h = Harness(ros, tmp_path, {1: ep})
    h.wait_connected(1)
    robot = h.robots.require(1)
    ep.close()
    down = h.wait_connected(1, False)
    assert down.last_error
    h.send(1, 1, 1)
    ros.spin_until(lambda: (s := h.last(1)) and s.refused == 1, 5, 'refused motion')
    ep.clear()
    ep.reopen()
    up = h.wait_connected(1, True)
    assert up.reconnects == 1
    seq = h.send(1, 1, 1)
    ros.spin_until(lambda: (s := h.last(1)) and s.sequence == seq and s.steps_done == 1 and not s.busy,
                   10, 'step after reconnect')
    want = b''.join(move_bytes(robot, 'forward'))
    ros.spin_until(lambda: len(ep.received()) >= len(want), 5, 'bytes after reconnect')
    assert ep.received() == want


def test_watchdog_stops_an_overrunning_move(ros, tmp_path, endpoints):
    # max_in_flight 6 and a link slowed to... instead: a tiny watchdog with max_silence.
    h = Harness(ros, tmp_path, {1: endpoints[1]}, max_silence=0.5)
    h.wait_connected(1)
    robot = h.robots.require(1)
    stand = move_bytes(robot, 'stand')[0]
    seq = h.send(1, 1, 10)
    ros.spin_until(lambda: (s := h.last(1)) and s.sequence == seq and not s.busy and 'watchdog' in s.last_error,
                   5, 'watchdog stop')
    ros.spin_until(lambda: endpoints[1].received().endswith(stand), 5, 'stand pose')


def test_diagnostics(ros, tmp_path, endpoints):
    from diagnostic_msgs.msg import DiagnosticArray

    got = []
    ros.node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, got.append, 10)
    endpoints[2].close()
    h = Harness(ros, tmp_path, endpoints, diagnostics_period=0.2)
    h.wait_connected(1)

    def ready():
        for arr in got:
            st = {s.name: s for s in arr.status}
            if len(st) == 2 and {kv.key: kv.value for kv in st['bt_bridge: robot 1 link'].values}.get(
                    'connected') == 'true':
                return st
        return None

    st = ros.spin_until(ready, 10, 'diagnostics for both links')
    assert st['bt_bridge: robot 2 link'].level == b'\x02'  # ERROR: its endpoint is down
    keys = {kv.key for kv in st['bt_bridge: robot 1 link'].values}
    assert {'connected', 'bytes_sent', 'queue_depth', 'reconnects', 'last_error'} <= keys


def test_bad_robots_file_fails_at_start(ros, tmp_path):
    from smart_bt_bridge.bridge_node import BridgeNode
    from smart_common.exceptions import ConfigError

    p = tmp_path / 'robots.yaml'
    p.write_text(yaml.safe_dump({'robots': [{'id': 1, 'kind': 'robot4l', 'serial_url': 'loop://',
                                             'protocol': 'rs485'}]}))
    with pytest.raises(ConfigError, match=r'robots\[0\].protocol'):
        BridgeNode(context=ros.context, parameter_overrides=[Parameter('robots_file', value=str(p))])


def _publish(h: Harness, rid: int, primitive: int, steps: int, sequence: int) -> float:
    m = h.MotionCommand()
    m.robot_id, m.primitive, m.steps, m.sequence = rid, primitive, steps, sequence
    h.pubs[rid].publish(m)
    return time.monotonic()


def test_keepalives_keep_a_move_walking_and_silence_stops_it(ros, tmp_path, endpoints):
    max_silence, period, keyframe = 1.0, 0.3, 0.08
    h = Harness(ros, tmp_path, {1: endpoints[1]}, max_silence=max_silence)
    h.wait_connected(1)
    robot = h.robots.require(1)
    frames = move_bytes(robot, 'forward')
    stand = move_bytes(robot, 'stand')[0]
    stream = b''.join(frames) * 20
    seq = h.send(1, 1, 20)  # FORWARD x20: 38 s on one command
    ros.spin_until(lambda: (s := h.last(1)) and s.sequence == seq and s.busy, 5, 'walking')
    # Keep-alives (same command, same sequence) for well past max(max_silence, one cycle).
    walk_until = time.monotonic() + 3.5
    last = [0.0]

    def keep_alive_until_done():
        now = time.monotonic()
        if now - last[0] >= period:
            last[0] = _publish(h, 1, 1, 20, seq)
        return now >= walk_until

    sizes = []
    ros.spin_until(lambda: (sizes.append(len(endpoints[1].received())), keep_alive_until_done())[1], 10,
                   'walking with keep-alives')
    t_last = last[0]
    got = endpoints[1].received()
    assert stream.startswith(got), 'a keep-alive restarted the move or a stop pose was sent'
    assert sizes[-1] > sizes[len(sizes) // 2] > sizes[0]  # bytes kept flowing
    s = h.last(1)
    assert s.sequence == seq and s.busy and s.steps_done >= 1 and 'watchdog' not in s.last_error
    st = h.node.links[1].state()
    assert st.preempted == 0 and st.keepalives >= 8
    # Keep-alives stop: the stand pose follows within max_silence + one keyframe.
    ros.spin_until(lambda: endpoints[1].received().endswith(stand), max_silence + 3, 'stand pose after silence')
    got = endpoints[1].received()
    walked = got[:-len(stand)]
    assert stream.startswith(walked)
    stopped = endpoints[1].arrival_of(len(walked))
    print(f'stand pose {stopped - t_last:.3f} s after the last keep-alive (max_silence {max_silence} s)')
    assert t_last + max_silence - 0.02 <= stopped <= t_last + max_silence + keyframe + 0.25
    ros.spin_until(lambda: (s := h.last(1)) and not s.busy and 'keep-alive' in s.last_error, 5, 'watchdog state')


def test_one_step_is_never_cut_and_late_keepalive_does_not_replay(ros, tmp_path, endpoints):
    # max_silence shorter than a cycle (1.92 s): the first cycle is never cut.
    h = Harness(ros, tmp_path, {1: endpoints[1]}, max_silence=1.0)
    h.wait_connected(1)
    robot = h.robots.require(1)
    want = b''.join(move_bytes(robot, 'forward'))
    seq = h.send(1, 1, 1)
    ros.spin_until(lambda: (s := h.last(1)) and s.sequence == seq and s.steps_done == 1 and not s.busy,
                   10, 'the step to finish')
    assert h.last(1).last_error == '' and h.node.links[1].state().watchdog_stops == 0
    ros.spin_until(lambda: len(endpoints[1].received()) >= len(want), 5, 'bytes')
    # A keep-alive that arrives after its move ended is dropped: the move is not played again.
    _publish(h, 1, 1, 1, seq)
    ros.spin_until(lambda: h.node.links[1].state().keepalives == 1, 5, 'late keep-alive handled')
    assert endpoints[1].received() == want
    # Long after the end (> max_silence) the same number is a new command again (a restarted publisher).
    later = time.monotonic() + 1.2
    ros.spin_until(lambda: time.monotonic() >= later, 5, 'the stale window to pass')
    _publish(h, 1, 1, 1, seq)
    ros.spin_until(lambda: len(endpoints[1].received()) >= 2 * len(want), 10, 'the step played again')
    assert endpoints[1].received() == want * 2
    # A different sequence still starts a move.
    seq2 = h.send(1, 1, 1)
    ros.spin_until(lambda: (s := h.last(1)) and s.sequence == seq2 and s.steps_done == 1 and not s.busy,
                   10, 'the second step')
