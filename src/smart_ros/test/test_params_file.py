"""Bad ``--params-file`` files (docs/reliability.md, bad-input table): one line naming the file and the reason.

The check itself on plain files, then each shipped node started on a truncated
file: it exits 2 at once with one FATAL line, no traceback, before any ROS
participant exists.
"""

from __future__ import annotations

from pathlib import Path
import shutil
import subprocess

import pytest

from smart_ros.exceptions import ParamsFileError
from smart_ros.params_file import check_params_file, params_files

ROOT = Path(__file__).resolve().parents[3]
GOOD = 'planner:\n  ros__parameters:\n    robot_speed: 0.02\n    coordination: true\n'


@pytest.mark.parametrize(('text', 'reason'), [
    (GOOD[:GOOD.index('0.02') + 3], ''),  # cut inside a value: still YAML (the node's range check's part)
    ('planner:\n  ros__parameters:\n    robot_speed: [0.02, 0.03\n', "not valid YAML: expected ',' or ']'"),
    ('planner:\n  ros__parameters:\n    robot_speed: "0.02\n', 'not valid YAML: found unexpected end of stream'),
    ('planner:\n  ros__parameters:\n    robot_speed: 0.02\n    robot_speed: 0.03\n',
     "duplicate key 'robot_speed' (line 4; first on line 3)"),
    ('planner:\n  ros__parameters: {}\nplanner:\n  ros__parameters: {}\n', "duplicate key 'planner' (line 3"),
    ('', 'got NoneType'),
    ('- planner\n', 'got list'),
    ('planner: 3\n', 'got a non-mapping'),
    ('\t\x00\x01', 'not valid YAML'),
])
def test_a_bad_parameters_file_is_refused_naming_the_file_and_the_reason(tmp_path, text, reason):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    if not reason:
        check_params_file(str(path))
        return
    with pytest.raises(ParamsFileError) as info:
        check_params_file(str(path))
    message = str(info.value)
    assert message.startswith(f'parameters file {path}: ') and reason in message, message
    assert '\n' not in message


def test_an_unreadable_parameters_file_is_named(tmp_path):
    with pytest.raises(ParamsFileError, match=r'nope\.yaml: cannot read: No such file'):
        check_params_file(str(tmp_path / 'nope.yaml'))


def test_the_shipped_parameters_files_pass():
    for path in sorted((ROOT / 'config').glob('*.yaml')):
        if path.name.startswith(('robots', 'my_lab')):
            continue  # not parameters files
        check_params_file(str(path))


def test_only_the_files_inside_ros_args_count():
    argv = ['planner', '--params-file', 'not.yaml', '--ros-args', '-p', 'a:=1', '--params-file', 'a.yaml',
            '--params-file', 'b.yaml', '--', '--params-file', 'after.yaml']
    assert params_files(argv) == ['a.yaml', 'b.yaml']


NODE_EXECUTABLES = ('planner', 'supervisor', 'vision', 'camera', 'bt_bridge', 'gateway', 'dashboard')


@pytest.mark.parametrize('node', NODE_EXECUTABLES)
def test_a_node_on_a_truncated_parameters_file_exits_2_with_one_line(tmp_path, node):
    assert shutil.which(node), f'{node} is not on PATH (scripts/setup.sh; source scripts/env.sh)'
    shipped = (ROOT / 'config' / f'{node}.yaml').read_text()
    cut = tmp_path / f'{node}.yaml'
    cut.write_text(shipped[:shipped.index('ros__parameters:') + 40] + '\n    x: [1, 2\n')
    res = subprocess.run([node, '--ros-args', '--params-file', str(cut)], capture_output=True, text=True,
                         timeout=60)
    out = (res.stdout + res.stderr).strip()
    assert res.returncode == 2, out
    assert 'Traceback' not in out, out
    lines = out.splitlines()
    assert len(lines) == 1 and f'[{node}]: cannot start: parameters file {cut}: not valid YAML' in lines[0], out


def test_what_only_rcl_refuses_is_one_line_too(tmp_path):
    assert shutil.which('planner'), 'planner is not on PATH (scripts/setup.sh; source scripts/env.sh)'
    mixed = tmp_path / 'mixed.yaml'
    mixed.write_text('planner:\n  ros__parameters:\n    robot_speed: [1, "x"]\n')  # YAML, but not one type
    res = subprocess.run(['planner', '--ros-args', '--params-file', str(mixed)], capture_output=True, text=True,
                         timeout=60)
    out = (res.stdout + res.stderr).strip()
    assert res.returncode == 2 and 'Traceback' not in out, out
    fatal = [line for line in out.splitlines() if 'FATAL' in line]
    assert len(fatal) == 1 and str(mixed) in fatal[0] and 'Sequence should be of same type' in fatal[0], out
    assert '/project/src' not in fatal[0], out
