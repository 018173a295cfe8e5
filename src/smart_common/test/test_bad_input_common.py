"""Bad robots YAML files (docs/reliability.md, bad-input table): each refused naming the file, field and reason."""

from __future__ import annotations

import pytest

from smart_common.exceptions import ConfigError
from smart_common.robot_config import load_robots

GOOD = 'robots:\n  - {id: 1, kind: robot4l, marker_id: 1, serial_url: "socket://127.0.0.1:7001", baud: 9600, ' \
       'protocol: pololu}\n'


@pytest.mark.parametrize(('name', 'text', 'field', 'reason'), [
    ('truncated', GOOD[:60], '-', 'not valid YAML'),
    ('empty', '', '-', 'expected a mapping, got NoneType'),
    ('not a mapping', '- 1\n', '-', 'expected a mapping, got list'),
    ('binary', '\x00\x01', '-', 'not valid YAML'),
    ('id a string', GOOD.replace('id: 1,', 'id: "one",'), 'robots[0].id', "expected an integer, got 'one'"),
    ('id a float', GOOD.replace('id: 1,', 'id: 1.5,'), 'robots[0].id', 'expected an integer, got 1.5'),
    ('id a bool', GOOD.replace('id: 1,', 'id: true,'), 'robots[0].id', 'expected an integer, got True'),
    ('id out of range', GOOD.replace('id: 1,', 'id: 46,'), 'robots[0].id', '46 outside 1..45'),
    ('baud NaN', GOOD.replace('baud: 9600', 'baud: .nan'), 'robots[0].baud', 'expected an integer, got nan'),
    ('baud a word', GOOD.replace('baud: 9600', 'baud: fast'), 'robots[0].baud', "expected an integer, got 'fast'"),
    ('unknown robot field', GOOD.replace('baud: 9600', 'bawd: 9600'), 'robots[0].bawd', 'unknown field'),
    ('unknown top-level key', GOOD + 'robotz: []\n', 'robotz', 'unknown field; expected one of robots'),
    ('duplicate id', GOOD + GOOD.split('\n')[1] + '\n', 'robots[1].id', 'duplicate robot id 1'),
    ('unknown kind', GOOD.replace('robot4l', 'robot5l'), 'robots[0].kind', "unknown kind 'robot5l'"),
    ('empty kind', GOOD.replace('kind: robot4l', 'kind: ""'), 'robots[0].kind', 'expected a non-empty string'),
    ('no robots', 'robots: []\n', 'robots', 'expected a non-empty list'),
])
def test_bad_robots_file_is_refused_naming_field_and_reason(tmp_path, name, text, field, reason):
    path = tmp_path / 'robots.yaml'
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_robots(path)
    err = info.value
    assert err.file == str(path), name
    assert err.field == field, (name, str(err))
    assert reason in err.reason, (name, str(err))


def test_the_shipped_robots_files_still_load():
    from smart_common.paths import repo_root

    root = repo_root()
    assert root is not None
    for name in ('config/robots.yaml', 'config/robots_lab.yaml', 'src/smart_sim/scenarios/robots9.yaml'):
        assert load_robots(root / name).robots
