"""Small parts of the supervisor with one job each: keep-alives, latency statistics, the collision monitor.

Plain objects the motion dispatch and the safety part own; neither knows
the tasks beyond the opaque ``owner`` a keep-alive is armed for.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
import itertools
import math

from smart_common.records import LinkState

from .model import Motion, Primitive, World


@dataclass
class KeepAlive:
    """A walking command being played for a robot: republished every ``keepalive_period`` until it ends."""

    motion: Motion  # the command as first published (world fields cleared: a keep-alive is no decision)
    owner: object  # the case that sent it (its ``final`` ends the keep-alive)
    next_at: float  # monotonic time of the next republish
    give_up_at: float  # monotonic time after which the bridge surely reported it done (no more republishes)


class KeepAlives(dict[int, KeepAlive]):
    """Robot id → its walking command still playing; republished at a fixed period (the bridge's keep-alive)."""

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
        self.count = 0  # every decision so far (the lists keep the last KEEP)

    def add(self, decision: float, capture: float) -> None:
        self.count += 1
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


class CollisionMonitor:
    """Finds pairs of robots that came too close while one walks towards the other (a collision case each).

    A pair is *armed* until a case starts for it, then disarmed until the two
    are ``release_distance`` apart again, so one approach gives one case.
    """

    def __init__(self) -> None:
        self._disarmed: set[frozenset[int]] = set()

    @property
    def disarmed(self) -> int:
        """Pairs waiting to be far enough apart to be armed again."""
        return len(self._disarmed)

    def scan(self, world: World, robot_ids: Iterable[int], collision_distance: float, release_distance: float,
             held: Callable[[int], bool], closing: Callable[[int, int], bool]) -> list[tuple[int, int]]:
        """The (higher-priority, lower-priority) pairs that need a collision case now (lower id = higher).

        ``held(rid)``: the robot is already held by a collision case; ``closing(a, b)``: robot a's walk
        heads towards robot b. The pairs returned are disarmed.
        """
        if world.stale:
            return []
        ids = sorted(r for r in robot_ids if r in world.robots and world.robots[r].visible)
        out = []
        for a, b in itertools.combinations(ids, 2):
            pair = frozenset((a, b))
            pa, pb = world.robots[a].pose, world.robots[b].pose
            d = pa.distance_to(pb.x, pb.y)
            if pair in self._disarmed:
                if d >= release_distance:
                    self._disarmed.discard(pair)
                continue
            if d >= collision_distance or held(a) or held(b):
                continue
            if not (closing(a, b) or closing(b, a)):
                continue  # nobody walks towards the other: the step guard is enough
            self._disarmed.add(pair)
            out.append((a, b))
        return out
