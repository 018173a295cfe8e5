"""Where the dashboard finds its files, and the arena facts it reads from ``arena.yaml``."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
import math
import os
from pathlib import Path

import yaml

from .exceptions import DashboardConfigError

PACKAGE = 'smart_control'


def _share_dir() -> Path | None:
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:
        return None
    with contextlib.suppress(PackageNotFoundError):
        return Path(get_package_share_directory(PACKAGE))
    return None


def default_config_file(name: str) -> Path:
    """``config/<name>``: of $SMART_ROOT, of the checkout around this file, or of share/smart_control."""
    candidates: list[Path] = []
    root = os.environ.get('SMART_ROOT')
    if root:
        candidates.append(Path(root) / 'config' / name)
    candidates.extend(parent / 'config' / name for parent in Path(__file__).resolve().parents)
    share = _share_dir()
    if share is not None:
        candidates.append(share / 'config' / name)
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise DashboardConfigError(f'config/{name}: not found (looked in {", ".join(str(c) for c in candidates)})')


def default_nets_dir() -> Path | None:
    """The task nets: ``src/smart_control/nets`` in a checkout, else share/smart_control/nets."""
    src = Path(__file__).resolve().parents[2] / 'nets'
    if src.is_dir() and any(src.glob('*.pnml')):
        return src
    share = _share_dir()
    if share is not None and (share / 'nets').is_dir():
        return share / 'nets'
    return None


@dataclass(frozen=True)
class ArenaInfo:
    """What the page needs from ``arena.yaml``."""

    length: float
    width: float
    camera_x: float
    camera_y: float
    corner_markers: dict[int, tuple[float, float]] = field(default_factory=dict)
    corner_marker_size: float = 0.0
    dictionary: str = 'DICT_4X4_50'


def load_arena(path: str | os.PathLike) -> ArenaInfo:
    """Read ``arena.length``, ``arena.width`` and ``camera.position`` (x, y) from an arena YAML."""
    try:
        with open(path, encoding='utf-8') as f:
            data = yaml.safe_load(f)
    except OSError as err:
        raise DashboardConfigError(f'{path}: cannot read: {err.strerror or err}') from err
    except yaml.YAMLError as err:
        raise DashboardConfigError(f'{path}: not valid YAML: {err}') from err
    if not isinstance(data, dict) or not isinstance(data.get('arena'), dict):
        raise DashboardConfigError(f'{path}: arena: missing (a mapping with length and width)')

    def number(section: dict, key: str, where: str) -> float:
        value = section.get(key)
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise DashboardConfigError(f'{path}: {where}.{key}: must be a number, got {value!r}')
        return float(value)

    arena = data['arena']
    length, width = number(arena, 'length', 'arena'), number(arena, 'width', 'arena')
    if length <= 0 or width <= 0:
        raise DashboardConfigError(f'{path}: arena: length and width must be positive, got {length} x {width}')
    camera = data.get('camera') or {}
    position = camera.get('position') if isinstance(camera, dict) else None
    if position is None:
        cx, cy = length / 2, width / 2
    elif (isinstance(position, list) and len(position) >= 2
          and all(isinstance(v, int | float) and not isinstance(v, bool) for v in position[:2])):
        cx, cy = float(position[0]), float(position[1])
    else:
        raise DashboardConfigError(f'{path}: camera.position: must be [x, y, z] in metres, got {position!r}')
    markers: dict[int, tuple[float, float]] = {}
    size = 0.0
    dictionary = 'DICT_4X4_50'
    cm = data.get('corner_markers')
    if cm is not None:
        if not isinstance(cm, dict) or not isinstance(cm.get('positions'), dict):
            raise DashboardConfigError(f'{path}: corner_markers: must have positions {{id: [x, y]}}')
        size = number(cm, 'size', 'corner_markers')
        dictionary = str(cm.get('dictionary', dictionary))
        for key, pos in cm['positions'].items():
            if (not isinstance(key, int) or not isinstance(pos, list) or len(pos) != 2
                    or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in pos)):
                raise DashboardConfigError(f'{path}: corner_markers.positions.{key}: must be id: [x, y], got {pos!r}')
            markers[key] = (float(pos[0]), float(pos[1]))
    return ArenaInfo(length, width, cx, cy, markers, size, dictionary)
