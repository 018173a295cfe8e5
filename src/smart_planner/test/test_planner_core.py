"""Planner core: inflation semantics, refusals, robots as obstacles, start escape, map files."""

from __future__ import annotations

import math

import numpy as np
from planner_maps import save_map
from planner_reference import dijkstra
import pytest

from smart_planner.exceptions import ConfigError, MapFileError
from smart_planner.grid import GridMap
from smart_planner.inflation import INSCRIBED, LETHAL, InflationParams, inflate, to_occupancy, travel_costs
from smart_planner.map_io import load_map
from smart_planner.planner import Planner, PlannerConfig

RES = 0.01


def _arena(wall: bool = True) -> GridMap:
    obstacle = np.zeros((150, 200), dtype=bool)
    if wall:
        obstacle[40:110, 95:105] = True  # a box in the middle: x 0.95-1.05, y 0.40-1.10
    return GridMap(obstacle, RES)


def _planner(**kw) -> Planner:
    planner = Planner(PlannerConfig(**kw), {1: 0.08, 2: 0.07})
    planner.set_map(_arena())
    return planner


def test_inflation_has_nav2_semantics() -> None:
    obstacle = np.zeros((1, 60), dtype=bool)
    obstacle[0, 0] = True
    p = InflationParams(robot_radius=0.08, safety_margin=0.02, inflation_radius=0.3, cost_scaling_factor=10.0,
                        border_is_obstacle=False)
    cost = inflate(obstacle, RES, p)[0]
    assert cost[0] == LETHAL
    assert all(cost[1:11] == INSCRIBED)  # centres within 0.10 m
    for i in (11, 20, 30):
        d = i * RES
        assert cost[i] == int(252 * math.exp(-10.0 * (d - 0.10)))
    assert all(cost[31:] == 0)
    assert np.all(np.diff(cost[11:31].astype(int)) <= 0), 'cost decays with distance'
    travel = travel_costs(cost[None, :], 2.0)[0]
    assert np.isinf(travel[:11]).all() and travel[40] == 1.0 and 1.0 < travel[15] < 3.0
    occ = to_occupancy(cost[None, :])[0]
    assert occ[0] == 100 and occ[5] == 99 and occ[40] == 0 and 1 <= occ[15] <= 98


def test_border_counts_as_obstacle() -> None:
    cost = inflate(np.zeros((50, 50), dtype=bool), RES, InflationParams(robot_radius=0.05, safety_margin=0.0))
    assert cost[0, 25] == INSCRIBED and cost[25, 25] < INSCRIBED


def test_path_is_optimal_on_the_inflated_costs_and_keeps_clearance() -> None:
    planner = _planner(coordination=False)
    result = planner.plan_path(1, (0.5, 0.75), (1.5, 0.75))
    assert result.success, result.message
    travel = planner.costmap(1, (0.5, 0.75)).travel
    ref = dijkstra(travel, (50, 75), (150, 75))
    assert abs(result.cost - ref) <= 1e-9 * ref
    # Every waypoint segment keeps the robot's radius + margin from the box.
    dense = np.concatenate([np.linspace(a, b, 200) for a, b in zip(result.waypoints[:-1], result.waypoints[1:],
                                                                     strict=True)])
    dx = np.maximum(np.maximum(0.95 - dense[:, 0], dense[:, 0] - 1.05), 0)
    dy = np.maximum(np.maximum(0.40 - dense[:, 1], dense[:, 1] - 1.10), 0)
    assert np.min(np.hypot(dx, dy)) >= 0.08 + 0.02 - RES
    assert result.waypoints[0].tolist() == [0.5, 0.75] and result.waypoints[-1].tolist() == [1.5, 0.75]
    assert 3 <= len(result.waypoints) <= 8
    assert result.length == pytest.approx(np.sum(np.hypot(*np.diff(result.waypoints, axis=0).T)))
    again = planner.plan_path(1, (0.5, 0.75), (1.5, 0.75))
    assert np.array_equal(again.waypoints, result.waypoints), 'deterministic'


@pytest.mark.parametrize(
    ('goal', 'words'),
    [
        ((2.5, 0.5), 'outside the arena'),
        ((1.0, -0.01), 'outside the arena'),
        ((1.0, 0.75), 'inside an obstacle'),
        ((1.1, 0.75), 'too close to an obstacle'),
        ((0.03, 0.75), 'too close to an obstacle'),
        ((1.5, 1.3), 'too close to robot 2'),
        ((math.nan, 0.2), 'not a finite position'),
    ],
)
def test_bad_goals_are_refused_with_a_reason(goal, words) -> None:
    result = _planner(coordination=False).plan_path(1, (0.3, 0.3), goal, {2: (1.5, 1.25)})
    assert not result.success
    assert words in result.message
    assert result.waypoints.size == 0 and result.length == 0.0


def test_no_path_says_why() -> None:
    obstacle = np.zeros((150, 200), dtype=bool)
    obstacle[:, 100:103] = True  # a wall across the arena
    planner = Planner(PlannerConfig(coordination=False))
    planner.set_map(GridMap(obstacle, RES))
    result = planner.plan_path(1, (0.5, 0.75), (1.5, 0.75))
    assert not result.success and 'no path' in result.message


def test_other_robots_are_obstacles_and_own_footprint_is_cleared() -> None:
    obstacle = np.zeros((150, 200), dtype=bool)
    obstacle[70:81, 25:36] = True  # vision saw robot 1's own body as a blob
    planner = Planner(PlannerConfig(coordination=False), {1: 0.08, 2: 0.07})
    planner.set_map(GridMap(obstacle, RES))
    free = planner.plan_path(1, (0.3, 0.75), (1.7, 0.75))
    assert free.success, free.message
    assert len(free.waypoints) == 2, 'straight line when robot 2 is elsewhere'
    blocked = planner.plan_path(1, (0.3, 0.75), (1.7, 0.75), {2: (1.0, 0.75)})
    assert blocked.success
    dense = np.concatenate([np.linspace(a, b, 300) for a, b in zip(blocked.waypoints[:-1], blocked.waypoints[1:],
                                                                     strict=True)])
    assert np.min(np.hypot(dense[:, 0] - 1.0, dense[:, 1] - 0.75)) >= 0.08 + 0.07 + 0.02


def test_start_inside_inflated_zone_escapes_to_nearest_free_cell() -> None:
    planner = _planner(coordination=False)
    result = planner.plan_path(1, (0.87, 0.75), (0.5, 0.75))  # 8 cm from the box, needs more than 10 cm
    assert result.success, result.message
    assert 'escapes' in result.message
    ex, ey = result.waypoints[1]
    assert ex == pytest.approx(0.845, abs=1e-9) and ey == pytest.approx(0.755, abs=0.011)


def test_map_file_round_trip_and_errors(tmp_path) -> None:
    grid = _arena()
    unknown = np.zeros_like(grid.obstacle)
    unknown[0:3, 0:3] = True
    grid = GridMap(grid.obstacle, RES, 0.0, 0.0, unknown)
    path = save_map(grid, tmp_path / 'arena.yaml')
    back = load_map(path)
    assert np.array_equal(back.obstacle, grid.obstacle)
    assert np.array_equal(back.unknown, unknown)
    assert back.resolution == RES and back.width == 200 and back.height == 150
    (tmp_path / 'noimg.yaml').write_text('image: missing.pgm\nresolution: 0.01\norigin: [0, 0, 0]\n')
    with pytest.raises(MapFileError, match=r'noimg\.yaml.*missing\.pgm.*does not exist'):
        load_map(tmp_path / 'noimg.yaml')
    (tmp_path / 'nores.yaml').write_text('image: arena.pgm\norigin: [0, 0, 0]\n')
    with pytest.raises(MapFileError, match=r"nores\.yaml: field 'resolution' is missing"):
        load_map(tmp_path / 'nores.yaml')
    (tmp_path / 'bad.pgm').write_bytes(b'P5\n10 10\n255\n' + bytes(20))
    (tmp_path / 'trunc.yaml').write_text('image: bad.pgm\nresolution: 0.01\norigin: [0, 0, 0]\n')
    with pytest.raises(MapFileError, match='truncated'):
        load_map(tmp_path / 'trunc.yaml')
    with pytest.raises(MapFileError, match='does not exist'):
        load_map(tmp_path / 'nothere.yaml')
    (tmp_path / 'rot.yaml').write_text('image: arena.pgm\nresolution: 0.01\norigin: [0, 0, 0.5]\n')
    with pytest.raises(MapFileError, match='rotated'):
        load_map(tmp_path / 'rot.yaml')


def test_occupancy_grid_conversion() -> None:
    data = [0] * 12
    data[5] = 100
    data[6] = -1
    grid = GridMap.from_occupancy(data, 4, 3, 0.05, 1.0, 2.0)
    assert grid.obstacle[1, 1] and grid.unknown[1, 2] and grid.obstacle.sum() == 1
    assert grid.cell_of(1.0 + 0.06, 2.0 + 0.06) == (1, 1)
    assert grid.extent == (1.0, 2.0, 1.2, 2.15)


def test_numba_cache_goes_to_the_user_cache_when_the_package_is_read_only(tmp_path, monkeypatch) -> None:
    import os

    from smart_planner import _numba

    monkeypatch.delenv('NUMBA_CACHE_DIR', raising=False)
    monkeypatch.setenv('XDG_CACHE_HOME', str(tmp_path / 'cache'))
    monkeypatch.setattr(os, 'access', lambda path, mode: False)  # as for a read-only install (we may be root)
    chosen = _numba.choose_cache_dir(tmp_path / 'pkg')
    assert chosen == str(tmp_path / 'cache' / 'smart_planner' / 'numba')
    assert os.environ['NUMBA_CACHE_DIR'] == chosen and (tmp_path / 'cache' / 'smart_planner' / 'numba').is_dir()
    monkeypatch.setenv('NUMBA_CACHE_DIR', '/explicit')
    assert _numba.choose_cache_dir(tmp_path / 'pkg') == '/explicit'


def test_nine_robots_plan_quickly() -> None:
    import time

    planner = Planner(PlannerConfig(), {i: 0.14 for i in range(1, 10)})
    planner.set_map(_arena(wall=False))
    robots = {1: (0.25, 0.75)}
    robots.update({i: (0.3 + 0.4 * ((i - 2) % 4), 0.2 if i < 6 else 1.3) for i in range(2, 10)})
    robots[9] = (1.0, 0.95)  # in the way: the path has to pass below it
    t0 = time.perf_counter()
    result = planner.plan_path(1, robots[1], (1.75, 0.75), robots, now=0.0)
    elapsed = time.perf_counter() - t0
    assert result.success, result.message
    for rid, (x, y) in robots.items():
        if rid == 1:
            continue
        dense = np.concatenate([np.linspace(a, b, 200) for a, b in zip(result.waypoints[:-1], result.waypoints[1:],
                                                                         strict=True)])
        assert np.min(np.hypot(dense[:, 0] - x, dense[:, 1] - y)) >= 0.14 + 0.14 + 0.02 - 0.01
    assert elapsed < 2.0


def test_a_built_costmap_is_what_the_path_is_planned_on() -> None:
    """Nav2's split: the costmap (map, other robots, inflation) first, then the search on it."""
    planner = _planner(coordination=False)
    robots = {2: (1.5, 0.3)}
    costmap = planner.costmap(1, (0.5, 0.75), robots)
    assert costmap.robot_id == 1 and costmap.start == (0.5, 0.75) and costmap.layers.robots == robots
    assert costmap.layers.inscribed == pytest.approx(0.08 + 0.02)
    cx, cy = costmap.grid.cell_of(1.5, 0.3)
    assert not costmap.passable(cx, cy), 'robot 2 is drawn into the costmap'
    assert costmap.passable(*costmap.grid.cell_of(0.5, 0.75)), "robot 1's own footprint is cleared"
    on_costmap = planner.plan(costmap, (1.5, 1.2))
    whole = planner.plan_path(1, (0.5, 0.75), (1.5, 1.2), robots)
    assert on_costmap.success and np.array_equal(on_costmap.waypoints, whole.waypoints)
    near_robot = planner.plan(costmap, (1.5, 0.45))
    assert not near_robot.success and 'too close to robot 2 (position' in near_robot.message
    with pytest.raises(ConfigError, match='no map yet'):
        Planner(PlannerConfig()).costmap(1, (0.5, 0.75))
