"""One robot's serial link (no ROS): a writer thread that plays basic moves, paced to the baud rate.

:class:`SerialLink` owns one robot's bounded command queue and its writer
thread, and puts together the two parts that do the work:

- :class:`smart_bt_bridge.port.PacedPort`: port I/O (opened with
  ``serial.serial_for_url`` — ``/dev/rfcomm0``, ``/dev/ttyUSB0``,
  ``socket://host:port``, ``loop://``) and byte pacing to the line rate;
- :class:`smart_bt_bridge.player.MovePlayer`: move playback, the watchdog and
  keep-alives (the rule is :func:`smart_common.motion.classify`).

The link itself does the queue, preemption, the AT script, reconnects and the
state. The node calls :meth:`SerialLink.submit` from its executor thread; the
writer thread calls the ``on_change`` callback with a :class:`LinkState` after
every change (the node hands it over to its executor). Every wait of the
writer thread (pacing, keyframe holds, backoff) is a wait on the link's
condition variable, so :meth:`SerialLink.close` ends it at once.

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
from dataclasses import dataclass, replace
import threading
import time
from typing import Any

import serial

from smart_common.motion import STOP, Verdict
from smart_common.moves import ServoPose

from .player import Motion, MovePlayer, Preempted, encode_frames
from .port import LinkDown, PacedPort

__all__ = ['STOP', 'LinkOptions', 'LinkState', 'Motion', 'SerialLink', 'encode_frames']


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


class _WriterIO:
    """The link as the player sees it (:class:`smart_bt_bridge.player.Playback`), on the writer thread."""

    def __init__(self, link: SerialLink) -> None:
        self._link = link

    def write(self, data: bytes) -> None:
        self._link._write(data)

    def check_preempt(self) -> None:
        self._link._check_preempt()

    def wait_until(self, deadline: float) -> None:
        self._link._wait_until(deadline)

    def report(self, *, publish: bool = True, count: str = '', **changes: Any) -> None:
        self._link._report(publish, count, changes)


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
        self._log = log or (lambda _level, _msg: None)
        self._clock = clock
        frames = {name: encode_frames(protocol, poses) for name, poses in moves.items()}
        self._player = MovePlayer(robot_id, frames, watchdog_timeout=self.options.watchdog_timeout,
                                  max_silence=self.options.max_silence, clock=clock, log=self._log)
        self._port = PacedPort(url, baud, max_in_flight_bytes=self.options.max_in_flight_bytes,
                               write_timeout=self.options.write_timeout, clock=clock, sleep=self._pause,
                               opener=opener)
        self.rate = self._port.rate  # bytes per second on an 8N1 line
        clamped = sum(len(p.clamped) for poses in moves.values() for p in poses)
        self._at_script = tuple(at_script)
        self._on_change = on_change or (lambda _s: None)
        self._cv = threading.Condition()
        self._pending: deque[Motion] = deque()
        self._closing = False
        self._state = LinkState(robot_id, clamped=clamped)
        # Bytes written: counted here by the writer thread, put into the state when one is read or
        # published (a dataclasses.replace per write was a quarter of the bridge's CPU at 40 robots).
        self._sent = 0
        self._io = _WriterIO(self)
        self._thread = threading.Thread(target=self._run, name=f'bt_link_{robot_id}', daemon=True)
        self._ever_connected = False

    # ------------------------------------------------------------- public
    @property
    def write_log(self) -> Callable[[float, bytes], None] | None:
        """Hook for benchmarks: called with (time, bytes) per write."""
        return self._port.write_log

    @write_log.setter
    def write_log(self, hook: Callable[[float, bytes], None] | None) -> None:
        self._port.write_log = hook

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
        self._port.close()

    def state(self) -> LinkState:
        """The current state snapshot."""
        with self._cv:
            return self._changed()

    def _changed(self, **changes: Any) -> LinkState:
        """The state with ``changes`` and the bytes written so far, kept as the state (the caller holds ``_cv``)."""
        if changes or self._state.bytes_sent != self._sent:
            self._state = replace(self._state, bytes_sent=self._sent, **changes)
        return self._state

    def cycle_time(self, primitive: int) -> float:
        """Duration (s) of one step of ``primitive``."""
        return self._player.cycle_time(primitive)

    def submit(self, motion: Motion) -> tuple[bool, str]:
        """Queue a command; (False, reason) when the link is down or the primitive is unknown.

        A keep-alive (see the module docstring) is not queued: it returns
        ``(True, 'keep-alive')`` when it refreshed the move being played or
        queued, ``(True, 'keep-alive for an ended move')`` when it was dropped.
        """
        why = self._player.can_play(motion)
        if why:
            return False, why
        with self._cv:
            if not self._state.connected:
                state = self._changed(refused=self._state.refused + 1)
                accepted = False
            else:
                queued = self._pending[-1].sequence if self._pending else None
                verdict = self._player.keep_alive(motion, queued)
                if verdict is not Verdict.COMMAND:
                    self._state = replace(self._state, keepalives=self._state.keepalives + 1)
                    return True, Verdict.LATE.value if verdict is Verdict.LATE else Verdict.KEEPALIVE.value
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

    # ------------------------------------------------------------ state
    def _update(self, **changes: Any) -> None:
        with self._cv:
            state = self._changed(**changes)
        self._on_change(state)

    def _report(self, publish: bool, count: str, changes: dict[str, Any]) -> None:
        with self._cv:
            if count:
                changes[count] = getattr(self._state, count) + 1
            state = self._changed(**changes)
        if publish:
            self._on_change(state)

    # ------------------------------------------------------------- port
    def _open(self) -> None:
        self._port.open()
        reconnects = self._state.reconnects + (1 if self._ever_connected else 0)
        self._ever_connected = True
        self._update(connected=True, reconnects=reconnects)
        self._log('info', f'robot {self.robot_id}: link {self.url} open')
        for line in self._at_script:
            self._write(line.encode('ascii', errors='replace') + b'\r')
            self._wait_until(self._clock() + self.options.at_guard, preempt=False)
            self._poll_input()

    def _link_lost(self, err: BaseException) -> None:
        self._port.close()
        with self._cv:
            dropped = len(self._pending)
            self._pending.clear()
        self._update(connected=False, busy=False, queue_depth=0, last_error=f'{type(err).__name__}: {err}')
        self._log('warn', f'robot {self.robot_id}: link {self.url} lost ({err}); {dropped} queued command(s) dropped')

    def _poll_input(self) -> None:
        """Read whatever the controller sent (and notice EOF: a closed socket)."""
        data = self._port.read()
        if data:
            self._update(bytes_received=self._state.bytes_received + len(data))

    def _write(self, data: bytes) -> None:
        """Write one atomic command once the line has room for it."""
        self._port.write(data)
        self._sent += len(data)  # this thread only; an int is read whole by the others

    # ----------------------------------------------------------- waits
    def _pause(self, seconds: float) -> None:
        """The port's pacing wait: interrupted (LinkDown) when the link closes."""
        with self._cv:
            if self._closing:
                raise LinkDown('closing')
            self._cv.wait(seconds)

    def _wait_until(self, deadline: float, preempt: bool = True) -> None:
        """Wait until ``deadline`` polling the input; raise Preempted as soon as a command waits."""
        while True:
            with self._cv:
                if self._closing:
                    raise LinkDown('closing')
                if preempt and self._pending:
                    raise Preempted
                left = deadline - self._clock()
                if left <= 0:
                    return
                self._cv.wait(min(left, self.options.poll_interval))
            self._poll_input()

    def _check_preempt(self) -> None:
        with self._cv:
            if self._closing:
                raise LinkDown('closing')
            if self._pending:
                raise Preempted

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
            if not self._port.is_open:
                try:
                    self._open()
                    opened_at = self._clock()
                except LinkDown as err:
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
                    self._player.play(motion, self._io)
            except LinkDown as err:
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
