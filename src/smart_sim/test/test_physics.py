"""Contacts of circles (robots) and oriented boxes: walls, blocking, pushing."""

from __future__ import annotations

import math

import pytest

from smart_sim import physics
from smart_sim.physics import Box, Circle

L, W = 2.0, 1.5


def test_circle_stays_inside_the_walls():
    c = Circle(1, 1.99, -0.2, 0.0, 0.14)
    contacts = physics.resolve([c], [], L, W)
    assert c.x == pytest.approx(L - 0.14)
    assert c.y == pytest.approx(0.14)
    assert any(ct.kind == 'robot-wall' for ct in contacts)


def test_robot_cannot_enter_a_fixed_box():
    box = Box(1, 1.0, 0.75, 0.3, 0.2, 0.4, movable=False)
    c = Circle(1, 0.85, 0.75, 0.0, 0.14, moved=0.01)
    physics.resolve([c], [box], L, W)
    hit = physics.circle_box(c.x, c.y, c.radius, box)
    assert hit is None or hit[0] <= 1e-9
    assert (box.x, box.y, box.theta) == (1.0, 0.75, 0.3)


def test_robot_pushes_a_movable_box_straight_when_centred():
    box = Box(1, 1.0, 0.75, 0.0, 0.1, 0.2, movable=True)
    c = Circle(1, 1.0 - 0.05 - 0.14 + 0.01, 0.75, 0.0, 0.14, moved=0.01)
    physics.resolve([c], [box], L, W)
    assert box.x == pytest.approx(1.01, abs=1e-6)
    assert box.y == pytest.approx(0.75, abs=1e-6)
    assert abs(box.theta) < 1e-9


def test_off_centre_push_turns_the_box():
    box = Box(1, 1.0, 0.75, 0.0, 0.1, 0.4, movable=True)
    c = Circle(1, 1.0 - 0.05 - 0.14 + 0.01, 0.85, 0.0, 0.14, moved=0.01)
    physics.resolve([c], [box], L, W)
    assert box.x > 1.0
    assert box.theta < 0.0  # pushed towards +x above its centre: turns clockwise


def test_box_pushed_into_the_wall_stops_the_robot():
    box = Box(1, L - 0.05, 0.75, 0.0, 0.1, 0.2, movable=True)
    c = Circle(1, L - 0.1 - 0.14 + 0.01, 0.75, 0.0, 0.14, moved=0.01)
    physics.resolve([c], [box], L, W)
    assert max(x for x, _ in box.corners()) <= L + 1e-9
    hit = physics.circle_box(c.x, c.y, c.radius, box)
    assert hit is None or hit[0] <= 1e-6


def test_robots_block_each_other_and_the_mover_yields():
    a = Circle(1, 1.0, 0.75, 0.0, 0.14, moved=0.01)
    b = Circle(2, 1.25, 0.75, 0.0, 0.14, moved=0.0)
    contacts = physics.resolve([a, b], [], L, W)
    assert math.hypot(b.x - a.x, b.y - a.y) == pytest.approx(0.28, abs=1e-9)
    assert (b.x, b.y) == (1.25, 0.75)
    assert [ct.kind for ct in contacts] == ['robot-robot']


def test_box_box_separating_axis():
    a = Box(1, 0.0, 0.0, 0.0, 0.2, 0.2)
    b = Box(2, 0.19, 0.0, 0.0, 0.2, 0.2)
    depth, nx, ny = physics.box_box(a, b)
    assert depth == pytest.approx(0.01)
    assert (nx, ny) == pytest.approx((1.0, 0.0))
    assert physics.box_box(a, Box(3, 0.5, 0.0, 0.7, 0.2, 0.2)) is None


def test_wrap_angle():
    assert physics.wrap_angle(3 * math.pi) == pytest.approx(math.pi)
    assert physics.wrap_angle(-math.pi) == pytest.approx(math.pi)
    assert physics.wrap_angle(0.5) == pytest.approx(0.5)


def test_many_robots_resolve_as_with_every_pair_tested(monkeypatch):
    """Above PAIR_FILTER_FROM robots only near pairs are tested: same result as testing every pair."""
    import random

    rng = random.Random(5)

    def crowd() -> list[Circle]:
        rng.seed(5)
        out = []
        for k in range(30):  # a 6 x 5 grid 0.27-0.29 m apart: many pairs just overlap, most are far
            out.append(Circle(k, 0.2 + 0.28 * (k % 6) + rng.uniform(-0.01, 0.01),
                              0.2 + 0.28 * (k // 6) + rng.uniform(-0.01, 0.01), 0.0, 0.14,
                              moved=rng.uniform(0.0, 1e-3)))
        return out

    filtered = crowd()
    c1 = physics.resolve(filtered, [], L, W)
    d1 = physics.min_distance(filtered)  # numpy above PAIR_FILTER_FROM
    monkeypatch.setattr(physics, 'PAIR_FILTER_FROM', 1000)
    every = crowd()
    c2 = physics.resolve(every, [], L, W)
    assert sum(ct.kind == 'robot-robot' for ct in c2) > 10
    assert sorted((c.kind, c.a, c.b) for c in c1) == sorted((c.kind, c.a, c.b) for c in c2)
    for a, b in zip(filtered, every, strict=True):
        assert (a.x, a.y) == pytest.approx((b.x, b.y), abs=1e-12)
    assert d1 == pytest.approx(physics.min_distance(every), abs=1e-12)
