"""Pictures for the page: camera frames as JPEG, the costmap as a transparent PNG overlay.

All functions are pure (numpy/OpenCV) and release the GIL in OpenCV calls, so
the server runs them in a worker thread.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from smart_common.floor import Homography

from .exceptions import ImageError
from .model import CostmapView

#: Channels per pixel of the sensor_msgs/Image encodings the page can show.
_CHANNELS = {'bgr8': 3, 'rgb8': 3, 'bgra8': 4, 'rgba8': 4, 'mono8': 1, '8uc1': 1, '8uc3': 3}


@dataclass(frozen=True)
class RawFrame:
    """A camera image as it came off the topic (not yet converted)."""

    width: int
    height: int
    encoding: str
    step: int
    data: object  # any buffer: bytes, array.array, memoryview


#: Bytes of a serialised sensor_msgs/Image before its frame id: the CDR encapsulation header (4) and the
#: header's stamp (sec, nanosec: 8). Two frames whose bytes after these are equal show the same picture.
_CDR_STAMP_END = 12


@dataclass(frozen=True)
class SerializedImage:
    """A sensor_msgs/Image still serialised (CDR, as a raw subscription gets it) and how to decode it."""

    data: bytes
    decode_with: Callable[[bytes], RawFrame]

    def decode(self) -> RawFrame:
        return self.decode_with(self.data)


def same_picture(a: RawFrame | SerializedImage, b: RawFrame | SerializedImage | None) -> bool:
    """True when ``a`` shows exactly what ``b`` shows (same size, encoding and pixels; the stamp aside)."""
    if b is None or type(a) is not type(b):
        return False
    if isinstance(a, SerializedImage):
        x, y = np.frombuffer(a.data, np.uint8), np.frombuffer(b.data, np.uint8)  # type: ignore[union-attr]
        return x.size == y.size and bool(np.array_equal(x[_CDR_STAMP_END:], y[_CDR_STAMP_END:]))
    if (a.width, a.height, a.encoding, a.step) != (b.width, b.height, b.encoding, b.step):  # type: ignore[union-attr]
        return False
    return bool(np.array_equal(np.frombuffer(a.data, np.uint8), np.frombuffer(b.data, np.uint8)))  # type: ignore


def to_bgr(frame: RawFrame) -> np.ndarray:
    """The frame as an HxWx3 BGR array; raises :class:`ImageError` for what it cannot show."""
    enc = frame.encoding.lower()
    if enc not in _CHANNELS:
        raise ImageError(f'image encoding {frame.encoding!r} is not supported ({", ".join(sorted(_CHANNELS))})')
    ch = _CHANNELS[enc]
    if frame.width <= 0 or frame.height <= 0:
        raise ImageError(f'image size {frame.width}x{frame.height} is empty')
    step = frame.step or frame.width * ch
    if step < frame.width * ch:
        raise ImageError(f'image step {step} is shorter than width {frame.width} x {ch} channels')
    buf = np.frombuffer(frame.data, dtype=np.uint8)
    if buf.size < step * frame.height:
        raise ImageError(f'image data has {buf.size} bytes, {step * frame.height} expected ({frame.encoding})')
    rows = buf[: step * frame.height].reshape(frame.height, step)[:, : frame.width * ch]
    img = rows.reshape(frame.height, frame.width, ch)
    if enc in ('bgr8', '8uc3'):
        return img
    if enc == 'rgb8':
        return cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
    if enc == 'bgra8':
        return cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
    if enc == 'rgba8':
        return cv2.cvtColor(img, cv2.COLOR_RGBA2BGR)
    return cv2.cvtColor(img.reshape(frame.height, frame.width), cv2.COLOR_GRAY2BGR)


def encode_jpeg(image: np.ndarray, max_width: int = 960, quality: int = 70) -> bytes:
    """JPEG bytes of a BGR image, shrunk (keeping its aspect) to at most ``max_width`` pixels wide."""
    h, w = image.shape[:2]
    if max_width > 0 and w > max_width:
        nh = max(1, round(h * max_width / w))
        image = cv2.resize(image, (max_width, nh), interpolation=cv2.INTER_AREA)
    ok, buf = cv2.imencode('.jpg', image, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ImageError('OpenCV could not encode the frame as JPEG')
    return buf.tobytes()


def jpeg_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from a JPEG's start-of-frame header, without decoding it; None if not a JPEG."""
    if len(data) < 4 or data[0] != 0xFF or data[1] != 0xD8:
        return None
    i = 2
    n = len(data)
    while i + 4 <= n:
        if data[i] != 0xFF:
            return None
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
            i += 2
            continue
        length = (data[i + 2] << 8) | data[i + 3]
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            if i + 9 > n:
                return None
            height = (data[i + 5] << 8) | data[i + 6]
            width = (data[i + 7] << 8) | data[i + 8]
            return width, height
        i += 2 + length
    return None


def decode_to_jpeg(data: bytes, max_width: int = 960, quality: int = 70,
                   calibrator=None) -> tuple[bytes, int, int, tuple | None]:
    """Any image file OpenCV reads (BMP, PNG, JPEG) → (JPEG, original width, height, corner detection or None).

    ``calibrator`` (a :class:`.calibration.CornerCalibrator`), when given, looks for the
    corner markers in the full-size image.
    """
    img = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise ImageError(f'the snapshot ({len(data)} bytes) is not an image OpenCV can read')
    h, w = img.shape[:2]
    found = calibrator.detect(img) if calibrator is not None else None
    return encode_jpeg(img, max_width, quality), w, h, found


def costmap_rgba(costmap: CostmapView, lethal: int = 99) -> np.ndarray:
    """An RGBA picture of the grid, one pixel per cell, row 0 = origin row (y up).

    Lethal cells (>= ``lethal``) are dark red, inflated cells (1 .. lethal−1)
    orange with an opacity growing with the cost, free and unknown cells clear.
    """
    expected = costmap.width * costmap.height
    grid = np.frombuffer(costmap.data, dtype=np.int8)
    if grid.size != expected:
        raise ImageError(f'costmap has {grid.size} cells, {costmap.width}x{costmap.height} expected')
    grid = grid.reshape(costmap.height, costmap.width).astype(np.int16)
    rgba = np.zeros((costmap.height, costmap.width, 4), dtype=np.uint8)
    inflated = (grid > 0) & (grid < lethal)
    rgba[inflated] = (255, 150, 40, 0)
    rgba[..., 3][inflated] = (30 + grid[inflated] * 60 // max(1, lethal)).astype(np.uint8)
    hard = grid >= lethal
    rgba[hard] = (200, 30, 30, 110)
    return rgba


def costmap_png(costmap: CostmapView, homography: Homography, view_width: int, view_height: int,
                scale: float = 0.5) -> bytes:
    """PNG of the costmap warped into view pixels (``scale`` × the view size), transparent elsewhere."""
    rgba = costmap_rgba(costmap)
    r = costmap.resolution
    # grid pixel (col, row) centre -> arena metres
    grid_to_arena = np.array(
        [[r, 0.0, costmap.origin_x + 0.5 * r], [0.0, r, costmap.origin_y + 0.5 * r], [0.0, 0.0, 1.0]]
    )
    shrink = np.diag([scale, scale, 1.0])
    m = shrink @ homography.matrix @ grid_to_arena
    out_w, out_h = max(1, round(view_width * scale)), max(1, round(view_height * scale))
    warped = cv2.warpPerspective(
        rgba, m, (out_w, out_h), flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0, 0)
    )
    # cv2 writes PNGs from BGRA; our array is RGBA
    ok, buf = cv2.imencode('.png', cv2.cvtColor(warped, cv2.COLOR_RGBA2BGRA))
    if not ok:
        raise ImageError('OpenCV could not encode the costmap as PNG')
    return buf.tobytes()
