"""smart_common.enums against the constants of smart_msgs' .msg files (parsed as text, no ROS)."""

from __future__ import annotations

from pathlib import Path
import re

import pytest

from smart_common.enums import (
    FINAL_STATES,
    Primitive,
    TaskStateCode,
    primitive_name,
    state_name,
)

MSG_DIR = Path(__file__).resolve().parents[2] / 'smart_msgs' / 'msg'
CONSTANT = re.compile(r'^\s*(?:u?int\d+|byte|char)\s+([A-Z][A-Z0-9_]*)\s*=\s*(-?\d+)\s*(?:#.*)?$')


def msg_constants(name: str) -> dict[str, int]:
    """NAME -> value of every integer constant of ``smart_msgs/msg/<name>.msg``."""
    out = {}
    for line in (MSG_DIR / f'{name}.msg').read_text(encoding='utf-8').splitlines():
        m = CONSTANT.match(line)
        if m:
            out[m.group(1)] = int(m.group(2))
    return out


@pytest.mark.parametrize('enum, msg', [(TaskStateCode, 'TaskState'), (Primitive, 'MotionCommand')])
def test_enum_values_are_the_msg_constants(enum, msg):
    constants = msg_constants(msg)
    assert constants, f'{msg}.msg has no constants (parser or file changed)'
    assert {e.name: int(e) for e in enum} == constants


def test_name_helpers():
    assert [state_name(v) for v in range(5)] == ['RUNNING', 'PAUSED', 'DONE', 'FAILED', 'CANCELLED']
    assert state_name(9) == '9' and primitive_name(7) == '7'
    assert primitive_name(3) == 'TURN_LEFT'
    assert {TaskStateCode.DONE, TaskStateCode.FAILED, TaskStateCode.CANCELLED} == FINAL_STATES
    assert not TaskStateCode.PAUSED.final and TaskStateCode.CANCELLED.final
    assert Primitive.TURN_RIGHT.move_name == 'turn_right'

