"""Basic-move files: shipped files match the gait model, loader errors name file, line and reason."""

from pathlib import Path

import numpy as np
import pytest

from smart_common import gait, moves
from smart_common.exceptions import MoveFileError
from smart_common.gait_cli import compile_moves
from smart_common.gait_cli import main as gait_main
from smart_common.leg_cli import main as leg_main
from smart_common.paths import config_file
from smart_common.robot_config import load_description, load_robots

SOURCE_MOVES = Path(moves.__file__).resolve().parent.parent / 'moves'
GOOD = """# a comment
kind robot4l
primitive forward   # trailing comment
units us
channels 0 1 2
80 1500 1500 1300
40.5 1510 1490 1310
"""


def test_parse_good():
    mv = moves.parse_move(GOOD, 'x.txt', kind='robot4l', primitive='forward')
    assert mv.channels == (0, 1, 2) and mv.units == 'us'
    assert [k.duration for k in mv.keyframes] == [0.08, 0.0405]
    assert mv.duration == pytest.approx(0.1205)


@pytest.mark.parametrize('text, line, reason', [
    (GOOD.replace('units us', 'units deg'), 4, 'units'),
    (GOOD.replace('80 1500 1500 1300', '80 1500 1500'), 6, '2 values for 3 channels'),
    (GOOD.replace('80 1500', '0 1500'), 6, 'duration must be > 0'),
    (GOOD.replace('40.5 1510', '40.5 abc'), 7, 'not a number'),
    (GOOD.replace('channels 0 1 2', 'channels 0 1 1'), 5, 'distinct'),
    (GOOD.replace('kind robot4l', 'kind robot3l'), 2, 'does not match'),
    (GOOD.replace('primitive forward', 'primitive backward'), 3, 'does not match'),
    (GOOD + 'jump 3\n', 8, 'unknown statement'),
    (GOOD + 'units us\n', 8, 'before the first keyframe'),
    (GOOD.replace('1300\n40.5', '99999\n40.5'), 6, 'not plausible'),
    ('units us\n80 1 2\n', 2, "before 'units' and 'channels'"),
    ('units us\nchannels 0\n', 2, 'no keyframes'),
])
def test_parse_errors_name_line_and_reason(text, line, reason):
    with pytest.raises(MoveFileError) as err:
        moves.parse_move(text, 'm.txt', kind='robot4l', primitive='forward')
    assert err.value.file == 'm.txt' and err.value.line == line and reason in err.value.reason
    assert str(err.value).startswith(f'm.txt:{line}: ')


@pytest.mark.parametrize('kind', ['robot4l', 'robot3l'])
def test_shipped_files_are_what_compile_writes(kind, tmp_path):
    desc = load_description(kind)
    compile_moves(desc, tmp_path)
    for name in moves.MOVE_NAMES:
        shipped = SOURCE_MOVES / kind / f'{name}.txt'
        assert shipped.read_text() == (tmp_path / kind / f'{name}.txt').read_text(), (
            f'{shipped} is stale: run smart-gait compile')
    loaded = moves.load_moves_for(kind, tmp_path)
    assert set(loaded) == set(moves.MOVE_NAMES)
    assert loaded['forward'].duration == pytest.approx(desc.gait.cycle_time)
    assert len(loaded['stand'].keyframes) == 1


@pytest.mark.parametrize('robot_id', [1, 2])
def test_servo_poses_reproduce_the_gait(robot_id):
    robot = load_robots(config_file('robots.yaml')).require(robot_id)
    desc = robot.description
    mv = moves.load_moves_for(robot.kind, SOURCE_MOVES)['forward']
    poses = moves.to_servo_poses(mv, robot)
    cyc = gait.generate(desc, 'forward')
    step = {'mini_ssc': 2000 / 254, 'pololu': 0.5, 'maestro': 0.25}[robot.protocol]
    for pose, joints in zip(poses, cyc.joints, strict=True):
        assert not pose.clamped
        for li, leg in enumerate(desc.legs):
            for j, name in enumerate(('hip', 'knee', 'ext')):
                c = leg.channels[name]
                q = desc.calibration.servo_to_joint(c, pose.values[c], robot.protocol)
                # half a protocol step, plus the 0.01 us the file rounds to
                assert abs(q - joints[li][j]) <= (step / 2 + 0.01) / desc.calibration.channel(c).scale


def test_clamped_values_are_reported(tmp_path):
    robot = load_robots(config_file('robots.yaml')).require(1)
    text = 'units us\nchannels ' + ' '.join(map(str, range(12))) + '\n80 ' + ' '.join(['2900'] + ['1500'] * 11)
    poses = moves.to_servo_poses(moves.parse_move(text, 'x.txt'), robot)
    assert poses[0].clamped == (0,) and poses[0].values[0] == 4400


def test_channel_mismatch_and_missing_file(tmp_path):
    mv = moves.parse_move(GOOD, 'x.txt')
    with pytest.raises(MoveFileError, match='differ'):
        moves.check_against(mv, load_description('robot4l'))
    with pytest.raises(MoveFileError, match='cannot read'):
        moves.load_move(tmp_path / 'none.txt')


def test_clis(tmp_path, capsys):
    assert gait_main(['compile', 'robot3l', '-o', str(tmp_path)]) == 0
    assert (tmp_path / 'robot3l' / 'turn_left.txt').exists()
    assert gait_main(['compile', str(tmp_path / 'nope.yaml')]) == 1
    out = tmp_path / 'ws.png'
    assert leg_main(['workspace', 'robot4l', '-o', str(out)]) == 0
    import cv2

    img = cv2.imread(str(out))
    assert img is not None and img.shape[0] > 100 and np.any(img != 255)
    assert 'forward knee' in capsys.readouterr().out
