"""The files the gateway reads: robot ids from the robots YAML, the grid from the arena YAML."""

from __future__ import annotations

import ipaddress

from smart_common.arena import load_arena
from smart_common.exceptions import ConfigError
from smart_common.robot_config import load_robots

from .dispatch import Grid
from .exceptions import LegacyConfigError


def load_robot_ids(path: str) -> frozenset[int]:
    """The robot ids of a robots YAML (``robots: [{id: N, ...}]``), read and checked whole by
    ``smart_common.robot_config.load_robots`` (the legacy protocol reaches only ids 1-9: frames
    carry one digit)."""
    try:
        config = load_robots(path)
    except (ConfigError, OSError) as err:  # ConfigError names file, field and reason
        raise LegacyConfigError(str(err)) from err
    return frozenset(int(robot.id) for robot in config.robots)


def load_grid(path: str) -> Grid:
    """The legacy grid (cell, length, width) of an arena YAML, read by smart_common.arena."""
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
