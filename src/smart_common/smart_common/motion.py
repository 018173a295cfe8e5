"""The motion keep-alive rule (no ROS): when a MotionCommand refreshes a move instead of starting one.

One rule, used by bt_bridge's links and by the supervisor's kinematic test
world, so the two can never disagree (docs/bt_bridge.md "Keep-alives",
docs/architecture.md "Motion keep-alive"):

- a **walking** command (primitive != STOP, steps > 0) with a sequence != 0
  equal to that of the command waiting to start is a keep-alive for it
  (:attr:`Verdict.KEEPALIVE_QUEUED`: the waiting command keeps its own receipt
  time);
- equal to that of the walking move being played (nothing waits) it is a
  keep-alive (:attr:`Verdict.KEEPALIVE`): it refreshes the silence watchdog,
  never preempts or restarts the move;
- equal to that of the last walking move that already ended (finished,
  preempted, stopped, abandoned), or played while another command waits to
  preempt it, it is a late keep-alive (:attr:`Verdict.LATE`), dropped, as
  long as the move ended at most :func:`stale_window` s ago; later it is a new
  command again (a restarted publisher numbers from 1);
- anything else (sequence 0, STOP, steps 0, another sequence) is a command
  (:attr:`Verdict.COMMAND`): it preempts.

And the silence rule of the watchdog: :func:`silence_deadline`.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
import math

from smart_common.enums import Primitive

STOP = int(Primitive.STOP)
"""smart_msgs/MotionCommand's STOP primitive."""

DEFAULT_STALE_WINDOW = 3.0
"""s a late keep-alive is recognised after its move ended, when the silence watchdog is off."""


class Verdict(enum.Enum):
    """What a received MotionCommand is, for the robot's link."""

    COMMAND = 'command'
    KEEPALIVE = 'keep-alive'
    KEEPALIVE_QUEUED = 'keep-alive for the waiting command'
    LATE = 'keep-alive for an ended move'


@dataclass(frozen=True)
class LastMove:
    """What a link knows about its robot's latest walking move."""

    sequence: int = 0  # 0 = none yet
    playing: bool = False
    ended_at: float = -math.inf  # clock time the move ended (when not playing)

    def ended(self, now: float) -> LastMove:
        """The same move, ended at ``now`` (unchanged if it already ended)."""
        return LastMove(self.sequence, False, now) if self.playing else self


def is_walking(primitive: int, steps: int) -> bool:
    """A command that walks (anything else sends the stand pose)."""
    return primitive != STOP and steps > 0


def stale_window(max_silence: float) -> float:
    """How long after a move ended a command with its sequence is a late keep-alive (s)."""
    return max_silence if max_silence > 0 else DEFAULT_STALE_WINDOW


def classify(
    primitive: int,
    steps: int,
    sequence: int,
    last: LastMove,
    now: float,
    *,
    queued: int | None = None,
    window: float = DEFAULT_STALE_WINDOW,
) -> Verdict:
    """The verdict for a command (see the module docstring).

    ``last`` is the latest walking move started, ``queued`` the sequence of the
    newest command waiting to start (None when none waits), ``now`` the
    receiver's clock and ``window`` the :func:`stale_window`.
    """
    if sequence == 0 or not is_walking(primitive, steps):
        return Verdict.COMMAND
    if queued is not None and queued == sequence:
        return Verdict.KEEPALIVE_QUEUED
    if sequence != last.sequence:
        return Verdict.COMMAND
    if last.playing and queued is None:
        return Verdict.KEEPALIVE
    if queued is not None or now - last.ended_at <= window:
        return Verdict.LATE  # the move ended a moment ago (or is about to be preempted): never replay it
    return Verdict.COMMAND  # long after: a new command that reuses the number


def silence_deadline(heard_at: float, started_at: float, cycle: float, max_silence: float) -> float:
    """Clock time after which a walking move with no command or keep-alive since ``heard_at`` is stopped.

    Never within the move's first gait cycle (``started_at + cycle``), so a
    one-step command needs no refresh; ``math.inf`` when ``max_silence`` <= 0 (off).
    """
    if max_silence <= 0:
        return math.inf
    return max(heard_at + max_silence, started_at + cycle)
