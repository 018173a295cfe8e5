"""One robot's serial link (no ROS): a writer thread that plays basic moves, paced to the baud rate.

:class:`SerialLink` owns the port of one robot (opened with
``serial.serial_for_url`` — ``/dev/rfcomm0``, ``/dev/ttyUSB0``, ``socket://host:port``,
``loop://``), a bounded command queue and one writer thread. The node calls
:meth:`SerialLink.submit` from its executor thread; the writer thread calls the
``on_change`` callback with a :class:`LinkState` after every change (the node
hands it over to its executor).

Behaviour:

- **Moves.** A walking :class:`Motion` plays its basic move ``steps`` times
  (one gait cycle per step); STOP (or steps = 0) sends the stand pose once.
  Keyframe k's servo commands are written at its start; the next keyframe starts
  ``duration`` later, or as soon as the line has room if the bytes take longer.
- **Pacing.** The line carries ``baud / 10`` bytes/s (8N1). The writer keeps a
  model of the bytes still in transit and never has more than
  ``max_in_flight_bytes`` in flight (a whole atomic servo command is written at
  once; a larger command waits for an empty line). Servo commands are never cut.
- **Preemption.** A new command (STOP or a motion) preempts the running one
  between two servo commands: the first byte of the stop pose is on the wire
  after at most the in-flight bytes plus one command (< one keyframe).
  The queue is bounded (``queue_size``); when several commands wait, the
  newest wins and the older ones count as superseded.
- **Watchdog.** A walking robot is stopped (stand pose, ``last_error``
  ``watchdog: ...``) when it is still walking ``watchdog_timeout`` s after the
  expected end of its command (receipt + steps x cycle time): the motion
  stream has stalled (a slow or flapping link). With ``max_silence`` > 0 it is
  also stopped when no command *and no keep-alive* came for ``max_silence`` s
  while walking; the first gait cycle of a move is never cut by this rule (a
  one-step command needs no refresh even when a cycle is longer than
  ``max_silence``), so silence only counts from ``max(last command or
  keep-alive + max_silence, move start + one cycle)``.
- **Keep-alives.** A walking command (primitive != STOP, steps > 0) whose
  sequence (!= 0) equals that of the move being played (or waiting in the
  queue) is a keep-alive: it refreshes the silence watchdog and neither
  preempts nor restarts the move. One with the sequence of the last move that
  already ended (finished, preempted or stopped) less than ``max_silence`` s
  ago (3 s when off) is dropped, so a late keep-alive never replays a finished
  move; later than that it is a new command (a restarted publisher may reuse
  the number). Sequence 0, STOP and any other sequence keep the preempting
  semantics.
- **Connect / reconnect.** On connect the optional AT script is sent (each
  line + CR, ``at_guard`` s apart). A port that fails (open error, write error,
  EOF on read — the input is polled every ``poll_interval`` s) is closed and
  reopened with exponential backoff from ``reconnect_min`` to ``reconnect_max``
  s. While it is down, :meth:`submit` refuses motions (counted in ``refused``);
  a move running when the link drops is abandoned (busy false).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Mapping, Sequence
import contextlib
from dataclasses import dataclass, replace
import threading
import time
from typing import Any

import serial

from smart_common import protocols
from smart_common.enums import Primitive
from smart_common.gait import PRIMITIVE_CODES, STAND
from smart_common.moves import ServoPose

STOP = int(Primitive.STOP)


@dataclass(frozen=True)
class Motion:
    """A command for one robot: primitive (MotionCommand constants), steps, sequence, receipt time."""

    primitive: int
    steps: int
    sequence: int = 0
    received: float = 0.0


@dataclass(frozen=True)
class LinkOptions:
    """Tunables of a link (node parameters; see docs/bt_bridge.md)."""

    max_in_flight_bytes: int = 32
    reconnect_min: float = 0.5
    reconnect_max: float = 2.0
    watchdog_timeout: float = 4.0
    max_silence: float = 0.0
    at_guard: float = 0.1
    poll_interval: float = 0.1
    queue_size: int = 4
    write_timeout: float = 2.0


@dataclass(frozen=True)
class LinkState:
    """Snapshot of a link, as published in smart_msgs/RobotLink (plus a few counters for diagnostics)."""

    robot_id: int
    connected: bool = False
    sequence: int = 0
    primitive: int = STOP
    steps_done: int = 0
    steps_total: int = 0
    busy: bool = False
    queue_depth: int = 0
    bytes_sent: int = 0
    reconnects: int = 0
    refused: int = 0
    last_error: str = ''
    bytes_received: int = 0
    watchdog_stops: int = 0
    preempted: int = 0
    superseded: int = 0
    clamped: int = 0
    keepalives: int = 0


@dataclass(frozen=True)
class _Frame:
    duration: float
    commands: tuple[bytes, ...]

    @property
    def size(self) -> int:
        return sum(len(c) for c in self.commands)


class _LinkDown(Exception):
    """The port failed; the writer reconnects."""


class _Preempted(Exception):
    """A new command is waiting."""


def encode_frames(protocol: str, poses: Sequence[ServoPose]) -> list[_Frame]:
    """Basic-move poses as atomic wire commands per keyframe."""
    return [_Frame(p.duration, tuple(protocols.encode_pose_commands(protocol, p.values))) for p in poses]


class SerialLink:
    """The serial link and writer thread of one robot (see the module docstring)."""

    def __init__(
        self,
        robot_id: int,
        url: str,
        baud: int,
        protocol: str,
        moves: Mapping[str, Sequence[ServoPose]],
        *,
        at_script: Sequence[str] = (),
        options: LinkOptions | None = None,
        on_change: Callable[[LinkState], None] | None = None,
        log: Callable[[str, str], None] | None = None,
        opener: Callable[..., Any] = serial.serial_for_url,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.robot_id = robot_id
        self.url = url
        self.baud = baud
        self.protocol = protocol
        self.options = options or LinkOptions()
        self._frames = {name: encode_frames(protocol, poses) for name, poses in moves.items()}
        if STAND not in self._frames:
            raise ValueError(f'robot {robot_id}: moves lack the {STAND!r} pose')
        self._clamped = sum(len(p.clamped) for poses in moves.values() for p in poses)
        self._at_script = tuple(at_script)
        self._on_change = on_change or (lambda _s: None)
        self._log = log or (lambda _level, _msg: None)
        self._opener = opener
        self._clock = clock
        self.rate = baud / 10.0  # bytes per second on an 8N1 line
        self._cv = threading.Condition()
        self._pending: deque[Motion] = deque()
        self._closing = False
        self._state = LinkState(robot_id, clamped=self._clamped)
        self._port: Any = None
        self._line_free = 0.0
        self._remaining_frames = 0
        self._walk_seq = 0  # sequence of the last walking move started (0 = none): keep-alives match it
        self._walk_busy = False  # that move is still playing
        self._heard_at = 0.0  # last command or keep-alive for that move (clock time)
        self._walk_ended_at = 0.0  # when that move ended (clock time)
        self._thread = threading.Thread(target=self._run, name=f'bt_link_{robot_id}', daemon=True)
        self._ever_connected = False
        self.write_log: Callable[[float, bytes], None] | None = None  # hook for benchmarks: (time, bytes) per write

    # ------------------------------------------------------------- public
    def start(self) -> None:
        """Start the writer thread (it opens the port)."""
        self._thread.start()

    def close(self, timeout: float = 2.0) -> None:
        """Stop the writer thread and close the port."""
        with self._cv:
            self._closing = True
            self._cv.notify_all()
        if self._thread.is_alive():
            self._thread.join(timeout)
        self._close_port()

    def state(self) -> LinkState:
        """The current state snapshot."""
        with self._cv:
            return self._state

    def cycle_time(self, primitive: int) -> float:
        """Duration (s) of one step of ``primitive``."""
        name = PRIMITIVE_CODES.get(primitive, STAND)
        return sum(f.duration for f in self._frames.get(name, self._frames[STAND]))

    def submit(self, motion: Motion) -> tuple[bool, str]:
        """Queue a command; (False, reason) when the link is down or the primitive is unknown.

        A keep-alive (see the module docstring) is not queued: it returns
        ``(True, 'keep-alive')`` when it refreshed the move being played or
        queued, ``(True, 'keep-alive for an ended move')`` when it was dropped.
        """
        if motion.primitive != STOP and motion.primitive not in PRIMITIVE_CODES:
            return False, f'unknown primitive {motion.primitive}'
        if motion.primitive != STOP and motion.steps > 0 and PRIMITIVE_CODES[motion.primitive] not in self._frames:
            return False, f'no basic move for {PRIMITIVE_CODES[motion.primitive]}'
        with self._cv:
            if not self._state.connected:
                self._state = replace(self._state, refused=self._state.refused + 1)
                state = self._state
                accepted = False
            elif (kept := self._keep_alive_locked(motion)) is not None:
                return True, kept
            else:
                if len(self._pending) >= self.options.queue_size:
                    self._pending.popleft()
                    self._state = replace(self._state, superseded=self._state.superseded + 1)
                self._pending.append(motion)
                self._cv.notify_all()
                accepted = True
        if not accepted:
            self._on_change(state)
            return False, f'link to robot {self.robot_id} is down ({state.last_error or "not connected"})'
        return True, ''

    def _keep_alive_locked(self, motion: Motion) -> str | None:
        """Under ``_cv``: handle ``motion`` as a keep-alive if it is one (return the outcome), else None."""
        if motion.sequence == 0 or motion.primitive == STOP or motion.steps <= 0:
            return None
        if self._pending and self._pending[-1].sequence == motion.sequence:
            outcome = 'keep-alive'  # the move waits to start; it keeps its own receipt time
        elif motion.sequence != self._walk_seq:
            return None
        elif self._walk_busy and not self._pending:
            self._heard_at = motion.received or self._clock()
            outcome = 'keep-alive'
        elif self._pending or self._clock() - self._walk_ended_at <= self._stale_window():
            # The move ended a moment ago (or another command is about to preempt it): never replay it.
            outcome = 'keep-alive for an ended move'
        else:
            return None  # long after: a new command that reuses the number (e.g. a restarted publisher)
        self._state = replace(self._state, keepalives=self._state.keepalives + 1)
        return outcome

    def _stale_window(self) -> float:
        """How long after a move ended a command with its sequence still counts as a late keep-alive (s)."""
        return self.options.max_silence if self.options.max_silence > 0 else 3.0

    # ------------------------------------------------------------ state
    def _update(self, **changes: Any) -> None:
        with self._cv:
            self._state = replace(self._state, **changes)
            state = self._state
        self._on_change(state)

    # ------------------------------------------------------------- port
    def _open(self) -> None:
        port = self._opener(self.url, baudrate=self.baud, timeout=0, write_timeout=self.options.write_timeout)
        self._port = port
        self._line_free = self._clock()
        reconnects = self._state.reconnects + (1 if self._ever_connected else 0)
        self._ever_connected = True
        self._update(connected=True, reconnects=reconnects)
        self._log('info', f'robot {self.robot_id}: link {self.url} open')
        for line in self._at_script:
            self._write(line.encode('ascii', errors='replace') + b'\r')
            self._sleep_interruptible(self.options.at_guard, preempt=False)
            self._poll_input()

    def _close_port(self) -> None:
        port, self._port = self._port, None
        if port is not None:
            with contextlib.suppress(Exception):  # closing a broken port may fail in many ways
                port.close()

    def _link_lost(self, err: BaseException) -> None:
        self._close_port()
        with self._cv:
            dropped = len(self._pending)
            self._pending.clear()
        self._remaining_frames = 0
        self._update(connected=False, busy=False, queue_depth=0, last_error=f'{type(err).__name__}: {err}')
        self._log('warn', f'robot {self.robot_id}: link {self.url} lost ({err}); {dropped} queued command(s) dropped')

    def _poll_input(self) -> None:
        """Read whatever the controller sent (and notice EOF: a closed socket)."""
        if self._port is None:
            raise _LinkDown('port closed')
        try:
            data = self._port.read(4096)
        except (serial.SerialException, OSError) as err:
            raise _LinkDown(str(err)) from err
        if data:
            self._update(bytes_received=self._state.bytes_received + len(data))

    def _write(self, data: bytes) -> None:
        """Write one atomic command once the line has room for it."""
        n = len(data)
        limit = self.options.max_in_flight_bytes
        while True:
            now = self._clock()
            in_flight = max(0.0, self._line_free - now) * self.rate
            if in_flight <= 1e-9 or in_flight + n <= limit:
                break
            time.sleep((in_flight + n - limit) / self.rate if n <= limit else in_flight / self.rate)
        try:
            self._port.write(data)
        except (serial.SerialException, OSError) as err:
            raise _LinkDown(str(err)) from err
        now = self._clock()
        if self.write_log is not None:
            self.write_log(now, data)
        self._line_free = max(self._line_free, now) + n / self.rate
        with self._cv:
            self._state = replace(self._state, bytes_sent=self._state.bytes_sent + n)

    # ----------------------------------------------------------- waits
    def _sleep_interruptible(self, seconds: float, preempt: bool = True) -> None:
        deadline = self._clock() + seconds
        self._wait_until(deadline, preempt)

    def _wait_until(self, deadline: float, preempt: bool = True) -> None:
        """Wait until ``deadline`` polling the input; raise _Preempted as soon as a command waits."""
        while True:
            with self._cv:
                if self._closing:
                    raise _LinkDown('closing')
                if preempt and self._pending:
                    raise _Preempted
                left = deadline - self._clock()
                if left <= 0:
                    return
                self._cv.wait(min(left, self.options.poll_interval))
            self._poll_input()

    def _check_preempt(self) -> None:
        with self._cv:
            if self._closing:
                raise _LinkDown('closing')
            if self._pending:
                raise _Preempted

    # ------------------------------------------------------------ thread
    def _backoff_wait(self, seconds: float) -> None:
        with self._cv:
            if not self._closing:
                self._cv.wait(seconds)

    def _run(self) -> None:
        backoff = self.options.reconnect_min
        opened_at = 0.0
        while True:
            with self._cv:
                if self._closing:
                    return
            if self._port is None:
                try:
                    self._open()
                    opened_at = self._clock()
                except _LinkDown as err:
                    if self._closing:
                        return
                    self._link_lost(err)
                    self._backoff_wait(backoff)
                    backoff = min(backoff * 2.0, self.options.reconnect_max)
                    continue
                except Exception as err:  # any open failure means "retry later"
                    self._update(connected=False, last_error=f'{type(err).__name__}: {err}')
                    self._log('warn', f'robot {self.robot_id}: cannot open {self.url}: {err}; retry in {backoff:.1f} s')
                    self._backoff_wait(backoff)
                    backoff = min(backoff * 2.0, self.options.reconnect_max)
                    continue
            try:
                motion = self._next_motion()
                if motion is not None:
                    self._play(motion)
            except _LinkDown as err:
                if self._closing:
                    return
                self._link_lost(err)
                # A link that was up for a while starts the backoff afresh; one that fails right
                # after opening keeps backing off (no busy loop on a port that opens but fails).
                if self._clock() - opened_at >= 2.0 * self.options.reconnect_max:
                    backoff = self.options.reconnect_min
                self._backoff_wait(backoff)
                backoff = min(backoff * 2.0, self.options.reconnect_max)

    def _next_motion(self) -> Motion | None:
        with self._cv:
            if not self._pending:
                self._cv.wait(self.options.poll_interval)
            if not self._pending:
                motion = None
            else:
                motion = self._pending.pop()
                if self._pending:
                    self._state = replace(self._state, superseded=self._state.superseded + len(self._pending))
                    self._pending.clear()
        if motion is None:
            self._poll_input()
        return motion

    def _play(self, motion: Motion) -> None:
        stop = motion.primitive == STOP or motion.steps <= 0
        if stop:
            self._update(sequence=motion.sequence, primitive=STOP, steps_done=0, steps_total=0, busy=False,
                         queue_depth=0)
            with contextlib.suppress(_Preempted):  # a newer command cuts the stand pose's hold time short
                self._send_stand()
            return
        frames = self._frames[PRIMITIVE_CODES[motion.primitive]]
        cycle = sum(f.duration for f in frames)
        received = motion.received or self._clock()
        watchdog = self.options.watchdog_timeout
        overrun_at = received + motion.steps * cycle + watchdog if watchdog > 0 else float('inf')
        max_silence = self.options.max_silence
        first_cycle_end = self._clock() + cycle  # silence never cuts the first cycle of a move
        with self._cv:
            self._walk_seq, self._walk_busy, self._heard_at = motion.sequence, True, received
        self._remaining_frames = motion.steps * len(frames)
        self._update(sequence=motion.sequence, primitive=motion.primitive, steps_done=0, steps_total=motion.steps,
                     busy=True, queue_depth=self._remaining_frames)
        try:
            for step in range(motion.steps):
                for frame in frames:
                    start = self._clock()
                    heard = self._heard_at
                    silent = max_silence > 0 and start > max(heard + max_silence, first_cycle_end)
                    if start > overrun_at or silent:
                        why = (f'watchdog: still walking {start - received:.1f} s after command {motion.sequence} '
                               f'(expected {motion.steps * cycle:.1f} s)' if start > overrun_at else
                               f'watchdog: no motion command or keep-alive for {start - heard:.1f} s while walking '
                               f'(command {motion.sequence})')
                        self._log('warn', f'robot {self.robot_id}: {why}; stopping')
                        self._remaining_frames = 0
                        self._update(busy=False, primitive=STOP, queue_depth=0, last_error=why,
                                     watchdog_stops=self._state.watchdog_stops + 1)
                        self._send_stand()
                        return
                    for cmd in frame.commands:
                        self._check_preempt()
                        self._write(cmd)
                    self._remaining_frames -= 1
                    with self._cv:
                        self._state = replace(self._state, queue_depth=self._remaining_frames)
                    self._wait_until(start + frame.duration)
                self._update(steps_done=step + 1, busy=step + 1 < motion.steps, queue_depth=self._remaining_frames)
        except _Preempted:
            self._remaining_frames = 0
            self._update(busy=False, queue_depth=0, preempted=self._state.preempted + 1)
        finally:
            with self._cv:
                self._walk_busy, self._walk_ended_at = False, self._clock()

    def _send_stand(self) -> None:
        for frame in self._frames[STAND]:
            start = self._clock()
            for cmd in frame.commands:
                self._write(cmd)
            self._update()  # publish bytes_sent once the stop pose is out
            self._wait_until(start + frame.duration)
