"""Geometry of the supervisor: rectangles, corridors and the clear_path push."""

from __future__ import annotations

import math

import pytest

from smart_common.records import Obstacle
from smart_control.supervisor import geometry as g

BOX = Obstacle(1, 1.0, 0.75, 0.0, 0.2, 0.4)


def test_point_and_segment_distances():
    assert g.point_rect_distance(BOX, (1.0, 0.75)) == 0.0
    assert g.point_rect_distance(BOX, (1.2, 0.75)) == pytest.approx(0.1)
    assert g.point_rect_distance(BOX, (1.2, 1.05)) == pytest.approx(math.hypot(0.1, 0.1))
    assert g.segment_rect_distance(BOX, (0.0, 0.75), (2.0, 0.75)) == 0.0
    assert g.segment_rect_distance(BOX, (0.0, 1.05), (2.0, 1.05)) == pytest.approx(0.1)
    rotated = Obstacle(2, 1.0, 0.75, math.pi / 2, 0.4, 0.2)
    assert g.point_rect_distance(rotated, (1.2, 0.75)) == pytest.approx(0.1)


def test_rect_overlap_and_obstacle_at():
    other = Obstacle(2, 1.25, 0.75, 0.0, 0.2, 0.2)
    assert not g.rects_overlap(BOX, other)
    assert g.rects_overlap(BOX, other, margin=0.06)
    assert g.obstacle_at((1.05, 0.8), [BOX]) is BOX
    assert g.obstacle_at((1.15, 0.75), [BOX], margin=0.1) is BOX
    assert g.obstacle_at((1.15, 0.75), [BOX], margin=0.04) is None


def test_blocking_obstacle_is_the_nearest_in_the_corridor():
    far = Obstacle(2, 1.6, 0.75, 0.0, 0.1, 0.1)
    aside = Obstacle(3, 0.6, 1.3, 0.0, 0.1, 0.1)
    assert g.blocking_obstacle((0.3, 0.75), (1.8, 0.75), [far, BOX, aside], 0.19) is BOX
    assert g.blocking_obstacle((0.3, 0.75), (1.8, 0.75), [aside], 0.19) is None


def _check_leg(leg, others, rb):
    # Staging is behind the obstacle (opposite to the push) and free for the helper.
    v = (leg.staging[0] - leg.start.x, leg.staging[1] - leg.start.y)
    assert v[0] * leg.push_dir[0] + v[1] * leg.push_dir[1] < 0
    assert g.obstacle_at(leg.staging, [*others, leg.start], rb - 1e-9) is None
    # The helper's push line is the push direction, and the obstacle hits nothing on its way.
    w = (leg.push_end[0] - leg.staging[0], leg.push_end[1] - leg.staging[1])
    assert abs(w[0] * leg.push_dir[1] - w[1] * leg.push_dir[0]) < 1e-9
    assert not any(g.rects_overlap(leg.final, o) for o in others)


def _check_plan(p, start, goal, ra, rb, others):
    # The obstacle ends out of A's corridor, never on A's goal; the last push is perpendicular to the corridor.
    assert g.segment_rect_distance(p.final, start, goal) >= p.corridor_half_width - 1e-9
    assert g.point_rect_distance(p.final, goal) >= ra
    ux, uy = (goal[0] - start[0]), (goal[1] - start[1])
    last = p.legs[-1]
    assert abs(last.push_dir[0] * ux + last.push_dir[1] * uy) < 1e-9
    for leg in p.legs:
        _check_leg(leg, others, rb)
    # After backing off, the helper's footprint is out of the corridor.
    end = (last.push_end[0] - last.push_dir[0] * p.back_off, last.push_end[1] - last.push_dir[1] * p.back_off)
    assert g.point_segment_distance(end, start, goal) >= p.corridor_half_width + rb - 1e-6


def test_open_floor_pushes_aside_towards_the_nearer_side():
    box = Obstacle(5, 1.0, 0.70, 0.0, 0.12, 0.12)
    start, goal = (0.3, 0.75), (1.7, 0.75)
    p = g.clear_path_pushes(start, goal, box, [box], 0.14, 0.14, (2.0, 1.5))
    assert p is not None and p.mode == 'aside' and len(p.legs) == 1
    assert p.legs[0].push_dir == pytest.approx((0.0, -1.0))  # its centre is below A's line: push it down
    _check_plan(p, start, goal, 0.14, 0.14, [])


def _gap_in_a_wall():
    # The example2 scenario (sizes as vision reports them): a wall with one gap, the movable box in it.
    wall = [Obstacle(1, 1.0, 0.275, -math.pi / 2, 0.55, 0.11),
            Obstacle(2, 1.0, 1.225, -math.pi / 2, 0.55, 0.11)]
    box = Obstacle(3, 1.0, 0.75, -math.pi / 2, 0.32, 0.14)
    start, goal = (0.42, 0.75), (1.70, 0.75)
    return wall, box, start, goal, g.clear_path_pushes(start, goal, box, [*wall, box], 0.14, 0.14, (2.0, 1.5))


def test_gap_in_a_wall_pushes_along_then_aside():
    wall, _box, start, goal, p = _gap_in_a_wall()
    assert p is not None and p.mode == 'along+aside'
    first, second = p.legs
    assert first.push_dir == pytest.approx((1.0, 0.0))
    # After the first push the helper fits between the wall and the box (its footprint twice plus margin).
    near_face = first.final.x - g.extent_along(first.final, 1.0, 0.0)
    assert near_face - 1.055 >= 2 * 0.16
    assert abs(second.push_dir[1]) == pytest.approx(1.0)
    _check_plan(p, start, goal, 0.14, 0.14, wall)


def test_polyline_blocked():
    assert g.polyline_blocked([(0.3, 0.75), (1.7, 0.75)], [BOX], 0.05)
    assert not g.polyline_blocked([(0.3, 0.2), (1.7, 0.2)], [BOX], 0.05)
    assert g.polyline_blocked([(0.3, 0.2), (1.7, 0.2)], [], 0.0, discs=[((1.0, 0.25), 0.1)])


def test_staging_keeps_the_clearance_from_walls_too():
    # A push whose staging point would stand just the helper's radius from a wall: the planner
    # refuses such a goal (it needs more than radius + safety margin), so the push is not taken.
    box = Obstacle(5, 1.0, 0.75, 0.0, 0.12, 0.12)
    staging_x = 1.0 - 0.06 - 0.14 - 0.04
    wall = Obstacle(6, staging_x - 0.14 - 0.03 - 0.05, 0.75, 0.0, 0.10, 0.60)  # 0.03 m from the disc
    assert g._leg(box, 1.0, 0.0, 0.2, [wall], 0.14, 0.04, (2.0, 1.5)) is None
    far_wall = Obstacle(6, staging_x - 0.14 - 0.05 - 0.05, 0.75, 0.0, 0.10, 0.60)
    leg = g._leg(box, 1.0, 0.0, 0.2, [far_wall], 0.14, 0.04, (2.0, 1.5))
    assert leg is not None and leg.staging == pytest.approx((staging_x, 0.75))


def test_the_next_push_is_aimed_again_from_where_the_obstacle_is_seen():
    wall, _box, _start, _goal, p = _gap_in_a_wall()
    second = p.legs[1]
    # The first push left the box 3 cm short, 2 cm towards the next staging point, turned by 8 degrees.
    b = second.start
    seen = Obstacle(3, b.x - 0.03, b.y - 0.02 * second.push_dir[1], b.theta + math.radians(8), b.size_x, b.size_y)
    assert g.point_rect_distance(seen, second.staging) < 0.14 + 0.04 - 0.005  # the old staging is too close
    leg = g.re_aim(second, seen, [*wall, seen], 0.14, 0.04, (2.0, 1.5))
    assert leg is not None and leg.push_dir == second.push_dir
    # It still ends as far along the push as planned (across the push it stays where it is).
    along = lambda ob: ob.x * second.push_dir[0] + ob.y * second.push_dir[1]  # noqa: E731
    assert along(leg.final) == pytest.approx(along(second.final))
    assert g.point_rect_distance(seen, leg.staging) >= 0.14 + 0.04 - 1e-6
    assert all(g.point_rect_distance(w, leg.staging) > 0.14 + 0.04 for w in wall)
    # A staging point that still has its clearance is kept: the push as planned.
    assert g.re_aim(second, second.start, [*wall, second.start], 0.14, 0.04, (2.0, 1.5)) is second
