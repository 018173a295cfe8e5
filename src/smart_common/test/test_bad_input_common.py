"""Bad robots and arena YAML files (docs/reliability.md, bad-input table): each refused naming file, field, reason."""

from __future__ import annotations

import pytest
import yaml

from smart_common.arena import load_arena
from smart_common.exceptions import ConfigError, DuplicateKeyError
from smart_common.robot_config import load_robots
from smart_common.yamlfile import load_strict, yaml_reason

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


BLOCK = ('robots:\n'                                   # line 1
         '  - id: 1\n'                                 # line 2
         '    kind: robot4l\n'                         # line 3
         '    serial_url: "socket://127.0.0.1:7001"\n'  # line 4
         '    baud: 9600\n')                           # line 5


@pytest.mark.parametrize(('name', 'text', 'field', 'reason'), [
    ('a misspelt field gets a suggestion', GOOD.replace('baud: 9600', 'bawd: 9600'), 'robots[0].bawd',
     'unknown field; expected one of id, kind, marker_id, serial_url, baud, protocol, at_script, calibration; '
     'did you mean baud?'),
    ('a misspelt top key gets a suggestion', GOOD.replace('robots:', 'robot:'), 'robot',
     'unknown field; expected one of robots; did you mean robots?'),
    ('a field nothing like a known one', GOOD.replace('baud: 9600', 'colour: red'), 'robots[0].colour',
     'unknown field; expected one of id, kind'),
    ('a field given twice', BLOCK + '    baud: 19200\n', 'baud',
     'duplicate key (line 6; first on line 5); YAML would keep the last'),
    ('the robots list given twice', GOOD + GOOD, 'robots', 'duplicate key (line 3; first on line 1)'),
    ('a calibration scale beyond a float', BLOCK + '    calibration: {4: {scale: ' + '9' * 400 + '}}\n',
     'robots[0].calibration.4.scale', 'expected a number, got ~1e+400'),
    ('an integer too long to read', BLOCK.replace('9600', '9' * 5000), '-',
     'not valid YAML: an integer of 5000 characters is too long to read (line 5, column 11)'),
])
def test_unknown_and_duplicate_keys_of_a_robots_file_are_refused(tmp_path, name, text, field, reason):
    path = tmp_path / 'robots.yaml'
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_robots(path)
    err = info.value
    assert (err.file, err.field) == (str(path), field), (name, str(err))
    assert reason in err.reason, (name, str(err))
    if 'suggestion' not in name:
        assert 'did you mean' not in err.reason, (name, str(err))


def test_a_robots_file_that_is_not_utf8_is_refused(tmp_path):
    path = tmp_path / 'robots.yaml'
    path.write_bytes(b'robots:\n  - id: \xff\xfe\n')
    with pytest.raises(ConfigError) as info:
        load_robots(path)
    assert (info.value.file, info.value.field) == (str(path), '-') and 'cannot read' in info.value.reason


ARENA = ('arena:\n'                      # line 1
         '  length: 2.0\n'               # line 2
         '  width: 1.5\n'                # line 3
         'corner_markers:\n'             # line 4
         '  positions:\n'                # line 5
         '    46: [0, 0]\n'              # line 6
         '    47: [2, 0]\n'              # line 7
         '    48: [2, 1.5]\n'            # line 8
         '    49: [0, 1.5]\n'            # line 9
         'camera: {position: [1.0, 0.75, 2.0]}\n')  # line 10


@pytest.mark.parametrize(('name', 'text', 'field', 'reason'), [
    ('misspelt length', ARENA.replace('  length: 2.0', '  lenght: 3'), 'arena.lenght',
     'unknown field; expected one of length, width, cell; did you mean length?'),
    ('misspelt section', ARENA.replace('camera:', 'cameras:'), 'cameras',
     'unknown field; expected one of arena, corner_markers, camera, lens_board; did you mean camera?'),
    ('unknown section', ARENA + 'lights: {on: true}\n', 'lights',
     'unknown field; expected one of arena, corner_markers, camera, lens_board'),
    ('misspelt corner field', ARENA.replace('  positions:', '  size: 0.1\n  positons:'), 'corner_markers.positons',
     'unknown field; expected one of dictionary, size, positions; did you mean positions?'),
    ('misspelt camera field', ARENA.replace('{position:', '{pos:'), 'camera.pos',
     'unknown field; expected one of position'),
    ('a field given twice', ARENA.replace('  width: 1.5\n', '  width: 1.5\n  length: 3.0\n'), 'length',
     'duplicate key (line 4; first on line 2); YAML would keep the last'),
    ('a corner given twice', ARENA.replace('    49: [0, 1.5]\n', '    47: [0, 1.5]\n'), '47',
     'duplicate key (line 9; first on line 7)'),
    ('a section given twice', ARENA + 'arena: {cell: 0.02}\n', 'arena', 'duplicate key (line 11; first on line 1)'),
    ('a huge length', ARENA.replace('length: 2.0', 'length: ' + '9' * 400), 'arena.length',
     'must be a number, got ~1e+400'),
    ('an overflowing length', ARENA.replace('length: 2.0', 'length: 1.0e+400'), 'arena.length',
     'must be a number, got inf'),
    ('a huge cell', ARENA.replace('  width: 1.5', '  width: 1.5\n  cell: 1.0e+300'), 'arena.cell',
     '1e+300 m is larger than the arena (2.0 x 1.5 m)'),
    ('a long list for the dictionary', ARENA.replace('  positions:', f'  dictionary: {[1] * 5000}\n  positions:'),
     'corner_markers.dictionary', '1, 1, 1,... (15000 characters)'),
    ('a huge camera height', ARENA.replace('2.0]}', '-1.0e+300]}'), 'camera.position[2]',
     'the camera must be above the floor (z > 0), got -1e+300'),
    ('a huge marker id', ARENA.replace('    49:', '    ' + '4' * 30 + ':'), 'corner_markers.positions',
     'bad marker id 4.44444e+29 (expected 0-49)'),
])
def test_unknown_and_duplicate_keys_and_huge_values_of_an_arena_file_are_refused(tmp_path, name, text, field,
                                                                                 reason):
    path = tmp_path / 'arena.yaml'
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_arena(path)
    err = info.value
    assert (err.file, err.field) == (str(path), field), (name, str(err))
    assert reason in err.reason, (name, str(err))
    assert len(str(err)) < 300, (name, len(str(err)))


def test_the_good_arena_text_of_these_cases_loads(tmp_path):
    path = tmp_path / 'arena.yaml'
    path.write_text(ARENA)
    assert load_arena(path).corner_positions[48] == (2.0, 1.5)


def test_the_shared_loader_names_key_and_lines_and_lets_a_merge_key_override():
    with pytest.raises(DuplicateKeyError) as info:
        load_strict('a:\n  b: 1\n  c:\n    d: 1\n    d: 2\n')
    assert (info.value.key, info.value.line, info.value.first_line) == ('d', 5, 4)
    assert str(info.value) == "duplicate key 'd' (line 5; first on line 4)"
    # explicit keys beside a merge key override the merged ones on purpose; 1 and 0x1 are the same key
    assert load_strict('base: &b {x: 1, y: 2}\nother:\n  <<: *b\n  x: 3\n')['other'] == {'x': 3, 'y': 2}
    with pytest.raises(DuplicateKeyError, match="duplicate key 1 "):
        load_strict('{1: a, 0x1: b}')
    with pytest.raises(yaml.YAMLError):  # an unhashable key: PyYAML's own refusal
        load_strict('? [1, 2]\n: x\n')
    with pytest.raises(yaml.YAMLError) as err:  # safe_load: a bare ValueError
        load_strict('a: ' + '1' * 5000)
    assert yaml_reason(err.value) == 'an integer of 5000 characters is too long to read (line 1, column 4)'
