"""Bad values to /smart/plan_path (docs/reliability.md, bad-input table): refused naming the reason, node alive."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

_spec = importlib.util.spec_from_file_location('planner_node_tests', Path(__file__).with_name('test_planner_node.py'))
_tests = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_tests)

NAN, INF = math.nan, math.inf
BAD = [
    ({'robot_id': 1, 'use_start': True, 'start': (0.4, 0.4), 'goal': (NAN, 0.5)}, 'goal'),
    ({'robot_id': 1, 'use_start': True, 'start': (0.4, 0.4), 'goal': (0.5, INF)}, 'goal'),
    ({'robot_id': 1, 'use_start': True, 'start': (NAN, 0.4), 'goal': (0.5, 0.5)}, 'start'),
    ({'robot_id': 1, 'use_start': True, 'start': (-INF, 0.4), 'goal': (0.5, 0.5)}, 'start'),
    ({'robot_id': 1, 'use_start': True, 'start': (0.4, 0.4), 'goal': (5.0, 0.5)}, 'outside the arena'),
    ({'robot_id': 1, 'use_start': True, 'start': (0.4, 0.4), 'goal': (-1e308, 0.5)}, 'outside the arena'),
    ({'robot_id': 0, 'use_start': True, 'start': (0.4, 0.4), 'goal': (0.5, 0.5)}, 'unknown robot 0'),
    ({'robot_id': 46, 'use_start': True, 'start': (0.4, 0.4), 'goal': (0.5, 0.5)}, 'unknown robot 46'),
    ({'robot_id': 1, 'use_start': False, 'goal': (0.5, 0.5)}, 'start pose'),  # no world yet
]


def test_every_bad_plan_request_is_refused_with_the_reason_and_the_node_goes_on_planning(ros, tmp_path):
    from smart_planner.map_io import save_map

    map_yaml = save_map(_tests._box_map(), tmp_path / 'box.yaml')
    _tests._node(ros, map_file=str(map_yaml), coordination=False)
    client = _tests._client(ros)
    warm = _tests._call(ros, client, use_start=True, start=(0.4, 0.75), goal=(1.6, 0.75))  # compiles the kernels
    assert warm.success, warm.message
    failures = []
    for fields, word in BAD:
        print(fields, flush=True)
        resp = _tests._call(ros, client, **dict(fields))
        if resp.success or word not in resp.message:
            failures.append(f'{fields}: success={resp.success} message={resp.message!r} (expected {word!r})')
    assert failures == [], '\n'.join(failures)
    good = _tests._call(ros, client, use_start=True, start=(0.4, 0.75), goal=(1.6, 0.75))
    assert good.success, good.message
