"""Small parts of the supervisor with one job each: walking-command keep-alives, decision-latency statistics.

Both are plain objects the :class:`.core.Supervisor` owns; neither knows
the tasks beyond the opaque ``owner`` a keep-alive is armed for.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import math

from .model import LinkState, Motion, Primitive


@dataclass
class KeepAlive:
    """A walking command being played for a robot: republished every ``keepalive_period`` until it ends."""

    motion: Motion  # the command as first published (world fields cleared: a keep-alive is no decision)
    owner: object  # the case that sent it (its ``final`` ends the keep-alive)
    next_at: float  # monotonic time of the next republish
    give_up_at: float  # monotonic time after which the bridge surely reported it done (no more republishes)
    sent: int = 0  # republishes so far


class KeepAlives(dict[int, KeepAlive]):
    """Robot id → its walking command still playing; republished at a fixed period (the bridge's keep-alive)."""

    def __init__(self) -> None:
        super().__init__()
        self.sent = 0  # keep-alive republishes (not decisions: not in the latency statistics)

    def arm(self, owner: object, m: Motion, period: float, play_time: float, now: float) -> None:
        """Remember a walking command for republishing (a STOP, or ``period`` <= 0, forgets the robot's)."""
        if m.primitive == Primitive.STOP or m.steps <= 0 or period <= 0:
            self.pop(m.robot_id, None)
            return
        self[m.robot_id] = KeepAlive(Motion(m.robot_id, m.primitive, m.steps, m.sequence), owner, now + period,
                                     now + play_time)

    def tick(self, now: float, period: float, publish: Callable[[Motion], None]) -> None:
        """Republish each command that is due (same sequence and fields); drop ended ones."""
        for rid, ka in list(self.items()):
            if period <= 0 or now > ka.give_up_at or getattr(ka.owner, 'final', False):
                del self[rid]
            elif now >= ka.next_at:
                publish(ka.motion)
                ka.sent += 1
                self.sent += 1
                # Fixed rate from the last due time; after a long stall, restart from now.
                ka.next_at = ka.next_at + period if ka.next_at + period > now else now + period

    def on_link(self, link: LinkState) -> None:
        """The move ended (done, preempted, watchdog) or the link dropped it: stop republishing."""
        ka = self.get(link.robot_id)
        if ka is not None and (not link.connected or (link.sequence == ka.motion.sequence and not link.busy)):
            del self[link.robot_id]

    def forget_owner(self, owner: object) -> None:
        for rid in [r for r, ka in self.items() if ka.owner is owner]:
            del self[rid]


class LatencyStats:
    """Decision latencies: world received → motion published, and image capture → motion published (s)."""

    KEEP = 5000  # the last this many of each

    def __init__(self) -> None:
        self.decision: list[float] = []
        self.capture: list[float] = []

    def add(self, decision: float, capture: float) -> None:
        self.decision.append(decision)
        self.capture.append(capture)
        del self.decision[:-self.KEEP]
        del self.capture[:-self.KEEP]

    def stats(self, capture: bool = False) -> tuple[int, float, float]:
        """(count, median, p95) so far (from image capture with ``capture``), seconds."""
        xs = sorted(self.capture if capture else self.decision)
        if not xs:
            return 0, math.nan, math.nan
        return len(xs), xs[len(xs) // 2], xs[min(len(xs) - 1, math.ceil(0.95 * len(xs)) - 1)]
