"""The files the gateway reads: robot ids from the robots YAML, the grid from the arena YAML."""

from __future__ import annotations

import ipaddress

import yaml

from .dispatch import Grid
from .exceptions import LegacyConfigError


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
    """The robot ids of a robots YAML (``robots: [{id: N, ...}]``), each 1-45 (the
    legacy protocol reaches only 1-9: frames carry one digit).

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
        if isinstance(rid, bool) or not isinstance(rid, int) or not 1 <= rid <= 45:
            raise LegacyConfigError(f'{path}: field robots[{index}].id: must be an integer 1-45, not {rid!r}')
        if rid in ids:
            raise LegacyConfigError(f'{path}: field robots[{index}].id: robot {rid} appears twice')
        ids.add(rid)
    return frozenset(ids)


def load_grid(path: str) -> Grid:
    """The legacy grid (cell, length, width) of an arena YAML, read by smart_common.arena."""
    from smart_common.arena import load_arena
    from smart_common.exceptions import ConfigError

    try:
        arena = load_arena(path)
    except ConfigError as err:  # names file, field and reason
        raise LegacyConfigError(str(err)) from err
    return Grid(cell=arena.cell, length=arena.length, width=arena.width)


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
