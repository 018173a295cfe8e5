"""The `smart` CLI: help, argument errors, the graph-not-running path, and real requests to stand-in services."""

from __future__ import annotations

import os
import random
import subprocess
import sys
import threading

import pytest

SUBCOMMANDS = [
    ['move', '1', '0.5', '0.4'],
    ['stop'],
    ['stop', '2'],
    ['ride', '1', 'forward', '3'],
    ['task', 'clear_path', '2', '1', '--goal', '1.5', '0.7'],
    ['world'],
    ['world', '--json'],
    ['watch'],
]


def smart(*args: str, env: dict[str, str] | None = None, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run(
        ['smart', *args], capture_output=True, text=True, env=env or os.environ.copy(), timeout=timeout
    )


def lonely_env() -> dict[str, str]:
    """An environment whose ROS domain has nothing in it."""
    env = os.environ.copy()
    own = int(os.environ['ROS_DOMAIN_ID'])
    env['ROS_DOMAIN_ID'] = str(random.choice([d for d in range(201, 230) if d != own]))
    return env


def test_help_lists_every_subcommand():
    res = smart('--help')
    assert res.returncode == 0
    for name in ('move', 'stop', 'ride', 'task', 'world', 'watch'):
        assert name in res.stdout


@pytest.mark.parametrize('args', SUBCOMMANDS, ids=lambda a: ' '.join(a))
def test_graph_not_running_is_one_line_and_exit_2(args):
    res = smart('--timeout', '0.5', *args, env=lonely_env())
    assert res.returncode == 2, res
    assert 'Traceback' not in res.stderr
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, res.stderr
    assert 'not available' in lines[0] or 'nobody publishes' in lines[0]


@pytest.mark.parametrize(
    'args',
    [['move', '46', '0', '0'], ['move', '0', '0', '0'], ['move', '1', 'x', '0'], ['ride', '1', 'sideways', '2'],
     ['ride', '1', 'forward', '0']],
    ids=lambda a: ' '.join(a),
)
def test_bad_arguments_are_refused_by_the_parser(args):
    res = smart(*args)
    assert res.returncode == 2
    assert 'Traceback' not in res.stderr
    assert 'error' in res.stderr


@pytest.fixture
def stand_in_supervisor(ros):
    """MoveTo/Stop/FreeRide/RunTask/GetWorldState services in this process, spun in a thread."""
    from smart_msgs.msg import RobotState, TaskState
    from smart_msgs.srv import FreeRide, GetWorldState, MoveTo, RunTask, Stop

    requests: list = []
    tasks = ros.node.create_publisher(TaskState, '/smart/tasks', 10)

    def move_to(req, res):
        requests.append(('move_to', req))
        if req.robot_id == 9:
            res.accepted, res.message = False, 'unknown robot 9'
            return res
        res.accepted, res.message, res.task_id = True, 'planned 3 waypoints', 'goto-1'
        tasks.publish(TaskState(task_id='goto-1', net='goto', robot_ids=[req.robot_id], state=TaskState.RUNNING))
        robot = req.robot_id

        def arrive():  # the stand-in's robot arrives a moment later
            timer.cancel()
            tasks.publish(TaskState(task_id='goto-1', net='goto', robot_ids=[robot], state=TaskState.DONE))

        timer = ros.node.create_timer(0.3, arrive)
        return res

    def stop(req, res):
        requests.append(('stop', req))
        res.ok, res.message = True, 'stopped all' if req.robot_id == 0 else f'stopped robot {req.robot_id}'
        return res

    def free_ride(req, res):
        requests.append(('free_ride', req))
        res.accepted, res.message = True, 'riding'
        return res

    def run_task(req, res):
        requests.append(('run_task', req))
        res.accepted, res.message, res.task_id = True, 'started', 'clear_path-1'
        return res

    def world_state(req, res):
        res.valid = True
        res.world.frame_number = 7
        res.world.robots = [RobotState(id=1, kind='robot4l', marker_id=1, visible=True)]
        res.world.robots[0].pose.x, res.world.robots[0].pose.y = 0.25, 0.5
        return res

    ros.node.create_service(MoveTo, '/smart/move_to', move_to)
    ros.node.create_service(Stop, '/smart/stop', stop)
    ros.node.create_service(FreeRide, '/smart/free_ride', free_ride)
    ros.node.create_service(RunTask, '/smart/run_task', run_task)
    ros.node.create_service(GetWorldState, '/smart/world_state', world_state)
    stop_flag = threading.Event()

    def spin():
        while not stop_flag.is_set():
            ros.executor.spin_once(timeout_sec=0.05)

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    try:
        yield requests
    finally:
        stop_flag.set()
        thread.join(5)


def test_requests_reach_the_services(stand_in_supervisor):
    requests = stand_in_supervisor
    res = smart('--timeout', '10', 'move', '1', '0.5', '0.4')
    assert res.returncode == 0, res
    assert 'accepted' in res.stdout and 'goto-1' in res.stdout
    kind, req = requests[-1]
    assert kind == 'move_to' and req.robot_id == 1 and req.x == pytest.approx(0.5) and req.y == pytest.approx(0.4)

    res = smart('--timeout', '10', 'move', '9', '0.5', '0.4')
    assert res.returncode == 1 and 'unknown robot 9' in res.stdout

    res = smart('--timeout', '10', 'stop')
    assert res.returncode == 0 and requests[-1][1].robot_id == 0

    res = smart('--timeout', '10', 'ride', '2', 'left', '4')
    assert res.returncode == 0
    assert (requests[-1][1].robot_id, requests[-1][1].primitive, requests[-1][1].steps) == (2, 3, 4)

    res = smart('--timeout', '10', 'task', 'clear_path', '2', '1', '--goal', '1.5', '0.7')
    assert res.returncode == 0
    req = requests[-1][1]
    assert req.name == 'clear_path' and list(req.robot_ids) == [2, 1] and req.x == pytest.approx(1.5)

    res = smart('--timeout', '10', 'world', '--json')
    assert res.returncode == 0 and '"frame_number": 7' in res.stdout
    res = smart('--timeout', '10', 'world')
    assert res.returncode == 0 and 'robot4l' in res.stdout


def test_move_wait_reports_the_end_of_the_task(stand_in_supervisor):
    res = smart('--timeout', '10', 'move', '1', '0.5', '0.4', '--wait', '--wait-timeout', '20')
    assert res.returncode == 0, res
    assert 'DONE' in res.stdout


if __name__ == '__main__':
    sys.exit(pytest.main([__file__, '-v']))
