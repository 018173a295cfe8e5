"""Plane geometry for the supervisor: obstacles as rotated rectangles, corridors, clear_path poses.

Obstacles are the minimum-area rectangles the vision node reports
(:class:`smart_common.records.Obstacle`); robots are discs (footprint radius).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
import itertools
import math

from smart_common.records import Obstacle

Point = tuple[float, float]


def _to_local(ob: Obstacle, p: Point) -> Point:
    c, s = math.cos(ob.theta), math.sin(ob.theta)
    dx, dy = p[0] - ob.x, p[1] - ob.y
    return (c * dx + s * dy, -s * dx + c * dy)


def point_rect_distance(ob: Obstacle, p: Point) -> float:
    """Distance from ``p`` to the obstacle's rectangle (0 inside it)."""
    lx, ly = _to_local(ob, p)
    ex = max(abs(lx) - ob.size_x / 2.0, 0.0)
    ey = max(abs(ly) - ob.size_y / 2.0, 0.0)
    return math.hypot(ex, ey)


def segment_rect_distance(ob: Obstacle, a: Point, b: Point) -> float:
    """Smallest distance between segment ``a``–``b`` and the obstacle's rectangle (0 when they touch).

    Computed exactly for the segment/rectangle pair: the minimum is reached at a
    segment end, or where the segment crosses the rectangle, or at a rectangle
    corner's projection on the segment.
    """
    if _segment_hits_rect(ob, a, b):
        return 0.0
    best = min(point_rect_distance(ob, a), point_rect_distance(ob, b))
    for corner in ob.corners():
        best = min(best, point_segment_distance(corner, a, b))
    return best


def point_segment_distance(p: Point, a: Point, b: Point) -> float:
    """Distance from ``p`` to the segment ``a``–``b``."""
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    L2 = dx * dx + dy * dy
    t = 0.0 if L2 == 0.0 else max(0.0, min(1.0, ((p[0] - ax) * dx + (p[1] - ay) * dy) / L2))
    return math.hypot(p[0] - (ax + t * dx), p[1] - (ay + t * dy))


def _segment_hits_rect(ob: Obstacle, a: Point, b: Point) -> bool:
    # Liang–Barsky clipping of the segment in the rectangle's own frame.
    la, lb = _to_local(ob, a), _to_local(ob, b)
    hx, hy = ob.size_x / 2.0, ob.size_y / 2.0
    t0, t1 = 0.0, 1.0
    d = (lb[0] - la[0], lb[1] - la[1])
    for p, q in ((-d[0], la[0] + hx), (d[0], hx - la[0]), (-d[1], la[1] + hy), (d[1], hy - la[1])):
        if p == 0.0:
            if q < 0.0:
                return False
            continue
        r = q / p
        if p < 0.0:
            t0 = max(t0, r)
        else:
            t1 = min(t1, r)
        if t0 > t1:
            return False
    return True


def inside_arena(p: Point, length: float, width: float, margin: float = 0.0) -> bool:
    """Whether ``p`` lies in the arena shrunk by ``margin`` on every side."""
    return margin <= p[0] <= length - margin and margin <= p[1] <= width - margin


def obstacle_at(p: Point, obstacles: Iterable[Obstacle], margin: float = 0.0) -> Obstacle | None:
    """The first obstacle within ``margin`` of ``p`` (``p`` inside it when margin is 0), or None."""
    for ob in obstacles:
        if point_rect_distance(ob, p) <= margin:
            return ob
    return None


def polyline_blocked(
    points: Sequence[Point],
    obstacles: Iterable[Obstacle],
    clearance: float,
    discs: Iterable[tuple[Point, float]] = (),
) -> bool:
    """Whether a polyline passes within ``clearance`` of an obstacle, or within a disc (centre, radius)."""
    obstacles = list(obstacles)
    discs = list(discs)
    for a, b in itertools.pairwise(points):
        for ob in obstacles:
            if segment_rect_distance(ob, a, b) < clearance:
                return True
        for centre, radius in discs:
            if point_segment_distance(centre, a, b) < radius:
                return True
    return False


def extent_along(ob: Obstacle, ux: float, uy: float) -> float:
    """Half the width of the obstacle's rectangle measured along the unit direction (ux, uy)."""
    c, s = math.cos(ob.theta), math.sin(ob.theta)
    return abs(ux * c + uy * s) * ob.size_x / 2.0 + abs(-ux * s + uy * c) * ob.size_y / 2.0


def rects_overlap(a: Obstacle, b: Obstacle, margin: float = 0.0) -> bool:
    """Whether two rotated rectangles overlap, or come closer than ``margin`` (separating axis test)."""
    ca, cb = a.corners(), b.corners()
    for ob in (a, b):
        for theta in (ob.theta, ob.theta + math.pi / 2.0):
            ux, uy = math.cos(theta), math.sin(theta)
            pa = [x * ux + y * uy for x, y in ca]
            pb = [x * ux + y * uy for x, y in cb]
            if max(pa) + margin < min(pb) or max(pb) + margin < min(pa):
                return False
    return True


def moved(ob: Obstacle, dx: float, dy: float) -> Obstacle:
    """The obstacle shifted by (dx, dy)."""
    return Obstacle(ob.id, ob.x + dx, ob.y + dy, ob.theta, ob.size_x, ob.size_y)


@dataclass(frozen=True)
class PushLeg:
    """One straight push: the helper walks from ``staging`` to ``push_end`` along ``push_dir``.

    ``start``/``final``: the obstacle before and after the push; ``distance``: how far it moves.
    """

    start: Obstacle
    final: Obstacle
    push_dir: Point
    distance: float
    staging: Point
    push_end: Point


@dataclass(frozen=True)
class ClearPathPushes:
    """How the helper clears robot A's corridor (the paper's Example 2).

    ``mode``: 'aside' (one push perpendicular to A's corridor) or 'along+aside'
    (first along the corridor, away from A, e.g. out of a gap in a wall, far
    enough for the helper to walk round it; then aside). ``legs``: the pushes
    in order; ``back_off``: how far the helper then walks backwards, against
    the last push, to leave A's corridor; ``final``: where the obstacle ends.
    """

    obstacle: Obstacle
    mode: str
    legs: tuple[PushLeg, ...]
    back_off: float
    corridor_half_width: float

    @property
    def final(self) -> Obstacle:
        return self.legs[-1].final


def blocking_obstacle(
    start: Point, goal: Point, obstacles: Iterable[Obstacle], half_width: float
) -> Obstacle | None:
    """The obstacle nearest to ``start`` that overlaps the straight corridor start→goal of ``half_width``."""
    best, best_t = None, math.inf
    dx, dy = goal[0] - start[0], goal[1] - start[1]
    L = math.hypot(dx, dy)
    if L == 0.0:
        return None
    for ob in obstacles:
        if segment_rect_distance(ob, start, goal) < half_width:
            t = ((ob.x - start[0]) * dx + (ob.y - start[1]) * dy) / L
            if t < best_t:
                best, best_t = ob, t
    return best


def _free_disc(p: Point, radius: float, obstacles: Sequence[Obstacle], arena: tuple[float, float]) -> bool:
    return inside_arena(p, arena[0], arena[1], radius) and obstacle_at(p, obstacles, radius) is None


def _inside_arena_rect(ob: Obstacle, arena: tuple[float, float]) -> bool:
    return all(inside_arena(c, arena[0], arena[1]) for c in ob.corners())


def _sweep_free(ob: Obstacle, ux: float, uy: float, dist: float, others: Sequence[Obstacle]) -> bool:
    n = max(1, int(dist / 0.01))
    for k in range(n + 1):
        shifted = moved(ob, ux * dist * k / n, uy * dist * k / n)
        if any(rects_overlap(shifted, o, 0.005) for o in others):
            return False
    return True


def _leg(ob: Obstacle, px: float, py: float, dist: float, others: Sequence[Obstacle],
         helper_radius: float, clearance: float, arena: tuple[float, float]) -> PushLeg | None:
    """The push of ``ob`` by ``dist`` along (px, py), or None when staging, sweep or push line is not free."""
    e = extent_along(ob, px, py)
    final = moved(ob, px * dist, py * dist)
    behind = e + helper_radius + clearance
    staging = (ob.x - px * behind, ob.y - py * behind)
    push_end = (final.x - px * (e + helper_radius), final.y - py * (e + helper_radius))
    # The helper must be able to stand at ``staging``: the planner refuses a goal whose clearance
    # is not above the robot's radius plus its safety margin, so the other obstacles and the
    # border get the same ``clearance`` as the pushed obstacle (which is ``clearance`` ahead).
    if dist <= 0.0 or not _free_disc(staging, helper_radius + clearance, others, arena) \
            or obstacle_at(staging, [ob], helper_radius) is not None:
        return None
    if not _inside_arena_rect(final, arena) or not _sweep_free(ob, px, py, dist, others):
        return None
    if polyline_blocked([staging, push_end], others, helper_radius * 0.9):
        return None
    return PushLeg(ob, final, (px, py), dist, staging, push_end)


def re_aim(leg: PushLeg, seen: Obstacle, others: Sequence[Obstacle], helper_radius: float,
           clearance: float, arena: tuple[float, float]) -> PushLeg | None:
    """``leg`` planned again from where the obstacle is seen now, or None.

    A push moves the obstacle a little off its planned end and turns it a few degrees, so the
    staging point of the next push, planned before the first, may stand too close to it (or to
    a wall) for the planner. Same direction; the obstacle still ends as far along it as ``leg``
    planned (across it, it stays where it is). ``leg`` itself when its staging point still
    has its clearance.
    """
    others = [o for o in others if o.id != seen.id]
    # Still a good place to push from (5 mm: what vision's noise moves an obstacle): as planned.
    if _free_disc(leg.staging, helper_radius + clearance - 0.005, [*others, seen], arena):
        return leg
    px, py = leg.push_dir
    dist = (leg.final.x - seen.x) * px + (leg.final.y - seen.y) * py
    return _leg(seen, px, py, dist, others, helper_radius, clearance, arena)


def _aside(ob: Obstacle, start: Point, u: Point, half_width: float, margin: float,
           others: Sequence[Obstacle], helper_radius: float, clearance: float,
           arena: tuple[float, float], goal: Point, robot_radius: float) -> PushLeg | None:
    """Push ``ob`` perpendicular to the corridor (the side it already leans to first) until it clears it."""
    nx, ny = -u[1], u[0]
    offset = (ob.x - start[0]) * nx + (ob.y - start[1]) * ny
    if abs(offset) > 1e-3:
        sides = (1.0, -1.0) if offset > 0.0 else (-1.0, 1.0)
    else:  # on the line: towards the side with more room
        up = _room(ob.x, ob.y, nx, ny, arena)
        down = _room(ob.x, ob.y, -nx, -ny, arena)
        sides = (1.0, -1.0) if up >= down else (-1.0, 1.0)
    for sign in sides:
        px, py = sign * nx, sign * ny
        e = extent_along(ob, px, py)
        leg = _leg(ob, px, py, max(0.0, half_width + e + margin - offset * sign), others, helper_radius,
                   clearance, arena)
        if leg is not None and point_rect_distance(leg.final, goal) >= robot_radius + margin:
            return leg
    return None


def _back_off(leg: PushLeg, start: Point, u: Point, half_width: float, helper_radius: float,
              others: Sequence[Obstacle], arena: tuple[float, float], minimum: float) -> float:
    """How far the helper walks backwards after ``leg`` to have its footprint out of A's corridor."""
    nx, ny = -u[1], u[0]
    px, py = leg.push_dir
    along_n = px * nx + py * ny  # the push is perpendicular to the corridor: +-1
    off = ((leg.push_end[0] - start[0]) * nx + (leg.push_end[1] - start[1]) * ny) * along_n
    need = max(minimum, off + half_width + helper_radius + 0.02)
    # Never further back than the free floor allows.
    step = 0.01
    d = 0.0
    obstacles = [*others, leg.final]
    while d + step <= need:
        p = (leg.push_end[0] - px * (d + step), leg.push_end[1] - py * (d + step))
        if not inside_arena(p, arena[0], arena[1], helper_radius) or \
                obstacle_at(p, obstacles, helper_radius * 0.9) is not None:
            break
        d += step
    return max(d, min(minimum, need))


def _room(x: float, y: float, ux: float, uy: float, arena: tuple[float, float]) -> float:
    """Free length from (x, y) along (ux, uy) to the arena border."""
    ts = []
    for coord, u, hi in ((x, ux, arena[0]), (y, uy, arena[1])):
        if u > 1e-9:
            ts.append((hi - coord) / u)
        elif u < -1e-9:
            ts.append(-coord / u)
    return min(ts) if ts else math.inf


def clear_path_pushes(
    start: Point,
    goal: Point,
    obstacle: Obstacle,
    others: Sequence[Obstacle],
    robot_radius: float,
    helper_radius: float,
    arena: tuple[float, float],
    margin: float = 0.05,
    clearance: float = 0.04,
    back_off: float = 0.04,
) -> ClearPathPushes | None:
    """Choose how the helper pushes ``obstacle`` out of robot A's corridor start→goal (None: no way found).

    The corridor's half width is A's footprint radius plus ``margin``. First
    choice: one push perpendicular to the corridor, towards the side the
    obstacle's centre lies on, else the other side; the obstacle ends
    ``margin`` beyond the corridor. When neither is possible (the obstacle
    plugs a gap between other obstacles), the obstacle is first pushed along
    the corridor, away from A, until the helper can walk round it between it
    and the gap, and then aside. A push is taken only when the helper's
    staging point is free, the obstacle's sweep hits no other obstacle and
    stays in the arena, and the helper's push line is clear. The helper then
    backs off (walks backwards) until its footprint has left the corridor.
    """
    others = [o for o in others if o.id != obstacle.id]
    dx, dy = goal[0] - start[0], goal[1] - start[1]
    L = math.hypot(dx, dy) or 1.0
    u = (dx / L, dy / L)
    half_width = robot_radius + margin
    leg = _aside(obstacle, start, u, half_width, margin, others, helper_radius, clearance, arena, goal,
                 robot_radius)
    if leg is not None:
        return ClearPathPushes(obstacle, 'aside', (leg,),
                             _back_off(leg, start, u, half_width, helper_radius, others, arena, back_off),
                             half_width)
    # Along the corridor: past every other obstacle near the push line, leaving a channel the
    # helper fits through (its inflated footprint twice, plus margin) to get round the obstacle.
    e_u = extent_along(obstacle, *u)
    c_along = (obstacle.x - start[0]) * u[0] + (obstacle.y - start[1]) * u[1]
    far = None
    for o in others:
        if point_segment_distance((o.x, o.y), (obstacle.x, obstacle.y), goal) < (
                helper_radius + robot_radius + margin + max(o.size_x, o.size_y)):
            o_far = max((cx - start[0]) * u[0] + (cy - start[1]) * u[1] for cx, cy in o.corners())
            if o_far > c_along - e_u:
                far = o_far if far is None else max(far, o_far)
    if far is None:
        return None
    target = far + 2.0 * (helper_radius + 0.02) + 2.0 * margin + e_u
    first = _leg(obstacle, u[0], u[1], target - c_along, others, helper_radius, clearance, arena)
    if first is None:
        return None
    second = _aside(first.final, start, u, half_width, margin, others, helper_radius, clearance, arena, goal,
                    robot_radius)
    if second is None:
        return None
    return ClearPathPushes(obstacle, 'along+aside', (first, second),
                         _back_off(second, start, u, half_width, helper_radius, others, arena, back_off), half_width)
