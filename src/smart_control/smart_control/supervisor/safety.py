"""Safety: why a robot must not move now, why a request is refused, and which pairs need a collision case.

One place decides each of these from the fleet's bookkeeping and the
configuration; the cases (through their context), the requests and the
collision monitor read the verdicts.
"""

from __future__ import annotations

from collections.abc import Callable
import math

from smart_common.reasons import Reason
from smart_common.text import shown

from . import geometry
from .config import SupervisorConfig
from .context import WalkView
from .fleet import Fleet
from .monitors import CollisionMonitor
from .replies import Reply, refuse

#: The pause reason while vision's world says it cannot place robots (smart_msgs/Reason CAMERA_NOT_CALIBRATED).
CAMERA_NOT_CALIBRATED = 'camera not calibrated'


def goal_not_finite(x: float, y: float) -> Reply | None:
    """The refusal of a goal that is not a finite point (NaN or infinity), or None."""
    if math.isfinite(x) and math.isfinite(y):
        return None
    return refuse(Reason.BAD_ARGUMENT, f'goal not finite: ({x}, {y})')


class Safety:
    """The safety verdicts on the fleet as last seen (``config`` gives the current configuration)."""

    def __init__(self, fleet: Fleet, config: Callable[[], SupervisorConfig], monotonic: Callable[[], float]) -> None:
        self._fleet = fleet
        self._config = config
        self._mono = monotonic
        self._collisions = CollisionMonitor()

    def reason(self, robot_id: int) -> str | None:
        """Why motion for ``robot_id`` must pause now ('world stale', 'camera not calibrated', 'robot not visible',
        'link down'), or None."""
        cfg = self._config()
        w = self._fleet.world
        now = self._mono()
        if w is None or w.stale or now - w.received > cfg.world_timeout:
            return 'world stale'
        if w.reason == Reason.CAMERA_NOT_CALIBRATED:  # vision cannot place robots: no pose to follow
            return CAMERA_NOT_CALIBRATED
        r = w.robots.get(robot_id)
        if r is None or not r.visible:
            seen = self._fleet.last_visible(robot_id)
            if seen is None or now - seen > cfg.invisible_grace or r is None:
                return 'robot not visible'
        if not self._fleet.link_up(robot_id):
            return 'link down'
        return None

    def refusal(self, robot_id: int, need_visible: bool = True) -> Reply | None:
        """Why ``robot_id`` cannot take a request now (a refusal), or None."""
        robots = self._fleet.robots
        if robot_id not in robots:
            return refuse(Reason.UNKNOWN_ROBOT,
                          f'unknown robot {robot_id} (robots: {", ".join(map(str, sorted(robots)))})')
        reason = self.reason(robot_id)
        if reason == 'link down':
            return refuse(Reason.LINK_DOWN, f'link down: robot {robot_id}')
        if need_visible and reason == 'world stale':
            none_yet = self._fleet.world is None
            return refuse(Reason.NOT_READY if none_yet else Reason.WORLD_STALE,
                          'robot not visible: world stale' + (' (no world yet)' if none_yet else ''))
        if need_visible and reason == CAMERA_NOT_CALIBRATED:
            return refuse(Reason.CAMERA_NOT_CALIBRATED, f'robot not visible: {reason}: robot {robot_id} (vision\'s '
                                                        '/diagnostics status "vision: calibration" says why)')
        if need_visible and reason is not None:
            return refuse(Reason.NOT_VISIBLE, f'{reason}: robot {robot_id}')
        return None

    def goal_refusal(self, robot_id: int, x: float, y: float) -> Reply | None:
        """Why the goal is refused for ``robot_id`` (not finite, outside the arena, in an obstacle), or None."""
        why = goal_not_finite(x, y)
        if why:
            return why
        length, width = self._fleet.arena_size()
        if not geometry.inside_arena((x, y), length, width):
            return refuse(Reason.OUT_OF_ARENA,
                          f'goal outside the arena: ({shown(x, 3)}, {shown(y, 3)}) '
                          f'not in [0, {length:.2f}] x [0, {width:.2f}] m')
        margin = self._config().goal_obstacle_margin
        if margin < 0.0:
            margin = self._fleet.robots[robot_id].footprint_radius
        w = self._fleet.world
        ob = geometry.obstacle_at((x, y), w.obstacles if w else (), margin)
        if ob is not None:
            return refuse(Reason.GOAL_IN_OBSTACLE,
                          f'goal inside an obstacle: ({x:.3f}, {y:.3f}) is within {margin:.2f} m of obstacle '
                          f'{ob.id} at ({ob.x:.2f}, {ob.y:.2f})')
        return None

    def collisions(self, walk_of: Callable[[int], WalkView | None], held: Callable[[int], bool],
                   walking: bool = True) -> list[tuple[int, int]]:
        """The (higher-priority, lower-priority) pairs of robots that need a collision case on the newest world.

        ``walk_of(rid)``: the walk of the case driving the robot (None: nothing walks it); ``held(rid)``: a
        collision case holds it already; ``walking``: some case may walk a robot (False: none runs, so no
        pair can need a case and only pairs waiting to be armed again are looked at).
        """
        w = self._fleet.world
        if w is None or (not walking and not self._collisions.disarmed):
            return []

        def closing(a: int, b: int) -> bool:
            walk, other = walk_of(a), w.robots[b].pose
            return walk is not None and walk.heading_towards(other.x, other.y)

        cfg = self._config()
        return self._collisions.scan(w, self._fleet.robots, cfg.collision_distance, cfg.release_distance, held,
                                     closing)
