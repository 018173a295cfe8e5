"""Motion dispatch: the commands the supervisor publishes, numbered per robot, kept alive while they play.

Which case may command a robot is the case book's decision; this part only
publishes: per-robot sequence numbers (never below what the bridge last
played), the keep-alives of walking commands (:class:`.monitors.KeepAlives`)
and the decision latency of commands decided on a world.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from types import MappingProxyType

from smart_common.records import LinkState

from .config import RobotSpec, SupervisorConfig
from .model import Motion, Primitive, World
from .monitors import KeepAlive, KeepAlives, LatencyStats


class MotionDispatch:
    """Publishes motion commands for the robots of the robots YAML (never for another id)."""

    def __init__(self, robots: Mapping[int, RobotSpec], publish: Callable[[Motion], None],
                 config: Callable[[], SupervisorConfig], monotonic: Callable[[], float], now: Callable[[], float],
                 on_motion: Callable[[], None]) -> None:
        self._robots = robots
        self._publish = publish
        self._config = config
        self._mono = monotonic
        self._now = now
        self._on_motion = on_motion  # a walking command was published (the example1 net counts them)
        self._sequence = dict.fromkeys(robots, 0)
        self._keepalives = KeepAlives()  # robot id → its walking command still playing
        self.keepalives: Mapping[int, KeepAlive] = MappingProxyType(self._keepalives)
        self._latency = LatencyStats()

    def send(self, owner: object, robot_id: int, primitive: Primitive, steps: int, world: World | None) -> int:
        """Publish a motion for ``robot_id`` on behalf of ``owner``, decided on ``world`` (None: not decided on a
        world); return its sequence (0: not a robot of the robots YAML)."""
        if robot_id not in self._robots:
            return 0
        self._sequence[robot_id] += 1
        seq = self._sequence[robot_id]
        m = Motion(robot_id, Primitive(primitive), int(steps), seq, world.stamp if world else 0.0,
                   world.received if world else 0.0, world.frame_number if world else 0)
        self._publish(m)
        if world is not None and world.received:
            self._latency.add(self._mono() - world.received, self._now() - world.stamp)
        if primitive != Primitive.STOP:
            self._on_motion()
        cfg = self._config()
        self._keepalives.arm(owner, m, cfg.keepalive_period,
                             cfg.move_deadline(self._robots[robot_id].cycle_time, m.steps), self._mono())
        return seq

    def stop(self, robot_id: int) -> None:
        """Publish STOP for a robot of the robots YAML (never for another id); its keep-alive ends."""
        if robot_id not in self._robots:
            return
        self._keepalives.pop(robot_id, None)
        self._sequence[robot_id] += 1
        self._publish(Motion(robot_id, Primitive.STOP, 0, self._sequence[robot_id]))

    def on_link(self, link: LinkState) -> None:
        """A RobotLink of a robot of the robots YAML: number on above it, end a keep-alive it reports ended."""
        # After a supervisor restart the bridge's latched RobotLink still shows the old supervisor's
        # sequence: a new command numbered from 1 would look played (a free ride ends DONE while the robot
        # walks on) or, within max_silence, like a late keep-alive.
        self._sequence[link.robot_id] = max(self._sequence[link.robot_id], link.sequence)
        self._keepalives.on_link(link)

    def tick(self) -> None:
        """Republish the keep-alives that are due."""
        self._keepalives.tick(self._mono(), self._config().keepalive_period, self._publish)

    def next_keepalive(self) -> float | None:
        """Monotonic time the next keep-alive is due or gives up (None: none armed)."""
        return min((min(ka.next_at, ka.give_up_at) for ka in self._keepalives.values()), default=None)

    def forget(self, owner: object) -> None:
        """The case ``owner`` ended: its commands are not kept alive any more."""
        self._keepalives.forget_owner(owner)

    def latency_stats(self, capture: bool = False) -> tuple[int, float, float]:
        """(count, median, p95) of the decision latencies so far (from capture with ``capture``), seconds."""
        return self._latency.stats(capture)

    @property
    def decisions(self) -> int:
        """Commands decided on a world so far."""
        return self._latency.count
