"""run_node: the exit codes and the clean-up of a node's main (each case in its own process)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

NODE = '''
import sys
from rclpy.node import Node
from smart_ros.node_main import run_node

class Fake(Node):
    def __init__(self):
        super().__init__('node_main_fake')
        if MODE == 'bad':
            raise ValueError('field x: must be > 0, got -1')
        self.declare_parameter('rate_limit', 1.0)
        self.create_timer(0.01, self.tick)
    def tick(self):
        raise SystemExit(3) if MODE == 'exit3' else SystemExit(0)

def at_exit(node):
    print('at_exit ran', flush=True)
    return 1 if MODE == 'failed' else None

sys.exit(run_node('fake', Fake, (ValueError,), args=sys.argv, at_exit=at_exit))
'''


def run(mode: str, *ros_args: str) -> subprocess.CompletedProcess:
    code = f'MODE = {mode!r}\n' + textwrap.dedent(NODE)
    args = ['--ros-args', *ros_args] if ros_args else []
    return subprocess.run([sys.executable, '-c', code, *args], capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize(('mode', 'code'), [('exit3', 3), ('failed', 1), ('clean', 0)])
def test_the_exit_code_comes_from_a_callback_or_at_exit_and_at_exit_always_runs(mode, code):
    res = run(mode)
    assert res.returncode == code, res
    assert 'at_exit ran' in res.stdout and 'Traceback' not in res.stderr, res


def test_a_configuration_error_is_one_fatal_line_and_exit_2():
    res = run('bad')
    assert res.returncode == 2, res
    assert '[fake]: cannot start: field x: must be > 0, got -1' in res.stderr, res
    assert 'at_exit ran' not in res.stdout and 'Traceback' not in res.stderr, res


def test_a_value_for_a_parameter_the_node_does_not_have_is_refused_with_a_suggestion():
    res = run('clean', '-p', 'rate_limt:=5.0')
    assert res.returncode == 2, res
    assert 'cannot start: node node_main_fake: parameter rate_limt refused: unknown parameter(s) rate_limt' \
        in res.stderr and 'did you mean rate_limit?' in res.stderr, res
    assert 'at_exit ran' not in res.stdout and 'Traceback' not in res.stderr, res
    res = run('clean', '-p', 'rate_limit:=5.0', '-p', 'use_sim_time:=false')  # its own and ROS's pass
    assert res.returncode == 0, res
