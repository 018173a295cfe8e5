"""Arena and scenario files of the simulator.

The arena file (``config/arena.yaml``) is read by :mod:`smart_common.arena`
(shared with vision and the planner). A scenario file says where the robots start and which box
obstacles stand in the arena::

    name: example1
    description: free text
    robots:                 # start poses by robot id (robots of the robots YAML)
      - {id: 1, x: 0.3, y: 0.75, theta: 0.0}
    obstacles:              # boxes; theta in rad, sizes and height in m
      - {id: 1, x: 1.0, y: 0.75, theta: 0.0, size_x: 0.2, size_y: 0.4, height: 0.08, movable: false}
    goals:                  # optional, informational (tests and demos read them)
      1: [1.7, 0.75]
    camera:                 # optional: the true camera, unknown to the product (docs/sim.md)
      distortion: [-0.25, 0.05]   # OpenCV's k1[, k2[, p1, p2[, k3]]]
      tilt: [3.0, 2.0]            # pitch[, roll[, yaw]], degrees in the camera's own axes
      offset: [0.0, 0.0, 0.05]    # m, true optical centre - the arena file's camera.position
      focal: 800                  # px (default: docs/sim.md's rule)

A robot's entry may give its servos' neutral errors, ``servo_errors_deg``:
a number D (each channel's error drawn uniformly in +-D, seeded by ``--seed``)
or a mapping ``{channel: degrees}`` (channels left out: none); without it the
robot gets ``--servo-errors``'s draw.

Robots of the robots YAML without a start pose get a free spot along the
arena's lower edge; scenario entries for robots that are not in the robots
YAML are ignored (reported by :attr:`Scenario.unused_robots`). An unknown
field (``thetta: 0``) and a key given twice are refused.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import os
from pathlib import Path
from typing import Any

import yaml

from smart_common.arena import ArenaConfig
from smart_common.exceptions import ConfigError, DuplicateKeyError
from smart_common.paths import data_dir
from smart_common.text import shown
from smart_common.yamlfile import finite_number, load_strict, unknown_field, yaml_reason

from .bodies import SimObstacle
from .camera import CameraOptions
from .exceptions import ScenarioError, SimError
from .robot import MAX_SERVO_ERROR

PACKAGE = 'smart_sim'
#: The fields of a scenario file, of a robot's start pose and of an obstacle.
SCENARIO_FIELDS = ('name', 'description', 'robots', 'obstacles', 'goals', 'camera')
ROBOT_FIELDS = ('id', 'x', 'y', 'theta', 'servo_errors_deg')
CAMERA_FIELDS = ('distortion', 'tilt', 'offset', 'focal')
OBSTACLE_FIELDS = ('id', 'x', 'y', 'theta', 'size_x', 'size_y', 'height', 'movable')


@dataclass(frozen=True)
class RobotStart:
    """Start pose of one robot."""

    id: int
    x: float
    y: float
    theta: float = 0.0
    servo_errors: float | tuple[tuple[int, float], ...] | None = None  # +-D drawn, or (channel, deg) pairs


@dataclass(frozen=True)
class Scenario:
    """A parsed scenario file."""

    name: str
    description: str = ''
    robots: tuple[RobotStart, ...] = ()
    obstacles: tuple[SimObstacle, ...] = ()
    goals: dict[int, tuple[float, float]] = field(default_factory=dict)
    path: str = ''
    camera: dict[str, Any] = field(default_factory=dict)  # CameraOptions fields the scenario sets

    def start_of(self, robot_id: int) -> RobotStart | None:
        """The start pose of ``robot_id``, or ``None`` when the scenario does not place it."""
        for r in self.robots:
            if r.id == robot_id:
                return r
        return None


# --------------------------------------------------------------------- helpers
def _num(where: str, data: dict, key: str, default: float | None = None, positive: bool = False) -> float:
    if key not in data:
        if default is None:
            raise ScenarioError(f'{where}: field {key!r} is missing')
        return default
    value = data[key]
    if not finite_number(value):
        raise ScenarioError(f'{where}: field {key!r} must be a finite number, not {shown(value)}')
    if positive and value <= 0:
        raise ScenarioError(f'{where}: field {key!r} must be > 0, not {shown(value)}')
    return float(value)


def _int(where: str, data: dict, key: str) -> int:
    value = data.get(key)
    if isinstance(value, bool) or not isinstance(value, int):
        raise ScenarioError(f'{where}: field {key!r} must be an integer, not {shown(value)}')
    return value


def _known(where: str, data: dict, fields: tuple[str, ...]) -> None:
    for key in data:
        if key not in fields:
            raise ScenarioError(f'{where}: field {shown(key)}: {unknown_field(key, fields)}')


def _load_yaml(path: Path) -> Any:
    try:
        return load_strict(path.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError) as err:
        raise ScenarioError(f'{path}: cannot read: {getattr(err, "strerror", None) or err}') from err
    except DuplicateKeyError as err:
        raise ScenarioError(f'{path}: {err}; YAML would keep the last') from err
    except yaml.YAMLError as err:
        raise ScenarioError(f'{path}: not valid YAML: {yaml_reason(err)}') from err


def _servo_errors(where: str, item: dict) -> float | tuple[tuple[int, float], ...] | None:
    """A robot entry's ``servo_errors_deg``: a number D (drawn in +-D) or ``{channel: degrees}``."""
    if 'servo_errors_deg' not in item:
        return None
    value = item['servo_errors_deg']
    where = f'{where}: field servo_errors_deg'
    if finite_number(value):
        if not 0.0 <= value <= MAX_SERVO_ERROR:
            raise ScenarioError(f'{where}: a number is the +- range in degrees, 0..{MAX_SERVO_ERROR:g}; '
                                f'not {shown(value)}')
        return float(value)
    if not isinstance(value, dict):
        raise ScenarioError(f'{where}: must be a number (+- degrees) or a mapping channel: degrees, '
                            f'not {shown(value)}')
    pairs = []
    for ch, deg in value.items():
        if isinstance(ch, bool) or not isinstance(ch, int) or not finite_number(deg) \
                or abs(deg) > MAX_SERVO_ERROR:
            raise ScenarioError(f'{where}: entry {shown(ch)}: {shown(deg)}: must be channel: degrees within '
                                f'+-{MAX_SERVO_ERROR:g}')
        pairs.append((ch, float(deg)))
    return tuple(pairs)


def _numbers(where: str, value: Any, counts: tuple[int, ...]) -> tuple[float, ...]:
    if finite_number(value):
        value = [value]
    if not isinstance(value, list) or len(value) not in counts or not all(finite_number(v) for v in value):
        raise ScenarioError(f'{where}: must be a list of {" or ".join(map(str, counts))} numbers, not {shown(value)}')
    return tuple(float(v) for v in value)


def _camera(path: str, section: Any) -> dict[str, Any]:
    """The scenario's ``camera`` section -> the CameraOptions fields it sets (checked as CameraOptions does)."""
    if section is None:
        return {}
    if not isinstance(section, dict):
        raise ScenarioError(f'{path}: field camera must be a mapping with {", ".join(CAMERA_FIELDS)}')
    _known(f'{path}: camera', section, CAMERA_FIELDS)
    out: dict[str, Any] = {}
    if 'distortion' in section:
        out['distortion'] = _numbers(f'{path}: camera.distortion', section['distortion'], (1, 2, 4, 5))
    if 'tilt' in section:
        tilt = (*_numbers(f'{path}: camera.tilt', section['tilt'], (1, 2, 3)), 0.0, 0.0)
        out.update(tilt_x=tilt[0], tilt_y=tilt[1], tilt_z=tilt[2])
    if 'offset' in section:
        out['offset'] = _numbers(f'{path}: camera.offset', section['offset'], (3,))
    if 'focal' in section:
        out['focal'] = _num(f'{path}: camera', section, 'focal', positive=True)
    try:
        CameraOptions(**out)
    except SimError as err:
        raise ScenarioError(f'{path}: camera: {err}') from err
    return out


# --------------------------------------------------------------------- scenario
def scenarios_dir() -> Path:
    """Folder of the shipped scenarios: the source tree's, else the installed share folder."""
    try:
        return data_dir(PACKAGE, 'scenarios')
    except ConfigError as err:
        raise ScenarioError(str(err)) from err


def scenario_names() -> list[str]:
    """Names of the shipped scenarios."""
    try:
        folder = scenarios_dir()
    except ScenarioError:
        return []
    return sorted(p.stem for p in folder.glob('*.yaml') if not p.stem.startswith('robots'))


def find_scenario(name_or_path: str) -> Path:
    """A scenario's file from a shipped name (``example1``) or a path."""
    p = Path(name_or_path)
    if p.suffix in ('.yaml', '.yml') or os.sep in name_or_path:
        if not p.is_file():
            raise ScenarioError(f'{name_or_path}: scenario file does not exist')
        return p
    folder = scenarios_dir()
    cand = folder / f'{name_or_path}.yaml'
    if not cand.is_file():
        raise ScenarioError(
            f'unknown scenario {name_or_path!r}; shipped scenarios: {", ".join(scenario_names()) or "none"}'
        )
    return cand


def load_scenario(name_or_path: str, arena: ArenaConfig | None = None) -> Scenario:
    """Parse a scenario by name or path; raises :class:`ScenarioError` naming file, field and reason."""
    arena = arena or ArenaConfig()
    path = find_scenario(name_or_path)
    data = _load_yaml(path)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ScenarioError(f'{path}: top level must be a mapping')
    _known(str(path), data, SCENARIO_FIELDS)
    name = str(data.get('name', path.stem))
    robots = []
    seen: set[int] = set()
    raw_robots = data.get('robots') or []
    if not isinstance(raw_robots, list):
        raise ScenarioError(f'{path}: field robots must be a list')
    for i, item in enumerate(raw_robots):
        where = f'{path}: robots[{i}]'
        if not isinstance(item, dict):
            raise ScenarioError(f'{where}: must be a mapping with id, x, y, theta')
        _known(where, item, ROBOT_FIELDS)
        rid = _int(where, item, 'id')
        if rid in seen:
            raise ScenarioError(f'{where}: robot id {rid} placed twice')
        seen.add(rid)
        x, y = _num(where, item, 'x'), _num(where, item, 'y')
        if not (0.0 < x < arena.length and 0.0 < y < arena.width):
            raise ScenarioError(f'{where}: ({x}, {y}) is outside the {arena.length} x {arena.width} m arena')
        robots.append(RobotStart(rid, x, y, _num(where, item, 'theta', 0.0), _servo_errors(where, item)))
    obstacles = []
    seen = set()
    raw_obs = data.get('obstacles') or []
    if not isinstance(raw_obs, list):
        raise ScenarioError(f'{path}: field obstacles must be a list')
    for i, item in enumerate(raw_obs):
        where = f'{path}: obstacles[{i}]'
        if not isinstance(item, dict):
            raise ScenarioError(f'{where}: must be a mapping')
        _known(where, item, OBSTACLE_FIELDS)
        oid = _int(where, item, 'id')
        if oid in seen:
            raise ScenarioError(f'{where}: obstacle id {oid} used twice')
        seen.add(oid)
        movable = item.get('movable', True)
        if not isinstance(movable, bool):
            raise ScenarioError(f'{where}: field movable must be true or false, not {shown(movable)}')
        obstacles.append(SimObstacle(
            oid, _num(where, item, 'x'), _num(where, item, 'y'), _num(where, item, 'theta', 0.0),
            _num(where, item, 'size_x', positive=True), _num(where, item, 'size_y', positive=True),
            height=_num(where, item, 'height', 0.06, positive=True), movable=movable,
        ))
    goals = {}
    raw_goals = data.get('goals') or {}
    if not isinstance(raw_goals, dict):
        raise ScenarioError(f'{path}: field goals must be a mapping robot id: [x, y]')
    for key, xy in raw_goals.items():
        if (isinstance(key, bool) or not isinstance(key, int) or not isinstance(xy, (list, tuple)) or len(xy) != 2
                or not all(finite_number(v) for v in xy)):
            raise ScenarioError(f'{path}: goals.{shown(key)}: must be robot id: [x, y], not {shown(xy)}')
        goals[key] = (float(xy[0]), float(xy[1]))
    return Scenario(name, str(data.get('description', '')).strip(), tuple(robots), tuple(obstacles), goals, str(path),
                    _camera(str(path), data.get('camera')))
