"""Shipped scenarios and the arena file load; bad files name file, field and reason."""

from __future__ import annotations

from dataclasses import replace
import math
from pathlib import Path

import pytest

from smart_common.arena import load_arena
from smart_common.records import Obstacle, rect_corners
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
                box = Box.of(o)
                assert circle_box(r.x, r.y, 0.14, box) is None, (name, r, o)


def test_a_scenario_box_is_the_shared_obstacle_record_with_height_and_mobility():
    (box,) = load_scenario('example1').obstacles
    assert isinstance(box, Obstacle) and box.corners() == rect_corners(box.x, box.y, box.theta, box.size_x,
                                                                       box.size_y)
    assert (box.height, box.movable) == (0.08, False)
    moved = Box.of(box)
    moved.x += 0.1
    assert moved.record() == replace(box, x=box.x + 0.1), 'the solver hands the pose back as the record'
    assert moved.record().state() == {'id': 1, 'x': box.x + 0.1, 'y': box.y, 'theta': box.theta,
                                      'size_x': box.size_x, 'size_y': box.size_y, 'height': 0.08, 'movable': False}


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


SCENARIO = ('name: mine\n'                                       # line 1
            'robots:\n'                                          # line 2
            '  - id: 1\n'                                        # line 3
            '    x: 0.5\n'                                       # line 4
            '    y: 0.5\n'                                       # line 5
            'obstacles:\n'                                       # line 6
            '  - {id: 1, x: 1.0, y: 0.7, size_x: 0.2, size_y: 0.2}\n'  # line 7
            'goals: {1: [1.5, 0.5]}\n')                          # line 8


@pytest.mark.parametrize(('name', 'text', 'message'), [
    ('misspelt top field', SCENARIO.replace('obstacles:', 'obstacle:'),
     "field 'obstacle': unknown field; expected one of name, description, robots, obstacles, goals, camera; "
     'did you mean obstacles?'),
    ('unknown top field', SCENARIO + 'lights: on\n', "field 'lights': unknown field; expected one of name,"),
    ('misspelt robot field', SCENARIO.replace('    y: 0.5\n', '    y: 0.5\n    thetta: 1.0\n'),
     "robots[0]: field 'thetta': unknown field; expected one of id, x, y, theta, servo_errors_deg; "
     "did you mean theta?"),
    ('misspelt obstacle field', SCENARIO.replace('size_y: 0.2}', 'size_y: 0.2, hieght: 0.1}'),
     "obstacles[0]: field 'hieght': unknown field; expected one of id, x, y, theta, size_x, size_y, height, "
     'movable; did you mean height?'),
    ('a field given twice', SCENARIO.replace('    y: 0.5\n', '    y: 0.5\n    x: 0.9\n'),
     "duplicate key 'x' (line 6; first on line 4); YAML would keep the last"),
    ('a section given twice', SCENARIO + 'robots: []\n', "duplicate key 'robots' (line 9; first on line 2)"),
    ('a goal given twice', SCENARIO.replace('{1: [1.5, 0.5]}', '{1: [1.5, 0.5], 1: [0.2, 0.2]}'),
     "duplicate key 1 (line 8; first on line 8)"),
    ('a goal that is not numbers', SCENARIO.replace('[1.5, 0.5]', '[east, 0.5]'),
     "goals.1: must be robot id: [x, y], not ['east', 0.5]"),
    ('a huge coordinate', SCENARIO.replace('x: 0.5', 'x: ' + '9' * 400),
     "robots[0]: field 'x' must be a finite number, not ~1e+400"),
    ('an integer too long to read', SCENARIO.replace('x: 0.5', 'x: ' + '9' * 5000),
     'not valid YAML: an integer of 5000 characters is too long to read (line 4, column 8)'),
])
def test_unknown_and_duplicate_keys_of_a_scenario_are_refused(tmp_path, name, text, message):
    p = tmp_path / 'bad.yaml'
    p.write_text(text)
    with pytest.raises(ScenarioError) as err:
        load_scenario(str(p))
    assert str(err.value).startswith(f'{p}: '), (name, str(err.value))
    assert message in str(err.value), (name, str(err.value))
    assert len(str(err.value)) < 300, name
    if 'misspelt' not in name:
        assert 'did you mean' not in str(err.value), name


def test_the_good_scenario_text_of_these_cases_loads(tmp_path):
    p = tmp_path / 'mine.yaml'
    p.write_text(SCENARIO)
    sc = load_scenario(str(p))
    assert (sc.name, sc.robots[0].x, sc.obstacles[0].size_x, sc.goals) == ('mine', 0.5, 0.2, {1: (1.5, 0.5)})


def test_a_scenario_that_is_not_utf8_is_refused(tmp_path):
    p = tmp_path / 'bad.yaml'
    p.write_bytes(b'name: \xff\xfe\n')
    with pytest.raises(ScenarioError, match=r'bad\.yaml: cannot read: .*utf-8'):
        load_scenario(str(p))
