"""Prioritized space-time coordination with the reservation table."""

from __future__ import annotations

import numpy as np
import pytest

from smart_planner.coordination import Trajectory
from smart_planner.grid import GridMap
from smart_planner.planner import Planner, PlannerConfig

R1, R2, MARGIN = 0.08, 0.07, 0.02
SAFETY = R1 + R2 + MARGIN


def _min_distance(a: Trajectory, b: Trajectory, dt: float = 0.01) -> tuple[float, float]:
    t = np.arange(min(a.start_time, b.start_time), max(a.end_time, b.end_time) + 1.0, dt)
    d = np.hypot(*(a.positions(t) - b.positions(t)).T)
    i = int(np.argmin(d))
    return float(d[i]), float(t[i])


def _planner(**kw) -> Planner:
    planner = Planner(PlannerConfig(safety_margin=MARGIN, robot_speed=0.05, **kw), {1: R1, 2: R2})
    planner.set_map(GridMap(np.zeros((150, 200), dtype=bool), 0.01))
    return planner


def test_crossing_robots_are_timed_not_to_meet() -> None:
    planner = _planner()
    now = 1000.0
    first = planner.plan_path(1, (0.3, 0.75), (1.7, 0.75), {2: (1.0, 0.2)}, now=now)
    second = planner.plan_path(2, (1.0, 0.2), (1.0, 1.3), {1: (0.3, 0.75)}, now=now)
    assert first.success and second.success, (first.message, second.message)
    assert first.waits == []
    # Both paths go straight: the crossing is resolved in time, not by a detour.
    assert len(first.waypoints) == 2 and np.ptp(second.waypoints[:, 0]) == pytest.approx(0.0)
    t1 = planner.reservations.get(1)
    t2 = planner.reservations.get(2)
    dist, when = _min_distance(t1, t2)
    assert dist >= SAFETY, f'robots come {dist:.3f} m close at t={when - now:.2f} s (safety {SAFETY} m)'
    # Without the wait they would have met: the test can fail.
    naive = Trajectory(2, np.array([now, now + 1.1 / 0.05]), np.array([[1.0, 0.2], [1.0, 1.3]]), R2)
    assert _min_distance(t1, naive)[0] < SAFETY
    # The result says who waits where, for whom.
    assert len(second.waits) >= 1
    wait = second.waits[0]
    assert wait.robot_id == 2 and wait.for_robot == 1 and wait.duration > 0
    assert 'robot 2 waits' in second.message and 'for robot 1' in second.message
    assert second.times is not None and np.all(np.diff(second.times) > 0)
    assert any(np.allclose(second.waypoints[i], second.waypoints[i + 1]) for i in range(len(second.waypoints) - 1))


def test_replanning_a_robot_replaces_its_reservation_and_plans_expire() -> None:
    planner = _planner(reservation_hold=2.0)
    planner.plan_path(1, (0.3, 0.75), (1.7, 0.75), {}, now=0.0)
    end = planner.reservations.get(1).end_time
    again = planner.plan_path(1, (0.3, 0.75), (1.7, 0.75), {}, now=1.0)
    assert again.waits == [], 'a robot never waits for its own old path'
    assert len(planner.reservations.active(now=1.0)) == 1
    assert planner.reservations.active(now=end + 1.0 + 2.5) == []


def test_goal_on_a_reserved_goal_is_refused_and_paths_avoid_it() -> None:
    planner = _planner()
    planner.plan_path(1, (0.3, 0.75), (1.0, 0.75), {}, now=0.0)
    refused = planner.plan_path(2, (1.0, 0.2), (1.0, 0.8), {1: (0.3, 0.75)}, now=0.0)
    assert not refused.success and 'planned goal' in refused.message
    around = planner.plan_path(2, (1.0, 0.2), (1.0, 1.3), {1: (0.3, 0.75)}, now=0.0)
    assert around.success, around.message
    dist, _ = _min_distance(planner.reservations.get(1), planner.reservations.get(2))
    assert dist >= SAFETY


def test_many_crossings_stay_apart() -> None:
    planner = _planner()
    rng = np.random.default_rng(7)
    for trial in range(4):
        planner.reservations.clear()
        a = (0.25, 0.4 + 0.7 * rng.random())
        b = (0.6 + 0.8 * rng.random(), 0.25)
        first = planner.plan_path(1, a, (1.75, 1.5 - a[1]), {2: b}, now=10.0 * trial)
        second = planner.plan_path(2, b, (2.0 - b[0], 1.25), {1: a}, now=10.0 * trial)
        assert first.success and second.success, (first.message, second.message)
        dist, _ = _min_distance(planner.reservations.get(1), planner.reservations.get(2))
        assert dist >= SAFETY
