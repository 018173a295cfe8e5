"""The arena description (config/arena.yaml) as the vision core needs it."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from smart_vision.exceptions import ConfigError


@dataclass(frozen=True)
class ArenaConfig:
    """Arena size, grid, corner markers and camera position (metres, arena frame)."""

    length: float
    width: float
    cell: float
    dictionary: str
    corner_size: float
    corner_positions: dict[int, tuple[float, float]]
    camera_position: tuple[float, float, float]

    @property
    def grid_shape(self) -> tuple[int, int]:
        """(rows, cols) of the occupancy grid: rows along y, columns along x."""
        return (round(self.width / self.cell), round(self.length / self.cell))


def _number(path: str, field: str, value: Any, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f'{path}: field {field!r}: expected a number, got {value!r}')
    if positive and value <= 0:
        raise ConfigError(f'{path}: field {field!r}: must be > 0, got {value!r}')
    return float(value)


def _section(path: str, data: dict, name: str) -> dict:
    value = data.get(name)
    if not isinstance(value, dict):
        raise ConfigError(f'{path}: field {name!r}: missing or not a mapping')
    return value


def parse_arena(data: Any, path: str = '<arena>') -> ArenaConfig:
    """Validate the parsed YAML of an arena file; raise ConfigError naming file, field, reason."""
    if not isinstance(data, dict):
        raise ConfigError(f'{path}: the file must hold a mapping with arena, corner_markers, camera')
    arena = _section(path, data, 'arena')
    markers = _section(path, data, 'corner_markers')
    camera = _section(path, data, 'camera')
    length = _number(path, 'arena.length', arena.get('length'), positive=True)
    width = _number(path, 'arena.width', arena.get('width'), positive=True)
    cell = _number(path, 'arena.cell', arena.get('cell', 0.01), positive=True)
    dictionary = markers.get('dictionary', 'DICT_4X4_50')
    if not isinstance(dictionary, str):
        raise ConfigError(f'{path}: field corner_markers.dictionary: expected a name such as DICT_4X4_50')
    size = _number(path, 'corner_markers.size', markers.get('size'), positive=True)
    positions_raw = markers.get('positions')
    if not isinstance(positions_raw, dict) or len(positions_raw) < 4:
        raise ConfigError(f'{path}: field corner_markers.positions: need at least 4 "id: [x, y]" entries')
    positions: dict[int, tuple[float, float]] = {}
    for key, value in positions_raw.items():
        try:
            marker_id = int(key)
        except (TypeError, ValueError) as err:
            raise ConfigError(f'{path}: field corner_markers.positions: bad marker id {key!r}') from err
        if not isinstance(value, (list, tuple)) or len(value) != 2:
            raise ConfigError(f'{path}: field corner_markers.positions.{key}: expected [x, y], got {value!r}')
        positions[marker_id] = (
            _number(path, f'corner_markers.positions.{key}[0]', value[0]),
            _number(path, f'corner_markers.positions.{key}[1]', value[1]),
        )
    cam = camera.get('position')
    if not isinstance(cam, (list, tuple)) or len(cam) != 3:
        raise ConfigError(f'{path}: field camera.position: expected [x, y, z], got {cam!r}')
    cam_pos = tuple(_number(path, f'camera.position[{i}]', v) for i, v in enumerate(cam))
    if cam_pos[2] <= 0:
        raise ConfigError(f'{path}: field camera.position[2]: the camera must be above the floor (z > 0)')
    return ArenaConfig(length, width, cell, dictionary, size, positions, cam_pos)  # type: ignore[arg-type]


def load_arena(path: str | Path) -> ArenaConfig:
    """Read and validate an arena YAML file (see config/arena.yaml)."""
    try:
        text = Path(path).read_text(encoding='utf-8')
    except OSError as err:
        raise ConfigError(f'{path}: cannot read the arena file: {err.strerror}') from err
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ConfigError(f'{path}: not valid YAML: {err}') from err
    return parse_arena(data, str(path))
