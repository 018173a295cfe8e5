"""Robots YAML and robot descriptions (no ROS).

API (the contract other packages code against)::

    cfg = load_robots(path)              # RobotsConfig; ConfigError(file, field, reason) on bad input
    cfg.robots                           # list[RobotConfig], in file order
    cfg.by_id(2)                         # RobotConfig, or None for an unknown id
    cfg.require(2)                       # RobotConfig, or ConfigError for an unknown id
    r.id, r.kind, r.marker_id, r.serial_url, r.baud, r.protocol, r.at_script, r.description
    d = r.description                    # RobotDescription (shared by all robots of a kind,
                                         # with this robot's calibration overrides applied)
    d.kind, d.body_radius, d.body_height, d.footprint_radius, d.marker_size, d.marker_height
    d.legs                               # tuple[LegDescription, ...]: name, mount, yaw (rad), l1, l2, l3,
                                         #   channels {'hip','knee','ext'} -> servo channel, .kinematics (Leg)
    d.calibration                        # calibration.Calibration (per channel)
    d.gait                               # GaitParams
    d.channels()                         # all servo channels, ascending
    load_description(kind_or_path)       # RobotDescription from config/<kind>.yaml

The robots YAML (``config/robots.yaml``)::

    robots:
      - id: 1                  # 1..45, unique (the legacy gateway reaches 1..9)
        kind: robot4l          # a description in smart_common's kinds/<kind>.yaml
        marker_id: 1           # ArUco DICT_4X4_50 id, 0..45, unique
        serial_url: socket://127.0.0.1:7001   # anything serial.serial_for_url opens
        baud: 9600
        protocol: pololu       # mini_ssc | pololu | maestro
        at_script: []          # optional: lines sent (each + CR) when the link opens
        calibration:           # optional: per-channel overrides for this robot
          4: {neutral_us: 1490}

Robot description files: see ``config/robot4l.yaml`` and docs/robot_model.md.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
import math
import os
from pathlib import Path
from typing import Any

from smart_common import protocols
from smart_common.calibration import Calibration, ChannelCalibration
from smart_common.exceptions import ConfigError
from smart_common.kinematics import CONFIGURATIONS, JOINT_NAMES, Leg
from smart_common.paths import data_dir
from smart_common.text import shown
from smart_common.yamlfile import check_fields, finite_number, read_yaml

KINDS = ('robot4l', 'robot3l')
MAX_ROBOT_ID = 45  # robot ids 1-45 on ROS interfaces (DESIGN.md); marker ids 46-49 are the arena corners
PACKAGE = 'smart_common'


# ------------------------------------------------------------ dataclasses
@dataclass(frozen=True)
class GaitParams:
    """Gait parameters of a robot kind (see docs/robot_model.md)."""

    cycle_time: float
    keyframes_per_cycle: int
    step_length: float
    turn_angle: float
    lift_height: float
    swing_fraction: float
    phase_order: tuple[str, ...]
    stand_reach: float
    knee: str = 'forward'
    start_phase: float = 0.0


@dataclass(frozen=True)
class LegDescription:
    """One leg: name, hip mount (body frame, m), yaw (rad), link lengths, limits, servo channels."""

    name: str
    mount: tuple[float, float, float]
    yaw: float
    l1: float
    l2: float
    l3: float
    limits: tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
    channels: Mapping[str, int]

    @property
    def kinematics(self) -> Leg:
        """The leg as a :class:`smart_common.kinematics.Leg`."""
        return Leg(self.l1, self.l2, self.l3, self.limits, self.mount, self.yaw, name=self.name)


@dataclass(frozen=True)
class RobotDescription:
    """Geometry, servo map and calibration, gait of one robot kind."""

    kind: str
    body_radius: float
    body_height: float
    footprint_radius: float
    marker_size: float
    marker_height: float
    marker_quiet_zone: float
    legs: tuple[LegDescription, ...]
    calibration: Calibration
    gait: GaitParams
    source: str = ''

    def channels(self) -> list[int]:
        """Every servo channel of the robot, ascending."""
        return sorted(c for leg in self.legs for c in leg.channels.values())

    def leg_models(self) -> list[Leg]:
        """Kinematic models of the legs, in description order."""
        return [leg.kinematics for leg in self.legs]

    def leg(self, name: str) -> LegDescription:
        """The leg called ``name``; ConfigError if there is none."""
        for leg in self.legs:
            if leg.name == name:
                return leg
        raise ConfigError(self.source, 'legs', f'no leg named {name!r}')


@dataclass(frozen=True)
class RobotConfig:
    """One robot of the robots YAML."""

    id: int
    kind: str
    marker_id: int
    serial_url: str
    baud: int
    protocol: str
    at_script: tuple[str, ...]
    description: RobotDescription


@dataclass(frozen=True)
class RobotsConfig:
    """Every robot of a robots YAML."""

    robots: list[RobotConfig]
    source: str = ''
    _index: dict[int, RobotConfig] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self._index.update({r.id: r for r in self.robots})

    def by_id(self, robot_id: int) -> RobotConfig | None:
        """The robot with ``robot_id``, or None."""
        return self._index.get(int(robot_id))

    def require(self, robot_id: int) -> RobotConfig:
        """The robot with ``robot_id``; ConfigError naming the file when it is unknown."""
        r = self.by_id(robot_id)
        if r is None:
            raise ConfigError(self.source, 'robots', f'no robot with id {robot_id}')
        return r

    @property
    def ids(self) -> list[int]:
        return [r.id for r in self.robots]


# ---------------------------------------------------------------- parsing
class _Reader:
    """Typed field access with ConfigError(file, field, reason)."""

    def __init__(self, file: str) -> None:
        self.file = file

    def fail(self, path: str, reason: str) -> ConfigError:
        return ConfigError(self.file, path, reason)

    def mapping(self, value: Any, path: str) -> dict:
        if not isinstance(value, dict):
            raise self.fail(path, f'expected a mapping, got {type(value).__name__}')
        return value

    def known(self, m: dict, keys: tuple[str, ...], path: str) -> None:
        """Refuse a key outside ``keys`` (a typo would otherwise fall back to a default without a word)."""
        check_fields(self.file, m, keys, path)

    def get(self, m: dict, key: str, path: str, default: Any = ...) -> Any:
        if key not in m:
            if default is ...:
                raise self.fail(f'{path}.{key}' if path else key, 'missing')
            return default
        return m[key]

    def number(self, m: dict, key: str, path: str, *, default: Any = ..., lo: float | None = None,
               hi: float | None = None, positive: bool = False) -> float:
        v = self.get(m, key, path, default)
        where = f'{path}.{key}' if path else key
        if not finite_number(v):
            raise self.fail(where, f'expected a number, got {shown(v)}')
        if positive and not v > 0:
            raise self.fail(where, f'must be > 0, got {shown(v)}')
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise self.fail(where, f'{shown(v)} outside [{lo}, {hi}]')
        return float(v)

    def integer(self, m: dict, key: str, path: str, *, default: Any = ..., lo: int | None = None,
                hi: int | None = None) -> int:
        v = self.get(m, key, path, default)
        where = f'{path}.{key}' if path else key
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.fail(where, f'expected an integer, got {shown(v)}')
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise self.fail(where, f'{shown(v)} outside {lo}..{hi}')
        return v

    def string(self, m: dict, key: str, path: str, default: Any = ...) -> str:
        v = self.get(m, key, path, default)
        if not isinstance(v, str) or not v:
            raise self.fail(f'{path}.{key}' if path else key, f'expected a non-empty string, got {shown(v)}')
        return v

    def vector(self, m: dict, key: str, path: str, n: int) -> tuple[float, ...]:
        v = self.get(m, key, path)
        where = f'{path}.{key}' if path else key
        if (not isinstance(v, list) or len(v) != n
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)):
            raise self.fail(where, f'expected a list of {n} numbers, got {shown(v)}')
        return tuple(float(x) for x in v)


_CAL_KEYS = ('neutral_us', 'scale', 'direction', 'zero', 'min_us', 'max_us')


def _channel_cal(rd: _Reader, base: dict, over: Any, path: str, channel: int, joint: str) -> ChannelCalibration:
    merged = dict(base)
    if over is not None:
        over = rd.mapping(over, path)
        for k in over:
            if k not in _CAL_KEYS:
                raise rd.fail(f'{path}.{k}', f'unknown calibration field; expected one of {_CAL_KEYS}')
        merged.update(over)
    vals = {k: rd.number(merged, k, path) for k in _CAL_KEYS}
    if vals['direction'] not in (1.0, -1.0):
        raise rd.fail(f'{path}.direction', f'must be 1 or -1, got {vals["direction"]}')
    if not vals['scale'] > 0:
        raise rd.fail(f'{path}.scale', f'must be > 0, got {vals["scale"]}')
    if not vals['min_us'] < vals['max_us']:
        raise rd.fail(f'{path}.min_us', f'must be below max_us ({vals["min_us"]} >= {vals["max_us"]})')
    return ChannelCalibration(channel, joint, vals['neutral_us'], vals['scale'], int(vals['direction']),
                              vals['zero'], vals['min_us'], vals['max_us'])


_DEFAULT_LIMITS = ((-math.pi / 3, math.pi / 3), (-math.pi / 3, math.pi / 3), (0.0, 0.10))  # q1, q2 (rad), q3 (m)


def _parse_limits(rd: _Reader, top: dict) -> tuple[tuple[float, float], ...]:
    """``joint_limits``: (lo, hi) per joint, the paper's ranges where the file gives none."""
    lim = rd.mapping(rd.get(top, 'joint_limits', '', {}), 'joint_limits')
    rd.known(lim, JOINT_NAMES, 'joint_limits')
    limits = []
    for j, default in zip(JOINT_NAMES, _DEFAULT_LIMITS, strict=True):
        if j in lim:
            lo, hi = rd.vector(lim, j, 'joint_limits', 2)
            if not lo < hi:
                raise rd.fail(f'joint_limits.{j}', f'lower limit {lo} must be below upper {hi}')
            limits.append((lo, hi))
        else:
            limits.append(default)
    return tuple(limits)


def _parse_legs(rd: _Reader, top: dict, limits: tuple) -> tuple[list[LegDescription], dict[int, str]]:
    """``legs`` (link lengths from ``leg_geometry`` where a leg has none); also channel → ``'<leg>.<joint>'``."""
    geo = rd.mapping(rd.get(top, 'leg_geometry', '', {}), 'leg_geometry')
    rd.known(geo, ('l1', 'l2', 'l3'), 'leg_geometry')
    legs_raw = rd.get(top, 'legs', '')
    if not isinstance(legs_raw, list) or not legs_raw:
        raise rd.fail('legs', 'expected a non-empty list of legs')
    legs: list[LegDescription] = []
    used: dict[int, str] = {}
    for i, raw in enumerate(legs_raw):
        p = f'legs[{i}]'
        m = rd.mapping(raw, p)
        rd.known(m, ('name', 'mount', 'yaw_deg', 'l1', 'l2', 'l3', 'channels'), p)
        name = rd.string(m, 'name', p)
        if any(leg.name == name for leg in legs):
            raise rd.fail(f'{p}.name', f'duplicate leg name {name!r}')
        mount = rd.vector(m, 'mount', p, 3)
        yaw = math.radians(rd.number(m, 'yaw_deg', p))
        lengths = {}
        for k in ('l1', 'l2', 'l3'):
            src = m if k in m else geo
            lengths[k] = rd.number(src, k, p if k in m else 'leg_geometry', positive=(k != 'l2'), lo=0.0)
        ch = rd.mapping(rd.get(m, 'channels', p), f'{p}.channels')
        rd.known(ch, JOINT_NAMES, f'{p}.channels')
        channels = {}
        for j in JOINT_NAMES:
            c = rd.integer(ch, j, f'{p}.channels', lo=0, hi=protocols.MINI_SSC_MAX_CHANNEL)
            if c in used:
                raise rd.fail(f'{p}.channels.{j}', f'channel {c} already used by {used[c]}')
            used[c] = f'{name}.{j}'
            channels[j] = c
        legs.append(LegDescription(name, mount, yaw, lengths['l1'], lengths['l2'], lengths['l3'], limits, channels))
    return legs, used


def _parse_calibration(rd: _Reader, top: dict, used: dict[int, str], overrides: Any, override_file: str,
                       override_path: str) -> Calibration:
    """Every used channel's calibration, in three layers that each may set any field of a channel.

    The kind's ``calibration.defaults`` per joint type (hip, knee, ext), then its
    ``calibration.channels`` per channel, then the robot's own ``overrides`` (the
    robots file's ``calibration:``; errors name that file and ``override_path``).
    """
    cal = rd.mapping(rd.get(top, 'calibration', ''), 'calibration')
    rd.known(cal, ('defaults', 'channels'), 'calibration')
    defaults = rd.mapping(rd.get(cal, 'defaults', 'calibration'), 'calibration.defaults')
    rd.known(defaults, JOINT_NAMES, 'calibration.defaults')
    per = rd.mapping(rd.get(cal, 'channels', 'calibration', {}) or {}, 'calibration.channels')
    for c in per:
        if c not in used:
            raise rd.fail(f'calibration.channels.{c}', 'no leg joint uses this channel')
    ovr = {}
    ord_ = _Reader(override_file or rd.file)
    if overrides is not None:
        ovr = ord_.mapping(overrides, override_path)
        for c in ovr:
            if c not in used:
                raise ord_.fail(f'{override_path}.{c}', 'no leg joint of this robot uses this channel')
    chan_cals: dict[int, ChannelCalibration] = {}
    for c, joint in used.items():
        jt = joint.split('.')[-1]
        base = rd.mapping(rd.get(defaults, jt, 'calibration.defaults'), f'calibration.defaults.{jt}')
        rd.known(base, _CAL_KEYS, f'calibration.defaults.{jt}')
        cc = _channel_cal(rd, base, per.get(c), f'calibration.channels.{c}', c, joint)
        if c in ovr:
            cc = _channel_cal(ord_, {k: getattr(cc, k) for k in _CAL_KEYS}, ovr[c], f'{override_path}.{c}', c, joint)
        chan_cals[c] = cc
    return Calibration(chan_cals)


def _parse_gait(rd: _Reader, top: dict, legs: list[LegDescription]) -> GaitParams:
    """``gait``: timing, stroke and the swing order (every leg once)."""
    g = rd.mapping(rd.get(top, 'gait', ''), 'gait')
    rd.known(g, GAIT_FIELDS, 'gait')
    order = rd.get(g, 'phase_order', 'gait')
    names = [leg.name for leg in legs]
    if not isinstance(order, list) or sorted(order) != sorted(names):
        raise rd.fail('gait.phase_order', f'must list every leg once ({names}), got {order!r}')
    knee = rd.string(g, 'knee', 'gait', 'forward')
    if knee not in CONFIGURATIONS:
        raise rd.fail('gait.knee', f'expected one of {CONFIGURATIONS}, got {knee!r}')
    return GaitParams(
        cycle_time=rd.number(g, 'cycle_time', 'gait', positive=True),
        keyframes_per_cycle=rd.integer(g, 'keyframes_per_cycle', 'gait', lo=4, hi=1000),
        step_length=rd.number(g, 'step_length', 'gait', lo=0.0, hi=0.5),
        turn_angle=rd.number(g, 'turn_angle', 'gait', lo=0.0, hi=math.pi / 2),
        lift_height=rd.number(g, 'lift_height', 'gait', positive=True, hi=0.1),
        swing_fraction=rd.number(g, 'swing_fraction', 'gait', lo=0.05, hi=1.0 / len(legs)),
        phase_order=tuple(order),
        stand_reach=rd.number(g, 'stand_reach', 'gait', positive=True),
        knee=knee,
        start_phase=rd.number(g, 'start_phase', 'gait', default=0.0, lo=0.0, hi=1.0),
    )


def _parse_description(data: Any, file: str, overrides: Any = None, override_file: str = '',
                       override_path: str = '') -> RobotDescription:
    rd = _Reader(file)
    top = rd.mapping(data, '-')
    rd.known(top, DESCRIPTION_FIELDS, '')
    kind = rd.string(top, 'kind', '')
    legs, used = _parse_legs(rd, top, _parse_limits(rd, top))
    calibration = _parse_calibration(rd, top, used, overrides, override_file, override_path)
    gait = _parse_gait(rd, top, legs)
    return RobotDescription(
        kind=kind,
        body_radius=rd.number(top, 'body_radius', '', positive=True),
        body_height=rd.number(top, 'body_height', '', positive=True),
        footprint_radius=rd.number(top, 'footprint_radius', '', positive=True),
        marker_size=rd.number(top, 'marker_size', '', positive=True),
        marker_height=rd.number(top, 'marker_height', '', positive=True),
        marker_quiet_zone=rd.number(top, 'marker_quiet_zone', '', default=0.0, lo=0.0),
        legs=tuple(legs),
        calibration=calibration,
        gait=gait,
        source=file,
    )


def description_file(kind: str) -> Path:
    """Path of the shipped description of ``kind`` (smart_common's ``kinds/<kind>.yaml``)."""
    return data_dir(PACKAGE, 'kinds') / f'{kind}.yaml'


def load_description(kind_or_path: str | os.PathLike, *, overrides: Any = None, override_file: str = '',
                     override_path: str = '') -> RobotDescription:
    """A robot description by kind name (``robot4l``) or YAML path."""
    s = str(kind_or_path)
    path = Path(s) if (s.endswith(('.yaml', '.yml')) or os.sep in s) else description_file(s)
    if not path.exists():
        raise ConfigError(str(path), 'kind', f'no robot description {s!r} (known kinds: {", ".join(KINDS)})')
    return _parse_description(read_yaml(path), str(path), overrides, override_file, override_path)


DESCRIPTION_FIELDS = ('kind', 'body_radius', 'body_height', 'footprint_radius', 'marker_size', 'marker_height',
                      'marker_quiet_zone', 'leg_geometry', 'joint_limits', 'legs', 'calibration', 'gait')
GAIT_FIELDS = ('cycle_time', 'keyframes_per_cycle', 'step_length', 'turn_angle', 'lift_height', 'swing_fraction',
               'phase_order', 'stand_reach', 'knee', 'start_phase')
ROBOT_FIELDS = ('id', 'kind', 'marker_id', 'serial_url', 'baud', 'protocol', 'at_script', 'calibration')


def load_robots(path: str | os.PathLike) -> RobotsConfig:
    """Read and validate a robots YAML; ConfigError(file, field, reason) on any problem."""
    path = Path(path)
    file = str(path)
    rd = _Reader(file)
    data = read_yaml(path)
    top = rd.mapping(data, '-')
    rd.known(top, ('robots',), '-')
    raw = rd.get(top, 'robots', '')
    if not isinstance(raw, list) or not raw:
        raise rd.fail('robots', 'expected a non-empty list of robots')
    robots: list[RobotConfig] = []
    cache: dict[str, RobotDescription] = {}
    for i, entry in enumerate(raw):
        p = f'robots[{i}]'
        m = rd.mapping(entry, p)
        rd.known(m, ROBOT_FIELDS, p)
        rid = rd.integer(m, 'id', p, lo=1, hi=MAX_ROBOT_ID)
        if any(r.id == rid for r in robots):
            raise rd.fail(f'{p}.id', f'duplicate robot id {rid}')
        kind = rd.string(m, 'kind', p)
        if kind not in KINDS:
            raise rd.fail(f'{p}.kind', f'unknown kind {kind!r}; expected one of {KINDS}')
        marker = rd.integer(m, 'marker_id', p, default=rid, lo=0, hi=45)
        if any(r.marker_id == marker for r in robots):
            raise rd.fail(f'{p}.marker_id', f'marker id {marker} already used')
        url = rd.string(m, 'serial_url', p)
        baud = rd.integer(m, 'baud', p, default=9600, lo=300, hi=4_000_000)
        proto = rd.string(m, 'protocol', p, 'pololu')
        if proto not in protocols.PROTOCOLS:
            raise rd.fail(f'{p}.protocol', f'unknown protocol {proto!r}; expected one of {protocols.PROTOCOLS}')
        at = rd.get(m, 'at_script', p, [])
        if at is None:
            at = []
        if not isinstance(at, list) or not all(isinstance(x, str) for x in at):
            raise rd.fail(f'{p}.at_script', 'expected a list of strings (one AT command per line)')
        over = m.get('calibration')
        try:
            if over is None:
                desc = cache.get(kind) or load_description(kind)
                cache[kind] = desc
            else:
                desc = load_description(kind, overrides=over, override_file=file, override_path=f'{p}.calibration')
        except ConfigError as err:
            if err.file == file:
                raise
            raise ConfigError(err.file, err.field, f'{err.reason} (description of {p}, kind {kind})') from err
        if desc.kind != kind:
            raise rd.fail(f'{p}.kind', f'description file says kind {desc.kind!r}')
        if proto == 'maestro' and max(desc.channels()) >= protocols.MAESTRO_CHANNELS:
            raise rd.fail(f'{p}.protocol', f'maestro has {protocols.MAESTRO_CHANNELS} channels')
        robots.append(RobotConfig(rid, kind, marker, url, baud, proto, tuple(at), desc))
    return RobotsConfig(robots, file)
