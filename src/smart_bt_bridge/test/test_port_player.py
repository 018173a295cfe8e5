"""PacedPort and MovePlayer on a fake clock: exact byte timing, watchdog and keep-alives, no wall time."""

from __future__ import annotations

from fake_endpoint import RecordingPort
import pytest

from smart_bt_bridge.player import Motion, MovePlayer, Preempted, Watchdog, encode_frames
from smart_bt_bridge.port import LinkDown, PacedPort
from smart_common import protocols
from smart_common.motion import Verdict
from smart_common.moves import load_moves_for, to_servo_poses
from smart_common.paths import config_file
from smart_common.robot_config import load_robots

T0 = 100.0


class FakeClock:
    """Time that only moves when someone sleeps or waits."""

    def __init__(self, t: float = T0) -> None:
        self.t = t
        self.slept: list[float] = []

    def __call__(self) -> float:
        return self.t

    def sleep(self, seconds: float) -> None:
        if seconds <= 0:
            raise AssertionError(f'a pacing wait of {seconds} s would spin')
        self.slept.append(seconds)
        self.t += seconds


def make_port(clock: FakeClock, max_in_flight: int, baud: int = 9600) -> tuple[PacedPort, RecordingPort]:
    raw = RecordingPort(clock)
    port = PacedPort('fake://', baud, max_in_flight_bytes=max_in_flight, write_timeout=2.0, clock=clock,
                     sleep=clock.sleep, opener=lambda *_a, **_k: raw)
    port.open()
    return port, raw


def test_pacing_writes_each_command_as_soon_as_it_fits_in_flight():
    clock = FakeClock()
    port, raw = make_port(clock, max_in_flight=20)
    logged = []
    port.write_log = lambda t, data: logged.append((t, len(data)))
    for k in range(10):
        port.write(bytes([0x80, 0x01, 0x04, k, 0x10, 0x20]))
    # 960 B/s: three 6-byte commands fit in 20 bytes at once; command k (1-based) then waits until the
    # line has carried 6k - 20 bytes.
    expected = [T0 + max(0, 6 * k - 20) / 960.0 for k in range(1, 11)]
    assert [t for t, _d in raw.writes] == pytest.approx(expected, abs=1e-12)
    assert all(len(d) == 6 for _t, d in raw.writes)
    assert port.bytes_written == 60 and logged == [(t, 6) for t, _d in raw.writes]
    assert port.in_flight() == pytest.approx(20.0)
    assert sum(clock.slept) == pytest.approx(40 / 960.0)
    clock.t += 1.0
    assert port.in_flight() == 0.0
    port.write(b'\xff\x00\x7f')  # an idle line takes the next command at once
    assert raw.writes[-1][0] == clock.t


def test_a_keyframe_goes_out_in_runs_of_whole_commands_with_room_for_about_half_the_limit():
    clock = FakeClock()
    port, raw = make_port(clock, max_in_flight=32)
    commands = [bytes([0x80, 0x01, 0x04, k, 0x10, 0x20]) for k in range(12)]  # one Pololu-mode keyframe, 72 B
    checked = []
    port.send(commands, lambda: checked.append(clock()))
    # 960 B/s, 32 B in flight at most: five commands (30 B) at once; then each wait is until there is room
    # for the three commands that reach half the limit (18 B); the last one only needs room for itself.
    assert [len(d) for _t, d in raw.writes] == [30, 18, 18, 6]
    assert [t for t, _d in raw.writes] == pytest.approx([T0 + b / 960 for b in (0, 16, 34, 40)], abs=1e-12)
    assert b''.join(d for _t, d in raw.writes) == b''.join(commands)
    assert port.bytes_written == 72 and port.writes == 4 and len(clock.slept) == 3
    # between() comes before every write and every wait: that is where a newer command cuts in
    assert checked == pytest.approx([T0 + b / 960 for b in (0, 0, 16, 16, 34, 34, 40)], abs=1e-12)
    # the line model never had more than the limit in flight
    line_free = T0
    for t, d in raw.writes:
        assert max(0.0, line_free - t) * 960 + len(d) <= 32 + 1e-6
        line_free = max(line_free, t) + len(d) / 960


def test_send_stops_where_between_raises():
    clock = FakeClock()
    port, raw = make_port(clock, max_in_flight=32)
    commands = [bytes([0xFF, k, 0x7F]) for k in range(30)]  # 3-byte Mini SSC commands, 90 B

    def between():
        if clock() > T0:
            raise Preempted

    with pytest.raises(Preempted):
        port.send(commands, between)
    assert [len(d) for _t, d in raw.writes] == [30]  # ten commands fitted; the wait for the rest was cut
    assert port.bytes_written == 30


def test_pacing_a_command_larger_than_the_limit_waits_for_an_empty_line():
    clock = FakeClock()
    port, raw = make_port(clock, max_in_flight=4, baud=1200)  # 120 B/s
    port.write(b'123456')
    port.write(b'abcdef')
    port.write(b'xy')
    assert [t for t, _d in raw.writes] == pytest.approx([T0, T0 + 6 / 120, T0 + 10 / 120], abs=1e-12)


def test_port_failures_raise_link_down():
    clock = FakeClock()
    port, raw = make_port(clock, max_in_flight=32)
    raw.fail = True
    with pytest.raises(LinkDown, match='vanished'):
        port.write(b'\xff\x00\x00')
    with pytest.raises(LinkDown, match='disconnected'):
        port.read()
    port.close()
    assert not port.is_open
    with pytest.raises(LinkDown, match='closed'):
        port.read()


class FakePlayback:
    """The link side of a MovePlayer on a fake clock: paced writes, scheduled events during waits."""

    def __init__(self, clock: FakeClock, port: PacedPort) -> None:
        self.clock = clock
        self.port = port
        self.events: list[tuple[float, object]] = []  # (time, callable), sorted
        self.reports: list[tuple[float, dict]] = []
        self.counts: dict[str, int] = {}
        self.preempt_at = float('inf')

    def at(self, t: float, fn) -> None:
        self.events.append((t, fn))
        self.events.sort(key=lambda e: e[0])

    def send(self, commands, *, preempt: bool = True) -> None:
        self.port.send(commands, self.check_preempt if preempt else lambda: None)

    def check_preempt(self) -> None:
        if self.clock() >= self.preempt_at:
            raise Preempted

    def keyframes_left(self, n: int) -> None:
        self.left = n

    def wait_until(self, deadline: float) -> None:
        while self.events and self.events[0][0] <= deadline:
            t, fn = self.events.pop(0)
            self.clock.t = max(self.clock.t, t)
            fn()
        self.clock.t = max(self.clock.t, deadline)
        self.check_preempt()

    def report(self, *, publish: bool = True, count: str = '', **changes) -> None:
        if count:
            self.counts[count] = self.counts.get(count, 0) + 1
        if publish:
            self.reports.append((self.clock(), dict(changes, count=count)))


@pytest.fixture(scope='module')
def frames():
    robot = load_robots(config_file('robots.yaml')).require(1)  # robot4l, Pololu mode: 72 B per 80 ms keyframe
    return {n: encode_frames(robot.protocol, to_servo_poses(m, robot)) for n, m in load_moves_for(robot.kind).items()}


def make_player(frames, clock: FakeClock, *, max_silence: float = 0.0, watchdog_timeout: float = 0.0,
                baud: int = 9600) -> tuple[MovePlayer, FakePlayback, RecordingPort]:
    port, raw = make_port(clock, max_in_flight=32, baud=baud)
    player = MovePlayer(1, frames, watchdog_timeout=watchdog_timeout, max_silence=max_silence, clock=clock)
    return player, FakePlayback(clock, port), raw


def walking_frames_sent(raw: RecordingPort, frames) -> int:
    stand = b''.join(frames['stand'][0].commands)
    data = b''.join(d for _t, d in raw.writes)
    walking = data[:-len(stand)] if data.endswith(stand) else data
    assert len(walking) % 72 == 0
    return len(walking) // 72


def test_silence_watchdog_stops_at_the_first_keyframe_past_the_deadline(frames):
    clock = FakeClock()
    player, io, raw = make_player(frames, clock, max_silence=2.03)
    player.play(Motion(1, 5, 7, T0), io)
    # Keyframes start every 80 ms; the one at 2.08 s is the first past max(2.03 s, one cycle 1.92 s).
    assert walking_frames_sent(raw, frames) == 26
    stop_t, stop = next((t, r) for t, r in io.reports if r['count'] == 'watchdog_stops')
    assert stop_t == pytest.approx(T0 + 26 * 0.08)
    assert 'no motion command or keep-alive for 2.1 s' in stop['last_error'] and stop['busy'] is False
    stand = b''.join(frames['stand'][0].commands)
    assert b''.join(d for _t, d in raw.writes).endswith(stand)
    assert io.counts == {'watchdog_stops': 1}
    # The move is over: a keep-alive for it now is a late one, and never replays it.
    assert player.keep_alive(Motion(1, 5, 7, clock()), None) is Verdict.LATE


def test_silence_never_cuts_the_first_cycle(frames):
    clock = FakeClock()
    player, io, raw = make_player(frames, clock, max_silence=0.5)
    player.play(Motion(1, 1, 3, T0), io)
    assert walking_frames_sent(raw, frames) == 24 and not io.counts
    assert io.reports[-1][1]['steps_done'] == 1 and io.reports[-1][1]['busy'] is False


def test_keepalives_refresh_the_silence_watchdog(frames):
    clock = FakeClock()
    player, io, raw = make_player(frames, clock, max_silence=1.0)
    verdicts = []
    for k in range(1, 11):  # every 0.9 s during the 9.6 s of five cycles
        io.at(T0 + 0.9 * k, lambda: verdicts.append(player.keep_alive(Motion(1, 5, 7, clock()), None)))
    player.play(Motion(1, 5, 7, T0), io)
    assert verdicts == [Verdict.KEEPALIVE] * 10
    assert walking_frames_sent(raw, frames) == 5 * 24 and not io.counts
    assert [r['steps_done'] for _t, r in io.reports if 'steps_done' in r] == [0, 1, 2, 3, 4, 5]
    end = clock()
    assert player.keep_alive(Motion(1, 5, 7, end), None) is Verdict.LATE
    clock.t = end + 1.01  # past the stale window (max_silence): the number counts as a new command again
    assert player.keep_alive(Motion(1, 5, 7, clock()), None) is Verdict.COMMAND


def test_keepalives_stop_then_the_watchdog_fires_max_silence_after_the_last(frames):
    clock = FakeClock()
    player, io, raw = make_player(frames, clock, max_silence=1.0)
    for t in (0.9, 1.8, 2.46):
        io.at(T0 + t, lambda: player.keep_alive(Motion(1, 10, 4, clock()), None))
    player.play(Motion(1, 10, 4, T0), io)
    stop_t = next(t for t, r in io.reports if r['count'] == 'watchdog_stops')
    # Last keep-alive at 2.46 s: the first keyframe past 3.46 s starts at 3.52 s.
    assert stop_t == pytest.approx(T0 + 44 * 0.08)
    assert walking_frames_sent(raw, frames) == 44


def test_overrun_watchdog_on_a_slow_line(frames):
    clock = FakeClock()
    # 1200 baud: a 72-byte keyframe needs 0.6 s instead of 0.08 s, so one step overruns 1.92 s + 0.2 s.
    player, io, raw = make_player(frames, clock, watchdog_timeout=0.2, baud=1200)
    player.play(Motion(1, 1, 3, T0), io)
    stop_t, stop = next((t, r) for t, r in io.reports if r['count'] == 'watchdog_stops')
    assert 'still walking' in stop['last_error'] and 'expected 1.9 s' in stop['last_error']
    # Checked at each keyframe's start; a keyframe takes about 0.6 s on this line.
    assert T0 + 2.12 < stop_t <= T0 + 2.12 + 0.61
    n = walking_frames_sent(raw, frames)
    assert 3 <= n < 24  # cut long before the end of the cycle


def test_watchdog_rules_on_plain_numbers():
    w = Watchdog(Motion(1, 2, 9), received=10.0, started=10.5, cycle=1.92, timeout=0.2, max_silence=0.0)
    assert w.reason(14.0) == ''  # 10 + 2 x 1.92 + 0.2 = 14.04
    assert 'still walking 4.1 s after command 9 (expected 3.8 s)' in w.reason(14.1)
    w = Watchdog(Motion(1, 9, 9), received=10.0, started=10.5, cycle=1.92, timeout=0.0, max_silence=1.0)
    assert w.reason(12.41) == '' and 'for 2.4 s' in w.reason(12.43)  # never before the first cycle's end
    w.heard(12.3)
    assert w.reason(13.3) == '' and w.reason(13.31) != ''
    # A first cycle played late (a loaded machine) is still never cut by silence; overrun still applies.
    w = Watchdog(Motion(1, 1, 9), received=10.0, started=10.5, cycle=1.92, timeout=1.0, max_silence=1.0)
    assert w.reason(12.6, first_cycle=True) == '' and 'for 2.6 s' in w.reason(12.6)
    assert 'still walking' in w.reason(13.0, first_cycle=True)


def test_preemption_between_whole_commands(frames):
    clock = FakeClock()
    player, io, raw = make_player(frames, clock)
    io.preempt_at = T0 + 0.5
    player.play(Motion(1, 3, 2, T0), io)
    assert io.counts == {'preempted': 1}
    assert all(len(d) % 6 == 0 for _t, d in raw.writes)  # runs of whole Pololu commands
    dec = protocols.make_decoder('pololu')
    dec.feed(b''.join(d for _t, d in raw.writes))
    assert dec.errors == 0
    # The request is seen before the next write (also when it comes during a pacing wait): nothing follows it.
    assert sum(len(d) for t, d in raw.writes if t >= T0 + 0.5) == 0
    assert sum(len(d) for _t, d in raw.writes) < 7 * 72
    assert player.keep_alive(Motion(1, 3, 2, clock()), None) is Verdict.LATE
