"""Geometry of the supervisor: rectangles, corridors and the clear_path push."""

from __future__ import annotations

import math

import pytest

from smart_control.supervisor import geometry as g
from smart_control.supervisor.model import ObstacleView

BOX = ObstacleView(1, 1.0, 0.75, 0.0, 0.2, 0.4)


def test_point_and_segment_distances():
    assert g.point_rect_distance(BOX, (1.0, 0.75)) == 0.0
    assert g.point_rect_distance(BOX, (1.2, 0.75)) == pytest.approx(0.1)
    assert g.point_rect_distance(BOX, (1.2, 1.05)) == pytest.approx(math.hypot(0.1, 0.1))
    assert g.segment_rect_distance(BOX, (0.0, 0.75), (2.0, 0.75)) == 0.0
    assert g.segment_rect_distance(BOX, (0.0, 1.05), (2.0, 1.05)) == pytest.approx(0.1)
    rotated = ObstacleView(2, 1.0, 0.75, math.pi / 2, 0.4, 0.2)
    assert g.point_rect_distance(rotated, (1.2, 0.75)) == pytest.approx(0.1)


def test_rect_overlap_and_obstacle_at():
    other = ObstacleView(2, 1.25, 0.75, 0.0, 0.2, 0.2)
    assert not g.rects_overlap(BOX, other)
    assert g.rects_overlap(BOX, other, margin=0.06)
    assert g.obstacle_at((1.05, 0.8), [BOX]) is BOX
    assert g.obstacle_at((1.15, 0.75), [BOX], margin=0.1) is BOX
    assert g.obstacle_at((1.15, 0.75), [BOX], margin=0.04) is None


def test_blocking_obstacle_is_the_nearest_in_the_corridor():
    far = ObstacleView(2, 1.6, 0.75, 0.0, 0.1, 0.1)
    aside = ObstacleView(3, 0.6, 1.3, 0.0, 0.1, 0.1)
    assert g.blocking_obstacle((0.3, 0.75), (1.8, 0.75), [far, BOX, aside], 0.19) is BOX
    assert g.blocking_obstacle((0.3, 0.75), (1.8, 0.75), [aside], 0.19) is None


def _check_plan(p, start, goal, ra, rb, others):
    # The obstacle ends out of A's corridor or (along) past the gap, never on A's goal.
    if p.mode == 'aside':
        assert g.segment_rect_distance(p.final, start, goal) >= p.corridor_half_width - 1e-9
        ux, uy = (goal[0] - start[0]), (goal[1] - start[1])
        assert abs(p.push_dir[0] * ux + p.push_dir[1] * uy) < 1e-9  # perpendicular to the corridor
    assert g.point_rect_distance(p.final, goal) >= ra
    # Staging is behind the obstacle (opposite to the push) and free for the helper.
    v = (p.staging[0] - p.obstacle.x, p.staging[1] - p.obstacle.y)
    assert v[0] * p.push_dir[0] + v[1] * p.push_dir[1] < 0
    assert g.obstacle_at(p.staging, [*others, p.obstacle], rb) is None
    # The helper's push line is the push direction.
    w = (p.push_end[0] - p.staging[0], p.push_end[1] - p.staging[1])
    assert abs(w[0] * p.push_dir[1] - w[1] * p.push_dir[0]) < 1e-9
    assert not any(g.rects_overlap(p.final, o) for o in others)


def test_open_floor_pushes_aside_towards_the_nearer_side():
    box = ObstacleView(5, 1.0, 0.70, 0.0, 0.12, 0.12)
    start, goal = (0.3, 0.75), (1.7, 0.75)
    p = g.plan_clear_path(start, goal, box, [box], 0.14, 0.14, (2.0, 1.5))
    assert p is not None and p.mode == 'aside'
    assert p.push_dir == pytest.approx((0.0, -1.0))  # its centre is below A's line: push it down
    _check_plan(p, start, goal, 0.14, 0.14, [])
    assert p.park is not None and p.park[1] > 0.75  # the helper waits on the other side


def test_gap_in_a_wall_pushes_along_the_corridor():
    # The example2 scenario: a wall with one gap, the movable box in the gap.
    wall = [ObstacleView(1, 1.0, 0.275, 0.0, 0.10, 0.55), ObstacleView(2, 1.0, 1.225, 0.0, 0.10, 0.55)]
    box = ObstacleView(3, 1.0, 0.75, 0.0, 0.12, 0.30)
    start, goal = (0.30, 0.75), (1.70, 0.75)
    p = g.plan_clear_path(start, goal, box, [*wall, box], 0.14, 0.14, (2.0, 1.5))
    assert p is not None and p.mode == 'along'
    assert p.push_dir == pytest.approx((1.0, 0.0))
    _check_plan(p, start, goal, 0.14, 0.14, wall)
    # The helper's centre ends beyond the wall by its radius (it can leave the gap).
    assert p.push_end[0] - 0.14 >= 1.05
    assert p.park is not None and g.obstacle_at(p.park, [*wall, p.final], 0.14) is None


def test_no_way_to_push_gives_none():
    # Boxed in on every side: nothing can move.
    box = ObstacleView(3, 1.0, 0.75, 0.0, 0.12, 0.12)
    walls = [ObstacleView(10 + k, 1.0 + dx, 0.75 + dy, 0.0, 0.1, 0.1)
             for k, (dx, dy) in enumerate([(0.12, 0), (0, 0.12), (0, -0.12), (-0.3, 0)])]
    assert g.plan_clear_path((0.3, 0.75), (1.7, 0.75), box, [*walls, box], 0.14, 0.14, (2.0, 1.5)) is None


def test_polyline_blocked():
    assert g.polyline_blocked([(0.3, 0.75), (1.7, 0.75)], [BOX], 0.05)
    assert not g.polyline_blocked([(0.3, 0.2), (1.7, 0.2)], [BOX], 0.05)
    assert g.polyline_blocked([(0.3, 0.2), (1.7, 0.2)], [], 0.0, discs=[((1.0, 0.25), 0.1)])
