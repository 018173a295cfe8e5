"""The arena file (``config/arena.yaml``): size, grid cell, corner markers, camera position (no ROS).

The one arena parser every part uses::

    arena = load_arena(path)         # ArenaConfig; ConfigError(file, field, reason) on bad input
    arena = load_arena(None)         # the DESIGN.md defaults (ArenaConfig())
    arena = parse_arena(data, file)  # from already parsed YAML
    arena.length, arena.width, arena.cell          # m
    arena.dictionary, arena.corner_size             # ArUco dictionary name, marker side (m)
    arena.corner_positions                          # {marker id: (x, y)} of the corner markers' centres
    arena.camera_position                           # (x, y, z) of the camera's optical centre
    arena.grid_shape                                # (rows along y, columns along x)
    arena.lens_board                                # LensBoard: the ChArUco board of the lens calibration

The file::

    arena: {length: 2.0, width: 1.5, cell: 0.01}
    corner_markers: {dictionary: DICT_4X4_50, size: 0.10, positions: {46: [0, 0], 47: [2, 0], ...}}
    camera: {position: [1.0, 0.75, 2.0]}
    lens_board: {squares: [7, 5], square_size: 0.04, marker_size: 0.03, dictionary: DICT_5X5_100}

``lens_board`` is the ChArUco board of the lens calibration (``smart markers``
prints it, the simulator shows it, ``smart calibrate lens`` detects it):
squares across and down, the side of a square and of its marker (m), and an
ArUco dictionary other than the corner markers' (so that no board marker is
ever taken for a robot or a corner).
A section or field that is left out takes the default (DESIGN.md: 2.0 m x
1.5 m, cell 0.01 m, corners 46-49 at (0, 0), (L, 0), (L, W), (0, W), the
camera above the centre); a field that is given must be valid. An unknown
section or field (``lenght: 3``) and a key given twice are refused.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import os
import re
from typing import Any

from smart_common.exceptions import ConfigError
from smart_common.text import shown
from smart_common.yamlfile import check_fields, finite_number, read_yaml

DEFAULT_LENGTH = 2.0
DEFAULT_WIDTH = 1.5
DEFAULT_CELL = 0.01
DEFAULT_DICTIONARY = 'DICT_4X4_50'
DEFAULT_CORNER_SIZE = 0.10
DEFAULT_CAMERA_HEIGHT = 2.0
#: Marker ids of the arena corners (0, 0), (L, 0), (L, W), (0, W).
CORNER_IDS = (46, 47, 48, 49)
#: Marker ids of DICT_4X4_50.
MARKER_IDS = range(50)
#: The sections of an arena file and the fields of each.
SECTIONS = {
    'arena': ('length', 'width', 'cell'),
    'corner_markers': ('dictionary', 'size', 'positions'),
    'camera': ('position',),
    'lens_board': ('squares', 'square_size', 'marker_size', 'dictionary'),
}
DEFAULT_BOARD_SQUARES = (7, 5)
DEFAULT_BOARD_SQUARE = 0.04
DEFAULT_BOARD_MARKER = 0.03
DEFAULT_BOARD_DICTIONARY = 'DICT_5X5_100'


def corner_layout(length: float, width: float) -> dict[int, tuple[float, float]]:
    """The default corner marker positions: 46-49 at the rectangle's corners."""
    return dict(zip(CORNER_IDS, ((0.0, 0.0), (length, 0.0), (length, width), (0.0, width)), strict=True))


@dataclass(frozen=True)
class LensBoard:
    """The ChArUco board of the lens calibration: squares (columns, rows), their side and the markers' (m)."""

    squares: tuple[int, int] = DEFAULT_BOARD_SQUARES
    square_size: float = DEFAULT_BOARD_SQUARE
    marker_size: float = DEFAULT_BOARD_MARKER
    dictionary: str = DEFAULT_BOARD_DICTIONARY

    @property
    def size(self) -> tuple[float, float]:
        """(width, height) of the squares, m."""
        return (self.squares[0] * self.square_size, self.squares[1] * self.square_size)


@dataclass(frozen=True)
class ArenaConfig:
    """Arena size, grid, corner markers and camera position (metres, arena frame)."""

    length: float = DEFAULT_LENGTH
    width: float = DEFAULT_WIDTH
    cell: float = DEFAULT_CELL
    dictionary: str = DEFAULT_DICTIONARY
    corner_size: float = DEFAULT_CORNER_SIZE
    corner_positions: dict[int, tuple[float, float]] = field(
        default_factory=lambda: corner_layout(DEFAULT_LENGTH, DEFAULT_WIDTH))
    camera_position: tuple[float, float, float] = (DEFAULT_LENGTH / 2, DEFAULT_WIDTH / 2, DEFAULT_CAMERA_HEIGHT)
    source: str = ''
    lens_board: LensBoard = field(default_factory=LensBoard)

    @property
    def size(self) -> tuple[float, float]:
        """(length, width) in metres."""
        return (self.length, self.width)

    @property
    def grid_shape(self) -> tuple[int, int]:
        """(rows, cols) of the occupancy grid: rows along y, columns along x."""
        return (round(self.width / self.cell), round(self.length / self.cell))


def _number(file: str, where: str, value: Any, positive: bool = False) -> float:
    if not finite_number(value):
        raise ConfigError(file, where, f'must be a number, got {shown(value)}')
    if positive and not value > 0:
        raise ConfigError(file, where, f'must be > 0, got {shown(value)}')
    return float(value)


def _section(file: str, data: dict, name: str) -> dict:
    value = data.get(name)
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ConfigError(file, name, f'must be a mapping, got {shown(value)}')
    check_fields(file, value, SECTIONS[name], name)
    return value


def _numbers(file: str, where: str, value: Any, n: int) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise ConfigError(file, where, f'expected a list of {n} numbers, got {shown(value)}')
    return tuple(_number(file, f'{where}[{i}]', v) for i, v in enumerate(value))


def _marker_id(file: str, key: Any) -> int:
    if isinstance(key, str) and key.strip().isdigit():
        key = int(key)
    if isinstance(key, bool) or not isinstance(key, int) or key not in MARKER_IDS:
        raise ConfigError(file, 'corner_markers.positions', f'bad marker id {shown(key)} (expected 0-{MARKER_IDS[-1]})')
    return key


def parse_arena(data: Any, file: str = '<arena>') -> ArenaConfig:
    """Validate the parsed YAML of an arena file; ConfigError(file, field, reason) on bad input."""
    if data is None:  # an empty (or truncated to nothing) file: never silently the defaults
        raise ConfigError(file, '-', 'the file is empty; it must hold a mapping with arena, corner_markers, camera')
    if not isinstance(data, dict):
        raise ConfigError(file, '-', 'the file must hold a mapping with arena, corner_markers, camera')
    check_fields(file, data, SECTIONS)
    arena = _section(file, data, 'arena')
    markers = _section(file, data, 'corner_markers')
    camera = _section(file, data, 'camera')
    board = _section(file, data, 'lens_board')
    length = _number(file, 'arena.length', arena.get('length', DEFAULT_LENGTH), positive=True)
    width = _number(file, 'arena.width', arena.get('width', DEFAULT_WIDTH), positive=True)
    cell = _number(file, 'arena.cell', arena.get('cell', DEFAULT_CELL), positive=True)
    if cell > min(length, width):
        raise ConfigError(file, 'arena.cell',
                          f'{shown(cell)} m is larger than the arena ({shown(length)} x {shown(width)} m)')
    dictionary = markers.get('dictionary', DEFAULT_DICTIONARY)
    if not isinstance(dictionary, str) or not dictionary:
        raise ConfigError(file, 'corner_markers.dictionary',
                          f'expected a name such as DICT_4X4_50, got {shown(dictionary)}')
    size = _number(file, 'corner_markers.size', markers.get('size', DEFAULT_CORNER_SIZE), positive=True)
    raw = markers.get('positions')
    if raw is None:
        positions = corner_layout(length, width)
    else:
        if not isinstance(raw, dict) or len(raw) < 4:
            raise ConfigError(file, 'corner_markers.positions',
                              f'need at least 4 "id: [x, y]" entries, got {shown(raw)}')
        positions = {}
        for key, value in raw.items():
            marker = _marker_id(file, key)
            if marker in positions:
                raise ConfigError(file, f'corner_markers.positions.{key}', f'marker {marker} given twice')
            x, y = _numbers(file, f'corner_markers.positions.{key}', value, 2)
            positions[marker] = (x, y)
    cam = camera.get('position', [length / 2, width / 2, DEFAULT_CAMERA_HEIGHT])
    cam_pos = _numbers(file, 'camera.position', cam, 3)
    if not cam_pos[2] > 0:
        raise ConfigError(file, 'camera.position[2]',
                          f'the camera must be above the floor (z > 0), got {shown(cam_pos[2])}')
    return ArenaConfig(length, width, cell, dictionary, size, positions, cam_pos, file,  # type: ignore[arg-type]
                       _lens_board(file, board, dictionary))


def _lens_board(file: str, board: dict, corner_dictionary: str) -> LensBoard:
    """The ``lens_board`` section: defaults for what is left out, the rest checked."""
    squares = board.get('squares', list(DEFAULT_BOARD_SQUARES))
    if (not isinstance(squares, (list, tuple)) or len(squares) != 2
            or any(isinstance(n, bool) or not isinstance(n, int) or n < 2 for n in squares)):
        raise ConfigError(file, 'lens_board.squares', f'expected [columns, rows], two integers >= 2, got '
                                                      f'{shown(squares)}')
    square = _number(file, 'lens_board.square_size', board.get('square_size', DEFAULT_BOARD_SQUARE), positive=True)
    marker = _number(file, 'lens_board.marker_size', board.get('marker_size', DEFAULT_BOARD_MARKER), positive=True)
    if marker >= square:
        raise ConfigError(file, 'lens_board.marker_size', f'{shown(marker)} m must be smaller than square_size '
                                                          f'({shown(square)} m): the marker sits inside a square')
    name = board.get('dictionary', DEFAULT_BOARD_DICTIONARY)
    if not isinstance(name, str) or not name.startswith('DICT_'):
        raise ConfigError(file, 'lens_board.dictionary', f'expected an ArUco dictionary name such as '
                                                         f'{DEFAULT_BOARD_DICTIONARY}, got {shown(name)}')
    if name == corner_dictionary:
        raise ConfigError(file, 'lens_board.dictionary', f'{name} is the corner markers\' dictionary: the board '
                                                         'needs another one, or its markers would be taken for '
                                                         'robots and corners')
    match = re.fullmatch(r'DICT_\d+X\d+_(\d+)', name)
    needed = squares[0] * squares[1] // 2
    if match and int(match.group(1)) < needed:
        raise ConfigError(file, 'lens_board.dictionary', f'{name} has {match.group(1)} markers; a {squares[0]} x '
                                                         f'{squares[1]} board needs {needed}')
    return LensBoard((squares[0], squares[1]), square, marker, name)


def load_arena(path: str | os.PathLike | None) -> ArenaConfig:
    """Read and validate an arena YAML file; ``None`` gives the defaults."""
    if path is None:
        return ArenaConfig()
    return parse_arena(read_yaml(path), str(path))
