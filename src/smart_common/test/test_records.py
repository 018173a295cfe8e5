"""The shared records: rectangle corners and the obstacle's geometry."""

import math

import pytest

from smart_common.records import LinkState, Obstacle, rect_corners


def test_rect_corners_counter_clockwise_from_plus_plus():
    assert rect_corners(1.0, 1.0, 0.0, 2.0, 1.0) == [(2.0, 1.5), (0.0, 1.5), (0.0, 0.5), (2.0, 0.5)]
    turned = rect_corners(0.0, 0.0, math.pi / 2, 2.0, 1.0)
    assert turned[0] == pytest.approx((-0.5, 1.0))
    # counter-clockwise: positive shoelace area equal to the rectangle's
    area = 0.5 * sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in zip(turned, turned[1:] + turned[:1], strict=True))
    assert area == pytest.approx(2.0)


def test_obstacle_corners_and_reach():
    ob = Obstacle(3, 0.5, 0.5, 0.3, 0.2, 0.1)
    assert ob.corners() == rect_corners(0.5, 0.5, 0.3, 0.2, 0.1)
    assert ob.reach == pytest.approx(0.5 * math.hypot(0.2, 0.1))
    assert max(math.hypot(x - 0.5, y - 0.5) for x, y in ob.corners()) == pytest.approx(ob.reach)


def test_link_state_defaults_are_a_link_that_is_down_and_idle():
    s = LinkState(4)
    assert (s.connected, s.busy, s.primitive, s.sequence) == (False, False, 0, 0)
