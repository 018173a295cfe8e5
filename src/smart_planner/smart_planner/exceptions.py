"""Exceptions of smart_planner."""

from __future__ import annotations


class PlannerError(Exception):
    """Base class of every error the planner raises."""


class MapFileError(PlannerError):
    """A Nav2 map_server map file (YAML + image) cannot be used; the message names file and problem."""


class MapError(PlannerError):
    """An occupancy grid is malformed (shape, resolution, values)."""


class ConfigError(PlannerError):
    """A planner parameter is out of range; the message names the parameter and the reason."""
