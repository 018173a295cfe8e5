"""Basic-move text files (no ROS): format, loader, writer, conversion to servo poses.

One file per (robot kind, primitive): ``moves/<kind>/<primitive>.txt`` with
primitive ``forward``, ``backward``, ``turn_left``, ``turn_right`` (one gait
cycle each) and ``stand`` (the STOP pose, one keyframe). ``smart-gait compile``
writes them from the gait model; they may be edited by hand.

Format (UTF-8 text, one statement per line; ``#`` starts a comment that runs to
the end of the line; blank lines are ignored; tokens separated by spaces)::

    kind robot4l              # optional; if present must match the folder's kind
    primitive forward         # optional; if present must match the file name
    units us                  # required: 'us' = servo pulse widths in microseconds,
                              #           'joint' = joint values (rad for hip/knee, m for ext)
    channels 0 1 2 3 4 5 6 7 8 9 10 11    # required, before the first keyframe; distinct
    80 1500 1623.5 1300 ...   # keyframe: duration in ms (> 0), then one value per channel

A keyframe means: send this pose now; the next keyframe starts ``duration``
ms later. Pulse widths are what the robot kind's calibration produces (the
bridge converts them back to joint values with the kind's calibration and then
to protocol units with the robot's own calibration, so per-robot calibration
overrides apply; out-of-range targets are clamped and reported).

Errors raise :class:`MoveFileError` with file, line and reason.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
import contextlib
from dataclasses import dataclass
import math
import os
from pathlib import Path

from smart_common.exceptions import CalibrationError, ConfigError, MoveFileError
from smart_common.paths import data_dir
from smart_common.robot_config import PACKAGE, RobotConfig, RobotDescription, load_description

UNITS = ('us', 'joint')
MOVE_NAMES = ('forward', 'backward', 'turn_left', 'turn_right', 'stand')


@dataclass(frozen=True)
class Keyframe:
    """A pose to send and how long (s) until the next keyframe."""

    duration: float
    values: tuple[float, ...]


@dataclass(frozen=True)
class BasicMove:
    """A parsed basic-move file."""

    kind: str | None
    primitive: str | None
    units: str
    channels: tuple[int, ...]
    keyframes: tuple[Keyframe, ...]
    source: str = ''

    @property
    def duration(self) -> float:
        """Total duration (s): the time of one gait cycle for a walking move."""
        return sum(k.duration for k in self.keyframes)


@dataclass(frozen=True)
class ServoPose:
    """A keyframe converted for one robot: channel -> value in protocol units."""

    duration: float
    values: dict[int, int]
    clamped: tuple[int, ...] = ()


def _number(tok: str, file: str, line: int, what: str) -> float:
    try:
        v = float(tok)
    except ValueError:
        raise MoveFileError(file, line, f'{what} {tok!r} is not a number') from None
    if not math.isfinite(v):
        raise MoveFileError(file, line, f'{what} {tok!r} is not finite')
    return v


def parse_move(text: str, file: str = '<string>', *, kind: str | None = None,
               primitive: str | None = None) -> BasicMove:
    """Parse basic-move text; ``kind``/``primitive`` are what the file's location says (checked if given)."""
    got_kind = got_prim = units = None
    channels: tuple[int, ...] | None = None
    frames: list[Keyframe] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        toks = raw.split('#', 1)[0].split()
        if not toks:
            continue
        head = toks[0]
        if head in ('kind', 'primitive', 'units'):
            if len(toks) != 2:
                raise MoveFileError(file, lineno, f"'{head}' takes exactly one value")
            if frames:
                raise MoveFileError(file, lineno, f"'{head}' must come before the first keyframe")
            val = toks[1]
            if head == 'kind':
                if kind is not None and val != kind:
                    raise MoveFileError(file, lineno, f'kind {val!r} does not match the folder ({kind!r})')
                got_kind = val
            elif head == 'primitive':
                if primitive is not None and val != primitive:
                    raise MoveFileError(file, lineno, f'primitive {val!r} does not match the file name ({primitive!r})')
                got_prim = val
            else:
                if val not in UNITS:
                    raise MoveFileError(file, lineno, f'units {val!r}; expected one of {UNITS}')
                units = val
        elif head == 'channels':
            if channels is not None:
                raise MoveFileError(file, lineno, "'channels' given twice")
            try:
                chans = tuple(int(t) for t in toks[1:])
            except ValueError:
                raise MoveFileError(file, lineno, 'channel numbers must be integers') from None
            if not chans or len(set(chans)) != len(chans) or min(chans) < 0:
                raise MoveFileError(file, lineno, 'channels must be distinct non-negative integers (at least one)')
            channels = chans
        elif head[0].isdigit() or head[0] in '.+-':
            if channels is None or units is None:
                raise MoveFileError(file, lineno, "keyframe before 'units' and 'channels'")
            if len(toks) != 1 + len(channels):
                raise MoveFileError(file, lineno, f'keyframe has {len(toks) - 1} values for {len(channels)} channels')
            dur = _number(head, file, lineno, 'duration')
            if not dur > 0:
                raise MoveFileError(file, lineno, f'duration must be > 0 ms, got {head}')
            vals = tuple(_number(t, file, lineno, f'value for channel {c}')
                         for t, c in zip(toks[1:], channels, strict=True))
            if units == 'us':
                for v, c in zip(vals, channels, strict=True):
                    if not 0 < v < 10000:
                        raise MoveFileError(file, lineno, f'pulse width {v} us for channel {c} is not plausible')
            frames.append(Keyframe(dur / 1000.0, vals))
        else:
            raise MoveFileError(file, lineno, f'unknown statement {head!r}')
    last = max(1, len(text.splitlines()))
    if units is None:
        raise MoveFileError(file, last, "missing 'units'")
    if channels is None:
        raise MoveFileError(file, last, "missing 'channels'")
    if not frames:
        raise MoveFileError(file, last, 'no keyframes')
    return BasicMove(got_kind or kind, got_prim or primitive, units, channels, tuple(frames), file)


def load_move(path: str | os.PathLike, *, kind: str | None = None, primitive: str | None = None) -> BasicMove:
    """Read and parse one basic-move file (MoveFileError on any problem)."""
    p = Path(path)
    try:
        text = p.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as err:
        raise MoveFileError(str(p), 0, f'cannot read: {err}') from err
    return parse_move(text, str(p), kind=kind, primitive=primitive)


def check_against(move: BasicMove, desc: RobotDescription) -> None:
    """MoveFileError unless the move drives exactly the description's channels."""
    if sorted(move.channels) != desc.channels():
        raise MoveFileError(move.source, 0, f'channels {list(move.channels)} differ from the {desc.kind} '
                                            f'description\'s {desc.channels()}')


def format_move(move: BasicMove, header: Iterable[str] = ()) -> str:
    """Text of a basic-move file (``header`` lines become comments)."""
    lines = [f'# {h}' if h else '#' for h in header]
    if move.kind:
        lines.append(f'kind {move.kind}')
    if move.primitive:
        lines.append(f'primitive {move.primitive}')
    lines.append(f'units {move.units}')
    lines.append('channels ' + ' '.join(str(c) for c in move.channels))
    lines.append('# duration_ms then one value per channel')
    fmt = '{:.2f}' if move.units == 'us' else '{:.6f}'
    for k in move.keyframes:
        lines.append(f'{k.duration * 1000:g} ' + ' '.join(fmt.format(v) for v in k.values))
    return '\n'.join(lines) + '\n'


def moves_dirs(extra: str | os.PathLike | None = None) -> list[Path]:
    """Where basic-move files are looked up, in order: ``extra``, then smart_common's ``moves/`` data folder."""
    out: list[Path] = [Path(extra)] if extra else []
    with contextlib.suppress(ConfigError):  # neither a source tree nor installed: only ``extra``
        out.append(data_dir(PACKAGE, 'moves'))
    return out


def find_move(kind: str, name: str, extra: str | os.PathLike | None = None) -> Path:
    """Path of ``<kind>/<name>.txt`` in the first of :func:`moves_dirs` that has it."""
    for d in moves_dirs(extra):
        p = d / kind / f'{name}.txt'
        if p.exists():
            return p
    raise MoveFileError(f'{kind}/{name}.txt', 0, f'not found in {[str(d) for d in moves_dirs(extra)]}')


def load_moves_for(kind: str, extra: str | os.PathLike | None = None,
                   names: Sequence[str] = MOVE_NAMES) -> dict[str, BasicMove]:
    """Every basic move of ``kind``, checked against its description."""
    desc = load_description(kind)
    out = {}
    for name in names:
        mv = load_move(find_move(kind, name, extra), kind=kind, primitive=name)
        check_against(mv, desc)
        out[name] = mv
    return out


def to_servo_poses(move: BasicMove, robot: RobotConfig, kind_desc: RobotDescription | None = None) -> list[ServoPose]:
    """The move's keyframes in ``robot``'s protocol units (clamped through the robot's calibration).

    ``kind_desc`` is the kind's shipped description (its calibration turns
    'us' files back into joint values); by default it is loaded.
    """
    kind_cal = (kind_desc or load_description(robot.kind)).calibration
    cal = robot.description.calibration
    out = []
    for k in move.keyframes:
        vals: dict[int, int] = {}
        clamped = []
        for c, v in zip(move.channels, k.values, strict=True):
            try:
                q = kind_cal.pulse_to_joint(c, v) if move.units == 'us' else v
                t = cal.joint_to_servo(c, q, robot.protocol)
            except CalibrationError as err:
                raise MoveFileError(move.source, 0, str(err)) from err
            vals[c] = t.value
            if t.clamped:
                clamped.append(c)
        out.append(ServoPose(k.duration, vals, tuple(clamped)))
    return out
