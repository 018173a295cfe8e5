"""``scripts/run.sh`` argument handling (scripts/smart_run.py), without starting processes."""

from __future__ import annotations

import importlib.util
from pathlib import Path
import sys

import pytest

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location('smart_run', ROOT / 'scripts' / 'smart_run.py')
smart_run = importlib.util.module_from_spec(_spec)
sys.modules['smart_run'] = smart_run  # dataclasses look their module up
_spec.loader.exec_module(smart_run)


def parts_of(*argv: str) -> dict[str, object]:
    parts, _info = smart_run.build_parts(smart_run.parse_args(list(argv)))
    return {p.name: p for p in parts}


def test_a_param_override_goes_to_its_node_only_and_after_the_shipped_values():
    parts = parts_of('--param', 'supervisor:decision_log:=/tmp/d.csv', '--param', 'vision:stale_after:=1.5')
    sup = parts['supervisor'].argv
    assert sup[-2:] == ['-p', 'decision_log:=/tmp/d.csv']
    assert sup.index('--params-file') < sup.index('decision_log:=/tmp/d.csv')
    assert parts['vision'].argv[-2:] == ['-p', 'stale_after:=1.5']
    assert not any('decision_log' in a for name, p in parts.items() if name != 'supervisor' for a in p.argv)


@pytest.mark.parametrize('bad', ['supervisor:decision_log', 'arena:x:=1', 'nobody:x:=1', 'supervisor::=1',
                                 'supervisor:1x:=2'])
def test_a_malformed_param_override_is_refused_with_the_form(bad):
    with pytest.raises(smart_run.RunError, match='expected NODE:NAME:=VALUE with NODE one of bt_bridge camera'):
        parts_of('--param', bad)


def test_only_the_parts_off_the_image_to_command_path_run_at_lower_priority():
    nice = {name: p.nice for name, p in parts_of().items()}
    assert nice == {'arena': 0, 'bt_bridge': 0, 'camera': 0, 'vision': 0, 'supervisor': 0,
                    'planner': smart_run.BACKGROUND_NICE, 'gateway': smart_run.BACKGROUND_NICE,
                    'dashboard': smart_run.BACKGROUND_NICE}
    assert smart_run.BACKGROUND_NICE > 0
