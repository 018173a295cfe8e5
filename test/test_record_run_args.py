"""``scripts/run.sh --record / --replay / --foxglove`` (scripts/smart_run.py), without starting processes."""

from __future__ import annotations

import importlib.util
from pathlib import Path
import sys

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location('smart_run_record', ROOT / 'scripts' / 'smart_run.py')
smart_run = importlib.util.module_from_spec(_spec)
sys.modules['smart_run_record'] = smart_run  # dataclasses look their module up
_spec.loader.exec_module(smart_run)


def parts_of(*argv: str) -> dict[str, object]:
    parts, _info = smart_run.build_parts(smart_run.parse_args(list(argv)))
    return {p.name: p for p in parts}


def test_record_adds_a_recorder_into_the_folder_with_the_image_mode(tmp_path):
    parts = parts_of('--record', str(tmp_path / 'run1'), '--record-images', 'raw')
    argv = parts['recorder'].argv
    assert argv[0] == 'recorder' and f'output:={tmp_path / "run1"}' in argv and 'images:=raw' in argv
    assert parts['recorder'].nice == smart_run.BACKGROUND_NICE
    assert {'arena', 'camera_vision', 'supervisor', 'bt_bridge'} <= set(parts)  # one host: one camera_vision
    assert 'recorder' not in parts_of()


def test_replay_runs_the_graph_on_the_recorded_camera_without_arena_camera_or_robots(tmp_path):
    parts = parts_of('--replay', str(tmp_path / 'run1'))
    assert not {'arena', 'camera', 'bt_bridge'} & set(parts)
    assert {'vision', 'planner', 'supervisor', 'replay'} <= set(parts)
    argv = parts['replay'].argv
    assert 'topics:=[/smart/camera/image_raw]' in argv and 'exit_when_done:=false' in argv
    assert f'bag:={tmp_path / "run1"}' in argv


def test_foxglove_adds_the_websocket_part_on_its_port():
    parts = parts_of('--foxglove', '--foxglove-port', '9876')
    assert parts['foxglove'].tcp_port == 9876 and 'port:=9876' in parts['foxglove'].argv
