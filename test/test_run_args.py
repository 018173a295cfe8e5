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
    assert parts['camera_vision'].argv[-2:] == ['-p', 'stale_after:=1.5']  # vision runs in camera_vision
    separate = parts_of('--separate-camera-vision', '--param', 'vision:stale_after:=1.5')
    assert separate['vision'].argv[-2:] == ['-p', 'stale_after:=1.5']
    assert not any('stale_after' in a for a in separate['camera'].argv)
    assert not any('decision_log' in a for name, p in parts.items() if name != 'supervisor' for a in p.argv)


@pytest.mark.parametrize('bad', ['supervisor:decision_log', 'arena:x:=1', 'nobody:x:=1', 'supervisor::=1',
                                 'supervisor:1x:=2'])
def test_a_malformed_param_override_is_refused_with_the_form(bad):
    with pytest.raises(smart_run.RunError, match='expected NODE:NAME:=VALUE with NODE one of bt_bridge camera'):
        parts_of('--param', bad)


def test_only_the_parts_off_the_image_to_command_path_run_at_lower_priority():
    nice = {name: p.nice for name, p in parts_of().items()}
    assert nice == {'arena': 0, 'bt_bridge': 0, 'camera_vision': 0, 'supervisor': 0,
                    'planner': smart_run.BACKGROUND_NICE, 'gateway': smart_run.BACKGROUND_NICE,
                    'dashboard': smart_run.BACKGROUND_NICE}
    assert smart_run.BACKGROUND_NICE > 0


def test_a_loopback_dashboard_gets_no_token():
    parts, info = smart_run.build_parts(smart_run.parse_args([]))
    dash = next(p for p in parts if p.name == 'dashboard')
    assert not any(a.startswith('token:=') for a in dash.argv)
    assert info['dashboard'] == 'http://127.0.0.1:8080/'
    assert dash.tcp_host == '127.0.0.1'


def test_an_exposed_dashboard_gets_a_generated_token_shown_in_its_url():
    args = smart_run.parse_args(['--param', 'dashboard:bind_address:=127.0.0.2', '--dashboard-port', '8181'])
    parts, info = smart_run.build_parts(args)
    dash = next(p for p in parts if p.name == 'dashboard')
    tokens = [a.partition(':=')[2] for a in dash.argv if a.startswith('token:=')]
    assert len(tokens) == 1 and len(tokens[0]) >= 16
    assert info['dashboard'].startswith(f'http://127.0.0.2:8181/?token={tokens[0]} (token generated')
    assert dash.tcp_host == '127.0.0.2'  # where run.sh looks for its port
    _parts, info2 = smart_run.build_parts(args)
    assert tokens[0] not in info2['dashboard']  # a fresh one each run


def test_a_given_token_is_passed_on_and_a_weak_one_refused():
    token = 'our-lab-token-for-today-1234'
    parts, info = smart_run.build_parts(smart_run.parse_args(
        ['--token', token, '--param', 'dashboard:bind_address:=0.0.0.0']))
    dash = next(p for p in parts if p.name == 'dashboard')
    assert f'token:={token}' in dash.argv
    assert info['dashboard'] == f'http://127.0.0.1:8080/?token={token} on every interface'
    with pytest.raises(smart_run.RunError, match='--token: must be at least 16 characters'):
        smart_run.build_parts(smart_run.parse_args(['--token', 'abc']))


def test_the_two_roles_split_the_graph_and_all_is_both():
    camera = set(parts_of('--role', 'camera-host'))
    control = set(parts_of('--role', 'control-host'))
    assert camera == {'arena', 'camera_vision'}  # camera and vision in one process on the camera host
    assert control == {'bt_bridge', 'planner', 'supervisor', 'gateway', 'dashboard'}
    assert camera | control == set(parts_of()) == set(parts_of('--role', 'all'))
    assert set(parts_of('--separate-camera-vision')) == set(smart_run.PART_NAMES)
    # without vision beside it the supervisor must notice a silent link by itself, quickly
    sup = parts_of('--role', 'control-host', '--param', 'supervisor:world_timeout:=0.5')['supervisor'].argv
    assert sup[-4:] == ['-p', f'world_timeout:={smart_run.REMOTE_WORLD_TIMEOUT}', '-p', 'world_timeout:=0.5']
    assert not any('world_timeout' in a for a in parts_of()['supervisor'].argv)


def test_only_and_except_pick_parts_by_name_and_refuse_unknown_ones():
    assert set(parts_of('--only', 'camera,vision')) == {'camera_vision'}
    assert set(parts_of('--only', 'camera,vision', '--separate-camera-vision')) == {'camera', 'vision'}
    assert set(parts_of('--only', 'vision')) == {'vision'}  # alone: it reads the topic
    assert set(parts_of('--except', 'dashboard,gateway', '--separate-camera-vision')) == \
        set(smart_run.PART_NAMES) - {'dashboard', 'gateway'}
    with pytest.raises(smart_run.RunError, match='comma-separated list of arena,bt_bridge'):
        parts_of('--only', 'camera,cameraa')
    with pytest.raises(SystemExit):  # one way of choosing at a time
        parts_of('--only', 'camera', '--role', 'camera-host')


def test_a_param_for_a_node_of_the_other_host_is_accepted_and_not_applied():
    parts = parts_of('--role', 'camera-host', '--param', 'supervisor:decision_log:=/tmp/d.csv',
                     '--param', 'vision:stale_after:=1.5')
    assert 'supervisor' not in parts
    assert parts['camera_vision'].argv[-2:] == ['-p', 'stale_after:=1.5']


def test_arena_host_moves_the_arena_and_the_camera_source():
    parts = parts_of('--arena-host', '198.18.0.1', '--arena-port', '8091')
    arena = parts['arena'].argv
    assert arena[arena.index('--http-host') + 1] == '198.18.0.1'
    assert arena[arena.index('--serial-host') + 1] == '198.18.0.1'
    assert (parts['arena'].tcp_host, parts['arena'].tcp_port) == ('198.18.0.1', 8091)
    assert 'source:=http://198.18.0.1:8091/snapshot.bmp' in parts['camera_vision'].argv
    local = parts_of()  # the single-host default: loopback, no bind options
    assert '--http-host' not in local['arena'].argv and '--serial-host' not in local['arena'].argv
    assert 'source:=http://127.0.0.1:8090/snapshot.bmp' in local['camera_vision'].argv


def test_image_transport_compressed_turns_on_jpeg_in_camera_and_vision_and_raw_is_the_default():
    parts = parts_of('--image-transport', 'compressed')
    assert 'publish_compressed:=true' in parts['camera'].argv
    assert 'image_transport:=compressed' in parts['vision'].argv
    default = parts_of()
    assert not any('compressed' in a for p in default.values() for a in p.argv)


def test_peers_set_subnet_discovery_and_static_peers():
    assert smart_run.dds_env(smart_run.parse_args([])) == {}
    env = smart_run.dds_env(smart_run.parse_args(['--peers', '198.18.0.2, 10.0.0.7']))
    assert env == {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'ROS_STATIC_PEERS': '198.18.0.2;10.0.0.7'}


def test_camera_and_vision_on_one_host_are_one_process_with_both_nodes_configuration():
    both = parts_of()['camera_vision']
    files = [both.argv[i + 1] for i, a in enumerate(both.argv) if a == '--params-file']
    assert [Path(f).name for f in files] == ['camera.yaml', 'vision.yaml']
    assert 'source:=http://127.0.0.1:8090/snapshot.bmp' in both.argv
    assert any(a.startswith('robots_file:=') for a in both.argv)
    assert both.topics == ['/smart/camera/image_raw', '/smart/world'] and both.services == ['/smart/world_state']
    # The JPEG path (vision meant for another host) and a replay keep vision on the topic.
    assert {'camera', 'vision'} <= set(parts_of('--image-transport', 'compressed'))
    replay = parts_of('--replay', '/tmp/some_bag')
    assert 'vision' in replay and 'camera_vision' not in replay and 'camera' not in replay
