"""Plane geometry for the supervisor: obstacles as rotated rectangles, corridors, clear_path poses.

Obstacles are the minimum-area rectangles the vision node reports
(:class:`.model.ObstacleView`); robots are discs (footprint radius).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
import itertools
import math

from .model import ObstacleView

Point = tuple[float, float]


def _to_local(ob: ObstacleView, p: Point) -> Point:
    c, s = math.cos(ob.theta), math.sin(ob.theta)
    dx, dy = p[0] - ob.x, p[1] - ob.y
    return (c * dx + s * dy, -s * dx + c * dy)


def point_rect_distance(ob: ObstacleView, p: Point) -> float:
    """Distance from ``p`` to the obstacle's rectangle (0 inside it)."""
    lx, ly = _to_local(ob, p)
    ex = max(abs(lx) - ob.size_x / 2.0, 0.0)
    ey = max(abs(ly) - ob.size_y / 2.0, 0.0)
    return math.hypot(ex, ey)


def segment_rect_distance(ob: ObstacleView, a: Point, b: Point) -> float:
    """Smallest distance between segment ``a``–``b`` and the obstacle's rectangle (0 when they touch).

    Computed exactly for the segment/rectangle pair: the minimum is reached at a
    segment end, or where the segment crosses the rectangle, or at a rectangle
    corner's projection on the segment.
    """
    if _segment_hits_rect(ob, a, b):
        return 0.0
    best = min(point_rect_distance(ob, a), point_rect_distance(ob, b))
    for corner in rect_corners(ob):
        best = min(best, point_segment_distance(corner, a, b))
    return best


def rect_corners(ob: ObstacleView) -> list[Point]:
    """The obstacle rectangle's four corners, counter-clockwise."""
    c, s = math.cos(ob.theta), math.sin(ob.theta)
    hx, hy = ob.size_x / 2.0, ob.size_y / 2.0
    out = []
    for lx, ly in ((hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy)):
        out.append((ob.x + c * lx - s * ly, ob.y + s * lx + c * ly))
    return out


def point_segment_distance(p: Point, a: Point, b: Point) -> float:
    """Distance from ``p`` to the segment ``a``–``b``."""
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    L2 = dx * dx + dy * dy
    t = 0.0 if L2 == 0.0 else max(0.0, min(1.0, ((p[0] - ax) * dx + (p[1] - ay) * dy) / L2))
    return math.hypot(p[0] - (ax + t * dx), p[1] - (ay + t * dy))


def _segment_hits_rect(ob: ObstacleView, a: Point, b: Point) -> bool:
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


def obstacle_at(p: Point, obstacles: Iterable[ObstacleView], margin: float = 0.0) -> ObstacleView | None:
    """The first obstacle within ``margin`` of ``p`` (``p`` inside it when margin is 0), or None."""
    for ob in obstacles:
        if point_rect_distance(ob, p) <= margin:
            return ob
    return None


def polyline_blocked(
    points: Sequence[Point],
    obstacles: Iterable[ObstacleView],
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


def extent_along(ob: ObstacleView, ux: float, uy: float) -> float:
    """Half the width of the obstacle's rectangle measured along the unit direction (ux, uy)."""
    c, s = math.cos(ob.theta), math.sin(ob.theta)
    return abs(ux * c + uy * s) * ob.size_x / 2.0 + abs(-ux * s + uy * c) * ob.size_y / 2.0


def rects_overlap(a: ObstacleView, b: ObstacleView, margin: float = 0.0) -> bool:
    """Whether two rotated rectangles overlap, or come closer than ``margin`` (separating axis test)."""
    ca, cb = rect_corners(a), rect_corners(b)
    for ob in (a, b):
        for theta in (ob.theta, ob.theta + math.pi / 2.0):
            ux, uy = math.cos(theta), math.sin(theta)
            pa = [x * ux + y * uy for x, y in ca]
            pb = [x * ux + y * uy for x, y in cb]
            if max(pa) + margin < min(pb) or max(pb) + margin < min(pa):
                return False
    return True


def moved(ob: ObstacleView, dx: float, dy: float) -> ObstacleView:
    """The obstacle shifted by (dx, dy)."""
    return ObstacleView(ob.id, ob.x + dx, ob.y + dy, ob.theta, ob.size_x, ob.size_y)


@dataclass(frozen=True)
class ClearPathPlan:
    """How the helper clears robot A's corridor (the paper's Example 2).

    ``mode``: 'aside' (pushed perpendicular to A's corridor) or 'along' (pushed
    along it, away from A, e.g. out of a gap in a wall); ``push_dir``: unit
    push direction; ``push_distance``: how far the obstacle moves;
    ``staging``: where helper B stands behind the obstacle; ``push_end``: B's
    centre when the push is done; ``park``: where B waits off A's corridor
    (None: no free spot found, B only backs off); ``final``: the obstacle
    where it ends.
    """

    obstacle: ObstacleView
    mode: str
    push_dir: Point
    push_distance: float
    staging: Point
    push_end: Point
    park: Point | None
    final: ObstacleView
    corridor_half_width: float


def blocking_obstacle(
    start: Point, goal: Point, obstacles: Iterable[ObstacleView], half_width: float
) -> ObstacleView | None:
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


def _free_disc(p: Point, radius: float, obstacles: Sequence[ObstacleView], arena: tuple[float, float]) -> bool:
    return inside_arena(p, arena[0], arena[1], radius) and obstacle_at(p, obstacles, radius) is None


def _inside_arena_rect(ob: ObstacleView, arena: tuple[float, float]) -> bool:
    return all(inside_arena(c, arena[0], arena[1]) for c in rect_corners(ob))


def _sweep_free(ob: ObstacleView, ux: float, uy: float, dist: float, others: Sequence[ObstacleView]) -> bool:
    n = max(1, int(dist / 0.01))
    for k in range(n + 1):
        shifted = moved(ob, ux * dist * k / n, uy * dist * k / n)
        if any(rects_overlap(shifted, o, 0.005) for o in others):
            return False
    return True


def plan_clear_path(
    start: Point,
    goal: Point,
    obstacle: ObstacleView,
    others: Sequence[ObstacleView],
    robot_radius: float,
    helper_radius: float,
    arena: tuple[float, float],
    margin: float = 0.05,
    clearance: float = 0.04,
) -> ClearPathPlan | None:
    """Choose how the helper pushes ``obstacle`` out of robot A's corridor start→goal (None: no way found).

    The corridor's half width is A's footprint radius plus ``margin``.
    Candidates, in order: perpendicular to the corridor towards the side the
    obstacle's centre lies on, then the other side (the obstacle ends
    ``margin`` beyond the corridor), then along the corridor away from A
    (for an obstacle plugging a gap: pushed until helper and A can leave the
    gap, but not onto A's goal). A candidate is taken when the helper's
    staging point is free, the obstacle's sweep hits no other obstacle and
    stays in the arena, and the helper's push line is clear of the others.
    """
    others = [o for o in others if o.id != obstacle.id]
    dx, dy = goal[0] - start[0], goal[1] - start[1]
    L = math.hypot(dx, dy) or 1.0
    ux, uy = dx / L, dy / L
    nx, ny = -uy, ux  # left normal of the corridor
    offset = (obstacle.x - start[0]) * nx + (obstacle.y - start[1]) * ny
    half_width = robot_radius + margin
    side = 1.0 if offset >= 0.0 else -1.0
    candidates: list[tuple[str, float, float, float]] = []
    for sign in (side, -side):
        px, py = sign * nx, sign * ny
        e = extent_along(obstacle, px, py)
        candidates.append(('aside', px, py, max(0.0, half_width + e + margin - offset * sign)))
    # Along the corridor: past every other obstacle that narrows the helper's push line.
    e_u = extent_along(obstacle, ux, uy)
    c_along = (obstacle.x - start[0]) * ux + (obstacle.y - start[1]) * uy
    reach = helper_radius + robot_radius + margin
    exit_along = c_along
    for o in others:
        if point_segment_distance((o.x, o.y), (obstacle.x, obstacle.y), goal) < reach + max(o.size_x, o.size_y):
            far = max((cx - start[0]) * ux + (cy - start[1]) * uy for cx, cy in rect_corners(o))
            if far > c_along - e_u:
                exit_along = max(exit_along, far + helper_radius + margin + e_u + helper_radius)
    goal_along = L
    max_along = goal_along - (e_u + robot_radius + margin)
    if exit_along > c_along and exit_along <= max_along:
        candidates.append(('along', ux, uy, exit_along - c_along))
    elif exit_along == c_along:
        candidates.append(('along', ux, uy, max(0.0, min(max_along - c_along, 2.0 * e_u + 2.0 * margin))))
    for mode, px, py, dist in candidates:
        e = extent_along(obstacle, px, py)
        final = moved(obstacle, px * dist, py * dist)
        behind = e + helper_radius + clearance
        staging = (obstacle.x - px * behind, obstacle.y - py * behind)
        contact = e + helper_radius
        push_end = (final.x - px * contact, final.y - py * contact)
        if dist <= 0.0 or not _free_disc(staging, helper_radius, [*others, obstacle], arena):
            continue
        if not _inside_arena_rect(final, arena) or not _sweep_free(obstacle, px, py, dist, others):
            continue
        if polyline_blocked([staging, push_end], others, helper_radius * 0.9):
            continue
        if point_rect_distance(final, goal) < robot_radius + margin:
            continue
        park = _park(start, ux, uy, nx, ny, push_end, half_width, helper_radius, margin, [*others, final], arena,
                     prefer=-1.0 if mode == 'aside' and (px * nx + py * ny) > 0 else 1.0)
        return ClearPathPlan(obstacle, mode, (px, py), dist, staging, push_end, park, final, half_width)
    return None


def _park(start: Point, ux: float, uy: float, nx: float, ny: float, near: Point, half_width: float,
          helper_radius: float, margin: float, obstacles: Sequence[ObstacleView],
          arena: tuple[float, float], prefer: float) -> Point | None:
    """A free spot for the helper beside A's corridor, level with ``near`` (the preferred side first)."""
    along = (near[0] - start[0]) * ux + (near[1] - start[1]) * uy
    base = (start[0] + ux * along, start[1] + uy * along)
    off = half_width + helper_radius + margin
    for extra in (0.0, 0.05, 0.10, -0.05, -0.10, 0.15, 0.20):
        for sign in (prefer, -prefer):
            p = (base[0] + ux * extra + sign * nx * off, base[1] + uy * extra + sign * ny * off)
            if _free_disc(p, helper_radius + 0.02, obstacles, arena):
                return p
    return None
