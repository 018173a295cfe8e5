"""The replay's core (no ROS): which messages of a recording to publish, when, and JPEG back to images.

:func:`schedule` yields each selected message with the time (seconds after
the replay started) at which to publish it: its log time from the first
replayed message, divided by ``rate``. A recording made with ``--images jpeg``
holds ``/smart/camera/image_raw/compressed``; asked for
``/smart/camera/image_raw``, the replay decodes each JPEG into a bgr8
``sensor_msgs/Image`` with the recorded header (:func:`jpeg_to_image`), so
vision runs on it as on the camera.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from smart_common import topics
from smart_record import bag
from smart_record.exceptions import RecordError


@dataclass(frozen=True)
class Scheduled:
    due: float  # s after the replay started
    topic: str  # the topic to publish on
    msgtype: str
    data: bytes
    log_time_ns: int


def topic_routes(table: dict[str, bag.TopicInfo], wanted: Iterable[str] | None) -> dict[str, str]:
    """The routes of a replay: recorded topic → topic to publish. ``wanted`` None: everything as recorded.

    Asking for the raw camera topic of a JPEG recording maps the compressed
    topic onto it (decoded on the way)."""
    if wanted is None:
        return {name: name for name in table}
    routes: dict[str, str] = {}
    for name in wanted:
        if name in table:
            routes[name] = name
        elif name == topics.IMAGE and topics.IMAGE_COMPRESSED in table:
            routes[topics.IMAGE_COMPRESSED] = topics.IMAGE
        else:
            raise RecordError(f'topic {name} is not in the recording (it has: {", ".join(sorted(table))})')
    return routes


def schedule(path: Path | str, routes: dict[str, str], rate: float = 1.0, start: float = 0.0,
             store=None) -> Iterator[Scheduled]:
    """The messages of ``routes`` from ``start`` s into the recording, timed for ``rate`` × real time."""
    if rate <= 0:
        raise RecordError(f'rate must be > 0, not {rate}')
    first: int | None = None
    origin: int | None = None
    for msg in bag.iter_messages(path, topics=list(routes)):
        first = msg.log_time_ns if first is None else first
        if msg.log_time_ns < first + start * 1e9:
            continue
        origin = msg.log_time_ns if origin is None else origin
        target = routes[msg.topic]
        data, msgtype = msg.data, msg.msgtype
        if msg.topic == topics.IMAGE_COMPRESSED and target == topics.IMAGE:
            store = store if store is not None else bag.smart_typestore()
            data, msgtype = jpeg_to_image(store, data), 'sensor_msgs/msg/Image'
        yield Scheduled((msg.log_time_ns - origin) * 1e-9 / rate, target, msgtype, data, msg.log_time_ns)


def jpeg_to_image(store, data: bytes) -> bytes:
    """A serialized JPEG ``CompressedImage`` → a serialized bgr8 ``Image`` with the same header."""
    msg = store.deserialize_cdr(data, 'sensor_msgs/msg/CompressedImage')
    pixels = cv2.imdecode(np.frombuffer(bytes(msg.data), np.uint8), cv2.IMREAD_COLOR)
    if pixels is None:
        raise RecordError(f'a recorded image ({msg.format!r}) is not a JPEG OpenCV can decode')
    h, w = pixels.shape[:2]
    img = store.types['sensor_msgs/msg/Image'](header=msg.header, height=h, width=w, encoding='bgr8',
                                               is_bigendian=0, step=w * 3, data=pixels.reshape(-1))
    return bytes(store.serialize_cdr(img, 'sensor_msgs/msg/Image'))
