"""The recorder's core (no ROS): serialized messages in from callbacks, a bounded queue, one writer thread.

:meth:`Recorder.offer` never blocks: a message that does not fit the queue
(``queue_messages`` messages or ``queue_bytes`` bytes) is dropped and counted
per topic. Camera images have a queue of their own (``image_queue`` frames)
and a thread of their own that turns them into JPEG
``sensor_msgs/CompressedImage`` when asked (``images='jpeg'``) and hands at
most two at a time to the writer, so images that cannot keep up are dropped
(counted) without ever crowding out the small messages. The writer thread
writes through :class:`~smart_record.bag.BagWriter`, which checkpoints every
half second. An
error of the disk (full, unwritable) stops the recording, keeps what was
written and is reported in :meth:`Recorder.stats`; the caller keeps running.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
import threading
import time

import cv2
import numpy as np

from smart_common import topics
from smart_record import bag
from smart_record.exceptions import BagError, RecordError

IMAGE_MODES = ('none', 'jpeg', 'raw')


@dataclass(frozen=True)
class RecorderConfig:
    """What and how to record."""

    images: str = 'jpeg'  # none | jpeg | raw
    image_rate: float = 0.0  # images kept per second, 0 = every frame
    jpeg_quality: int = 90
    queue_messages: int = 2000  # messages other than images waiting for the disk
    queue_bytes: int = 64 * 1024 * 1024
    image_queue: int = 8  # camera images waiting for the image thread (2.7 MB each)
    checkpoint_interval: float = 0.5

    def validate(self) -> None:
        if self.images not in IMAGE_MODES:
            raise RecordError(f'images must be one of {"|".join(IMAGE_MODES)}, not {self.images!r}')
        if not 1 <= self.jpeg_quality <= 100:
            raise RecordError(f'jpeg_quality must be 1-100, not {self.jpeg_quality}')
        if self.image_rate < 0:
            raise RecordError(f'image_rate must be >= 0, not {self.image_rate}')
        if self.queue_messages < 1 or self.queue_bytes < 1 or self.image_queue < 1:
            raise RecordError('queue_messages, queue_bytes and image_queue must be positive')


@dataclass
class TopicStats:
    """Per-topic counters: received by the callback, written, dropped (queue full or after an error)."""

    received: int = 0
    written: int = 0
    dropped: int = 0
    skipped: int = 0  # images left out on purpose by image_rate (not drops)


@dataclass
class RecorderStats:
    state: str  # recording | stopped | error
    path: str
    error: str = ''
    topics: dict[str, TopicStats] = field(default_factory=dict)
    bytes_written: int = 0
    queued: int = 0

    @property
    def dropped(self) -> int:
        return sum(t.dropped for t in self.topics.values())

    @property
    def written(self) -> int:
        return sum(t.written for t in self.topics.values())

    def to_dict(self) -> dict:
        return {'state': self.state, 'path': self.path, 'error': self.error, 'written': self.written,
                'dropped': self.dropped, 'bytes_written': self.bytes_written, 'queued': self.queued,
                'topics': {name: vars(t).copy() for name, t in sorted(self.topics.items())}}

    def summary(self) -> str:
        drops = ', '.join(f'{name} {t.dropped}' for name, t in sorted(self.topics.items()) if t.dropped)
        line = (f'{self.state}: {self.written} messages ({self.bytes_written / 1e6:.1f} MB) in {self.path}; '
                f'dropped {self.dropped}' + (f' ({drops})' if drops else ''))
        return line + (f'; error: {self.error}' if self.error else '')


def image_to_jpeg(store, data: bytes, quality: int) -> bytes:
    """A serialized ``sensor_msgs/Image`` (bgr8, rgb8 or mono8) → a serialized JPEG ``CompressedImage``."""
    img = store.deserialize_cdr(data, 'sensor_msgs/msg/Image')
    channels = {'bgr8': 3, 'rgb8': 3, 'mono8': 1}.get(img.encoding)
    if channels is None:
        raise RecordError(f'cannot JPEG-encode an image of encoding {img.encoding!r}')
    pixels = np.asarray(img.data, dtype=np.uint8).reshape(img.height, img.step)[:, :img.width * channels]
    pixels = pixels.reshape(img.height, img.width, channels) if channels > 1 else pixels
    if img.encoding == 'rgb8':
        pixels = cv2.cvtColor(pixels, cv2.COLOR_RGB2BGR)
    ok, jpeg = cv2.imencode('.jpg', pixels, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise RecordError('OpenCV could not encode the image as JPEG')
    fmt = 'mono8; jpeg compressed mono8' if channels == 1 else 'bgr8; jpeg compressed bgr8'  # image_transport's
    msg = store.types['sensor_msgs/msg/CompressedImage'](header=img.header, format=fmt,
                                                          data=np.frombuffer(jpeg.tobytes(), dtype=np.uint8))
    return bytes(store.serialize_cdr(msg, 'sensor_msgs/msg/CompressedImage'))


class Recorder:
    """Records the offered messages into one rosbag2 directory until :meth:`stop`."""

    def __init__(self, path, config: RecorderConfig = RecorderConfig(), store=None,
                 writer_factory: Callable[..., bag.BagWriter] | None = None,
                 clock: Callable[[], int] = time.time_ns) -> None:
        config.validate()
        self.config = config
        self.path = str(path)
        self.store = store if store is not None else bag.smart_typestore()
        self._clock = clock
        factory = writer_factory or bag.BagWriter
        self._writer = factory(path, self.store, checkpoint_interval=config.checkpoint_interval)  # may raise BagError
        self._io_lock = threading.Lock()  # the BagWriter's; taken before _lock, never while offer waits
        self._lock = threading.Lock()
        self._ready = threading.Condition(self._lock)  # the writer's queue has work (or stop)
        self._image_ready = threading.Condition(self._lock)  # an image waits (or stop)
        self._room = threading.Condition(self._lock)  # the writer took an image
        self._queue: deque[tuple[str, str, int, bytes]] = deque()  # topic, target topic, log time, data
        self._queued_bytes = 0
        self._images: deque[tuple[int, bytes]] = deque()
        self._images_in_queue = 0
        self._stats: dict[str, TopicStats] = {}
        self._state = 'recording'
        self._error = ''
        self._stopping = False
        self._images_done = False
        self._last_image_ns: int | None = None
        self._image_thread = threading.Thread(target=self._run_images, name='recorder-images', daemon=True)
        self._thread = threading.Thread(target=self._run, name='recorder-writer', daemon=True)
        self._image_thread.start()
        self._thread.start()

    # ------------------------------------------------------------ topics
    def add_topic(self, topic: str, msgtype: str, qos: list[bag.Qos]) -> str | None:
        """Declare a topic; returns the topic written (the JPEG one for images), None if not recorded."""
        target = topic
        if topic == topics.IMAGE:
            if self.config.images == 'none':
                return None
            if self.config.images == 'jpeg':
                target, msgtype = topics.IMAGE_COMPRESSED, 'sensor_msgs/msg/CompressedImage'
        with self._io_lock, self._lock:
            if target in self._writer.topics:
                return target
            if self._state != 'recording':
                return None
            try:
                self._writer.add_topic(target, msgtype, qos)
            except BagError as err:
                if 'unknown' in str(err):
                    return None  # a type without a definition here: not recordable
                self._fail(str(err))
                return None
            self._stats.setdefault(topic, TopicStats())
        return target

    @property
    def topics(self) -> set[str]:
        with self._lock:
            return set(self._stats)

    # ------------------------------------------------------------ input
    def offer(self, topic: str, data: bytes, log_time_ns: int | None = None) -> bool:
        """Queue one serialized message of a declared topic; False if it was dropped (counted)."""
        now = self._clock() if log_time_ns is None else log_time_ns
        with self._lock:
            stats = self._stats.get(topic)
            if stats is None:
                return False
            stats.received += 1
            if topic == topics.IMAGE and self.config.image_rate > 0:
                if self._last_image_ns is not None and now - self._last_image_ns < 1e9 / self.config.image_rate:
                    stats.skipped += 1
                    return False
                self._last_image_ns = now
            if self._state != 'recording':
                stats.dropped += 1
                return False
            if topic == topics.IMAGE:
                if len(self._images) >= self.config.image_queue:
                    stats.dropped += 1
                    return False
                self._images.append((now, data))
                self._image_ready.notify()
                return True
            if (len(self._queue) >= self.config.queue_messages
                    or self._queued_bytes + len(data) > self.config.queue_bytes):
                stats.dropped += 1
                return False
            self._queue.append((topic, topic, now, data))
            self._queued_bytes += len(data)
            self._ready.notify()
        return True

    # ------------------------------------------------------------ image thread
    def _run_images(self) -> None:
        jpeg = self.config.images == 'jpeg'
        target = topics.IMAGE_COMPRESSED if jpeg else topics.IMAGE
        while True:
            with self._lock:
                while not self._images and not self._stopping:
                    self._image_ready.wait()
                if not self._images:
                    self._images_done = True
                    self._ready.notify()
                    return
                stamp, data = self._images.popleft()
            if jpeg:
                try:
                    data = image_to_jpeg(self.store, data, self.config.jpeg_quality)  # OpenCV frees the GIL
                except RecordError as err:
                    with self._lock:
                        self._stats[topics.IMAGE].dropped += 1
                        self._error = str(err)
                    continue
            with self._lock:
                while self._images_in_queue >= 2 and self._state == 'recording':
                    self._room.wait(1.0)
                if self._state != 'recording':
                    self._stats[topics.IMAGE].dropped += 1
                    continue
                self._queue.append((topics.IMAGE, target, stamp, data))
                self._images_in_queue += 1
                self._ready.notify()

    # ------------------------------------------------------------ writer thread
    def _run(self) -> None:
        while True:
            with self._lock:
                if not self._queue and not (self._stopping and self._images_done):
                    self._ready.wait(self.config.checkpoint_interval)
                item = None
                if self._queue:
                    item = self._queue.popleft()
                    if item[0] == topics.IMAGE:
                        self._images_in_queue -= 1
                        self._room.notify()
                    else:
                        self._queued_bytes -= len(item[3])
                elif self._stopping and self._images_done:
                    return
                recording = self._state == 'recording'
            if recording:
                self._write(item)

    def _write(self, item: tuple[str, str, int, bytes] | None) -> None:
        """Write one message (None: nothing came for a while, checkpoint what was written)."""
        try:
            with self._io_lock:
                if item is None:
                    self._writer.checkpoint()
                    return
                _, target, stamp, data = item
                self._writer.write(target, stamp, data)
        except BagError as err:
            with self._lock:
                if item is not None:  # the message that met the error is lost
                    self._stats[item[0]].dropped += 1
                self._fail(str(err))
            return
        if item is not None:
            with self._lock:
                self._stats[item[0]].written += 1

    def _fail(self, message: str) -> None:
        """Called with the lock held: stop recording, keep what is on disk, count what was queued as dropped."""
        self._state = 'error'
        self._error = message
        for item in self._queue:
            self._stats[item[0]].dropped += 1
        if self._images:
            self._stats[topics.IMAGE].dropped += len(self._images)
        self._queue.clear()
        self._images.clear()
        self._queued_bytes = 0
        self._images_in_queue = 0
        self._room.notify_all()
        self._writer.abort()

    # ------------------------------------------------------------ control
    def stats(self) -> RecorderStats:
        with self._lock:
            return RecorderStats(self._state, self.path, self._error,
                                 {k: TopicStats(**vars(v)) for k, v in self._stats.items()},
                                 self._writer.bytes_written, len(self._queue) + len(self._images))

    def stop(self, timeout: float = 30.0) -> RecorderStats:
        """Write what is queued, close the recording (summary, footer, metadata) and return the counts."""
        with self._lock:
            self._stopping = True
            self._ready.notify()
            self._image_ready.notify()
        deadline = time.monotonic() + timeout
        self._image_thread.join(timeout)
        self._thread.join(max(0.1, deadline - time.monotonic()))
        with self._lock:
            if self._thread.is_alive():  # the disk is too slow: what is still queued is dropped, counted
                self._fail(f'the writer did not finish within {timeout:g} s')
            elif self._state == 'recording':
                try:
                    self._writer.close()
                    self._state = 'stopped'
                except BagError as err:
                    self._fail(str(err))
        return self.stats()
