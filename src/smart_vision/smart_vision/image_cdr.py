"""A ``sensor_msgs/Image`` read straight from its serialized (CDR) bytes, pixels as a view; its pixels as an array.

rclpy's normal take of a 1280×720 bgr8 Image copies the 2.7 MB of pixels twice
(CDR → C struct → ``array.array``) and builds the Python message: ~2–3 ms per
frame on this machine. The vision node subscribes ``raw=True`` instead and
reads the few header fields here; ``data`` stays a zero-copy ``memoryview`` of
the received bytes. Only the little-endian plain CDR that Fast DDS and Cyclone
DDS send for ROS 2 is read; anything else returns ``None`` (the caller then
deserializes the usual way).
"""

from __future__ import annotations

from dataclasses import dataclass
import struct
from typing import Any

import cv2
import numpy as np

from smart_vision.exceptions import VisionError

_CHANNELS = {'bgr8': 3, 'rgb8': 3, 'mono8': 1, 'bgra8': 4, 'rgba8': 4}
_TO_BGR = {'rgb8': cv2.COLOR_RGB2BGR, 'bgra8': cv2.COLOR_BGRA2BGR, 'rgba8': cv2.COLOR_RGBA2BGR}

_CDR_LE = (b'\x00\x01',)  # encapsulation id of plain CDR, little endian (what ROS 2 sends)


@dataclass(frozen=True)
class Stamp:
    """``builtin_interfaces/Time`` fields."""

    sec: int
    nanosec: int


@dataclass(frozen=True)
class ImageHeader:
    """``std_msgs/Header`` fields."""

    stamp: Stamp
    frame_id: str


@dataclass(frozen=True)
class CdrImage:
    """The fields of a ``sensor_msgs/Image``; ``data`` is a view of the serialized bytes."""

    header: Any  # an ImageHeader from parse_image_cdr; the node swaps in a std_msgs/Header
    height: int
    width: int
    encoding: str
    is_bigendian: int
    step: int
    data: memoryview


class _Reader:
    def __init__(self, buf: memoryview) -> None:
        self.buf = buf
        self.pos = 4  # after the encapsulation header; alignment counts from here

    def _align(self, n: int) -> None:
        self.pos += (-(self.pos - 4)) % n

    def u32(self) -> int:
        self._align(4)
        if self.pos + 4 > len(self.buf):
            raise VisionError(f'serialized Image: truncated at byte {self.pos} of {len(self.buf)}')
        (v,) = struct.unpack_from('<I', self.buf, self.pos)
        self.pos += 4
        return v

    def u8(self) -> int:
        if self.pos >= len(self.buf):
            raise VisionError(f'serialized Image: truncated at byte {self.pos} of {len(self.buf)}')
        v = self.buf[self.pos]
        self.pos += 1
        return v

    def raw(self, n: int) -> memoryview:
        if self.pos + n > len(self.buf):
            raise VisionError(f'serialized Image: {n} bytes announced at byte {self.pos}, only '
                              f'{len(self.buf) - self.pos} left')
        v = self.buf[self.pos:self.pos + n]
        self.pos += n
        return v

    def string(self) -> str:
        n = self.u32()  # includes the terminating NUL
        return bytes(self.raw(n)).rstrip(b'\x00').decode('utf-8', 'replace')


def parse_image_cdr(data: bytes | memoryview) -> CdrImage | None:
    """The Image in ``data`` (serialized, with its 4-byte encapsulation header), or ``None``.

    ``None`` when the encapsulation is not little-endian plain CDR; VisionError when the
    bytes are truncated or inconsistent.
    """
    buf = memoryview(data).cast('B') if not isinstance(data, memoryview) else data.cast('B')
    if len(buf) < 4 or bytes(buf[:2]) not in _CDR_LE:
        return None
    r = _Reader(buf)
    sec = r.u32()
    if sec >= 1 << 31:
        sec -= 1 << 32  # int32
    nanosec = r.u32()
    frame_id = r.string()
    height = r.u32()
    width = r.u32()
    encoding = r.string()
    is_bigendian = r.u8()
    step = r.u32()
    n = r.u32()
    pixels = r.raw(n)
    return CdrImage(ImageHeader(Stamp(sec, nanosec), frame_id), height, width, encoding, is_bigendian, step, pixels)


def image_array(msg: Any) -> np.ndarray:
    """An Image (``sensor_msgs/Image`` or :class:`CdrImage`) as a BGR (or grey) array, without a copy for bgr8.

    VisionError for other encodings than bgr8, rgb8, mono8, bgra8, rgba8, and for too few bytes.
    """
    channels = _CHANNELS.get(msg.encoding)
    if channels is None:
        raise VisionError(f'image encoding {msg.encoding!r} not supported (bgr8, rgb8, mono8, bgra8, rgba8)')
    buf = np.frombuffer(msg.data, np.uint8)
    if buf.size < msg.step * msg.height or msg.step < msg.width * channels:
        raise VisionError(f'image {msg.width}x{msg.height} step {msg.step}: only {buf.size} bytes')
    rows = buf[: msg.step * msg.height].reshape(msg.height, msg.step)[:, : msg.width * channels]
    img = rows.reshape(msg.height, msg.width, channels) if channels > 1 else rows
    code = _TO_BGR.get(msg.encoding)
    return img if code is None else cv2.cvtColor(img, code)
