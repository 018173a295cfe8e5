"""Bad values to every /smart service and action of a running graph, while a robot walks (issue 21, item 3).

One graph on the empty arena (docs/reliability.md, bad-input table). Robot 1
walks a /smart/move_to of 20 cm: the canary. While it walks, every service and
both actions get out-of-range values, NaN/inf, unknown ids, empty and overlong
names and malformed, deep or oversized PNML; each must be refused at once with
the right ``reason`` code and a message that names the thing and the reason (and
stays short: no 309-digit 1e308). Afterwards: no case but the canary's was ever
started, the canary's case was never preempted and reaches its goal (truth),
robot 2 never moved, and the services still answer good requests.
"""

from __future__ import annotations

import math
from pathlib import Path
import time

from action_msgs.msg import GoalStatus
import pytest
from rclpy.action import ActionClient
from test_supervisor_graph import FINAL, report, start_graph

from smart_common.reasons import Reason
from smart_msgs.action import Navigate
from smart_msgs.action import RunTask as RunTaskAction
from smart_msgs.msg import TaskState
from smart_msgs.srv import FreeRide, GetWorldState, LoadTask, MoveTo, PlanPath, RunTask, Stop

pytestmark = pytest.mark.graph
NAN, INF = math.nan, math.inf
EXAMPLES = Path(__file__).resolve().parent.parent / 'src' / 'smart_control' / 'nets' / 'examples'
# Refusals that say the world is not ready this moment (a frame late under load): asked again.
TRANSIENT = (Reason.WORLD_STALE, Reason.NOT_VISIBLE, Reason.LINK_DOWN, Reason.NOT_READY, Reason.CAMERA_NOT_CALIBRATED)
NS = 'xmlns="http://www.pnml.org/version-2009/grammar/pnml"'
NET = f'<pnml {NS}><net id="n" type="http://www.pnml.org/version-2009/grammar/ptnet"><page id="g">{{}}</page></net>' \
      '</pnml>'

# (service, request fields, reason, words the message must hold)
SERVICES = [
    ('move_to', {'robot_id': 1, 'x': NAN, 'y': 0.5}, Reason.BAD_ARGUMENT, 'goal not finite: (nan, 0.5)'),
    ('move_to', {'robot_id': 1, 'x': 0.5, 'y': INF}, Reason.BAD_ARGUMENT, 'goal not finite: (0.5, inf)'),
    ('move_to', {'robot_id': 2, 'x': -INF, 'y': -INF}, Reason.BAD_ARGUMENT, 'goal not finite: (-inf, -inf)'),
    ('move_to', {'robot_id': 1, 'x': -0.5, 'y': 0.5}, Reason.OUT_OF_ARENA, 'goal outside the arena: (-0.500, 0.500)'),
    ('move_to', {'robot_id': 1, 'x': 1e308, 'y': 0.5}, Reason.OUT_OF_ARENA, 'goal outside the arena: (1e+308, 0.500)'),
    ('move_to', {'robot_id': 2, 'x': 0.5, 'y': 1.51}, Reason.OUT_OF_ARENA, 'not in [0, 2.00] x [0, 1.50] m'),
    ('move_to', {'robot_id': 0, 'x': 0.5, 'y': 0.5}, Reason.UNKNOWN_ROBOT, 'unknown robot 0 (robots: 1, 2)'),
    ('move_to', {'robot_id': 9, 'x': 0.5, 'y': 0.5}, Reason.UNKNOWN_ROBOT, 'unknown robot 9'),
    ('move_to', {'robot_id': 46, 'x': NAN, 'y': 0.5}, Reason.UNKNOWN_ROBOT, 'unknown robot 46'),
    ('move_to', {'robot_id': 255, 'x': 0.5, 'y': 0.5}, Reason.UNKNOWN_ROBOT, 'unknown robot 255'),
    ('stop', {'robot_id': 9}, Reason.UNKNOWN_ROBOT, 'unknown robot 9'),
    ('stop', {'robot_id': 46}, Reason.UNKNOWN_ROBOT, 'unknown robot 46'),
    ('stop', {'robot_id': 255}, Reason.UNKNOWN_ROBOT, 'unknown robot 255'),
    ('free_ride', {'robot_id': 1, 'primitive': 99, 'steps': 1}, Reason.BAD_ARGUMENT, 'primitive 99 (0-4)'),
    ('free_ride', {'robot_id': 2, 'primitive': 255, 'steps': 1}, Reason.BAD_ARGUMENT, 'primitive 255 (0-4)'),
    ('free_ride', {'robot_id': 1, 'primitive': 1, 'steps': 0}, Reason.BAD_ARGUMENT, 'steps 0 (1-255)'),
    ('free_ride', {'robot_id': 2, 'primitive': 3, 'steps': 65535}, Reason.BAD_ARGUMENT, 'steps 65535 (1-255)'),
    ('free_ride', {'robot_id': 0, 'primitive': 1, 'steps': 1}, Reason.UNKNOWN_ROBOT, 'unknown robot 0'),
    ('free_ride', {'robot_id': 46, 'primitive': 1, 'steps': 1}, Reason.UNKNOWN_ROBOT, 'unknown robot 46'),
    ('run_task', {'name': '', 'robot_ids': [1, 2], 'x': 1.0, 'y': 1.0}, Reason.UNKNOWN_TASK,
     "unknown task '' (tasks: clear_path, goto"),
    ('run_task', {'name': 'dance', 'robot_ids': [1, 2], 'x': 1.0, 'y': 1.0}, Reason.UNKNOWN_TASK,
     "unknown task 'dance'"),
    ('run_task', {'name': 'x' * 10_000, 'robot_ids': [1], 'x': 1.0, 'y': 1.0}, Reason.UNKNOWN_TASK,
     '(10002 characters)'),
    ('run_task', {'name': 'clear_path', 'robot_ids': [], 'x': 1.0, 'y': 1.0}, Reason.BAD_ARGUMENT,
     'task clear_path binds roles A, B: needs 2 different robot ids, got []'),
    ('run_task', {'name': 'clear_path', 'robot_ids': [1, 1], 'x': 1.0, 'y': 1.0}, Reason.BAD_ARGUMENT,
     'needs 2 different robot ids, got [1, 1]'),
    ('run_task', {'name': 'clear_path', 'robot_ids': [1, 2, 2], 'x': 1.0, 'y': 1.0}, Reason.BAD_ARGUMENT,
     'needs 2 different robot ids'),
    ('run_task', {'name': 'clear_path', 'robot_ids': [1, 46], 'x': 1.0, 'y': 1.0}, Reason.UNKNOWN_ROBOT,
     'unknown robot 46'),
    ('run_task', {'name': 'clear_path', 'robot_ids': [1, 2], 'x': NAN, 'y': 1.0}, Reason.BAD_ARGUMENT,
     'goal not finite: (nan, 1.0)'),
    ('run_task', {'name': 'clear_path', 'robot_ids': [2, 1], 'x': 1.0, 'y': -1e308}, Reason.OUT_OF_ARENA,
     'goal outside the arena: (1.000, -1e+308)'),
    ('run_task', {'name': 'goto', 'robot_ids': [0], 'x': 1.0, 'y': 1.0}, Reason.UNKNOWN_ROBOT, 'unknown robot 0'),
    ('plan_path', {'robot_id': 1, 'use_start': True, 'start': (0.4, 0.4), 'goal': (NAN, 0.5)},
     Reason.BAD_ARGUMENT, 'goal (nan, 0.5) is not a finite position'),
    ('plan_path', {'robot_id': 2, 'use_start': True, 'start': (-INF, 0.4), 'goal': (0.5, 0.5)},
     Reason.BAD_ARGUMENT, 'start (-inf, 0.4) is not a finite position'),
    ('plan_path', {'robot_id': 1, 'use_start': False, 'goal': (1e308, 0.5)}, Reason.OUT_OF_ARENA,
     'goal (1e+308, 0.500) is outside the arena'),
    ('plan_path', {'robot_id': 2, 'use_start': True, 'start': (0.4, 1e308), 'goal': (0.5, 0.5)},
     Reason.OUT_OF_ARENA, 'start (0.400, 1e+308) of robot 2 is outside the arena'),
    ('plan_path', {'robot_id': 0, 'use_start': False, 'goal': (0.5, 0.5)}, Reason.UNKNOWN_ROBOT, 'unknown robot 0'),
    ('plan_path', {'robot_id': 46, 'use_start': True, 'start': (0.4, 0.4), 'goal': (0.5, 0.5)},
     Reason.UNKNOWN_ROBOT, 'unknown robot 46 (robots: 1, 2)'),
    ('load_task', {}, Reason.BAD_ARGUMENT, 'give either the PNML text or a path'),
    ('load_task', {'pnml': '<pnml/>', 'path': '/tmp/x.pnml'}, Reason.BAD_ARGUMENT, 'give either the PNML text or'),
    ('load_task', {'pnml': '<pnml><net id="a"><place id="p"></net></pnml>'}, Reason.INVALID_NET,
     'not well-formed XML: mismatched tag'),
    ('load_task', {'pnml': NET.format('<place id="p">')[:-20]}, Reason.INVALID_NET, 'not well-formed XML'),
    ('load_task', {'pnml': NET.format('<place id="p"/><place id="p"/>')}, Reason.INVALID_NET,
     "id 'p' is used twice"),
    ('load_task', {'pnml': NET.format(''.join(f'<page id="x{i}">' for i in range(5000)) + '</page>' * 5000)},
     Reason.INVALID_NET, 'nested more than 200 deep'),
    ('load_task', {'pnml': NET.format(''.join(f'<place id="p{i}"/>' for i in range(50_000)) +
                                      ''.join(f'<transition id="t{i}"/>' for i in range(50_000)))},
     Reason.BAD_ARGUMENT, 'bytes is larger than 1048576 bytes'),
    ('load_task', {'path': '/nonexistent/net.pnml'}, Reason.INVALID_NET, '/nonexistent/net.pnml'),
    ('load_task', {'pnml': (EXAMPLES / 'patrol.pnml').read_text().replace(
        '<name><text>patrol</text></name>', '<name><text>clear_path</text></name>', 1)},
     Reason.BAD_ARGUMENT, "the name 'clear_path' is a built-in task"),
]

# (action, goal fields, reason, words the result's message must hold)
ACTIONS = [
    ('navigate', {'robot_id': 1, 'x': NAN, 'y': 0.5}, Reason.BAD_ARGUMENT, 'goal not finite'),
    ('navigate', {'robot_id': 2, 'x': 0.5, 'y': -INF}, Reason.BAD_ARGUMENT, 'goal not finite: (0.5, -inf)'),
    ('navigate', {'robot_id': 1, 'x': 1e308, 'y': 0.5}, Reason.OUT_OF_ARENA, 'goal outside the arena: (1e+308, 0.500)'),
    ('navigate', {'robot_id': 1, 'x': 0.7, 'y': 0.5, 'use_heading': True, 'theta': NAN}, Reason.BAD_ARGUMENT,
     'heading not finite: nan'),
    ('navigate', {'robot_id': 46, 'x': 0.5, 'y': 0.5}, Reason.UNKNOWN_ROBOT, 'unknown robot 46'),
    ('navigate', {'robot_id': 0, 'x': 0.5, 'y': 0.5}, Reason.UNKNOWN_ROBOT, 'unknown robot 0'),
    ('task', {'name': '', 'robot_ids': [1, 2]}, Reason.UNKNOWN_TASK, "unknown task ''"),
    ('task', {'name': 'clear_path', 'robot_ids': [1, 1], 'x': 1.0, 'y': 1.0}, Reason.BAD_ARGUMENT,
     'needs 2 different robot ids'),
    ('task', {'name': 'clear_path', 'robot_ids': [1, 255], 'x': 1.0, 'y': 1.0}, Reason.UNKNOWN_ROBOT,
     'unknown robot 255'),
    ('task', {'name': 'clear_path', 'robot_ids': [1, 2], 'x': 1.0, 'y': INF}, Reason.BAD_ARGUMENT,
     'goal not finite'),
    ('task', {'name': 'goto', 'robot_ids': [2], 'x': 5.0, 'y': 1.0}, Reason.OUT_OF_ARENA, 'goal outside the arena'),
]

TYPES = {'move_to': MoveTo, 'stop': Stop, 'free_ride': FreeRide, 'run_task': RunTask, 'plan_path': PlanPath,
         'load_task': LoadTask, 'world_state': GetWorldState}


def _request(service: str, fields: dict):
    req = TYPES[service].Request()
    for key, value in fields.items():
        if key in ('start', 'goal'):
            getattr(req, key).x, getattr(req, key).y = value
        else:
            setattr(req, key, value)
    return req


def _goal(action: str, fields: dict):
    goal = (Navigate if action == 'navigate' else RunTaskAction).Goal()
    for key, value in fields.items():
        setattr(goal, key, value)
    return goal


class Caller:
    """Service clients and action clients on the test's node; each call waited for with a deadline."""

    def __init__(self, ros) -> None:
        self.ros = ros
        self.clients = {name: ros.node.create_client(t, f'/smart/{name}') for name, t in TYPES.items()}
        self.actions = {'navigate': ActionClient(ros.node, Navigate, '/smart/navigate'),
                        'task': ActionClient(ros.node, RunTaskAction, '/smart/task')}
        for name, client in self.clients.items():
            ros.spin_until(client.service_is_ready, 30, f'/smart/{name}')
        for name, client in self.actions.items():
            ros.spin_until(client.server_is_ready, 30, f'/smart/{name} action')

    def call(self, service: str, req, timeout: float = 15.0):
        fut = self.clients[service].call_async(req)
        self.ros.spin_until(fut.done, timeout, f'/smart/{service} reply')
        return fut.result()

    def send(self, action: str, goal, timeout: float = 15.0):
        """Send a goal; (status, result) once it ended."""
        sent = self.actions[action].send_goal_async(goal)
        handle = self.ros.spin_until(lambda: sent.done() and sent.result(), timeout, f'/smart/{action} goal response')
        assert handle.accepted  # goals are accepted; a refusal ends them with its reason
        result = handle.get_result_async()
        res = self.ros.spin_until(lambda: result.done() and result.result(), timeout, f'/smart/{action} result')
        return res.status, res.result


def _refusal(reply) -> tuple[bool, int, str]:
    ok = reply.ok if hasattr(reply, 'ok') else reply.success if hasattr(reply, 'success') else reply.accepted
    return bool(ok), int(reply.reason), reply.message


def _check(what: str, ok: bool, code: int, message: str, reason: Reason, words: str) -> str | None:
    if ok or code != reason or words not in message or len(message) > 300:
        return f'{what}: ok={ok} reason={Reason(code).name if code in Reason._value2member_map_ else code} ' \
               f'message={message[:300]!r} (expected {reason.name}, {words!r})'
    return None


def _until_final(ros, call, deadline: float):
    """Ask again while the refusal is a moment's (the world a frame late under load): a refusal changes nothing."""
    while True:
        answer = call()
        if answer[1] not in TRANSIENT or time.monotonic() > deadline:
            return answer
        pause = time.monotonic() + 0.2
        ros.spin_until(lambda pause=pause: time.monotonic() > pause, 2, 'a short pause')


def test_bad_values_to_every_service_and_action_are_refused_and_change_nothing(graph, ros, tmp_path):
    g = start_graph(graph, ros, tmp_path, 'empty')
    g.place(robot=1, x=0.50, y=0.50, theta=0.0)
    g.place(robot=2, x=1.50, y=1.00, theta=0.0)
    g.settle()
    calls = Caller(ros)
    goal = (0.80, 0.50)  # 30 cm: about 12 s of walking, longer than the bad requests take
    canary = g.accepted(lambda: g.move_to(1, *goal))
    assert canary.accepted and canary.reason == Reason.OK, canary.message
    g.ros.spin_until(lambda: (s := g.last(canary.task_id)) is not None and s.state == TaskState.RUNNING, 30,
                     'the canary case running')
    still = g.truth(2)
    t0 = time.monotonic()
    failures = []
    for service, fields, reason, words in SERVICES:
        req = _request(service, fields)
        ok, code, message = _until_final(ros, lambda req=req, s=service: _refusal(calls.call(s, req)), t0 + 40)
        failures.append(_check(f'{service} {str(fields)[:80]}', ok, code, message, reason, words))
    for action, fields, reason, words in ACTIONS:
        goal_msg = _goal(action, fields)

        def send(a=action, m=goal_msg):
            status, result = calls.send(a, m)
            return status == GoalStatus.STATUS_SUCCEEDED, int(result.reason), result.message, status, result

        ok, code, message, status, result = _until_final(ros, send, t0 + 40)
        bad = _check(f'{action} {fields}', ok, code, message, reason, words)
        if bad is None and (status != GoalStatus.STATUS_ABORTED or result.outcome != TaskState.FAILED
                            or result.task_id):
            bad = f'{action} {fields}: status {status}, outcome {result.outcome}, task {result.task_id!r}'
        failures.append(bad)
    took = time.monotonic() - t0
    failures = [f for f in failures if f]
    assert failures == [], '\n'.join(failures)
    walking = g.last(canary.task_id)
    assert walking.state == TaskState.RUNNING, f'the canary ended during the bad requests: {walking.message}'

    # The other services still answer good requests.
    world = calls.call('world_state', GetWorldState.Request())
    assert world.valid and {r.id for r in world.world.robots} == {1, 2}
    plan = calls.call('plan_path', _request('plan_path', {'robot_id': 2, 'use_start': True, 'start': (1.5, 1.0),
                                                          'goal': (1.6, 1.2)}))
    assert plan.success and plan.reason == Reason.OK, plan.message

    # The canary walks on to its goal, never preempted; no refused request ever started a case.
    ends = g.wait_final([canary.task_id], timeout=120)
    end = g.last(canary.task_id)
    assert end.state == TaskState.DONE, end.message
    truth = g.truth(1)
    error = math.hypot(truth['x'] - goal[0], truth['y'] - goal[1])
    assert error <= 0.03, truth
    cases = {t.task_id for t in g.tasks if t.task_id != 'system'}
    assert cases == {canary.task_id}, cases
    states = [t.state for t in g.tasks if t.task_id == canary.task_id]
    assert all(s not in FINAL for s in states[:-1]), states  # one end only: DONE
    now = g.truth(2)
    assert math.hypot(now['x'] - still['x'], now['y'] - still['y']) < 0.01, (still, now)
    report('bad input on a running graph', requests=len(SERVICES) + len(ACTIONS), seconds=f'{took:.1f}',
           canary_s=f'{ends[canary.task_id]:.1f}', canary_error_m=f'{error:.3f}')
