"""Nav2 ``map_server`` map files: a YAML description plus a PGM/PNG image.

YAML keys (as map_server): ``image`` (path, relative to the YAML file),
``resolution`` (m/cell), ``origin`` ([x, y, yaw]; yaw must be 0 here),
``negate`` (0/1), ``occupied_thresh``, ``free_thresh`` (0-1), ``mode``
(``trinary`` default, ``scale`` or ``raw``). The image's top row is the
map's far (+y) edge. Trinary/scale: p = (255 - v) / 255 (v / 255 when
negated); p > occupied_thresh is an obstacle, p < free_thresh free, else
unknown. Raw: the pixel value is the occupancy (0-100, anything else unknown).

Only reading: the planner never writes maps (the tests' writer is
``src/smart_planner/test/planner_maps.py``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from .exceptions import MapFileError
from .grid import GridMap


def _read_pnm(path: Path) -> np.ndarray:
    """Greyscale image from a binary (P5) or ASCII (P2) PGM file, 8 or 16 bit (scaled to 8)."""
    raw = path.read_bytes()
    tokens: list[bytes] = []
    pos = 0
    while len(tokens) < 4:
        while pos < len(raw) and raw[pos : pos + 1].isspace():
            pos += 1
        if raw[pos : pos + 1] == b'#':
            while pos < len(raw) and raw[pos : pos + 1] not in (b'\n', b'\r'):
                pos += 1
            continue
        start = pos
        while pos < len(raw) and not raw[pos : pos + 1].isspace():
            pos += 1
        if start == pos:
            raise MapFileError(f'{path}: truncated PGM header')
        tokens.append(raw[start:pos])
    magic = tokens[0]
    try:
        width, height, maxval = (int(t) for t in tokens[1:4])
    except ValueError as err:
        raise MapFileError(f'{path}: bad PGM header {tokens!r}') from err
    if width <= 0 or height <= 0 or not 0 < maxval < 65536:
        raise MapFileError(f'{path}: bad PGM size {width}x{height} or maxval {maxval}')
    if magic == b'P5':
        pos += 1  # the single whitespace after maxval
        dtype = np.dtype('>u2') if maxval > 255 else np.dtype('u1')
        need = width * height * dtype.itemsize
        if len(raw) - pos < need:
            raise MapFileError(f'{path}: PGM pixel data truncated ({len(raw) - pos} of {need} bytes)')
        img = np.frombuffer(raw, dtype=dtype, count=width * height, offset=pos).reshape(height, width)
    elif magic == b'P2':
        values = raw[pos:].split()
        if len(values) < width * height:
            raise MapFileError(f'{path}: PGM has {len(values)} of {width * height} pixel values')
        img = np.array([int(v) for v in values[: width * height]], dtype=np.int64).reshape(height, width)
    else:
        raise MapFileError(f'{path}: not a PGM file (magic {magic!r}, expected P5 or P2)')
    return (img.astype(np.float64) * (255.0 / maxval)).round().astype(np.uint8)


def _read_image(path: Path) -> np.ndarray:
    """Greyscale uint8 image (colour averaged, alpha ignored)."""
    if not path.is_file():
        raise MapFileError(f'{path}: image file does not exist')
    if path.suffix.lower() in ('.pgm', '.pnm'):
        return _read_pnm(path)
    try:
        import cv2
    except ImportError as err:  # pragma: no cover - opencv is a project requirement
        raise MapFileError(f'{path}: reading {path.suffix} images needs OpenCV (use a PGM image)') from err
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise MapFileError(f'{path}: cannot decode the image')
    if img.ndim == 3:
        img = img[:, :, :3].mean(axis=2)
    if img.dtype != np.uint8:
        img = img.astype(np.float64) * (255.0 / float(np.iinfo(img.dtype).max if img.dtype.kind == 'u' else 1.0))
    return np.asarray(img).round().astype(np.uint8)


def load_map(yaml_path: str | Path) -> GridMap:
    """Load a map_server YAML + image into a :class:`GridMap`; raises :class:`MapFileError` naming file and problem."""
    path = Path(yaml_path)
    if not path.is_file():
        raise MapFileError(f'{path}: map file does not exist')
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as err:
        raise MapFileError(f'{path}: not valid YAML: {err}') from err
    if not isinstance(doc, dict):
        raise MapFileError(f'{path}: expected a mapping with image, resolution, origin, ...')

    def field(name: str, default: object = None) -> object:
        if name not in doc:
            if default is None:
                raise MapFileError(f'{path}: field {name!r} is missing')
            return default
        return doc[name]

    image = field('image')
    if not isinstance(image, str) or not image:
        raise MapFileError(f'{path}: field image must be a file name, got {image!r}')
    try:
        resolution = float(field('resolution'))
        origin = [float(v) for v in field('origin')]
        negate = int(field('negate', 0))
        occupied = float(field('occupied_thresh', 0.65))
        free = float(field('free_thresh', 0.25))
    except (TypeError, ValueError) as err:
        raise MapFileError(f'{path}: bad number in resolution/origin/negate/thresholds: {err}') from err
    mode = str(field('mode', 'trinary'))
    if not resolution > 0:
        raise MapFileError(f'{path}: field resolution must be > 0 m, got {resolution}')
    if len(origin) != 3:
        raise MapFileError(f'{path}: field origin must be [x, y, yaw], got {origin}')
    if abs(origin[2]) > 1e-9:
        raise MapFileError(f'{path}: field origin: a rotated map (yaw {origin[2]}) is not supported')
    if not 0 <= free <= occupied <= 1:
        raise MapFileError(f'{path}: thresholds need 0 <= free_thresh <= occupied_thresh <= 1, got {free}, {occupied}')
    if mode not in ('trinary', 'scale', 'raw'):
        raise MapFileError(f'{path}: field mode must be trinary, scale or raw, got {mode!r}')
    image_path = (path.parent / image) if not Path(image).is_absolute() else Path(image)
    try:
        img = _read_image(image_path)
    except MapFileError as err:
        raise MapFileError(f'{path}: {err}') from err
    img = np.flipud(img)  # image row 0 is the top (+y) edge
    if mode == 'raw':
        obstacle = (img >= 65) & (img <= 100)
        unknown = img > 100
    else:
        v = img.astype(np.float64)
        p = v / 255.0 if negate else (255.0 - v) / 255.0
        obstacle = p > occupied
        unknown = ~obstacle & ~(p < free)
    return GridMap(
        obstacle=np.ascontiguousarray(obstacle),
        resolution=resolution,
        origin_x=origin[0],
        origin_y=origin[1],
        unknown=np.ascontiguousarray(unknown) if unknown.any() else None,
    )
