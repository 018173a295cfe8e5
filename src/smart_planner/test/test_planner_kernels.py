"""A*, distance transform and simplification kernels against references."""

from __future__ import annotations

import itertools
import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
from planner_reference import brute_edt, dijkstra
import pytest

from smart_planner import kernels


def _astar(cost: np.ndarray, start, goal, corner_cutting=False):
    h, w = cost.shape
    flat = np.ascontiguousarray(cost.ravel())
    hscale = float(flat[np.isfinite(flat)].min())
    return kernels.astar(flat, w, h, start[1] * w + start[0], goal[1] * w + goal[0], hscale, corner_cutting)


def _random_costs(seed: int, shape=(23, 31), blocked=0.3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    cost = 1.0 + rng.random(shape) * rng.choice([0.0, 3.0])
    cost[rng.random(shape) < blocked] = np.inf
    return cost


def _check_path(cost: np.ndarray, path: np.ndarray, start, goal) -> float:
    _h, w = cost.shape
    xs, ys = path % w, path // w
    assert (xs[0], ys[0]) == start and (xs[-1], ys[-1]) == goal
    total = 0.0
    for i in range(1, path.size):
        dx, dy = xs[i] - xs[i - 1], ys[i] - ys[i - 1]
        assert max(abs(dx), abs(dy)) == 1, 'consecutive cells must be 8-neighbours'
        assert math.isfinite(cost[ys[i], xs[i]])
        if dx and dy:  # never through a blocked corner
            assert math.isfinite(cost[ys[i - 1], xs[i]]) and math.isfinite(cost[ys[i], xs[i - 1]])
        step = math.sqrt(2.0) if dx and dy else 1.0
        total += step * 0.5 * (cost[ys[i - 1], xs[i - 1]] + cost[ys[i], xs[i]])
    return total


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000), blocked=st.sampled_from([0.0, 0.15, 0.3, 0.4]))
def test_astar_cost_equals_dijkstra(seed: int, blocked: float) -> None:
    cost = _random_costs(seed, blocked=blocked)
    rng = np.random.default_rng(seed + 1)
    free = np.argwhere(np.isfinite(cost))
    if len(free) < 2:
        return
    (sy, sx), (gy, gx) = free[rng.choice(len(free), 2, replace=False)]
    path, c, _ = _astar(cost, (sx, sy), (gx, gy))
    ref = dijkstra(cost, (sx, sy), (gx, gy))
    if math.isinf(ref):
        assert path.size == 0 and math.isinf(c)
    else:
        assert abs(c - ref) <= 1e-9 * max(1.0, ref)
        assert abs(_check_path(cost, path, (sx, sy), (gx, gy)) - c) <= 1e-9 * max(1.0, c)


def test_never_cuts_a_blocked_corner() -> None:
    cost = np.ones((2, 2))
    cost[0, 1] = cost[1, 0] = np.inf  # only a diagonal squeeze connects (0,0) and (1,1)
    path, c, _ = _astar(cost, (0, 0), (1, 1))
    assert path.size == 0 and math.isinf(c)
    cut, c2, _ = _astar(cost, (0, 0), (1, 1), corner_cutting=True)
    assert cut.size == 2 and c2 == pytest.approx(math.sqrt(2.0))
    cost[0, 1] = 1.0  # one side free is not enough either
    path, c, _ = _astar(cost, (0, 0), (1, 1))
    assert c == pytest.approx(2.0) and path.size == 3


def test_deterministic_and_straight_on_empty_grid() -> None:
    cost = np.ones((40, 50))
    a = _astar(cost, (3, 4), (45, 30))
    b = _astar(cost, (3, 4), (45, 30))
    assert np.array_equal(a[0], b[0]) and a[1] == b[1]
    assert a[1] == pytest.approx(26 * math.sqrt(2.0) + 16)
    assert a[2] <= 200, 'octile heuristic is exact on an empty grid: few expansions'


def test_start_or_goal_blocked() -> None:
    cost = np.ones((5, 5))
    cost[2, 2] = np.inf
    assert _astar(cost, (2, 2), (0, 0))[0].size == 0
    assert _astar(cost, (0, 0), (2, 2))[0].size == 0


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_distance_transform_is_exact(seed: int) -> None:
    rng = np.random.default_rng(seed)
    obstacle = rng.random((17, 26)) < rng.choice([0.02, 0.1, 0.5])
    obstacle[rng.integers(17), rng.integers(26)] = True
    np.testing.assert_allclose(kernels.distance_transform(obstacle), brute_edt(obstacle), atol=1e-9)


def test_simplify_keeps_cost_and_free_cells() -> None:
    cost = np.ones((60, 80))
    cost[10:50, 38:42] = np.inf
    _h, w = cost.shape
    flat = cost.ravel()
    path, c, _ = _astar(cost, (5, 30), (75, 30))
    kept = kernels.simplify(flat, w, path)
    assert kept[0] == path[0] and kept[-1] == path[-1]
    assert 3 <= kept.size <= 6
    total = 0.0
    for a, b in itertools.pairwise(kept):
        seg = kernels.segment_cost(flat, w, int(a), int(b))
        assert math.isfinite(seg), 'every shortcut runs through passable cells'
        total += seg
    assert total <= c + 1e-9
    straight = kernels.simplify(np.ones(100), 10, np.array([0, 11, 22, 33, 44]))
    assert list(straight) == [0, 44]


def test_segment_cost_corner_rule() -> None:
    cost = np.ones((3, 3)).ravel()
    cost[1] = np.inf  # cell (1, 0)
    # (0,0) -> (2,2) passes exactly through the corners of (1,0)/(0,1) and (2,1)/(1,2)
    assert math.isinf(kernels.segment_cost(cost, 3, 0, 8))
    assert kernels.segment_cost(cost, 3, 3, 5) == pytest.approx(2.0)
