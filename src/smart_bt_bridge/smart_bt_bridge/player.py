"""Move playback, watchdog and keep-alives of one serial link (no ROS, no threads of its own).

:class:`MovePlayer` plays a :class:`Motion` on the link's writer thread: a
walking motion plays its basic move ``steps`` times (keyframe k's servo
commands at its start, the next keyframe ``duration`` later or when the line
has room), STOP (or steps = 0) the stand pose once. Between two writes of
whole servo commands the link checks whether a newer command waits
(:class:`Preempted`). The link
is reached through the small :class:`Playback` interface, so a fake one with a
fake clock drives the player in tests.

:class:`Watchdog` decides when a walking move is stopped: still walking
``watchdog_timeout`` s after its expected end (receipt + steps x cycle), or
silent (no command or keep-alive) past
:func:`smart_common.motion.silence_deadline`. Keep-alives are classified by
:func:`smart_common.motion.classify` against the player's last walking move.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
import contextlib
from dataclasses import dataclass
import math
import threading
from typing import Protocol

from smart_common import protocols
from smart_common.gait import PRIMITIVE_CODES, STAND
from smart_common.motion import STOP, LastMove, Verdict, classify, is_walking, silence_deadline, stale_window
from smart_common.moves import ServoPose


@dataclass(frozen=True)
class Motion:
    """A command for one robot: primitive (MotionCommand constants), steps, sequence, receipt time."""

    primitive: int
    steps: int
    sequence: int = 0
    received: float = 0.0


@dataclass(frozen=True)
class Frame:
    """One keyframe as atomic wire commands."""

    duration: float
    commands: tuple[bytes, ...]

    @property
    def size(self) -> int:
        return sum(len(c) for c in self.commands)


class Preempted(Exception):
    """A new command is waiting."""


def encode_frames(protocol: str, poses: Sequence[ServoPose]) -> list[Frame]:
    """Basic-move poses as atomic wire commands per keyframe."""
    return [Frame(p.duration, tuple(protocols.encode_pose_commands(protocol, p.values))) for p in poses]


class Playback(Protocol):
    """What the player needs from its link (called on the writer thread)."""

    def send(self, commands: Sequence[bytes], *, preempt: bool = True) -> None:
        """Write whole servo commands, paced (:meth:`smart_bt_bridge.port.PacedPort.send`; LinkDown on failure).

        With ``preempt``, raise :class:`Preempted` before a write when a newer command waits.
        """

    def wait_until(self, deadline: float) -> None:
        """Wait until ``deadline`` (the link's clock), raising :class:`Preempted` as soon as a command waits."""

    def report(self, *, publish: bool = True, count: str = '', **changes: object) -> None:
        """Change the link state (``count`` names a counter to add 1 to); publish it unless ``publish`` is False."""

    def keyframes_left(self, n: int) -> None:
        """Keyframes of the move still to send (the state's ``queue_depth``; not published by itself)."""


class Watchdog:
    """When a walking move must stop: overrun past its expected end, or silence (times on the link's clock)."""

    def __init__(self, motion: Motion, received: float, started: float, cycle: float, timeout: float,
                 max_silence: float) -> None:
        self.sequence = motion.sequence
        self.received = received
        self.expected = motion.steps * cycle
        self.overrun_at = received + self.expected + timeout if timeout > 0 else math.inf
        self.started = started
        self.cycle = cycle
        self.max_silence = max_silence
        self.heard_at = received  # last command or keep-alive for this move

    def heard(self, t: float) -> None:
        """A keep-alive arrived at ``t``."""
        self.heard_at = t

    def reason(self, now: float, first_cycle: bool = False) -> str:
        """Why the move must stop at ``now`` ('' = it may go on).

        ``first_cycle``: a keyframe of the move's first gait cycle is being sent.
        Silence never cuts it, also when a loaded machine plays the cycle slower
        than its nominal time (the time rule alone would cut its last keyframes).
        """
        if now > self.overrun_at:
            return (f'watchdog: still walking {now - self.received:.1f} s after command {self.sequence} '
                    f'(expected {self.expected:.1f} s)')
        if not first_cycle and now > silence_deadline(self.heard_at, self.started, self.cycle, self.max_silence):
            return (f'watchdog: no motion command or keep-alive for {now - self.heard_at:.1f} s while walking '
                    f'(command {self.sequence})')
        return ''


class MovePlayer:
    """Plays motions of one robot and keeps its last walking move for keep-alives (see the module docstring).

    :meth:`play` runs on the writer thread; :meth:`keep_alive` on the caller's
    thread (its own lock guards the shared record).
    """

    def __init__(
        self,
        robot_id: int,
        frames: Mapping[str, Sequence[Frame]],
        *,
        watchdog_timeout: float,
        max_silence: float,
        clock: Callable[[], float],
        log: Callable[[str, str], None] | None = None,
    ) -> None:
        if STAND not in frames:
            raise ValueError(f'robot {robot_id}: moves lack the {STAND!r} pose')
        self.robot_id = robot_id
        self.frames = {name: tuple(f) for name, f in frames.items()}
        self.watchdog_timeout = watchdog_timeout
        self.max_silence = max_silence
        self._clock = clock
        self._log = log or (lambda _level, _msg: None)
        self._lock = threading.Lock()
        self._last = LastMove()
        self._watchdog: Watchdog | None = None

    def cycle_time(self, primitive: int) -> float:
        """Duration (s) of one step of ``primitive``."""
        name = PRIMITIVE_CODES.get(primitive, STAND)
        return sum(f.duration for f in self.frames.get(name, self.frames[STAND]))

    def can_play(self, motion: Motion) -> str:
        """'' when ``motion`` can be played, else why not."""
        if motion.primitive != STOP and motion.primitive not in PRIMITIVE_CODES:
            return f'unknown primitive {motion.primitive}'
        if is_walking(motion.primitive, motion.steps) and PRIMITIVE_CODES[motion.primitive] not in self.frames:
            return f'no basic move for {PRIMITIVE_CODES[motion.primitive]}'
        return ''

    def keep_alive(self, motion: Motion, queued: int | None) -> Verdict:
        """Classify ``motion`` (``queued``: sequence of the newest waiting command); a keep-alive refreshes."""
        now = self._clock()
        with self._lock:
            verdict = classify(motion.primitive, motion.steps, motion.sequence, self._last, now, queued=queued,
                               window=stale_window(self.max_silence))
            if verdict is Verdict.KEEPALIVE and self._watchdog is not None:
                self._watchdog.heard(motion.received or now)
        return verdict

    def play(self, motion: Motion, io: Playback) -> None:
        """Play ``motion`` to its end, a preemption or a watchdog stop (the link's LinkDown propagates)."""
        if not is_walking(motion.primitive, motion.steps):
            io.report(sequence=motion.sequence, primitive=STOP, steps_done=0, steps_total=0, busy=False,
                      queue_depth=0)
            with contextlib.suppress(Preempted):  # a newer command cuts the stand pose's hold time short
                self.send_stand(io)
            return
        frames = self.frames[PRIMITIVE_CODES[motion.primitive]]
        cycle = sum(f.duration for f in frames)
        received = motion.received or self._clock()
        watchdog = Watchdog(motion, received, self._clock(), cycle, self.watchdog_timeout, self.max_silence)
        with self._lock:
            self._last, self._watchdog = LastMove(motion.sequence, True), watchdog
        remaining = motion.steps * len(frames)
        io.report(sequence=motion.sequence, primitive=motion.primitive, steps_done=0, steps_total=motion.steps,
                  busy=True, queue_depth=remaining)
        try:
            for step in range(motion.steps):
                for frame in frames:
                    start = self._clock()
                    with self._lock:
                        why = watchdog.reason(start, first_cycle=step == 0)
                    if why:
                        self._log('warn', f'robot {self.robot_id}: {why}; stopping')
                        io.report(busy=False, primitive=STOP, queue_depth=0, last_error=why, count='watchdog_stops')
                        self.send_stand(io)
                        return
                    io.send(frame.commands)
                    remaining -= 1
                    io.keyframes_left(remaining)
                    io.wait_until(start + frame.duration)
                io.report(steps_done=step + 1, busy=step + 1 < motion.steps, queue_depth=remaining)
        except Preempted:
            io.report(busy=False, queue_depth=0, count='preempted')
        finally:
            with self._lock:
                self._last, self._watchdog = self._last.ended(self._clock()), None

    def send_stand(self, io: Playback) -> None:
        """The stand pose, held for its keyframe durations (a waiting command cuts the hold: Preempted)."""
        for frame in self.frames[STAND]:
            start = self._clock()
            io.send(frame.commands, preempt=False)
            io.report()  # publish bytes_sent once the stop pose is out
            io.wait_until(start + frame.duration)
