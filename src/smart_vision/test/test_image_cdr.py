"""parse_image_cdr against rclpy's own serialization of sensor_msgs/Image."""

from __future__ import annotations

import array

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Image

from smart_vision.exceptions import VisionError
from smart_vision.image_cdr import parse_image_cdr


def make(h: int, w: int, frame_id: str, encoding: str = 'bgr8', sec: int = 1_700_000_000) -> tuple[Image, np.ndarray]:
    img = np.random.default_rng(h * w).integers(0, 255, (h, w, 3), dtype=np.uint8)
    m = Image()
    m.header.stamp.sec, m.header.stamp.nanosec = sec, 123_456_789
    m.header.frame_id = frame_id
    m.height, m.width, m.encoding, m.step = h, w, encoding, w * 3
    m.data = array.array('B', img.tobytes())
    return m, img


@pytest.mark.parametrize('frame_id', ['', 'camera', 'cam'])  # string lengths move the alignment
def test_fields_and_pixels_match(frame_id):
    m, img = make(7, 5, frame_id)
    v = parse_image_cdr(serialize_message(m))
    assert v is not None
    assert (v.header.stamp.sec, v.header.stamp.nanosec, v.header.frame_id) == (1_700_000_000, 123_456_789, frame_id)
    assert (v.height, v.width, v.encoding, v.step, v.is_bigendian) == (7, 5, 'bgr8', 15, 0)
    assert np.array_equal(np.frombuffer(v.data, np.uint8).reshape(7, 5, 3), img)


def test_negative_seconds_and_mono():
    m, _ = make(2, 3, 'x', 'mono8', sec=-5)
    v = parse_image_cdr(serialize_message(m))
    assert v is not None and v.header.stamp.sec == -5 and v.encoding == 'mono8'


def test_truncated_and_foreign_encapsulation():
    data = serialize_message(make(4, 4, 'camera')[0])
    with pytest.raises(VisionError, match='bytes announced'):
        parse_image_cdr(data[:-5])
    with pytest.raises(VisionError, match='truncated'):
        parse_image_cdr(data[:10])
    assert parse_image_cdr(b'\x00\x00\x00\x00' + data[4:]) is None  # big-endian CDR: not ours
    assert parse_image_cdr(b'') is None
