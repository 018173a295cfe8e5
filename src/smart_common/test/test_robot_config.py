"""Robots YAML and robot descriptions: shipped files load, bad input names file, field, reason."""

from pathlib import Path

import pytest
import yaml

from smart_common.exceptions import ConfigError
from smart_common.paths import config_file
from smart_common.robot_config import load_description, load_robots


def test_shipped_robots_file():
    cfg = load_robots(config_file('robots.yaml'))
    assert [r.id for r in cfg.robots] == [1, 2]
    r1, r2 = cfg.by_id(1), cfg.by_id(2)
    assert (r1.kind, r1.protocol, r1.serial_url) == ('robot4l', 'pololu', 'socket://127.0.0.1:7001')
    assert (r2.kind, r2.protocol, r2.serial_url) == ('robot3l', 'mini_ssc', 'socket://127.0.0.1:7002')
    assert cfg.by_id(5) is None
    with pytest.raises(ConfigError, match='no robot with id 5'):
        cfg.require(5)
    assert len(r1.description.legs) == 4 and len(r2.description.legs) == 3
    assert r1.description.channels() == list(range(12))


@pytest.mark.parametrize('kind', ['robot4l', 'robot3l'])
def test_descriptions_fit_the_paper(kind):
    d = load_description(kind)
    assert 0.07 <= d.body_radius <= 0.09
    assert d.footprint_radius <= 0.15
    assert 0.08 <= d.marker_size <= 0.10 and 0.10 <= d.marker_height <= 0.16
    # The marker with its quiet zone fits on the round top.
    half = d.marker_size / 2 + d.marker_quiet_zone
    assert half * 2 ** 0.5 <= d.body_radius + 1e-9
    for leg in d.legs:
        assert leg.limits[2] == (0.0, 0.10)


def write(tmp_path: Path, data) -> Path:
    p = tmp_path / 'robots.yaml'
    p.write_text(yaml.safe_dump(data))
    return p


GOOD = {'id': 1, 'kind': 'robot4l', 'marker_id': 1, 'serial_url': 'loop://', 'baud': 9600, 'protocol': 'pololu'}


def test_robot_ids_go_up_to_45(tmp_path):
    entries = [{**GOOD, 'id': i, 'marker_id': i, 'serial_url': f'socket://127.0.0.1:{7000 + i}'} for i in (1, 10, 45)]
    assert [r.id for r in load_robots(write(tmp_path, {'robots': entries})).robots] == [1, 10, 45]


@pytest.mark.parametrize('change, field, reason', [
    ({'id': 46}, 'robots[0].id', 'outside'),
    ({'id': 0}, 'robots[0].id', 'outside'),
    ({'kind': 'robot6l'}, 'robots[0].kind', 'unknown kind'),
    ({'protocol': 'ssc32'}, 'robots[0].protocol', 'unknown protocol'),
    ({'baud': 'fast'}, 'robots[0].baud', 'integer'),
    ({'serial_url': ''}, 'robots[0].serial_url', 'non-empty'),
    ({'at_script': 'AT'}, 'robots[0].at_script', 'list'),
    ({'calibration': {40: {'direction': -1}}}, 'robots[0].calibration.40', 'no leg joint'),
    ({'calibration': {3: {'direction': 3}}}, 'robots[0].calibration.3.direction', '1 or -1'),
])
def test_bad_robot_entries(tmp_path, change, field, reason):
    p = write(tmp_path, {'robots': [{**GOOD, **change}]})
    with pytest.raises(ConfigError) as err:
        load_robots(p)
    assert err.value.file == str(p) and err.value.field == field and reason in err.value.reason


def test_duplicates_and_missing(tmp_path):
    with pytest.raises(ConfigError, match=r'robots\[1\].id: duplicate'):
        load_robots(write(tmp_path, {'robots': [GOOD, GOOD]}))
    with pytest.raises(ConfigError, match=r'robots\[0\].serial_url: missing'):
        load_robots(write(tmp_path, {'robots': [{k: v for k, v in GOOD.items() if k != 'serial_url'}]}))
    with pytest.raises(ConfigError, match='robots: expected a non-empty list'):
        load_robots(write(tmp_path, {'robots': []}))
    with pytest.raises(ConfigError, match='cannot read'):
        load_robots(tmp_path / 'nope.yaml')
    (tmp_path / 'bad.yaml').write_text('robots: [\n')
    with pytest.raises(ConfigError, match='not valid YAML'):
        load_robots(tmp_path / 'bad.yaml')


def test_calibration_override(tmp_path):
    cfg = load_robots(write(tmp_path, {'robots': [{**GOOD, 'calibration': {4: {'neutral_us': 1490}}}]}))
    assert cfg.robots[0].description.calibration.channel(4).neutral_us == 1490
    assert load_description('robot4l').calibration.channel(4).neutral_us == 1510


def test_bad_description(tmp_path):
    d = yaml.safe_load((Path(load_description('robot4l').source)).read_text())
    d['legs'][1]['channels']['hip'] = 0
    p = tmp_path / 'r.yaml'
    p.write_text(yaml.safe_dump(d))
    with pytest.raises(ConfigError, match=r'legs\[1\].channels.hip: channel 0 already used'):
        load_description(p)


@pytest.mark.parametrize(('where', 'key', 'field'), [
    ((), 'footprint_raduis', r'footprint_raduis: unknown field.*did you mean footprint_radius'),
    (('gait',), 'step_lenght', r'gait.step_lenght: unknown field.*did you mean step_length'),
    (('legs', 0), 'yaw', r'legs\[0\].yaw: unknown field'),
    (('legs', 2, 'channels'), 'hips', r'legs\[2\].channels.hips: unknown field.*did you mean hip'),
    (('leg_geometry',), 'l4', r'leg_geometry.l4: unknown field'),
    (('joint_limits',), 'elbow', r'joint_limits.elbow: unknown field'),
    (('calibration',), 'default', r'calibration.default: unknown field.*did you mean defaults'),
    (('calibration', 'defaults', 'knee'), 'neutral', r'calibration.defaults.knee.neutral: unknown field'),
])
def test_a_description_with_an_unknown_field_is_refused_with_its_path(tmp_path, where, key, field):
    # A misspelt key would leave its field at the default (or at the shared value): refused instead.
    d = yaml.safe_load((Path(load_description('robot4l').source)).read_text())
    target = d
    for k in where:
        target = target[k]
    target[key] = 1
    p = tmp_path / 'r.yaml'
    p.write_text(yaml.safe_dump(d))
    with pytest.raises(ConfigError, match=field):
        load_description(p)
