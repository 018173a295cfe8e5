"""2-D rigid-body contacts of the arena: circles (robots) and oriented rectangles (boxes).

The world is quasi-static: robots move kinematically (their feet carry them),
boxes only move when something pushes them. Every world step first applies
the robots' own motion, then :func:`resolve` removes the overlaps by moving
bodies apart along the contact normal (position-based, a few Gauss-Seidel
passes). Motion per step is a fraction of a millimetre, so nothing tunnels.

Rules:

- the arena boundary is a wall: nothing leaves ``[0, L] x [0, W]``;
- fixed boxes (``movable: false``) never move;
- robots never push robots: two overlapping robots are separated, the one
  that moved during this step taking the correction;
- a robot overlapping a movable box pushes it; the box translates and turns
  as a quasi-static pushed body (the contact point moves by the push, the
  split between translation and rotation given by the box's radius of
  gyration); a box pushed into a wall, a fixed box or another robot stops and
  then stops the robot as well.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
import math

import numpy as np

from smart_common.records import rect_corners

from .bodies import SimObstacle

#: Contacts closer than this (m) count as touching for the contact report.
CONTACT_SLOP = 5e-4
#: With more robots than this, each pass first finds the robot pairs within NEAR_MARGIN of touching (numpy)
#: and tests only those: 40 robots are 780 pairs, ~0.5 ms of Python per step for a handful of contacts.
PAIR_FILTER_FROM = 12
NEAR_MARGIN = 0.02  # m; a pass moves a body by far less, except right after a /place (the next pass sees it)


@dataclass
class Circle:
    """A robot's footprint: centre ``x, y`` (m), heading ``theta`` (rad), radius (m)."""

    key: int
    x: float
    y: float
    theta: float
    radius: float
    moved: float = 0.0  # length of this step's own motion, decides who yields


@dataclass
class Box:
    """An oriented rectangle the solver moves: centre, heading, full side lengths (m), height (m).

    The mutable working copy of a :class:`~smart_sim.bodies.SimObstacle` (:meth:`of`, :meth:`record`).
    """

    key: int
    x: float
    y: float
    theta: float
    size_x: float
    size_y: float
    height: float = 0.05
    movable: bool = True
    moved: bool = field(default=False, repr=False)

    @property
    def reach(self) -> float:
        """Half diagonal: no point of the box is farther from its centre."""
        return 0.5 * math.hypot(self.size_x, self.size_y)

    def corners(self) -> list[tuple[float, float]]:
        """The four corners, counter-clockwise from (+x, +y) half sizes."""
        return rect_corners(self.x, self.y, self.theta, self.size_x, self.size_y)

    @staticmethod
    def of(obstacle: SimObstacle) -> Box:
        """The solver's mutable copy of a box obstacle."""
        return Box(obstacle.id, obstacle.x, obstacle.y, obstacle.theta, obstacle.size_x, obstacle.size_y,
                   obstacle.height, obstacle.movable)

    def record(self) -> SimObstacle:
        """The box as it stands now, as the plain record."""
        return SimObstacle(self.key, self.x, self.y, self.theta, self.size_x, self.size_y, height=self.height,
                           movable=self.movable)


@dataclass(frozen=True)
class Contact:
    """One touching pair found while resolving; ``kind`` like ``robot-obstacle``."""

    kind: str
    a: int | None
    b: int | None
    x: float
    y: float


def wrap_angle(a: float) -> float:
    """Angle in (-pi, pi]."""
    a = math.fmod(a + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


def circle_box(cx: float, cy: float, r: float, box: Box) -> tuple[float, float, float, float, float] | None:
    """Penetration of a circle into a box.

    Returns ``(depth, nx, ny, px, py)`` with the unit normal pointing from the
    circle into the box and the contact point on the box, or ``None`` when
    they are apart (by more than :data:`CONTACT_SLOP`; a negative depth means a
    gap smaller than the slop).
    """
    dx, dy = cx - box.x, cy - box.y
    far = r + box.reach + CONTACT_SLOP
    if dx * dx + dy * dy > far * far:  # broad phase
        return None
    c, s = math.cos(box.theta), math.sin(box.theta)
    lx, ly = c * dx + s * dy, -s * dx + c * dy  # circle centre in the box frame
    hx, hy = box.size_x / 2.0, box.size_y / 2.0
    qx, qy = min(max(lx, -hx), hx), min(max(ly, -hy), hy)
    ex, ey = lx - qx, ly - qy
    d2 = ex * ex + ey * ey
    if d2 > 1e-18:
        d = math.sqrt(d2)
        depth = r - d
        if depth < -CONTACT_SLOP:
            return None
        nlx, nly = -ex / d, -ey / d  # from circle towards the box
    else:
        # centre inside the box: leave through the nearest side
        pen_x, pen_y = hx - abs(lx), hy - abs(ly)
        if pen_x < pen_y:
            nlx, nly = (-1.0 if lx > 0 else 1.0), 0.0
            depth = r + pen_x
            qx = hx if lx > 0 else -hx
        else:
            nlx, nly = 0.0, (-1.0 if ly > 0 else 1.0)
            depth = r + pen_y
            qy = hy if ly > 0 else -hy
    nx, ny = c * nlx - s * nly, s * nlx + c * nly
    px, py = box.x + c * qx - s * qy, box.y + s * qx + c * qy
    return depth, nx, ny, px, py


def _project(corners: list[tuple[float, float]], ax: float, ay: float) -> tuple[float, float]:
    vals = [x * ax + y * ay for x, y in corners]
    return min(vals), max(vals)


def box_box(a: Box, b: Box) -> tuple[float, float, float] | None:
    """Separating-axis test; ``(depth, nx, ny)`` with the normal from ``a`` to ``b``, or ``None``."""
    far = a.reach + b.reach + CONTACT_SLOP
    if (b.x - a.x) ** 2 + (b.y - a.y) ** 2 > far * far:  # broad phase
        return None
    ca, cb = a.corners(), b.corners()
    best = None
    for theta in (a.theta, b.theta):
        for ax, ay in ((math.cos(theta), math.sin(theta)), (-math.sin(theta), math.cos(theta))):
            amin, amax = _project(ca, ax, ay)
            bmin, bmax = _project(cb, ax, ay)
            depth = min(amax, bmax) - max(amin, bmin)
            if depth < -CONTACT_SLOP:
                return None
            if best is None or depth < best[0]:
                sign = 1.0 if (b.x - a.x) * ax + (b.y - a.y) * ay >= 0 else -1.0
                best = (depth, sign * ax, sign * ay)
    return best


def _push_box(box: Box, px: float, py: float, dx: float, dy: float) -> None:
    """Move ``box`` so that its point (px, py) moves by (dx, dy), quasi-statically."""
    rx, ry = px - box.x, py - box.y
    rho2 = (box.size_x ** 2 + box.size_y ** 2) / 12.0
    w = (rx * dy - ry * dx) / (rho2 + rx * rx + ry * ry)
    box.theta = wrap_angle(box.theta + w)
    # contact point velocity = v + w x r = d  ->  v = d - w x r
    box.x += dx + w * ry
    box.y += dy - w * rx
    box.moved = True


def _box_into_arena(box: Box, length: float, width: float) -> bool:
    xs, ys = zip(*box.corners(), strict=True)
    sx = max(0.0, -min(xs)) - max(0.0, max(xs) - length)
    sy = max(0.0, -min(ys)) - max(0.0, max(ys) - width)
    if sx or sy:
        box.x += sx
        box.y += sy
        return True
    return False


def _circle_into_arena(c: Circle, length: float, width: float) -> bool:
    r = c.radius
    x = min(max(c.x, r), length - r)
    y = min(max(c.y, r), width - r)
    hit = (x != c.x) or (y != c.y)
    c.x, c.y = x, y
    return hit


class _Contacts:
    """The touching pairs found while resolving, each kept once (its first contact point)."""

    def __init__(self) -> None:
        self._found: dict[tuple[str, int | None, int | None], Contact] = {}

    def note(self, kind: str, a: int | None, b: int | None, x: float, y: float) -> None:
        self._found.setdefault((kind, a, b), Contact(kind, a, b, x, y))

    def found(self) -> list[Contact]:
        return list(self._found.values())


def resolve(
    robots: list[Circle],
    boxes: list[Box],
    length: float,
    width: float,
    passes: int = 4,
) -> list[Contact]:
    """Remove overlaps in place; return the touching pairs (see the module docstring)."""
    contacts = _Contacts()
    n = len(robots)
    for _ in range(passes):
        near = _near_pairs(robots) if n > PAIR_FILTER_FROM else None
        changed = False
        for i, rb in enumerate(robots):
            changed |= _robot_in_arena(rb, length, width, contacts)
            changed |= _robot_against_boxes(rb, boxes, contacts)
            for other in (robots[i + 1:] if near is None else [robots[j] for j in near[i]]):
                changed |= _robots_apart(rb, other, contacts)
        for box in boxes:
            if box.movable and box.moved:  # a box that nothing moved this step cannot have run into anything
                changed |= _pushed_box(box, boxes, robots, length, width, contacts)
        if not changed:
            break
    # last word: no robot stays inside a box that could not move
    for rb in robots:
        for box in boxes:
            hit = circle_box(rb.x, rb.y, rb.radius, box)
            if hit is not None and hit[0] > 0.0:
                depth, nx, ny, _, _ = hit
                rb.x -= nx * depth
                rb.y -= ny * depth
        _circle_into_arena(rb, length, width)
    return contacts.found()


def _robot_in_arena(rb: Circle, length: float, width: float, contacts: _Contacts) -> bool:
    """The arena's wall against robot ``rb``: pushed back inside; True when it moved."""
    moved = _circle_into_arena(rb, length, width)
    if (rb.x - rb.radius <= CONTACT_SLOP or rb.y - rb.radius <= CONTACT_SLOP
            or rb.x + rb.radius >= length - CONTACT_SLOP or rb.y + rb.radius >= width - CONTACT_SLOP):
        contacts.note('robot-wall', rb.key, None, rb.x, rb.y)
    return moved


def _robot_against_boxes(rb: Circle, boxes: list[Box], contacts: _Contacts) -> bool:
    """Robot ``rb`` pushes the movable boxes it overlaps and is pushed out of the fixed ones; True when any moved."""
    changed = False
    for box in boxes:
        hit = circle_box(rb.x, rb.y, rb.radius, box)
        if hit is None:
            continue
        depth, nx, ny, px, py = hit
        contacts.note('robot-obstacle', rb.key, box.key, px, py)
        if depth <= 0.0:
            continue
        changed = True
        if box.movable:
            _push_box(box, px, py, nx * depth, ny * depth)
        else:
            rb.x -= nx * depth
            rb.y -= ny * depth
    return changed


def _robots_apart(rb: Circle, other: Circle, contacts: _Contacts) -> bool:
    """Two overlapping robots separated, the one that moved more this step taking more; True when they moved."""
    dx, dy = other.x - rb.x, other.y - rb.y
    d = math.hypot(dx, dy)
    depth = rb.radius + other.radius - d
    if depth < -CONTACT_SLOP:
        return False
    a, b = sorted((rb.key, other.key))
    contacts.note('robot-robot', a, b, (rb.x + other.x) / 2, (rb.y + other.y) / 2)
    if depth <= 0.0:
        return False
    if d < 1e-12:
        dx, dy, d = 1.0, 0.0, 1.0
    nx, ny = dx / d, dy / d
    total = rb.moved + other.moved
    share = 0.5 if total <= 0.0 else rb.moved / total
    rb.x -= nx * depth * share
    rb.y -= ny * depth * share
    other.x += nx * depth * (1.0 - share)
    other.y += ny * depth * (1.0 - share)
    return True


def _pushed_box(box: Box, boxes: list[Box], robots: list[Circle], length: float, width: float,
                contacts: _Contacts) -> bool:
    """A box pushed this step against the wall, the other boxes and the robots; True when anything moved."""
    changed = False
    if _box_into_arena(box, length, width):
        contacts.note('obstacle-wall', box.key, None, box.x, box.y)
        changed = True
    for other in boxes:
        if other is not box:
            changed |= _boxes_apart(box, other, contacts)
    for rb in robots:
        hit = circle_box(rb.x, rb.y, rb.radius, box)
        if hit is None or hit[0] <= 0.0 or rb.moved > 0.0:
            # a box never pushes a robot: the robot that pushed it is stopped in the next pass by the box's
            # new place; only a robot at rest makes the box yield
            continue
        depth, nx, ny, _, _ = hit
        box.x += nx * depth
        box.y += ny * depth
        changed = True
    return changed


def _boxes_apart(box: Box, other: Box, contacts: _Contacts) -> bool:
    """Pushed ``box`` against ``other``: a movable one still is pushed on, else ``box`` yields; True when moved."""
    hit = box_box(box, other)
    if hit is None:
        return False
    depth, nx, ny = hit
    a, b = sorted((box.key, other.key))
    contacts.note('obstacle-obstacle', a, b, (box.x + other.x) / 2, (box.y + other.y) / 2)
    if depth <= 0.0:
        return False
    if other.movable and box.moved and not other.moved:
        other.x += nx * depth
        other.y += ny * depth
        other.moved = True
    elif other.movable and box.moved == other.moved:
        box.x -= nx * depth / 2
        box.y -= ny * depth / 2
        other.x += nx * depth / 2
        other.y += ny * depth / 2
    else:
        box.x -= nx * depth
        box.y -= ny * depth
    return True


def pair_distances(robots: Sequence[Circle]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every pair i < j of ``robots`` (row-major, j ascending within i) and their centre distance (m).

    The one pairwise computation of the contacts: the near-pair filter, the
    smallest distance and the smallest gap all read it.
    """
    xy = np.array([(r.x, r.y) for r in robots], dtype=np.float64).reshape(-1, 2)
    i, j = np.triu_indices(len(robots), 1)
    return i, j, np.hypot(xy[j, 0] - xy[i, 0], xy[j, 1] - xy[i, 1])


def _near_pairs(robots: list[Circle]) -> list[list[int]]:
    """Per robot i, the indices j > i (ascending) of robots within NEAR_MARGIN of touching it."""
    i, j, d = pair_distances(robots)
    rad = np.array([r.radius for r in robots])
    close = d <= rad[i] + rad[j] + CONTACT_SLOP + NEAR_MARGIN
    out: list[list[int]] = [[] for _ in robots]
    for a, b in zip(i[close].tolist(), j[close].tolist(), strict=True):
        out[a].append(b)
    return out


def min_distance(robots: Sequence[Circle]) -> float | None:
    """Smallest centre-to-centre distance between two robots, or ``None`` for fewer than two."""
    _, _, d = pair_distances(robots)
    return float(d.min()) if d.size else None


def min_gap(robots: Sequence[Circle]) -> float | None:
    """Smallest distance minus both footprint radii over every pair (negative: overlap), or ``None``."""
    i, j, d = pair_distances(robots)
    if not d.size:
        return None
    rad = np.array([r.radius for r in robots])
    return float((d - rad[i] - rad[j]).min())
