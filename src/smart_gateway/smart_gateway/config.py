"""The files the gateway reads: robot ids from the robots YAML, the grid from the arena YAML."""

from __future__ import annotations

import contextlib
import ipaddress
import os
from pathlib import Path

import yaml

from .dispatch import Grid
from .exceptions import LegacyConfigError


def default_file(name: str) -> str:
    """Where the shared ``config/<name>`` is: $SMART_ROOT, the checkout around this file, or share/."""
    candidates: list[Path] = []
    root = os.environ.get('SMART_ROOT')
    if root:
        candidates.append(Path(root) / 'config' / name)
    candidates.extend(parent / 'config' / name for parent in Path(__file__).resolve().parents)
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

        with contextlib.suppress(PackageNotFoundError):
            candidates.append(Path(get_package_share_directory('smart_control')) / 'config' / name)
    except ImportError:
        pass
    for candidate in candidates:
        if candidate.is_file():
            return str(candidate)
    return str(Path('config') / name)


def _read_yaml(path: str) -> dict:
    try:
        with open(path, encoding='utf-8') as f:
            data = yaml.safe_load(f)
    except OSError as err:
        raise LegacyConfigError(f'{path}: cannot read: {err.strerror or err}') from err
    except yaml.YAMLError as err:
        raise LegacyConfigError(f'{path}: not valid YAML: {err}') from err
    if not isinstance(data, dict):
        raise LegacyConfigError(f'{path}: top level must be a mapping')
    return data


def load_robot_ids(path: str) -> frozenset[int]:
    """The robot ids of a robots YAML (``robots: [{id: N, ...}]``), each 1-9.

    Uses ``smart_common.robot_config.load_robots`` when that module is
    installed (it validates the whole file); otherwise reads the ids itself.
    """
    try:
        from smart_common.exceptions import ConfigError
        from smart_common.robot_config import load_robots
    except ImportError:
        load_robots = None
    if load_robots is not None:
        try:
            config = load_robots(path)
        except (ConfigError, OSError) as err:  # the bridge's ConfigError names file, field and reason
            raise LegacyConfigError(str(err)) from err
        return frozenset(int(robot.id) for robot in config.robots)
    data = _read_yaml(path)
    robots = data.get('robots')
    if not isinstance(robots, list):
        raise LegacyConfigError(f'{path}: field robots: must be a list of robots')
    ids: set[int] = set()
    for index, robot in enumerate(robots):
        rid = robot.get('id') if isinstance(robot, dict) else None
        if isinstance(rid, bool) or not isinstance(rid, int) or not 1 <= rid <= 9:
            raise LegacyConfigError(f'{path}: field robots[{index}].id: must be an integer 1-9, not {rid!r}')
        if rid in ids:
            raise LegacyConfigError(f'{path}: field robots[{index}].id: robot {rid} appears twice')
        ids.add(rid)
    return frozenset(ids)


def load_grid(path: str) -> Grid:
    """The legacy grid from an arena YAML: ``arena.cell`` (default 0.01 m), ``arena.length``, ``arena.width``."""
    data = _read_yaml(path)
    arena = data.get('arena', {})
    if not isinstance(arena, dict):
        raise LegacyConfigError(f'{path}: field arena: must be a mapping')
    values: dict[str, float] = {}
    for field, default in (('cell', 0.01), ('length', 2.0), ('width', 1.5)):
        value = arena.get(field, default)
        if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
            raise LegacyConfigError(f'{path}: field arena.{field}: must be a positive number of metres, not {value!r}')
        values[field] = float(value)
    return Grid(cell=values['cell'], length=values['length'], width=values['width'])


def parse_allowlist(entries: list[str] | tuple[str, ...]) -> tuple[ipaddress.IPv4Network | ipaddress.IPv6Network, ...]:
    """Client addresses allowed to connect: IP addresses or CIDR networks; empty = everyone."""
    networks = []
    for entry in entries:
        text = entry.strip()
        if not text:
            continue
        try:
            networks.append(ipaddress.ip_network(text, strict=False))
        except ValueError as err:
            raise LegacyConfigError(f'parameter allowlist: {text!r} is not an IP address or network') from err
    return tuple(networks)
