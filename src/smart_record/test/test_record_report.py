"""The report of a recording: a made-up run whose every number is known, worked out, written and drawn."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from record_samples import T0, link_cdr, motion_cdr, path_cdr, task_cdr, world_cdr, write_recording
from smart_record.report import (
    Report,
    analyse,
    draw_arena,
    draw_distance,
    nice_step,
    path_length,
    robot_leaf,
    summary_text,
    write_report,
)

from smart_common import topics
from smart_record import bag

S = 10**9  # ns per second
CAPTURE_DELAY = 0.05  # s: every world is received 50 ms after its capture


@pytest.fixture(scope='module')
def store():
    return bag.smart_typestore()


def at(t: float) -> int:
    return T0 + round(t * S)


def robot1_x(t: float) -> float:
    return 0.2 + 0.1 * t  # walks +x at 0.1 m/s


def robot2(t: float) -> tuple[float, float, float]:
    return (0.555, 0.5, 0.0) if t < 2.5 else (1.5, 0.5, 0.0)  # stands, then is carried away


def run_messages(store) -> list[tuple[str, int, bytes]]:
    """4 s of a run: worlds every 0.1 s, three tasks (and the supervisor's own), paths, commands, links."""
    msgs = []
    for k in range(40):
        t = k / 10
        obstacles = [] if t < 0.5 else [(1.2 if t < 3.0 else 1.3, 1.0, 0.0, 0.1, 0.2)]
        msgs.append((topics.WORLD, at(t), world_cdr(
            store, at(t - CAPTURE_DELAY), k, 0.0, robots={1: (robot1_x(t), 0.5, 0.0), 2: robot2(t)},
            obstacles=obstacles, stale=1.0 <= t < 1.3 or t >= 3.75, invisible=[2] if k == 10 else [])))
    tasks = [(0.0, 'system', [], 0, ''), (0.05, 't1', [1], 0, ''), (2.0, 't2', [2], 0, ''),
             (2.6, 't2', [2], 3, 'no path'), (3.5, 't1', [1], 2, 'reached'), (3.6, 't3', [1], 0, '')]
    msgs += [(topics.TASKS, at(t), task_cdr(store, at(t), tid, robots, state, text))
             for t, tid, robots, state, text in tasks]
    paths = [(0.1, [(0.2, 0.5), (0.4, 0.5), (0.6, 0.5)]), (2.0, [(0.4, 0.5), (0.6, 0.5)]), (3.55, [(0.5, 0.5)])]
    msgs += [(topics.robot_topic(1, topics.PATH), at(t) + 1, path_cdr(store, at(t), pts)) for t, pts in paths]
    # (log time, decision time, primitive, sequence): seq 1 twice (a keep-alive), then 2, then a STOP
    commands = [(0.25, 0.23, 1, 1), (1.25, 1.24, 1, 1), (2.05, 2.04, 1, 2), (3.5, 3.49, 0, 3)]
    msgs += [(topics.robot_topic(1, topics.MOTION), at(t), motion_cdr(store, at(d), 1, prim, seq))
             for t, d, prim, seq in commands]
    links = [(0.0, 1, True), (0.0, 2, True), (1.5, 1, False), (1.8, 1, True), (3.0, 1, False)]
    msgs += [(topics.robot_topic(rid, topics.LINK), at(t) + 2, link_cdr(store, at(t), rid, up)) for t, rid, up in links]
    return msgs


@pytest.fixture(scope='module')
def recording(store, tmp_path_factory):
    path = tmp_path_factory.mktemp('report') / 'run'
    write_recording(store, path, run_messages(store))
    return path


@pytest.fixture(scope='module')
def rep(store, recording):
    return analyse(recording, store)


def test_duration_topics_and_trajectories(rep):
    assert rep.duration == pytest.approx(3.9)
    assert rep.worlds == 40 and rep.topics[topics.WORLD] == 40 and rep.topics[topics.TASKS] == 6
    assert rep.topics[topics.robot_topic(1, topics.MOTION)] == 4 and rep.arena == (2.0, 1.5)
    assert len(rep.trajectories[1]) == 40
    assert len(rep.trajectories[2]) == 39  # not seen in one world: no pose for it there
    assert path_length(rep.trajectories[1]) == pytest.approx(0.39)
    assert [o.x for o in rep.obstacles_first] == [1.2] and [o.x for o in rep.obstacles_last] == [1.3]
    assert rep.obstacles_first[0].size_y == 0.2


def test_tasks_goal_planned_and_walked_lengths(rep):
    assert [t.task_id for t in rep.tasks] == ['t1', 't2', 't3']  # by start; 'system' has no robots: no task
    t1, t2, t3 = rep.tasks
    assert (t1.outcome, t1.message) == ('DONE', 'reached')
    assert t1.start == pytest.approx(0.05) and t1.end == pytest.approx(3.5)
    assert t1.goal == pytest.approx((0.6, 0.5))  # the end of its robot's last path while it ran
    assert t1.planned_length == pytest.approx(0.4)  # its first path
    assert t1.walked_length == pytest.approx(robot1_x(3.5) - robot1_x(0.1))
    assert t1.final_distance == pytest.approx(0.6 - robot1_x(3.5))
    assert t1.distance[0] == pytest.approx((0.1, 0.6 - robot1_x(0.1)))
    assert (t2.outcome, t2.message, t2.goal) == ('FAILED', 'no path', None)  # robot 2 never got a path
    assert t2.to_dict()['duration_s'] == pytest.approx(0.6)
    # still running at the end; its only path is one pose (a stop): a goal, but no plan
    assert t3.outcome == 'RUNNING' and t3.end is None and t3.to_dict()['duration_s'] is None
    assert t3.goal == pytest.approx((0.5, 0.5)) and t3.planned_length is None


def test_commands_keepalives_stops_and_latency(rep):
    # seq 1 twice is one decision (the second is the supervisor's keep-alive); the STOP counts apart
    assert rep.commands == {1: {'walk': 2, 'stop': 1}}
    # decision stamp - capture stamp of the newest world recorded before the command
    assert rep.latencies_ms == pytest.approx([230 - 150, 2040 - 1950])
    lat = rep.summary()['capture_to_command_ms']
    assert lat['count'] == 2 and lat['p50'] == pytest.approx(85.0) and lat['max'] == pytest.approx(90.0)


def test_link_drops_stale_periods_distances_and_collisions(rep):
    assert rep.link_drops == {1: 2, 2: 0}  # connected true -> false, twice for robot 1
    # from the first stale world to the first fresh one; the last one lasts to the end
    assert [t for period in rep.stale_periods for t in period] == pytest.approx([1.0, 1.3, 3.8, 3.9])
    assert rep.min_robot_distance == {'distance_m': pytest.approx(0.115), 't_s': 2.4, 'robots': [1, 2]}
    # robots closer than 0.20 m from t = 1.6 s until robot 2 goes away: one collision, not one per world
    assert len(rep.collisions) == 1
    c = rep.collisions[0]
    assert c['t_s'] == 1.6 and c['robots'] == [1, 2] and c['distance_m'] == pytest.approx(0.195)
    assert (c['x'], c['y']) == pytest.approx(((robot1_x(1.6) + 0.555) / 2, 0.5), abs=1e-4)


def test_summary_json_and_text(rep):
    s = rep.summary()
    assert s['robots']['1'] == {'path_length_m': 0.39, 'poses': 40, 'commands': 2, 'stops': 1, 'link_drops': 2}
    assert s['robots']['2']['commands'] == 0 and s['link_drops'] == 2
    assert [p['duration_s'] for p in s['stale_periods']] == pytest.approx([0.3, 0.1])
    json.dumps(s)  # plain JSON types only
    text = summary_text(s)
    assert text.startswith(f'recording {rep.path}: 3.9 s, 40 worlds\n')
    assert 'task t1 (goto, robots 1): DONE after 3.5 s; walked 0.340 m, planned 0.400 m' in text
    assert 'task t3 (goto, robots 1): RUNNING after -; walked' in text and 'planned -' in text
    assert 'robot 1: walked 0.390 m, 2 commands, 1 stops, 2 link drops' in text
    assert 'closest robots: 1 and 2 at 0.115 m (t = 2.4 s); collisions: 1' in text
    assert 'stale periods: 2 (0.4 s)' in text
    assert 'capture -> command: p50 85.0 ms, p95 89.5 ms, max 90.0 ms over 2 commands' in text


def test_the_arena_picture_shows_obstacles_and_the_collision(rep):
    img = draw_arena(rep)
    assert img.shape == (600 + 2 * 40 + 60, 800 + 2 * 40, 3)  # 400 px per metre, margins, the legend
    # the obstacle where vision first saw it is filled grey (1.2, 1.0 m -> px 40 + 480, 40 + 200)
    assert tuple(img[240, 520]) == (170, 170, 170)
    # where it ended: outlined (its left edge at x 1.25 m), empty inside
    assert tuple(img[240, 40 + round(1.25 * 400)]) == (80, 80, 80) and tuple(img[240, 560]) != (80, 80, 80)
    c = rep.collisions[0]
    cx, cy = round(40 + c['x'] * 400), round(40 + (1.5 - c['y']) * 400)
    assert tuple(img[cy, cx]) == (0, 0, 230)  # red cross on the collision


def test_the_distance_picture_has_one_line_per_task_with_a_goal(rep):
    img = draw_distance(rep)
    assert img.shape == (450 + 2 * 18, 900, 3)  # two tasks with a goal: two legend lines
    colours = {tuple(int(v) for v in px) for px in img.reshape(-1, 3)}
    assert (200, 80, 30) in colours and (60, 170, 60) in colours  # task 1 and task 3 (colours by task number)
    empty = draw_distance(Report('nothing'))
    assert empty.shape == (450, 900, 3)


def test_write_report_beside_the_recording_or_into_a_folder(recording, tmp_path):
    files = write_report(recording, tmp_path / 'out')
    assert set(files) == {'json', 'text', 'arena', 'distance'}
    assert all(f.parent == tmp_path / 'out' and f.name.startswith('run.') and f.stat().st_size > 0
               for f in files.values())
    summary = json.loads(files['json'].read_text())
    assert summary['worlds'] == 40 and summary['tasks'][0]['task_id'] == 't1'
    assert files['text'].read_text() == summary_text(summary)


def test_a_crashed_recording_is_reported_up_to_its_last_whole_chunk(store, tmp_path):
    w = write_recording(store, tmp_path / 'crashed', run_messages(store)[:40], close=False)  # the worlds only
    w.checkpoint()
    w.abort()  # no summary, no footer: as SIGKILL leaves it
    rep = analyse(tmp_path / 'crashed', store)
    assert rep.worlds == 40 and rep.tasks == [] and rep.latencies_ms == []
    assert rep.summary()['capture_to_command_ms'] is None and 'capture' not in summary_text(rep.summary())


def test_robot_leaf_and_nice_step():
    assert robot_leaf(topics.robot_topic(12, topics.MOTION)) == (12, 'motion')
    assert robot_leaf('/smart/robot_x/motion') == (0, '') and robot_leaf(topics.WORLD) == (0, '')
    assert robot_leaf('/other/robot_3/path') == (0, '')
    assert [nice_step(s) for s in (0.13, 1.0, 7.0, 45.0)] == pytest.approx([0.05, 0.2, 2.0, 10.0])
    assert nice_step(0.0) > 0 and math.isfinite(nice_step(1e12))
    assert path_length([(0, 0, 0, 0), (1, 3, 4, 0)]) == 5.0 and path_length([]) == 0.0
    assert np.isclose(nice_step(61.0, ticks=10), 10.0)
