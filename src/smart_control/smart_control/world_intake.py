"""How the supervisor node takes ``/smart/world``: followed while anything moves, sampled while all is quiet.

Any subscriber of ``/smart/world`` pays about 2 % of a core at 30 Hz even
with an empty callback (rclpy's executor wakes for every message). So the
world comes two ways (docs/supervisor.md, "Quiet when idle"):

- **followed**: a subscription the executor runs for every world, while the
  node wants it (:meth:`WorldIntake.follow`); from its start a fresh world is
  due within ``fresh_timeout`` (the freshness watchdog, one timer armed at
  the deadline), and without one the newest world is handed on marked stale;
- **sampled**: a reader the executor never waits on keeps the newest world in
  the middleware; :meth:`WorldIntake.pull` takes it (before every request) and
  a timer takes one every ``sample_period`` for the system case. A sample that
  came into the reader more than ``fresh_timeout`` ago (vision stopped
  publishing) is handed on marked stale.

Raw: the bytes are read straight into a World (``supervisor.world_cdr``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
import math
import time

from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from smart_common import topics
from smart_common.arena import DEFAULT_LENGTH, DEFAULT_WIDTH
from smart_control.freshness import FreshnessWatchdog
from smart_control.supervisor.exceptions import WorldDecodeError
from smart_control.supervisor.model import Pose, RobotView, World
from smart_control.supervisor.world_cdr import world_from_cdr
from smart_msgs.msg import WorldState
from smart_ros.demand import DemandSubscription
from smart_ros.on_demand import OnDemandMessage
from smart_ros.records import obstacle_from_msg, seconds

WORLD_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)


def world_from_msg(msg: WorldState, received: float) -> World:
    """WorldState → domain World (``received``: monotonic receive time)."""
    robots = {
        int(r.id): RobotView(int(r.id), Pose(r.pose.x, r.pose.y, r.pose.theta), bool(r.visible)) for r in msg.robots
    }
    obstacles = tuple(obstacle_from_msg(o, outline=False) for o in msg.obstacles)  # the rectangles suffice
    return World(seconds(msg.header.stamp), robots, obstacles, bool(msg.stale),
                 msg.arena_length or DEFAULT_LENGTH, msg.arena_width or DEFAULT_WIDTH, int(msg.frame_number), received,
                 int(msg.reason))


def decode_world(data: bytes, now: float) -> World:
    """Serialised WorldState → World, straight from the CDR bytes (the full way for another encoding)."""
    try:
        return world_from_cdr(data, now)
    except WorldDecodeError:
        return world_from_msg(deserialize_message(data, WorldState), now)


class WorldIntake:
    """Hands every world the node should see to ``take(world)``; ``current()`` is the newest the core holds."""

    def __init__(self, node: Node, take: Callable[[World], None], current: Callable[[], World | None], *,
                 fresh_timeout: float, follow_linger: float, sample_period: float) -> None:
        self._node = node
        self._take = take
        self._current = current
        self._fresh_timeout = fresh_timeout
        self._pulled: World | None = None  # the last sampled world handed on
        self._now = OnDemandMessage(node, WorldState, topics.WORLD, WORLD_QOS,
                                    lambda data: decode_world(data, time.monotonic()), raw=True)
        self._feed = DemandSubscription(node, WorldState, topics.WORLD, self._world_callback, WORLD_QOS, raw=True,
                                        linger=follow_linger, on_subscribe=self._following,
                                        on_drop=self._sampling)
        self.freshness = FreshnessWatchdog(fresh_timeout)
        self._fresh_timer = node.create_timer(max(fresh_timeout, 0.01), self._freshness_callback, autostart=False)
        self._fresh_armed_for = math.inf  # monotonic time the freshness timer fires (inf: it is off)
        self._sample_timer = node.create_timer(sample_period, self.pull)

    @property
    def following(self) -> bool:
        """True while every world is followed (the subscription exists; it may linger after the last want)."""
        return self._feed.active

    def follow(self, wanted: bool) -> None:
        """Follow every world from now on (True), or only sample it again after ``follow_linger`` (False)."""
        self._feed.want('active', wanted)

    def pull(self) -> None:
        """While not following: hand on the newest world (a no-op while following, whose worlds are current)."""
        if self._feed.active:
            return
        world = self._now.get()
        if world is None:
            return
        age = self._now.age()
        if not world.stale and age is not None and age > self._fresh_timeout:
            world = replace(world, stale=True)  # vision is not publishing: decide nothing on this world
        elif world is self._pulled:
            return  # handed on already, and still fresh
        self._pulled = world
        self._take(world)

    # ------------------------------------------------------------ executor callbacks
    def _world_callback(self, data: bytes) -> None:
        now = time.monotonic()
        world = decode_world(data, now)
        latency = time.time() - world.stamp  # capture → here, on the wall clocks
        if self.freshness.on_world(world.stale, world.frame_number, now, latency) and \
                self.freshness.deadline < self._fresh_armed_for:
            # The timer fires at the deadline it was armed for and then waits out the rest (below): only a
            # deadline earlier than that one (a world that came late) re-arms it. A reset per world would
            # wake the executor once more per world.
            self._arm_freshness(now)
        self._take(world)

    def _following(self) -> None:
        self._sample_timer.cancel()
        now = time.monotonic()
        self.freshness.expect(now)
        self._arm_freshness(now)

    def _sampling(self) -> None:
        self._fresh_timer.cancel()
        self._fresh_armed_for = math.inf
        self.freshness.deadline = None  # no freshness deadline while nothing moves
        self._sample_timer.reset()

    def _freshness_callback(self) -> None:
        now = time.monotonic()
        world = self._current()
        if self.freshness.due(now) and world is not None and not world.stale:
            self._node.get_logger().warning(
                f'no fresh world for {self.freshness.timeout:.2f} s: stopping walking robots')
            self._take(replace(world, stale=True, received=now))
        self._arm_freshness(now)  # a fresh world moved the deadline (or the timer was early): the rest of the wait

    def _arm_freshness(self, now: float) -> None:
        """Fire the freshness timer once, at the watchdog's deadline (not at all when it has none)."""
        after = self.freshness.remaining(now)
        if after is None:
            self._fresh_timer.cancel()
            self._fresh_armed_for = math.inf
            return
        self._fresh_timer.timer_period_ns = max(1_000_000, int(after * 1e9))
        self._fresh_timer.reset()
        self._fresh_armed_for = now + after
