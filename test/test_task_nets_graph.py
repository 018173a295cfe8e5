"""Users' task nets on the whole graph (simulated arena): the five shipped examples, each run to DONE.

Each net is given to the supervisor only as a PNML file in a task folder
(``task_dirs``), under a name of its own (``lab_<example>``), and started with
/smart/run_task with role bindings and parameters; the outcome is checked
against the simulator's ground truth (GET /state). One graph serves the whole
file (the planner compiles its kernels once); robots are placed with POST
/place before each example and walk short distances in real time.
"""

from __future__ import annotations

import math
from pathlib import Path
import sys

import pytest
from smart_harness import ARTIFACTS, ProcessGraph, start_pipeline, write_robots
from test_supervisor_graph import Graph, report

from smart_msgs.msg import TaskState
from smart_msgs.srv import RunTask

pytestmark = pytest.mark.graph
EXAMPLES = Path(__file__).resolve().parent.parent / 'src' / 'smart_control' / 'nets' / 'examples'


@pytest.fixture(scope='module')
def lab(tmp_path_factory):
    """One graph on the example2 arena with a task folder holding the examples renamed ``lab_<name>``."""
    from smart_harness import RosFixture

    tmp = tmp_path_factory.mktemp('task_nets')
    folder = tmp / 'tasks'
    folder.mkdir()
    for src in EXAMPLES.glob('*.pnml'):
        text = src.read_text().replace(f'<name><text>{src.stem}</text></name>',
                                       f'<name><text>lab_{src.stem}</text></name>', 1)
        assert f'lab_{src.stem}' in text
        (folder / f'lab_{src.stem}.pnml').write_text(text)
    graph = ProcessGraph(ARTIFACTS / 'logs' / 'test_task_nets_graph')
    ros = RosFixture()
    ok = False
    try:
        robots = write_robots(tmp / 'robots.yaml')
        arena = graph.start('arena', ['arena', '--scenario', 'example2', '--robots', str(robots),
                                      '--http-port', '0'], ready_output='arena ready')
        camera_url = arena.wait_for_output(r'camera: (http://\S+)').group(1)
        start_pipeline(graph, robots, camera_url, tmp / 'cal.yaml', supervisor_args=['-p', f'task_dirs:={folder}'])
        g = Graph(graph, ros, camera_url.rsplit('/', 1)[0])
        g.warm_up_planner()
        g.warm_up_supervisor()
        out = graph.processes['supervisor'].wait_for_output(r'task nets ([^\n]*)')
        assert all(f'lab_{n}' in out.group(1) for n in ('patrol', 'rendezvous', 'gatekeeper', 'escort',
                                                        'recovery')), out.group(0)
        yield g
        ok = True
    finally:
        if not ok:
            sys.stderr.write(f'\n===== process logs of test_task_nets_graph =====\n{graph.logs()}\n')
        graph.stop_all()
        ros.close()


def run(g: Graph, name: str, robots: list[int], params: list[str], timeout: float,
        goal: tuple[float, float] = (0.0, 0.0)):
    """Start ``lab_<name>`` and wait for its end; return (end state, fired transitions, seconds)."""
    req = RunTask.Request()
    req.name, req.robot_ids, req.x, req.y, req.parameters = f'lab_{name}', robots, goal[0], goal[1], params
    seen = len(g.tasks)
    seen_obstacles = [(o.id, round(o.pose.x, 3), round(o.pose.y, 3)) for o in g.worlds[-1].obstacles] \
        if g.worlds else []
    r = g.accepted(lambda: g._call(g.task_client, req, 'run_task'))
    assert r.accepted, r.message
    ends = g.wait_final([r.task_id], timeout=timeout)
    end = g.last(r.task_id)
    fired = [t.last_transition for t in g.tasks if t.task_id == r.task_id and t.last_transition]
    said = [t.message for t in g.tasks if t.task_id == r.task_id]
    # On a failure, what every case of this run said (the children too) and the obstacles vision saw at the start.
    children = [f'{t.task_id}: {t.message}' for t in g.tasks[seen:] if t.task_id != r.task_id and t.message]
    assert end.state == TaskState.DONE, \
        f'{end.message}; fired {fired}; said {said}; children said {children}; obstacles {seen_obstacles}'
    report(f'task net {name}', time_to_done_s=round(ends[r.task_id], 1), fired=' '.join(fired))
    return end, fired


def place(g: Graph, **robots: tuple[float, float, float]) -> None:
    for rid, (x, y, th) in robots.items():
        g.place(robot=int(rid[1:]), x=x, y=y, theta=th)
    g.settle()


def error_cm(g: Graph, rid: int, x: float, y: float) -> float:
    t = g.truth(rid)
    return 100 * math.hypot(t['x'] - x, t['y'] - y)


def test_patrol_walks_its_points(lab):
    place(lab, r1=(0.30, 0.30, 0.0), r2=(0.30, 1.20, 0.0))
    _end, fired = run(lab, 'patrol', [1], ['points=0.38,0.30;0.46,0.30', 'laps=1'], timeout=90)
    assert fired == ['lap', 'finish']
    assert error_cm(lab, 1, 0.46, 0.30) <= 3.0


def test_rendezvous_and_join(lab):
    place(lab, r1=(0.20, 0.75, 0.0), r2=(0.80, 0.75, math.pi))
    _end, fired = run(lab, 'rendezvous', [1, 2], ['a=0.28,0.75', 'b=0.73,0.75'], timeout=90)
    assert fired == ['go', 'met']
    assert error_cm(lab, 1, 0.28, 0.75) <= 3.0 and error_cm(lab, 2, 0.73, 0.75) <= 3.0


def test_gatekeeper_b_waits_for_a(lab):
    place(lab, r1=(0.25, 0.30, 0.0), r2=(0.25, 1.15, 0.0))
    b_start = lab.truth(2)
    moved_early = []
    case: list[str] = []

    def watch_b() -> None:  # B must not move while the case runs and A has not passed the gate
        mine = [t for t in lab.tasks if case and t.task_id == case[0]]
        if mine and mine[-1].state == TaskState.RUNNING and not {'passed', 'b_goes'} & set(mine[-1].places):
            b = lab.truth(2)
            moved_early.append(math.hypot(b['x'] - b_start['x'], b['y'] - b_start['y']) > 0.01)

    req = RunTask.Request()
    req.name, req.robot_ids = 'lab_gatekeeper', [1, 2]
    req.parameters = ['gate=0.33,0.30', 'a_goal=0.41,0.30', 'b_goal=0.33,1.15']
    r = lab.accepted(lambda: lab._call(lab.task_client, req, 'run_task'))
    assert r.accepted, r.message
    case.append(r.task_id)
    ends = lab.wait_final([r.task_id], timeout=100, watch=watch_b)
    end = lab.last(r.task_id)
    fired = [t.last_transition for t in lab.tasks if t.task_id == r.task_id and t.last_transition]
    assert end.state == TaskState.DONE, f'{end.message}; fired {fired}'
    report('task net gatekeeper', time_to_done_s=round(ends[r.task_id], 1), fired=' '.join(fired))
    assert fired == ['start', 'passed', 'b_go', 'both_there']
    assert moved_early and not any(moved_early)
    assert error_cm(lab, 1, 0.41, 0.30) <= 3.0 and error_cm(lab, 2, 0.33, 1.15) <= 3.0


def test_escort_b_follows_a(lab):
    place(lab, r1=(0.50, 0.55, math.pi / 2), r2=(0.50, 0.20, math.pi / 2))
    _end, fired = run(lab, 'escort', [1, 2], [], timeout=120, goal=(0.50, 1.05))
    assert fired == ['start', 'arrived', 'caught_up']
    assert error_cm(lab, 1, 0.50, 1.05) <= 3.0
    b = lab.truth(2)
    assert b['y'] > 0.35, 'B followed A'
    a = lab.truth(1)
    # caught_up fired on vision's poses (near(B, A, 0.58)); the truth may differ by vision's 2 cm.
    assert math.hypot(b['x'] - a['x'], b['y'] - a['y']) < 0.58 + 0.02


def test_recovery_calls_clear_path_when_a_is_blocked(lab):
    # example2: the wall at x = 1 has one gap, plugged by the movable box; A (robot 2) wants just through it.
    place(lab, r1=(0.74, 0.75, 0.0), r2=(0.42, 0.75, 0.0))
    box0 = next(o for o in lab.state()['obstacles'] if o['movable'])
    _end, fired = run(lab, 'recovery', [2, 1], [], timeout=240, goal=(1.25, 0.75))
    assert fired[0] == 'go' and fired[1] in ('stuck', 'no_way') and fired[-1] == 'cleared'
    assert error_cm(lab, 2, 1.25, 0.75) <= 3.0
    box = next(o for o in lab.state()['obstacles'] if o['movable'])
    assert math.hypot(box['x'] - box0['x'], box['y'] - box0['y']) > 0.1, 'the box was pushed out of the gap'
