"""The camera pose file: where the camera is and how it is turned, in the arena frame (numpy, PyYAML; no ROS).

Written by vision when ``smart calibrate pose`` calls its ``~/calibrate``
service (``solvePnP`` on the corner markers' corners with the lens
intrinsics), read by vision at start and by the bring-up commands::

    position: [1.002, 0.751, 2.049]     # m, arena frame: the camera's optical centre
    rotation: [[...], [...], [...]]      # camera -> arena (OpenCV camera axes: x right, y down, z forward)
    rpy_deg: [-3.0, 2.0, 0.0]            # for people: roll, pitch, yaw (below)
    reprojection_px: 0.12                # RMS over every corner-marker corner used
    markers: [46, 47, 48, 49]
    intrinsics_file: camera_info.yaml    # the lens the pose was computed with
    created: '2026-12-25T14:20:34+0000'

``rpy_deg`` is the turn from a camera looking plumb down with its image x
along arena +x (camera axes x, y, z = arena x, -y, -z: :data:`PLUMB`):
``rotation = Rz(yaw) Ry(pitch) Rx(roll) @ PLUMB``, each about the arena's
own axis, so a small roll tips the view along arena y and a small pitch
along arena x. When given it must agree with ``rotation`` (a hand-edited
angle that no longer matches is refused, naming both).

::

    pose = read_camera_pose(path)        # CameraPose; ConfigError(file, field, reason) on a bad file
    write_camera_pose(pose, path)        # checked, written beside and renamed
    rpy_of(rotation) / rotation_of(roll, pitch, yaw)   # degrees
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
import math
import os
from pathlib import Path
import time
from typing import Any

import numpy as np
import yaml

from smart_common.exceptions import ConfigError
from smart_common.text import shown
from smart_common.yamlfile import check_fields, finite_number, read_yaml

#: Camera -> arena rotation of a camera looking plumb down, image x along arena +x.
PLUMB = np.diag([1.0, -1.0, -1.0])
KEYS = ('position', 'rotation', 'rpy_deg', 'reprojection_px', 'markers', 'intrinsics_file', 'created')
ORTHONORMAL_TOLERANCE = 1e-4  # |R^T R - I| allowed: rotations written with a few digits fewer
RPY_TOLERANCE_DEG = 0.01  # rpy_deg and rotation may differ by rounding only


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotation_of(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Camera -> arena rotation of the angles (degrees): ``Rz(yaw) Ry(pitch) Rx(roll) @ PLUMB``."""
    return _rz(math.radians(yaw)) @ _ry(math.radians(pitch)) @ _rx(math.radians(roll)) @ PLUMB


def rpy_of(rotation: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in degrees of a camera -> arena rotation (the inverse of :func:`rotation_of`)."""
    rel = np.asarray(rotation, dtype=np.float64) @ PLUMB.T
    pitch = math.degrees(math.asin(float(np.clip(-rel[2, 0], -1.0, 1.0))))
    roll = math.degrees(math.atan2(rel[2, 1], rel[2, 2]))
    yaw = math.degrees(math.atan2(rel[1, 0], rel[0, 0]))
    return (roll, pitch, yaw)


def angle_between(a: np.ndarray, b: np.ndarray) -> float:
    """The angle (degrees) of the rotation that turns ``a`` into ``b``."""
    rel = np.asarray(a, dtype=np.float64).T @ np.asarray(b, dtype=np.float64)
    return math.degrees(math.acos(float(np.clip((np.trace(rel) - 1.0) / 2.0, -1.0, 1.0))))


def tilt_deg(rotation: np.ndarray) -> float:
    """Angle (degrees) between the optical axis and straight down (0: the camera looks plumb down)."""
    axis = np.asarray(rotation, dtype=np.float64) @ np.array([0.0, 0.0, 1.0])
    return math.degrees(math.acos(float(np.clip(-axis[2], -1.0, 1.0))))


@dataclass(frozen=True, eq=False)
class CameraPose:
    """A camera's optical centre (m) and rotation camera -> arena, with how well it fitted."""

    position: tuple[float, float, float]
    rotation: np.ndarray  # (3, 3) camera -> arena
    reprojection_px: float | None = None
    markers: tuple[int, ...] = ()
    intrinsics_file: str = ''
    created: str = ''
    source: str = field(default='', compare=False)  # the file it was read from

    @property
    def rpy_deg(self) -> tuple[float, float, float]:
        """(roll, pitch, yaw) in degrees (module docstring)."""
        return rpy_of(self.rotation)

    @property
    def tilt_deg(self) -> float:
        """Angle between the optical axis and straight down, degrees."""
        return tilt_deg(self.rotation)

    def to_dict(self) -> dict[str, Any]:
        """The pose file's mapping."""
        out: dict[str, Any] = {
            'position': [float(v) for v in self.position],
            'rotation': [[float(v) for v in row] for row in np.asarray(self.rotation, dtype=np.float64)],
            'rpy_deg': [round(v, 4) for v in self.rpy_deg],
        }
        if self.reprojection_px is not None:
            out['reprojection_px'] = float(self.reprojection_px)
        out['markers'] = [int(m) for m in self.markers]
        out['intrinsics_file'] = str(self.intrinsics_file)
        out['created'] = self.created
        return out


def _numbers(file: str, name: str, value: Any, n: int) -> list[float]:
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != n:
        raise ConfigError(file, name, f'expected a list of {n} numbers, got {shown(value)}')
    for i, v in enumerate(value):
        if not finite_number(v):
            raise ConfigError(file, f'{name}[{i}]', f'must be a finite number, got {shown(v)}')
    return [float(v) for v in value]


def _rotation(file: str, value: Any) -> np.ndarray:
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != 3:
        raise ConfigError(file, 'rotation', f'expected 3 rows of 3 numbers, got {shown(value)}')
    r = np.array([_numbers(file, f'rotation[{i}]', row, 3) for i, row in enumerate(value)])
    off = float(np.abs(r.T @ r - np.eye(3)).max())
    if off > ORTHONORMAL_TOLERANCE or np.linalg.det(r) <= 0:
        raise ConfigError(file, 'rotation', f'not a rotation matrix (orthonormal, determinant +1): R^T R differs '
                                            f'from I by {off:.2g}, det {np.linalg.det(r):.4f}')
    return r


def parse_camera_pose(doc: Any, file: str = '<camera_pose>') -> CameraPose:
    """Check the parsed YAML of a camera pose file; ConfigError(file, field, reason) on bad input."""
    if not isinstance(doc, Mapping):
        raise ConfigError(file, '-', f'expected a camera pose mapping (position, rotation), got {shown(doc)}')
    check_fields(file, doc, KEYS)
    for name in ('position', 'rotation'):
        if name not in doc:
            raise ConfigError(file, name, 'missing')
    position = _numbers(file, 'position', doc['position'], 3)
    if not position[2] > 0:
        raise ConfigError(file, 'position[2]', f'the camera must be above the floor (z > 0), got {position[2]:g}')
    rotation = _rotation(file, doc['rotation'])
    if doc.get('rpy_deg') is not None:
        given = _numbers(file, 'rpy_deg', doc['rpy_deg'], 3)
        if angle_between(rotation_of(*given), rotation) > RPY_TOLERANCE_DEG:
            implied = ', '.join(f'{v:.3f}' for v in rpy_of(rotation))
            raise ConfigError(file, 'rpy_deg', f'{given} does not match rotation, which gives [{implied}]: '
                                               'edit both or neither')
    err = doc.get('reprojection_px')
    if err is not None and (not finite_number(err) or err < 0):
        raise ConfigError(file, 'reprojection_px', f'must be a number >= 0, got {shown(err)}')
    markers = doc.get('markers') or []
    if not isinstance(markers, list) or any(isinstance(m, bool) or not isinstance(m, int) for m in markers):
        raise ConfigError(file, 'markers', f'expected a list of marker ids, got {shown(markers)}')
    intrinsics = doc.get('intrinsics_file', '')
    if not isinstance(intrinsics, str):
        raise ConfigError(file, 'intrinsics_file', f'must be a path (text), got {shown(intrinsics)}')
    return CameraPose(tuple(position), rotation, None if err is None else float(err),  # type: ignore[arg-type]
                      tuple(markers), intrinsics, str(doc.get('created') or ''), file)


def read_camera_pose(path: str | os.PathLike) -> CameraPose:
    """Read and check a camera pose file; ConfigError(file, field, reason) when it is not one."""
    return parse_camera_pose(read_yaml(path), str(path))


def write_camera_pose(pose: CameraPose, path: str | os.PathLike) -> None:
    """Write ``pose`` (checked first; ``created`` now when it has none), beside and renamed. OSError if it cannot."""
    doc = pose.to_dict()
    if not doc['created']:
        doc['created'] = time.strftime('%Y-%m-%dT%H:%M:%S%z')
    path = Path(path)
    parse_camera_pose(doc, str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f'.{path.name}.{os.getpid()}.tmp')
    tmp.write_text('# Camera pose in the arena frame from the corner markers (docs/vision.md)\n'
                   + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None), encoding='utf-8')
    tmp.replace(path)
