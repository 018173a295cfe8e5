"""The `smart` CLI: help, argument errors, the graph-not-running path, and real requests to stand-in services."""

from __future__ import annotations

import json
import os
from pathlib import Path
import random
import re
import signal
import subprocess
import sys
import threading

import pytest
from smart_harness import wait_until

EXAMPLES = Path(__file__).resolve().parent.parent / 'src' / 'smart_control' / 'nets' / 'examples'

SUBCOMMANDS = [
    ['move', '1', '0.5', '0.4'],
    ['stop'],
    ['stop', '2'],
    ['ride', '1', 'forward', '3'],
    ['task', 'clear_path', '2', '1', '--goal', '1.5', '0.7'],
    ['world'],
    ['world', '--json'],
    ['watch'],
    ['move', '1', '0.5', '0.4', '--wait'],
    ['task', 'clear_path', '2', '1', '--wait', '--json'],
    ['task', 'load', str(EXAMPLES / 'patrol.pnml')],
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


class StandIn:
    """The supervisor's services and actions in this process (spun in a thread), refusing like it does.

    Robot 0 (the CLI's probe) and 9 are unknown robots; task names other than clear_path are unknown;
    ``valid_world`` False answers 'no world yet'. The navigate action walks robot 1 in three
    feedbacks to SUCCEEDED, refuses robot 9 (ABORTED, UNKNOWN_ROBOT), and keeps robot 2 walking
    until the goal is cancelled (CANCELED).
    """

    def __init__(self, ros) -> None:
        from rclpy.action import ActionServer, CancelResponse
        from rclpy.callback_groups import ReentrantCallbackGroup

        from smart_msgs.action import Navigate
        from smart_msgs.action import RunTask as RunTaskAction
        from smart_msgs.msg import TaskState
        from smart_msgs.srv import FreeRide, GetWorldState, LoadTask, MoveTo, RunTask, Stop

        self.ros = ros
        self.requests: list = []
        self.goals: list = []
        self.cancels = 0
        self.valid_world = True
        self.tasks = ros.node.create_publisher(TaskState, '/smart/tasks', 10)
        node = ros.node
        node.create_service(MoveTo, '/smart/move_to', self._move_to)
        node.create_service(Stop, '/smart/stop', self._stop)
        node.create_service(FreeRide, '/smart/free_ride', self._free_ride)
        node.create_service(RunTask, '/smart/run_task', self._run_task)
        node.create_service(GetWorldState, '/smart/world_state', self._world_state)
        node.create_service(LoadTask, '/smart/load_task', self._load_task)
        group = ReentrantCallbackGroup()
        self._cancelled: dict = {}
        self.servers = [
            ActionServer(node, Navigate, '/smart/navigate', self._navigate, callback_group=group,
                         cancel_callback=self._cancel),
            ActionServer(node, RunTaskAction, '/smart/task', self._task, callback_group=group,
                         cancel_callback=lambda _h: CancelResponse.ACCEPT),
        ]
        self._stop_flag = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop_flag.is_set():
            self.ros.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self._stop_flag.set()
        self._thread.join(5)
        for server in self.servers:
            server.destroy()

    @staticmethod
    def _refuse(res, reason: int, message: str):
        res.accepted, res.reason, res.message = False, reason, message
        return res

    def _load_task(self, req, res):
        self.requests.append(('load_task', req))
        ok = 'fly(' not in req.pnml
        res.accepted, res.reason, res.name = ok, 0 if ok else 14, 'patrol' if ok else ''
        res.message = 'loaded task net patrol' if ok else "walking: unknown action 'fly'"
        return res

    def _move_to(self, req, res):
        from smart_msgs.msg import Reason, TaskState

        if req.robot_id in (0, 9):
            return self._refuse(res, Reason.UNKNOWN_ROBOT, f'unknown robot {req.robot_id}')
        self.requests.append(('move_to', req))
        res.accepted, res.message, res.task_id = True, 'planned 3 waypoints', 'goto-1'
        self.tasks.publish(TaskState(task_id='goto-1', net='goto', robot_ids=[req.robot_id], state=TaskState.RUNNING))
        return res

    def _stop(self, req, res):
        from smart_msgs.msg import Reason

        self.requests.append(('stop', req))
        if req.robot_id == 9:
            res.ok, res.reason, res.message = False, Reason.UNKNOWN_ROBOT, 'unknown robot 9'
            return res
        res.ok, res.message = True, 'stopped all' if req.robot_id == 0 else f'stopped robot {req.robot_id}'
        return res

    def _free_ride(self, req, res):
        from smart_msgs.msg import Reason

        if req.robot_id in (0, 9):
            return self._refuse(res, Reason.UNKNOWN_ROBOT, f'unknown robot {req.robot_id}')
        self.requests.append(('free_ride', req))
        if req.robot_id == 2:
            return self._refuse(res, Reason.LINK_DOWN, 'link down: robot 2')
        res.accepted, res.message = True, 'riding'
        return res

    def _run_task(self, req, res):
        from smart_msgs.msg import Reason

        if req.name not in ('clear_path', 'lab_patrol'):
            return self._refuse(res, Reason.UNKNOWN_TASK, f'unknown task {req.name!r}')
        self.requests.append(('run_task', req))
        res.accepted, res.message, res.task_id = True, 'started', 'clear_path-1'
        return res

    def _world_state(self, req, res):
        from smart_msgs.msg import RobotState

        self.requests.append(('world_state', req))
        res.valid = self.valid_world
        res.world.frame_number = 7
        res.world.robots = [RobotState(id=1, kind='robot4l', marker_id=1, visible=True)]
        res.world.robots[0].pose.x, res.world.robots[0].pose.y = 0.25, 0.5
        return res

    def _cancel(self, handle):
        from rclpy.action import CancelResponse

        self.cancels += 1
        future = self._cancelled.get(bytes(handle.goal_id.uuid))
        if future is not None:
            future.set_result(True)
        return CancelResponse.ACCEPT

    async def _navigate(self, handle):
        from rclpy.task import Future

        from smart_msgs.action import Navigate
        from smart_msgs.msg import Reason, TaskState

        req = handle.request
        result = Navigate.Result()
        if req.robot_id in (0, 9):
            handle.abort()
            result.outcome, result.reason, result.message = TaskState.FAILED, Reason.UNKNOWN_ROBOT, 'unknown robot'
            return result
        self.goals.append(('navigate', req))
        result.task_id = 'goto-7'
        if req.robot_id == 2:  # walks until cancelled
            cancelled = Future()
            self._cancelled[bytes(handle.goal_id.uuid)] = cancelled
            handle.publish_feedback(Navigate.Feedback(task_id='goto-7', distance_remaining=0.5, marking='[stepping]'))
            await cancelled
            handle.canceled()
            result.outcome, result.reason, result.message = TaskState.CANCELLED, Reason.CANCELLED, 'stopped'
            return result
        for left in (0.3, 0.2, 0.1):
            handle.publish_feedback(Navigate.Feedback(task_id='goto-7', distance_remaining=left,
                                                      time_remaining=left * 40, marking='[stepping]'))
        handle.succeed()
        result.outcome, result.message, result.final_error = TaskState.DONE, 'arrived 1.0 cm from the goal', 0.01
        return result

    def _task(self, handle):
        from smart_msgs.action import RunTask as RunTaskAction
        from smart_msgs.msg import Reason, TaskState

        req = handle.request
        result = RunTaskAction.Result()
        if req.name != 'clear_path':
            handle.abort()
            result.outcome, result.reason, result.message = TaskState.FAILED, Reason.UNKNOWN_TASK, 'unknown task'
            return result
        self.goals.append(('task', req))
        handle.publish_feedback(RunTaskAction.Feedback(task_id='clear_path-1', places=['pushing'], tokens=[1],
                                                       last_transition='start'))
        handle.succeed()
        result.outcome, result.task_id = TaskState.DONE, 'clear_path-1'
        return result


@pytest.fixture
def stand_in(ros):
    s = StandIn(ros)
    try:
        yield s
    finally:
        s.close()


def test_requests_reach_the_services(stand_in):
    requests = stand_in.requests
    res = smart('--timeout', '10', 'move', '1', '0.5', '0.4')
    assert res.returncode == 0, res
    assert 'accepted' in res.stdout and 'goto-1' in res.stdout
    kind, req = requests[-1]
    assert kind == 'move_to' and req.robot_id == 1 and req.x == pytest.approx(0.5) and req.y == pytest.approx(0.4)
    assert len([r for r in requests if r[0] == 'move_to']) == 1  # the probe (robot 0) has no effect

    res = smart('--timeout', '10', 'stop')
    assert res.returncode == 0 and requests[-1][1].robot_id == 0

    res = smart('--timeout', '10', 'ride', '1', 'left', '4')
    assert res.returncode == 0
    assert (requests[-1][1].robot_id, requests[-1][1].primitive, requests[-1][1].steps) == (1, 3, 4)

    res = smart('--timeout', '10', 'task', 'clear_path', '2', '1', '--goal', '1.5', '0.7')
    assert res.returncode == 0
    req = requests[-1][1]
    assert req.name == 'clear_path' and list(req.robot_ids) == [2, 1] and req.x == pytest.approx(1.5)

    res = smart('--timeout', '10', 'world', '--json')
    assert res.returncode == 0 and json.loads(res.stdout)['frame_number'] == 7
    res = smart('--timeout', '10', 'world')
    assert res.returncode == 0 and 'robot4l' in res.stdout


#: Every verb, its arguments and the exit code the stand-in's answer gives (README's table).
EXIT_CASES = [
    (['move', '1', '0.5', '0.4'], 0),
    (['move', '9', '0.5', '0.4'], 1),
    (['move', '1', '0.5', '0.4', '--wait'], 0),
    (['move', '9', '0.5', '0.4', '--wait'], 1),
    (['stop'], 0),
    (['stop', '9'], 1),
    (['ride', '1', 'forward', '3'], 0),
    (['ride', '2', 'forward', '3'], 1),
    (['task', 'clear_path', '2', '1', '--goal', '1.5', '0.7'], 0),
    (['task', 'patrol', '1'], 1),
    (['task', 'clear_path', '2', '1', '--wait'], 0),
    (['task', 'patrol', '1', '--wait'], 1),
    (['world'], 0),
]


@pytest.mark.parametrize(('args', 'code'), EXIT_CASES, ids=lambda a: ' '.join(a) if isinstance(a, list) else a)
def test_exit_code_of_every_verb(stand_in, args, code):
    res = smart('--timeout', '10', *args)
    assert res.returncode == code, res
    assert 'Traceback' not in res.stderr
    res = smart('--timeout', '10', *args, '--json')
    assert res.returncode == code, res
    lines = [json.loads(line) for line in res.stdout.splitlines()]
    assert lines, res
    last = lines[-1]
    if args[0] in ('move', 'ride', 'task', 'stop') and '--wait' not in args:
        assert last['accepted'] is (code == 0) and set(last) == {'accepted', 'reason', 'reason_name', 'message',
                                                                  'task_id'}
    if '--wait' in args:
        assert last['status'] == ('SUCCEEDED' if code == 0 else 'ABORTED')


def test_refusals_print_the_reason_name(stand_in):
    res = smart('--timeout', '10', 'move', '9', '0.5', '0.4')
    assert res.stdout.startswith('refused (unknown_robot): unknown robot 9'), res
    res = smart('--timeout', '10', 'ride', '2', 'forward', '3', '--json')
    assert json.loads(res.stdout)['reason_name'] == 'link_down' and json.loads(res.stdout)['reason'] == 6


def test_world_without_a_world_is_exit_1(stand_in):
    stand_in.valid_world = False
    res = smart('--timeout', '10', 'world', '--json')
    assert res.returncode == 1 and json.loads(res.stdout) == {'valid': False}


def test_move_wait_prints_feedback_and_the_result(stand_in):
    res = smart('--timeout', '10', 'move', '1', '0.5', '0.4', '--wait')
    assert res.returncode == 0, res
    lines = res.stdout.splitlines()
    assert '0.300 m left' in lines[1] and all('m left' in line for line in lines[1:-1])
    assert lines[0] == 'accepted: /smart/navigate goal (task goto-7)'
    assert lines[-1] == 'SUCCEEDED (DONE, ok): arrived 1.0 cm from the goal (task goto-7), 0.010 m from the goal'
    assert [g[1].robot_id for g in stand_in.goals] == [1]  # the probe goal (robot 0) started nothing
    res = smart('--timeout', '10', 'move', '1', '0.5', '0.4', '--wait', '--json')
    fb = [json.loads(line) for line in res.stdout.splitlines()]
    left = [d['distance_remaining'] for d in fb[:-1]]  # the last feedback may come after the result: not shown
    assert left and left == pytest.approx([0.3, 0.2, 0.1][:len(left)])
    assert fb[-1]['status'] == 'SUCCEEDED' and fb[-1]['final_error'] == pytest.approx(0.01)


def test_ctrl_c_cancels_a_waiting_goal(stand_in):
    proc = subprocess.Popen(['smart', '--timeout', '10', 'move', '2', '0.5', '0.4', '--wait'],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = proc.stdout.readline()  # the goal is running
        assert first.startswith('accepted') and 'goto-7' in first, first
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, (out, err)
    assert stand_in.cancels == 1
    assert 'CANCELED (CANCELLED, cancelled): stopped' in out and 'Traceback' not in err


def test_watch_json_lines_and_ctrl_c_is_exit_0(stand_in):
    proc = subprocess.Popen(['smart', '--timeout', '10', 'watch', '--json'],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_until(lambda: stand_in.tasks.get_subscription_count() > 0, 20, 'smart watch to subscribe')
        from smart_msgs.msg import TaskState

        stand_in.tasks.publish(TaskState(task_id='goto-3', net='goto', robot_ids=[1], places=['ready'], tokens=[1]))
        line = json.loads(proc.stdout.readline())
        assert line['task_id'] == 'goto-3' and line['marking'] == {'ready': 1} and line['state'] == 'RUNNING'
        proc.send_signal(signal.SIGINT)
        _out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0 and 'Traceback' not in err


def test_a_closed_pipe_is_quiet(stand_in):
    res = subprocess.run('smart --timeout 10 world | head -1', shell=True, capture_output=True, text=True,
                         timeout=60, executable='/bin/bash')
    assert res.returncode == 0 and res.stdout.startswith('frame 7')
    assert 'Traceback' not in res.stderr and 'BrokenPipe' not in res.stderr, res.stderr
    # Deterministic: stdout is a pipe whose reader is gone before the first line (Python ignores
    # SIGPIPE, so the write raises BrokenPipeError), as `head` exiting early does.
    code = ('import os, sys; r, w = os.pipe(); os.close(r); os.dup2(w, 1); '
            'from smart_control.cli import main; sys.exit(main(["--timeout", "10", "world", "--json"]))')
    res = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res
    assert res.stderr == '', res.stderr



def test_task_check_is_offline_with_the_exit_codes_of_smart_petri(tmp_path):
    res = smart('task', 'check', str(EXAMPLES / 'rendezvous.pnml'), env=lonely_env())
    assert res.returncode == 0 and res.stdout.startswith('ok: task net rendezvous: sound WF-net'), res
    bad = tmp_path / 'bad.pnml'
    bad.write_text((EXAMPLES / 'rendezvous.pnml').read_text().replace('goto(B, $b)', 'goto(C, $b)'))
    res = smart('task', 'check', str(bad))
    assert res.returncode == 1 and "b_walks: goto(C, $b): unknown role 'C'" in res.stdout, res
    broken = tmp_path / 'broken.pnml'
    broken.write_text('<pnml><net')
    res = smart('task', 'check', str(broken))
    assert res.returncode == 2 and 'cannot load the net' in res.stdout and 'Traceback' not in res.stderr


def test_task_load_and_parameters_reach_the_services(stand_in, tmp_path):
    res = smart('--timeout', '10', 'task', 'load', str(EXAMPLES / 'patrol.pnml'))
    assert res.returncode == 0 and 'loaded' in res.stdout and '(as patrol)' in res.stdout, res
    kind, req = stand_in.requests[-1]
    assert kind == 'load_task' and req.pnml == (EXAMPLES / 'patrol.pnml').read_text() and req.path == ''
    bad = tmp_path / 'bad.pnml'
    bad.write_text((EXAMPLES / 'patrol.pnml').read_text().replace('goto(', 'fly('))
    res = smart('--timeout', '10', 'task', 'load', str(bad))
    assert res.returncode == 1 and "walking: unknown action 'fly'" in res.stdout, res
    res = smart('--timeout', '10', 'task', 'lab_patrol', '1', '--param', 'points=0.5,0.5;0.8,0.5', '--param', 'laps=1')
    assert res.returncode == 0, res
    kind, req = stand_in.requests[-1]
    assert kind == 'run_task' and req.name == 'lab_patrol'
    assert list(req.parameters) == ['points=0.5,0.5;0.8,0.5', 'laps=1']

if __name__ == '__main__':
    sys.exit(pytest.main([__file__, '-v']))


# ---------------------------------------------------------------------- waits under load (issue 28)
def test_a_server_that_never_answers_is_named_as_slow_not_as_a_graph_that_is_down(ros):
    """A supervisor that is discovered but never answers (its node is never spun): the call was slow."""
    import time

    import rclpy

    from smart_msgs.srv import MoveTo

    stuck = rclpy.create_node('supervisor', context=ros.context)  # in this process, never spun
    try:
        stuck.create_service(MoveTo, '/smart/move_to', lambda _req, res: res)
        t0 = time.monotonic()
        res = smart('--timeout', '4', 'move', '1', '0.5', '0.4')
        took = time.monotonic() - t0
    finally:
        stuck.destroy_node()
    assert res.returncode == 2, res
    line = res.stderr.strip()
    assert 'no node of the SMART graph' not in line and 'Traceback' not in line, line
    assert '/smart/move_to did not answer: it was discovered after' in line, line
    assert 'not answered within' in line and 'the supervisor node is busy or stuck' in line, line
    # --timeout still bounds it: the call waited --timeout x the discovery's slowness, at most 5 x.
    waited = float(re.search(r'not answered within ([0-9.]+) s', line).group(1))
    assert 4.0 <= waited <= 20.0 and took < 2 * 20.0 + 10, (waited, took)


def test_a_running_graph_without_the_service_says_which_node_is_missing(ros):
    """Nodes are discovered but none offers /smart/move_to: the message names its server, not a dead graph."""
    # The fixture's node is the graph seen (a new client may take seconds to discover it: --timeout 5).
    res = smart('--timeout', '5', 'move', '1', '0.5', '0.4')
    assert res.returncode == 2, res
    line = res.stderr.strip()
    assert 'although the graph is running' in line and 'discovery of /smart/move_to was not done' in line, line
    assert 'the supervisor node that serves it was not discovered' in line, line
