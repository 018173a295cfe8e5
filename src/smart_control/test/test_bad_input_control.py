"""Bad values to the supervisor's services (docs/reliability.md, bad-input table).

Each request is refused at once with a message naming the thing and the reason;
the node keeps serving, no robot gets a walking command, and a case already
running is untouched.
"""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

from smart_msgs.msg import MotionCommand, TaskState

_spec = importlib.util.spec_from_file_location('supervisor_node_tests', Path(__file__).with_name(
    'test_supervisor_node.py'))
_tests = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_tests)
_start = _tests._start

NAN, INF = math.nan, math.inf
BAD = [
    ('move_to', {'robot_id': 1, 'x': NAN, 'y': 0.5}, 'goal not finite: (nan'),
    ('move_to', {'robot_id': 1, 'x': 0.5, 'y': INF}, 'goal not finite'),
    ('move_to', {'robot_id': 1, 'x': -INF, 'y': 0.5}, 'goal not finite: (-inf'),
    ('move_to', {'robot_id': 1, 'x': -0.5, 'y': 0.5}, 'outside the arena'),
    ('move_to', {'robot_id': 1, 'x': 1e308, 'y': 0.5}, 'outside the arena'),
    ('move_to', {'robot_id': 0, 'x': 0.5, 'y': 0.5}, 'unknown robot'),
    ('move_to', {'robot_id': 45, 'x': 0.5, 'y': 0.5}, 'unknown robot'),
    ('move_to', {'robot_id': 255, 'x': 0.5, 'y': 0.5}, 'unknown robot'),
    ('free_ride', {'robot_id': 1, 'primitive': 99, 'steps': 1}, 'primitive 99 (0-4)'),
    ('free_ride', {'robot_id': 1, 'primitive': 1, 'steps': 0}, 'steps 0 (1-255)'),
    ('free_ride', {'robot_id': 9, 'primitive': 1, 'steps': 1}, 'unknown robot'),
    ('run_task', {'name': '', 'robot_ids': [1, 2], 'x': 1.0, 'y': 1.0}, "unknown task ''"),
    ('run_task', {'name': 'dance', 'robot_ids': [1, 2], 'x': 1.0, 'y': 1.0}, 'unknown task'),
    ('run_task', {'name': 'clear_path', 'robot_ids': [], 'x': 1.0, 'y': 1.0}, 'needs 2 different robot ids'),
    ('run_task', {'name': 'clear_path', 'robot_ids': [1, 1], 'x': 1.0, 'y': 1.0}, 'needs 2 different robot ids'),
    ('run_task', {'name': 'clear_path', 'robot_ids': [1, 7], 'x': 1.0, 'y': 1.0}, 'unknown robot'),
    ('run_task', {'name': 'clear_path', 'robot_ids': [1, 2], 'x': NAN, 'y': 1.0}, 'goal not finite'),
    ('stop', {'robot_id': 9}, 'unknown robot'),
]


def test_every_bad_request_is_refused_naming_the_reason_and_a_running_case_goes_on(ros):
    node, fake = _start(ros)
    go = fake.call('move_to', robot_id=2, x=1.0, y=1.0)
    assert go.accepted, go.message
    ros.spin_until(lambda: len(fake.moves[2]) >= 2, 10, 'robot 2 walking')
    failures = []
    for service, fields, word in BAD:
        reply = fake.call(service, **fields)
        ok = reply.ok if service == 'stop' else reply.accepted
        if ok or word not in reply.message:
            failures.append(f'{service} {fields}: ok={ok} message={reply.message!r} (expected {word!r})')
    assert failures == [], '\n'.join(failures)
    assert not [m for m in fake.moves[1] if m.primitive != MotionCommand.STOP]  # robot 1 never walked
    state = fake.last_task(go.task_id)
    assert state.state in (TaskState.RUNNING, TaskState.DONE), state  # robot 2's case untouched
    ros.spin_until(lambda: fake.last_task(go.task_id).state == TaskState.DONE, 30, "robot 2's arrival")
    assert node.sup.world is not None
