"""smart_common.arena: the shipped file, the DESIGN.md defaults, strict validation naming file and field."""

from __future__ import annotations

from pathlib import Path

import pytest

from smart_common.arena import ArenaConfig, LensBoard, load_arena, parse_arena
from smart_common.exceptions import ConfigError

REPO = Path(__file__).resolve().parents[3]
CORNERS = {46: (0.0, 0.0), 47: (2.0, 0.0), 48: (2.0, 1.5), 49: (0.0, 1.5)}


def test_the_shipped_file_is_the_design_default():
    a = load_arena(REPO / 'config' / 'arena.yaml')
    assert (a.length, a.width, a.cell, a.dictionary, a.corner_size) == (2.0, 1.5, 0.01, 'DICT_4X4_50', 0.10)
    assert a.corner_positions == CORNERS and a.camera_position == (1.0, 0.75, 2.0)
    assert a.grid_shape == (150, 200) and a.size == (2.0, 1.5)
    d = ArenaConfig()
    assert (d.length, d.width, d.cell, d.corner_positions, d.camera_position) == (
        a.length, a.width, a.cell, a.corner_positions, a.camera_position)
    assert load_arena(None) == ArenaConfig()
    assert a.lens_board == LensBoard((7, 5), 0.04, 0.03, 'DICT_5X5_100') == d.lens_board
    assert a.lens_board.size == pytest.approx((0.28, 0.20))


def test_the_lens_board_section():
    b = parse_arena({'lens_board': {'squares': [9, 6], 'square_size': 0.05}}).lens_board
    assert b == LensBoard((9, 6), 0.05, 0.03, 'DICT_5X5_100')  # the fields left out take the defaults
    with pytest.raises(ConfigError, match='smaller than square_size'):  # the default marker no longer fits
        parse_arena({'lens_board': {'square_size': 0.03}})
    b = parse_arena({'lens_board': {'squares': [9, 6], 'square_size': 0.05, 'marker_size': 0.035,
                                    'dictionary': 'DICT_6X6_250'}}).lens_board
    assert b == LensBoard((9, 6), 0.05, 0.035, 'DICT_6X6_250')


def test_left_out_fields_follow_the_given_size():
    a = parse_arena({'arena': {'length': 3.0, 'width': 1.0}}, 'small.yaml')
    assert a.corner_positions == {46: (0.0, 0.0), 47: (3.0, 0.0), 48: (3.0, 1.0), 49: (0.0, 1.0)}
    assert a.camera_position[:2] == (1.5, 0.5) and a.camera_position[2] > 0
    assert a.grid_shape == (100, 300) and a.source == 'small.yaml'
    assert parse_arena({'corner_markers': {'positions': {'46': [0, 0], 47: [1, 0], 48: [1, 1], 49: [0, 1]}}}
                       ).corner_positions[46] == (0.0, 0.0)


@pytest.mark.parametrize('text, field', [
    ('arena: {length: .nan}', 'arena.length'),
    ('arena: {length: two}', 'arena.length'),
    ('arena: {width: 0}', 'arena.width'),
    ('arena: {cell: -1}', 'arena.cell'),
    ('arena: {cell: 5}', 'arena.cell'),
    ('arena: [2, 1.5]', 'arena'),
    ('corner_markers: {size: .inf}', 'corner_markers.size'),
    ('corner_markers: {dictionary: 7}', 'corner_markers.dictionary'),
    ('corner_markers: {positions: {46: [0, 0]}}', 'corner_markers.positions'),
    ('corner_markers: {positions: {46: [0, 0], 47: [1, 0], 48: [1, 1], x: [0, 1]}}', 'corner_markers.positions'),
    ('corner_markers: {positions: {46: [0, 0], 47: [1, 0], 48: [1, 1], 60: [0, 1]}}', 'corner_markers.positions'),
    ('corner_markers: {positions: {46: [0, 0], 47: [1, 0], 48: [1, 1], 49: [0]}}', 'corner_markers.positions.49'),
    ('corner_markers: {positions: {46: [0, 0], 47: [1, 0], 48: [1, 1], 49: [0, yes]}}',
     'corner_markers.positions.49[1]'),
    ('camera: {position: [1, 1]}', 'camera.position'),
    ('camera: {position: [1, 1, 0]}', 'camera.position[2]'),
    ('camera: {position: [1, 1, -2]}', 'camera.position[2]'),
    ('lens_board: {squares: [7]}', 'lens_board.squares'),
    ('lens_board: {squares: [7, 1]}', 'lens_board.squares'),
    ('lens_board: {squares: [7, 5.5]}', 'lens_board.squares'),
    ('lens_board: {square_size: 0}', 'lens_board.square_size'),
    ('lens_board: {marker_size: 0.05}', 'lens_board.marker_size'),
    ('lens_board: {dictionary: DICT_4X4_50}', 'lens_board.dictionary'),
    ('lens_board: {dictionary: 5x5}', 'lens_board.dictionary'),
    ('lens_board: {squares: [12, 10], dictionary: DICT_5X5_50}', 'lens_board.dictionary'),
    ('lens_board: {sqares: [7, 5]}', 'lens_board.sqares'),
    ('[1, 2]', '-'),
    ('arena: {length: [', '-'),
])
def test_bad_fields_are_named(tmp_path, text, field):
    path = tmp_path / 'arena.yaml'
    path.write_text(text + '\n')
    with pytest.raises(ConfigError) as err:
        load_arena(path)
    assert err.value.file == str(path) and err.value.field == field
    assert str(path) in str(err.value) and err.value.reason


def test_an_unreadable_file_is_named(tmp_path):
    with pytest.raises(ConfigError, match=r'missing\.yaml: -: cannot read'):
        load_arena(tmp_path / 'missing.yaml')
