"""Bad values to /smart/plan_path (docs/reliability.md, bad-input table): refused naming the reason (text and
``reason`` code), node alive."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

from smart_common.reasons import Reason

_spec = importlib.util.spec_from_file_location('planner_node_tests', Path(__file__).with_name('test_planner_node.py'))
_tests = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_tests)

NAN, INF = math.nan, math.inf
S = {'use_start': True, 'start': (0.4, 0.4)}
BAD = [
    ({'robot_id': 1, **S, 'goal': (NAN, 0.5)}, 'goal (nan', Reason.BAD_ARGUMENT),
    ({'robot_id': 1, **S, 'goal': (0.5, INF)}, 'goal (0.5, inf', Reason.BAD_ARGUMENT),
    ({'robot_id': 1, 'use_start': True, 'start': (NAN, 0.4), 'goal': (0.5, 0.5)}, 'start (nan', Reason.BAD_ARGUMENT),
    ({'robot_id': 1, 'use_start': True, 'start': (-INF, 0.4), 'goal': (0.5, 0.5)}, 'start (-inf', Reason.BAD_ARGUMENT),
    ({'robot_id': 1, **S, 'goal': (5.0, 0.5)}, 'outside the arena', Reason.OUT_OF_ARENA),
    ({'robot_id': 1, **S, 'goal': (-1e308, 0.5)},
     'goal (-1e+308, 0.500) is outside the arena', Reason.OUT_OF_ARENA),
    ({'robot_id': 1, 'use_start': True, 'start': (1e308, 0.4), 'goal': (0.5, 0.5)},
     'start (1e+308, 0.400) of robot 1 is outside', Reason.OUT_OF_ARENA),
    ({'robot_id': 0, **S, 'goal': (0.5, 0.5)}, 'unknown robot 0', Reason.UNKNOWN_ROBOT),
    ({'robot_id': 46, **S, 'goal': (0.5, 0.5)}, 'unknown robot 46', Reason.UNKNOWN_ROBOT),
    ({'robot_id': 1, 'use_start': False, 'goal': (0.5, 0.5)}, 'start pose', Reason.NOT_READY),  # no world yet
]


def test_every_bad_plan_request_is_refused_with_the_reason_and_the_node_goes_on_planning(ros, tmp_path):
    map_yaml = _tests.save_map(_tests._box_map(), tmp_path / 'box.yaml')
    _tests._node(ros, map_file=str(map_yaml), coordination=False)
    client = _tests._client(ros)
    warm = _tests._call(ros, client, use_start=True, start=(0.4, 0.75), goal=(1.6, 0.75))  # compiles the kernels
    assert warm.success, warm.message
    failures = []
    for fields, word, reason in BAD:
        resp = _tests._call(ros, client, **dict(fields))
        if resp.success or word not in resp.message or resp.reason != reason:
            failures.append(f'{fields}: success={resp.success} reason={resp.reason} message={resp.message!r} '
                            f'(expected {word!r}, {reason.name})')
    assert failures == [], '\n'.join(failures)
    good = _tests._call(ros, client, use_start=True, start=(0.4, 0.75), goal=(1.6, 0.75))
    assert good.success and good.reason == Reason.OK, good.message
