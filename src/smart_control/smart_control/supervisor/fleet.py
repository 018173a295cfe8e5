"""Robot bookkeeping: the robots of the robots YAML as last seen (the newest world, each link, last sighting).

The fleet decides nothing: :class:`.safety.Safety` reads it to say why a
robot must not move, the cases read the world and links through their
context. The supervisor hands it every world and RobotLink.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import replace
from types import MappingProxyType

from smart_common.records import LinkState

from .config import RobotSpec
from .model import World, link_up


class Fleet:
    """The newest world, each robot's last RobotLink and when each robot was last visible (monotonic s)."""

    def __init__(self, robots: Mapping[int, RobotSpec], arena: tuple[float, float],
                 monotonic: Callable[[], float]) -> None:
        self._robots = dict(robots)
        self.robots: Mapping[int, RobotSpec] = MappingProxyType(self._robots)
        self.arena = arena  # (length, width) from the arena file: the size until a world says otherwise
        self._mono = monotonic
        self._world: World | None = None
        self._links: dict[int, LinkState] = {}
        self.links: Mapping[int, LinkState] = MappingProxyType(self._links)
        self._last_visible: dict[int, float] = {}

    @property
    def world(self) -> World | None:
        """The newest WorldState taken (immutable)."""
        return self._world

    def link(self, robot_id: int) -> LinkState | None:
        return self._links.get(robot_id)

    def link_up(self, robot_id: int) -> bool:
        return link_up(self._links.get(robot_id))

    def last_visible(self, robot_id: int) -> float | None:
        """Monotonic time of the last fresh world in which the robot was visible (None: never)."""
        return self._last_visible.get(robot_id)

    def arena_size(self) -> tuple[float, float]:
        """(length, width) in m: the newest world's, else the arena file's."""
        length, width = self.arena
        w = self._world
        if w is not None:
            length, width = w.arena_length or length, w.arena_width or width
        return length, width

    def take_world(self, world: World) -> tuple[World, bool] | None:
        """Keep ``world`` as the newest: (the world as kept, whether it is a new frame not stale); None when an
        older frame overtook (it is ignored). A world without a receive time gets the current one."""
        old = self._world
        if old is not None and world.stamp < old.stamp:
            return None
        if world.received == 0.0:
            world = replace(world, received=self._mono())
        self._world = world
        if world.stale:
            return world, False
        for rid, r in world.robots.items():
            if r.visible:
                self._last_visible[rid] = world.received
        return world, old is None or world.frame_number != old.frame_number

    def take_link(self, link: LinkState) -> bool:
        """Keep a robot's RobotLink; whether the link or its move changed (not only the bridge's counters).

        A RobotLink of a robot outside the robots YAML is ignored (False).
        """
        if link.robot_id not in self._robots:
            return False
        prev = self._links.get(link.robot_id)
        self._links[link.robot_id] = link
        return prev is None or not _same_move(prev, link)


def _same_move(a: LinkState, b: LinkState) -> bool:
    """Whether two RobotLink states of a robot show the same link and move (their stamps may differ)."""
    return (a.connected, a.sequence, a.primitive, a.steps_done, a.steps_total, a.busy) == (
        b.connected, b.sequence, b.primitive, b.steps_done, b.steps_total, b.busy)
