"""What the vision core needs to know about each robot, from the robots YAML.

The robots file and the robot descriptions are owned by smart_common
(``smart_common.robot_config``); this module only picks out the fields
vision uses.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from smart_vision.exceptions import ConfigError


@dataclass(frozen=True)
class RobotInfo:
    """One robot as vision sees it: ids, kind, marker geometry, footprint (metres)."""

    id: int
    kind: str
    marker_id: int
    marker_size: float
    marker_height: float
    footprint_radius: float
    body_radius: float = 0.0  # radius of the body under the marker (0 = use footprint_radius)


def load_robot_infos(path: str | Path) -> list[RobotInfo]:
    """Load the robots YAML through smart_common.robot_config; robots ordered by id.

    Raises ConfigError (of smart_vision) wrapping the bridge's ConfigError, and
    when two robots share a marker id.
    """
    try:
        from smart_common.robot_config import load_robots
    except ImportError as err:
        raise ConfigError(f'{path}: cannot load robots: smart_common.robot_config is not available ({err})') from err
    try:
        config = load_robots(path)
    except Exception as err:  # the bridge's ConfigError; its message names file, field, reason
        raise ConfigError(str(err)) from err
    infos = []
    for robot in config.robots:
        desc = robot.description
        infos.append(
            RobotInfo(
                id=int(robot.id),
                kind=str(robot.kind),
                marker_id=int(robot.marker_id),
                marker_size=float(desc.marker_size),
                marker_height=float(desc.marker_height),
                footprint_radius=float(desc.footprint_radius),
                body_radius=float(getattr(desc, 'body_radius', 0.0) or 0.0),
            )
        )
    infos.sort(key=lambda r: r.id)
    seen: dict[int, int] = {}
    for info in infos:
        if info.marker_id in seen:
            raise ConfigError(
                f'{path}: field robots[id={info.id}].marker_id: marker {info.marker_id} is already used by '
                f'robot {seen[info.marker_id]}'
            )
        seen[info.marker_id] = info.id
    return infos
