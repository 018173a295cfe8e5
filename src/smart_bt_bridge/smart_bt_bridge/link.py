"""One robot's serial link (no ROS): a writer thread that plays basic moves, paced to the baud rate.

:class:`SerialLink` runs one robot's writer thread and puts together the
parts that do the work:

- :class:`smart_bt_bridge.port.PacedPort`: port I/O (opened with
  ``serial.serial_for_url`` — ``/dev/rfcomm0``, ``/dev/ttyUSB0``,
  ``socket://host:port``, ``loop://``) and byte pacing to the line rate;
- :class:`smart_bt_bridge.command_queue.CommandQueue`: the bounded queue of
  waiting commands and every wait of the writer thread (pacing, keyframe
  holds, backoff), so a new command or :meth:`SerialLink.close` ends a wait
  at once;
- :class:`smart_bt_bridge.player.MovePlayer`: move playback, the watchdog and
  keep-alives (the rule is :func:`smart_common.motion.classify`);
- :class:`smart_bt_bridge.status.LinkStatus`: the state snapshot
  (:class:`smart_common.records.LinkState`) and its counters;
- :class:`Backoff`: when to try the port again after a failure.

The link itself connects (the AT script), reconnects and hands commands from
the queue to the player. The node calls :meth:`SerialLink.submit` from its
executor thread; the writer thread calls the ``on_change`` callback with a
:class:`~smart_common.records.LinkState` after every change (the node hands
it over to its executor).

Behaviour:

- **Moves.** A walking :class:`Motion` plays its basic move ``steps`` times
  (one gait cycle per step); STOP (or steps = 0) sends the stand pose once.
  Keyframe k's servo commands are written from its start, as the line takes
  them; the next keyframe starts ``duration`` later, or as soon as the line has
  room if the bytes take longer.
- **Pacing.** The line carries ``baud / 10`` bytes/s (8N1). The writer keeps a
  model of the bytes still in transit and never has more than
  ``max_in_flight_bytes`` in flight. It writes every run of whole servo
  commands that fits in one write, and when the next one does not fit it
  waits for room for half the limit (fewer, larger writes: each wake-up and
  write costs CPU); a command larger than the limit waits for an empty line.
  Servo commands are never cut.
- **Preemption.** A new command (STOP or a motion) preempts the running one
  before the next write of servo commands (it also ends a pacing wait): the
  first byte of the stop pose is on the wire after at most the bytes already
  in flight (< one keyframe).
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

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
import threading
import time
from typing import Any

import serial

from smart_common.motion import Verdict
from smart_common.moves import ServoPose
from smart_common.records import LinkState

from .command_queue import CommandQueue
from .player import Motion, MovePlayer, encode_frames
from .port import LinkDown, PacedPort
from .status import LinkStatus

__all__ = ['Backoff', 'LinkOptions', 'LinkState', 'Motion', 'SerialLink', 'encode_frames']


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


class Backoff:
    """Waits between attempts to open a failed port: from ``low`` doubling up to ``high``.

    A port that stayed open for at least twice ``high`` starts again from
    ``low`` when it fails; one that fails right after opening keeps backing off
    (no busy loop on a port that opens but fails).
    """

    def __init__(self, low: float, high: float, clock: Callable[[], float]) -> None:
        self.low, self.high = low, high
        self._clock = clock
        self._next = low
        self._opened_at = -float('inf')

    def opened(self) -> None:
        self._opened_at = self._clock()

    def failed(self) -> float:
        """The wait before the next attempt (and the one after doubles)."""
        wait = self._next
        self._next = min(self._next * 2.0, self.high)
        return wait

    def lost(self) -> float:
        """The port failed after it was open: the wait before reopening it."""
        if self._clock() - self._opened_at >= 2.0 * self.high:
            self._next = self.low
        return self.failed()


class _WriterIO:
    """The link as the player sees it (:class:`smart_bt_bridge.player.Playback`), on the writer thread."""

    def __init__(self, link: SerialLink) -> None:
        self._port = link._port
        self._queue = link._queue
        self._status = link._status
        self._poll = link.options.poll_interval
        self._poll_input = link._poll_input
        queue = self._queue
        self._preemptible = queue.check
        self._closing_only = lambda: queue.check(preempt=False)

    def send(self, commands: Sequence[bytes], *, preempt: bool = True) -> None:
        self._port.send(commands, self._preemptible if preempt else self._closing_only)

    def wait_until(self, deadline: float) -> None:
        self._queue.wait_until(deadline, self._poll, self._poll_input)

    def report(self, *, publish: bool = True, count: str = '', **changes: Any) -> None:
        self._status.change(publish=publish, count=count, **changes)

    def keyframes_left(self, n: int) -> None:
        self._status.keyframes_left(n)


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
        self.options = opts = options or LinkOptions()
        self._log = log or (lambda _level, _msg: None)
        self._clock = clock
        frames = {name: encode_frames(protocol, poses) for name, poses in moves.items()}
        self._player = MovePlayer(robot_id, frames, watchdog_timeout=opts.watchdog_timeout,
                                  max_silence=opts.max_silence, clock=clock, log=self._log)
        self._queue = CommandQueue(opts.queue_size, clock)
        self._port = PacedPort(url, baud, max_in_flight_bytes=opts.max_in_flight_bytes,
                               write_timeout=opts.write_timeout, clock=clock, sleep=self._queue.pause,
                               opener=opener)
        self.rate = self._port.rate  # bytes per second on an 8N1 line
        clamped = sum(len(p.clamped) for poses in moves.values() for p in poses)
        self._status = LinkStatus(robot_id, bytes_sent=lambda: self._port.bytes_written, clamped=clamped,
                                  on_change=on_change)
        self._backoff = Backoff(opts.reconnect_min, opts.reconnect_max, clock)
        self._at_script = tuple(at_script)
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
        self._queue.close()
        if self._thread.is_alive():
            self._thread.join(timeout)
        self._port.close()

    def state(self) -> LinkState:
        """The current state snapshot."""
        return self._status.snapshot()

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
        if not self._status.connected:
            state = self._status.change(count='refused')
            return False, f'link to robot {self.robot_id} is down ({state.last_error or "not connected"})'
        verdict, superseded = self._queue.offer(motion, lambda queued: self._player.keep_alive(motion, queued))
        if verdict is not Verdict.COMMAND:
            self._status.add('keepalives')
            return True, Verdict.LATE.value if verdict is Verdict.LATE else Verdict.KEEPALIVE.value
        if superseded:
            self._status.add('superseded')
        return True, ''

    # ------------------------------------------------------------- port
    def _open(self) -> None:
        """Open the port and send the AT script (LinkDown, or the opener's exception, when it fails)."""
        self._port.open()
        reconnects = self._status.snapshot().reconnects + (1 if self._ever_connected else 0)
        self._ever_connected = True
        self._status.change(connected=True, reconnects=reconnects)
        self._log('info', f'robot {self.robot_id}: link {self.url} open')
        for line in self._at_script:
            self._port.send((line.encode('ascii', errors='replace') + b'\r',),
                            lambda: self._queue.check(preempt=False))
            self._queue.wait_until(self._clock() + self.options.at_guard, self.options.poll_interval,
                                   self._poll_input, preempt=False)
            self._poll_input()

    def _connect(self) -> bool:
        """Open the port if it is closed; False (after the backoff wait) when it cannot be opened now."""
        if self._port.is_open:
            return True
        try:
            self._open()
        except LinkDown as err:
            if self._queue.closing:
                return False
            self._link_lost(err)
            self._queue.rest(self._backoff.failed())
            return False
        except Exception as err:  # any open failure means "retry later"
            wait = self._backoff.failed()
            self._status.change(connected=False, last_error=f'{type(err).__name__}: {err}')
            self._log('warn', f'robot {self.robot_id}: cannot open {self.url}: {err}; retry in {wait:.1f} s')
            self._queue.rest(wait)
            return False
        self._backoff.opened()
        return True

    def _link_lost(self, err: BaseException) -> None:
        self._port.close()
        dropped = self._queue.drop_all()
        self._status.change(connected=False, busy=False, queue_depth=0, last_error=f'{type(err).__name__}: {err}')
        self._log('warn', f'robot {self.robot_id}: link {self.url} lost ({err}); {dropped} queued command(s) dropped')

    def _poll_input(self) -> None:
        """Read whatever the controller sent (and notice EOF: a closed socket)."""
        data = self._port.read()
        if data:
            self._status.add('bytes_received', len(data))
            self._status.change()

    # ------------------------------------------------------------ thread
    def _run(self) -> None:
        while not self._queue.closing:
            if not self._connect():
                continue
            try:
                motion, older = self._queue.take(self.options.poll_interval)
                if older:
                    self._status.add('superseded', older)
                if motion is None:
                    self._poll_input()
                else:
                    self._player.play(motion, self._io)
            except LinkDown as err:
                if self._queue.closing:
                    return
                self._link_lost(err)
                self._queue.rest(self._backoff.lost())
