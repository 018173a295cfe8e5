"""Shipped scenarios and the arena file load; bad files name file, field and reason."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from smart_common.arena import load_arena
from smart_common.robot_config import load_robots
from smart_sim.exceptions import ScenarioError
from smart_sim.physics import Box, circle_box
from smart_sim.scenario import find_scenario, load_scenario, scenario_names, scenarios_dir

REPO = Path(__file__).resolve().parents[3]


def test_shipped_scenarios_are_there_and_valid():
    names = scenario_names()
    for name in ('empty', 'example1', 'example2', 'crossing', 'nine'):
        assert name in names
    arenas = {'forty': load_arena(REPO / 'config' / 'arena_large.yaml')}  # the others: the shipped arena
    for name in names:
        arena = arenas.get(name, load_arena(REPO / 'config' / 'arena.yaml'))
        sc = load_scenario(name, arena)
        # start poses are inside the arena and clear of every obstacle
        for r in sc.robots:
            assert 0.14 <= r.x <= arena.length - 0.14 and 0.14 <= r.y <= arena.width - 0.14
            for o in sc.obstacles:
                box = Box(o.id, o.x, o.y, o.theta, o.size_x, o.size_y)
                assert circle_box(r.x, r.y, 0.14, box) is None, (name, r, o)


def test_nine_has_nine_robots_six_obstacles_and_a_robots_file():
    sc = load_scenario('nine')
    assert len(sc.robots) == 9 and len(sc.obstacles) == 6
    robots = load_robots(scenarios_dir() / 'robots9.yaml')
    assert [r.id for r in robots.robots] == list(range(1, 10))
    assert {r.kind for r in robots.robots} == {'robot4l', 'robot3l'}


def test_forty_robots_on_the_large_arena_in_lanes_clear_of_each_other():
    arena = load_arena(REPO / 'config' / 'arena_large.yaml')
    assert (arena.length, arena.width) == (4.2, 2.3) and arena.corner_positions[48] == (4.2, 2.3)
    sc = load_scenario('forty', arena)
    assert sorted(r.id for r in sc.robots) == list(range(1, 41))
    assert sorted(sc.goals) == list(range(1, 41))
    ends = {r.id: ((r.x, r.y), sc.goals[r.id]) for r in sc.robots}
    for rid, (start, goal) in ends.items():
        assert min(start[0], goal[0]) >= 0.25 and max(start[0], goal[0]) <= arena.length - 0.25, rid
        assert 0.25 <= start[1] <= arena.width - 0.25 and goal[1] == start[1], rid  # a lane along x
    # wherever each robot is on its segment, no two centres come within the supervisor's collision
    # distance (safety 0.30 + margin 0.12 m) and a few cm of drift: checked at both ends of both segments
    for a in ends:
        for b in ends:
            if a < b:
                d = min(math.dist(p, q) for p in ends[a] for q in ends[b])
                assert d >= 0.45 - 1e-9, (a, b, d)
    robots = load_robots(scenarios_dir() / 'robots40.yaml')
    assert [r.id for r in robots.robots] == list(range(1, 41))
    assert [r.marker_id for r in robots.robots] == list(range(1, 41))  # corners 46-49 stay free


def test_arena_file_values():
    a = load_arena(REPO / 'config' / 'arena.yaml')
    assert (a.length, a.width) == (2.0, 1.5)
    assert a.corner_positions[48] == (2.0, 1.5)
    assert a.camera_position == (1.0, 0.75, 2.0)


@pytest.mark.parametrize('text, field', [
    ('robots: [{id: 1, x: 5.0, y: 0.5}]', 'robots[0]'),
    ('robots: [{id: 1, x: 0.5}]', "'y'"),
    ('obstacles: [{id: 1, x: 1, y: 1, size_x: -1, size_y: 1}]', "'size_x'"),
    ('obstacles: [{id: 1, x: 1, y: 1, size_x: 1, size_y: 1, movable: maybe}]', 'movable'),
    ('robots: 3', 'robots'),
    ('[1, 2', 'YAML'),
])
def test_bad_scenarios_are_rejected_with_file_and_field(tmp_path, text, field):
    p = tmp_path / 'bad.yaml'
    p.write_text(text)
    with pytest.raises(ScenarioError) as err:
        load_scenario(str(p))
    assert str(p) in str(err.value) and field in str(err.value)


def test_unknown_scenario_lists_the_shipped_ones():
    with pytest.raises(ScenarioError, match='example1'):
        find_scenario('no_such_scenario')
