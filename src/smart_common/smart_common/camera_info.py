"""Lens intrinsics files: ROS ``camera_info`` YAML, read, checked and written (numpy and PyYAML, no ROS).

The format of ROS ``camera_calibration_parsers`` (what ``camera_calibration``
writes and ``camera_info_manager`` reads), plus four keys of our own::

    image_width: 1280
    image_height: 720
    camera_name: camera
    camera_matrix: {rows: 3, cols: 3, data: [fx, 0, cx, 0, fy, cy, 0, 0, 1]}
    distortion_model: plumb_bob            # k1 k2 p1 p2 k3; rational_polynomial: 8 numbers
    distortion_coefficients: {rows: 1, cols: 5, data: [k1, k2, p1, p2, k3]}
    rectification_matrix: {rows: 3, cols: 3, data: [1, 0, 0, 0, 1, 0, 0, 0, 1]}
    projection_matrix: {rows: 3, cols: 4, data: [fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1, 0]}
    rms_reprojection_px: 0.21              # ours: the calibration's RMS reprojection error
    views: 32                              # ours: images it used
    coverage: {x: 0.93, y: 0.88, size: 0.71, skew: 0.52}   # ours: how much of the image they covered
    created: '2026-12-25T14:20:34+0000'    # ours: ISO time

One reader and writer for the product (``smart calibrate lens`` writes through
:func:`write_camera_info`, vision reads with :func:`read_camera_info`)::

    info = read_camera_info(path)          # CameraInfo; ConfigError(file, field, reason) on a bad file
    info = parse_camera_info(doc, file)    # from already parsed YAML
    info = CameraInfo.of(k, dist, (w, h))  # from OpenCV's camera matrix and coefficients
    write_camera_info(info, path)          # checked, then written beside and renamed (never half a file)

A file that is not one names the field and the reason: a matrix of the wrong
size, a number that is not finite, a focal length that is not positive, a
principal point outside the image, a distortion model other than the two
above or coefficients that do not match it, an unknown key.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
import os
from pathlib import Path
import time
from typing import Any

import numpy as np
import yaml

from smart_common.exceptions import ConfigError
from smart_common.text import shown
from smart_common.yamlfile import check_fields, finite_number, read_yaml

#: Distortion models and how many coefficients each has (OpenCV's order).
DISTORTION_MODELS = {'plumb_bob': 5, 'rational_polynomial': 8}
#: The keys of camera_calibration_parsers' YAML.
ROS_KEYS = ('image_width', 'image_height', 'camera_name', 'camera_matrix', 'distortion_model',
            'distortion_coefficients', 'rectification_matrix', 'projection_matrix')
#: Our own keys (bringup.md).
OWN_KEYS = ('rms_reprojection_px', 'views', 'coverage', 'created')
_MATRIX_KEYS = ('rows', 'cols', 'data')


@dataclass(frozen=True, eq=False)
class CameraInfo:
    """A camera's lens model and image size, as in a camera_info file (arrays are float64 copies)."""

    image_width: int
    image_height: int
    camera_matrix: np.ndarray  # (3, 3)
    distortion_model: str
    distortion_coefficients: np.ndarray  # (5,) plumb_bob or (8,) rational_polynomial
    camera_name: str = 'camera'
    rectification_matrix: np.ndarray = field(default_factory=lambda: np.eye(3))
    projection_matrix: np.ndarray | None = None  # (3, 4); None: [K | 0]
    rms_reprojection_px: float | None = None
    views: int | None = None
    coverage: Mapping[str, float] = field(default_factory=dict)
    created: str = ''
    source: str = ''  # the file it was read from ('' when built in Python)

    @classmethod
    def of(cls, camera_matrix: Any, dist_coeffs: Any, image_size: tuple[int, int], **extra: Any) -> CameraInfo:
        """From OpenCV's camera matrix and distortion coefficients (4, 5 or 8 numbers), checked.

        Four coefficients (k1 k2 p1 p2) are plumb_bob with k3 = 0; ``extra``: the other fields.
        """
        d = np.asarray(dist_coeffs, dtype=np.float64).ravel()
        if d.size == 4:
            d = np.append(d, 0.0)
        model = next((name for name, n in DISTORTION_MODELS.items() if n == d.size), None)
        if model is None:
            raise ConfigError('<camera_info>', 'distortion_coefficients',
                              f'expected 4, 5 (plumb_bob) or 8 (rational_polynomial) numbers, got {d.size}')
        info = cls(int(image_size[0]), int(image_size[1]), np.asarray(camera_matrix, dtype=np.float64), model, d,
                   **extra)
        return parse_camera_info(info.to_dict(), info.source or '<camera_info>')

    @property
    def image_size(self) -> tuple[int, int]:
        """(width, height) in pixels."""
        return (self.image_width, self.image_height)

    @property
    def dist_coeffs(self) -> np.ndarray:
        """The distortion coefficients as OpenCV takes them (k1 k2 p1 p2 k3 [k4 k5 k6])."""
        return self.distortion_coefficients

    def to_dict(self) -> dict[str, Any]:
        """The camera_info YAML mapping (bringup.md), our own keys only when set."""
        k = np.asarray(self.camera_matrix, dtype=np.float64).reshape(3, 3)
        p = self.projection_matrix if self.projection_matrix is not None else np.hstack([k, np.zeros((3, 1))])
        d = np.asarray(self.distortion_coefficients, dtype=np.float64).ravel()
        out: dict[str, Any] = {
            'image_width': int(self.image_width),
            'image_height': int(self.image_height),
            'camera_name': self.camera_name,
            'camera_matrix': _matrix(k, 3, 3),
            'distortion_model': self.distortion_model,
            'distortion_coefficients': _matrix(d, 1, d.size),
            'rectification_matrix': _matrix(self.rectification_matrix, 3, 3),
            'projection_matrix': _matrix(p, 3, 4),
        }
        if self.rms_reprojection_px is not None:
            out['rms_reprojection_px'] = float(self.rms_reprojection_px)
        if self.views is not None:
            out['views'] = int(self.views)
        if self.coverage:
            out['coverage'] = {str(name): float(v) for name, v in self.coverage.items()}
        if self.created:
            out['created'] = self.created
        return out


def _matrix(values: Any, rows: int, cols: int) -> dict[str, Any]:
    return {'rows': rows, 'cols': cols, 'data': [float(v) for v in np.asarray(values, dtype=np.float64).ravel()]}


def _read_matrix(file: str, doc: Mapping, name: str, shape: tuple[int, int] | None,
                 required: bool = True) -> np.ndarray | None:
    """The ``{rows, cols, data}`` matrix ``name`` (``shape`` None: one row of any length); None when absent."""
    node = doc.get(name)
    if node is None:
        if required:
            raise ConfigError(file, name, 'missing')
        return None
    if not isinstance(node, Mapping):
        raise ConfigError(file, name, f'expected a mapping with rows, cols, data, got {shown(node)}')
    check_fields(file, node, _MATRIX_KEYS, name)
    data = node.get('data')
    if not isinstance(data, list) or not data:
        raise ConfigError(file, f'{name}.data', f'expected a list of numbers, got {shown(data)}')
    for i, v in enumerate(data):
        if not finite_number(v):
            raise ConfigError(file, f'{name}.data[{i}]', f'must be a finite number, got {shown(v)}')
    rows, cols = node.get('rows'), node.get('cols')
    for key, value in (('rows', rows), ('cols', cols)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
            raise ConfigError(file, f'{name}.{key}', f'must be a positive integer, got {shown(value)}')
    want = shape or (1, cols if isinstance(cols, int) and not isinstance(cols, bool) else len(data))
    if (rows is not None and rows != want[0]) or (cols is not None and cols != want[1]):
        raise ConfigError(file, name, f'expected {want[0]} x {want[1]}, got {rows} x {cols}')
    if len(data) != want[0] * want[1]:
        raise ConfigError(file, f'{name}.data', f'expected {want[0] * want[1]} numbers ({want[0]} x {want[1]}), '
                                                f'got {len(data)}')
    return np.asarray(data, dtype=np.float64).reshape(want)


def _positive_int(file: str, doc: Mapping, name: str) -> int:
    value = doc.get(name)
    if value is None:
        raise ConfigError(file, name, 'missing')
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ConfigError(file, name, f'must be a positive integer (pixels), got {shown(value)}')
    return value


def _check_camera_matrix(file: str, k: np.ndarray, width: int, height: int) -> None:
    if not (k[0, 0] > 0 and k[1, 1] > 0):
        raise ConfigError(file, 'camera_matrix', f'focal lengths fx, fy must be > 0, got {k[0, 0]:g}, {k[1, 1]:g}')
    if k[1, 0] != 0 or k[2, 0] != 0 or k[2, 1] != 0 or k[2, 2] != 1:
        raise ConfigError(file, 'camera_matrix', 'expected [fx, s, cx, 0, fy, cy, 0, 0, 1] (an upper triangular '
                                                 'matrix with 1 in the corner)')
    if not (0 <= k[0, 2] < width and 0 <= k[1, 2] < height):
        raise ConfigError(file, 'camera_matrix', f'principal point ({k[0, 2]:g}, {k[1, 2]:g}) lies outside the '
                                                 f'{width} x {height} image')


def _own_keys(file: str, doc: Mapping) -> dict[str, Any]:
    out: dict[str, Any] = {}
    rms = doc.get('rms_reprojection_px')
    if rms is not None:
        if not finite_number(rms) or rms < 0:
            raise ConfigError(file, 'rms_reprojection_px', f'must be a number >= 0, got {shown(rms)}')
        out['rms_reprojection_px'] = float(rms)
    views = doc.get('views')
    if views is not None:
        if isinstance(views, bool) or not isinstance(views, int) or views < 0:
            raise ConfigError(file, 'views', f'must be an integer >= 0, got {shown(views)}')
        out['views'] = views
    coverage = doc.get('coverage')
    if coverage is not None:
        if not isinstance(coverage, Mapping):
            raise ConfigError(file, 'coverage', f'expected a mapping of name: fraction, got {shown(coverage)}')
        for name, v in coverage.items():
            if not finite_number(v):
                raise ConfigError(file, f'coverage.{name}', f'must be a number, got {shown(v)}')
        out['coverage'] = {str(name): float(v) for name, v in coverage.items()}
    created = doc.get('created')
    if created is not None:
        out['created'] = str(created)
    return out


def parse_camera_info(doc: Any, file: str = '<camera_info>') -> CameraInfo:
    """Check the parsed YAML of a camera_info file; ConfigError(file, field, reason) on bad input."""
    if not isinstance(doc, Mapping):
        raise ConfigError(file, '-', 'expected a camera_info mapping (image_width, image_height, camera_matrix, '
                                     f'distortion_model, distortion_coefficients), got {shown(doc)}')
    check_fields(file, doc, ROS_KEYS + OWN_KEYS)
    width, height = _positive_int(file, doc, 'image_width'), _positive_int(file, doc, 'image_height')
    k = _read_matrix(file, doc, 'camera_matrix', (3, 3))
    _check_camera_matrix(file, k, width, height)
    model = doc.get('distortion_model', 'plumb_bob')
    if model not in DISTORTION_MODELS:
        raise ConfigError(file, 'distortion_model', f'must be one of {", ".join(DISTORTION_MODELS)}, got '
                                                    f'{shown(model)}')
    d = _read_matrix(file, doc, 'distortion_coefficients', None).ravel()
    if d.size != DISTORTION_MODELS[model]:
        raise ConfigError(file, 'distortion_coefficients', f'{model} has {DISTORTION_MODELS[model]} coefficients, '
                                                           f'got {d.size}')
    rect = _read_matrix(file, doc, 'rectification_matrix', (3, 3), required=False)
    proj = _read_matrix(file, doc, 'projection_matrix', (3, 4), required=False)
    name = doc.get('camera_name', 'camera')
    if not isinstance(name, str):
        raise ConfigError(file, 'camera_name', f'must be text, got {shown(name)}')
    return CameraInfo(width, height, k, model, d, name, np.eye(3) if rect is None else rect, proj,
                      source=file, **_own_keys(file, doc))


def read_camera_info(path: str | os.PathLike) -> CameraInfo:
    """Read and check a camera_info YAML file; ConfigError(file, field, reason) when it is not one."""
    return parse_camera_info(read_yaml(path), str(path))


def write_camera_info(info: CameraInfo, path: str | os.PathLike, comment: str = '') -> None:
    """Write ``info`` as camera_info YAML, checked first; written beside and renamed, so no reader sees half.

    ``created`` is set to now when ``info`` has none. OSError when the folder cannot be written.
    """
    doc = info.to_dict()
    doc.setdefault('created', time.strftime('%Y-%m-%dT%H:%M:%S%z'))
    path = Path(path)
    parse_camera_info(doc, str(path))  # never write a file read_camera_info would refuse
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f'.{path.name}.{os.getpid()}.tmp')
    head = ''.join(f'# {line}\n' for line in comment.splitlines()) if comment else (
        '# Lens intrinsics (ROS camera_info format, docs/vision.md).\n')
    tmp.write_text(head + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None), encoding='utf-8')
    tmp.replace(path)
