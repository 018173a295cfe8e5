"""The camera node: one image source → ``/smart/camera/image_raw`` (sensor_msgs/Image, bgr8), and JPEG on request."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
import contextlib
import ctypes
from dataclasses import dataclass
import statistics
import struct
import threading
import time
from typing import TypeVar

import cv2
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rclpy.node import Node
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import CompressedImage, Image

from smart_camera.exceptions import SourceConfigError, SourceReadError
from smart_camera.sources import FrameSource, make_source
from smart_common import topics
from smart_ros.node_main import run_node
from smart_ros.param_spec import param
from smart_ros.params import ParameterError, declare_config

JPEG_FORMAT = 'bgr8; jpeg compressed bgr8'  # what image_transport's compressed plugin writes in ``format``

#: Called in the capture thread with each new frame (BGR, possibly a view of the snapshot), its capture
#: stamp (ns) and frame_id: how vision in the same process takes frames without DDS (smart_vision.camera_vision).
FrameSink = Callable[[np.ndarray, int, str], None]
T = TypeVar('T')
DIAGNOSTICS_PERIOD = 1.0  # s between /diagnostics
IDLE_DIAGNOSTICS_PERIOD = 5.0  # s between them while vision says the arena is idle
_FAILED = object()  # what CameraNode._rcl returns for a call that failed


class _Stopped(Exception):
    """Raised in the capture thread when the node is being destroyed or the context is shut down."""


@dataclass
class CameraConfig:
    """The camera node's parameters (docs/vision.md); rate, frame_id, backoffs and clock use may change at run
    time (the capture thread reads them on every frame)."""

    source: str = param('', 'http(s) snapshot URL (one GET per frame), a folder of images (or folder:PATH), a '
                            'device index (0), a video file or a stream URL for OpenCV VideoCapture (cv: prefix '
                            'forces VideoCapture for an http MJPEG stream)')
    rate: float = param(30.0, 'frames per second for HTTP and folder sources (VideoCapture sources run at their '
                              'own rate)', unit='1/s', range=(0.0, None), min_exclusive=True, read_only=False)
    frame_id: str = param('camera', 'header.frame_id of the images', read_only=False)
    timeout: float = param(2.0, 'HTTP connect/read timeout', unit='s', range=(0.0, None), min_exclusive=True)
    loop: bool = param(True, 'replay a folder source in a loop (false: stop with an error at its end)')
    backoff_initial: float = param(0.2, 'first retry delay of a failing source (doubled per failure)', unit='s',
                                   range=(0.0, None), min_exclusive=True, read_only=False)
    backoff_max: float = param(5.0, 'largest retry delay', unit='s', range=(0.0, None), min_exclusive=True,
                               read_only=False)
    use_capture_time: bool = param(True, "stamp HTTP frames with the camera's X-Capture-Wall-Time header when it "
                                         'sends one and it agrees with our clock', read_only=False)
    max_clock_offset: float = param(1.0, 'largest accepted difference between the camera clock and ours',
                                    unit='s', range=(0.0, None), read_only=False)
    publish_compressed: bool = param(False, 'also publish each frame as JPEG (sensor_msgs/CompressedImage) on '
                                            '/smart/camera/image_raw/compressed, for vision on another host; '
                                            'encoded only while something subscribes')
    jpeg_quality: int = param(80, 'JPEG quality of the compressed image', range=(1, 100), read_only=False)
    idle_rate: float = param(10.0, 'frames per second while vision in this process (camera_vision) reports the '
                                   'arena idle (nothing moved for a second; never slower than vision can take '
                                   'without going stale); the full rate is back on the first frame where '
                                   'something moves; >= rate: always rate', unit='1/s', range=(0.0, None),
                             min_exclusive=True, read_only=False)


def _cdr_align(out: bytearray, n: int) -> None:
    """Pad ``out`` so the next field starts at a multiple of ``n`` (counted after the 4-byte encapsulation)."""
    out += bytes((-(len(out) - 4)) % n)


def _cdr_string(out: bytearray, text: str) -> None:
    raw = text.encode() + b'\0'
    _cdr_align(out, 4)
    out += struct.pack('<I', len(raw))
    out += raw


def image_cdr(frame: np.ndarray, stamp_ns: int, frame_id: str) -> bytes:
    """The serialized bgr8 ``sensor_msgs/Image`` of ``frame`` (plain CDR, little endian), ready to publish.

    Publishing these bytes (``Publisher.publish(bytes)``) skips rclpy's Python → C message
    conversion and the CDR serialization, two more copies of the 2.7 MB of a 720p frame:
    the pixels are copied once, from ``frame`` (a view of the snapshot) into the bytes.
    The same bytes as ``rclpy.serialization.serialize_message`` of that Image (padding zeroed).
    """
    if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
        raise ValueError(f'a bgr8 frame is (height, width, 3) uint8, not {frame.shape} {frame.dtype}')
    height, width = int(frame.shape[0]), int(frame.shape[1])
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    head = bytearray(b'\x00\x01\x00\x00')  # encapsulation: plain CDR, little endian
    head += struct.pack('<iI', sec, nsec)
    _cdr_string(head, frame_id)
    _cdr_align(head, 4)
    head += struct.pack('<II', height, width)
    _cdr_string(head, 'bgr8')
    head += b'\x00'  # is_bigendian
    _cdr_align(head, 4)
    head += struct.pack('<II', width * 3, frame.size)  # step, then the length of data
    if not frame.flags.c_contiguous:  # e.g. a bottom-up BMP's reversed rows, or padded rows
        frame = np.ascontiguousarray(frame)
    return b''.join((head, memoryview(frame).cast('B')))


def compressed_cdr(jpeg: bytes | memoryview, stamp_ns: int, frame_id: str, fmt: str = JPEG_FORMAT) -> bytes:
    """The serialized ``sensor_msgs/CompressedImage`` of encoded bytes (plain CDR, little endian)."""
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    head = bytearray(b'\x00\x01\x00\x00')
    head += struct.pack('<iI', sec, nsec)
    _cdr_string(head, frame_id)
    _cdr_string(head, fmt)
    _cdr_align(head, 4)
    head += struct.pack('<I', len(jpeg))
    return b''.join((head, jpeg))


def encode_jpeg(frame: np.ndarray, quality: int) -> memoryview:
    """``frame`` (bgr8) as JPEG bytes at ``quality`` (1-100); ValueError when OpenCV refuses it."""
    ok, buf = cv2.imencode('.jpg', frame, (cv2.IMWRITE_JPEG_QUALITY, int(quality)))
    if not ok:
        raise ValueError(f'JPEG encoding of a {frame.shape} frame failed')
    return memoryview(buf).cast('B')


class CameraNode(Node):
    """Reads frames from one source in its own thread and publishes the newest.

    Parameters: the fields of :class:`CameraConfig` (source, rate, frame_id,
    timeout, loop, backoff_initial, backoff_max, use_capture_time,
    max_clock_offset, publish_compressed, jpeg_quality, idle_rate; described there and
    in docs/vision.md). Paced sources (HTTP, folders) are read at ``rate``, or at
    ``idle_rate`` while vision in the same process says the arena is idle (:meth:`set_idle`).

    The stamp is the capture time: the camera's header when trusted, else the
    time the request was sent (for VideoCapture and folders: when the read began).
    An HTTP frame whose ``X-Frame-Index`` equals the previous one is not new
    (camera slower than ``rate``, or frozen) and is not published.

    Publishes ``/smart/camera/image_raw`` (bgr8, sensor-data QoS, depth 1,
    stamp = capture time) straight from the capture thread; with ``publish_compressed``
    also ``/smart/camera/image_raw/compressed`` (sensor_msgs/CompressedImage, JPEG at
    ``jpeg_quality``, same stamp and QoS), encoded only while it has a subscriber; and
    ``/diagnostics`` (once a second: frames, failures, last error, JPEG size and time).
    Nothing queues: each frame is published as soon as it is read, and the depth-1 QoS
    keeps only the newest for a slow reader.
    While nothing subscribes to the raw image, frames are read (the source stays watched)
    but not published.

    ``frame_sink`` (in-process use, not a parameter) is called from the capture thread with
    every new frame, whether or not anything subscribes: vision in the same process
    (``camera_vision``). ``on_capture_end(reason)`` is called once if the capture thread
    ends without :meth:`destroy_node` asking it to (an error in it): that process then exits
    non-zero so the runner starts it again, instead of serving stale worlds forever.
    """

    def __init__(self, *, frame_sink: FrameSink | None = None,
                 on_capture_end: Callable[[str], None] | None = None, **kwargs) -> None:
        super().__init__('camera', **kwargs)
        self._sink = frame_sink
        self._on_capture_end = on_capture_end
        self.config: CameraConfig = declare_config(self, CameraConfig)
        self.source: FrameSource = make_source(self.config.source, self.config.timeout, self.config.loop)
        qos = QoSProfile(
            history=qos_profile_sensor_data.history,
            depth=1,
            reliability=qos_profile_sensor_data.reliability,
            durability=qos_profile_sensor_data.durability,
        )
        self._pub = self.create_publisher(Image, topics.IMAGE, qos)
        self._jpeg_pub = (self.create_publisher(CompressedImage, topics.IMAGE_COMPRESSED, qos)
                          if self.config.publish_compressed else None)
        self._jpeg_stats: deque[tuple[int, float]] = deque(maxlen=300)  # (bytes, encode s) of the last JPEGs
        self.compressed = 0
        self._diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._wake = threading.Event()  # the pace changed (set_idle) or the node stops: the wait ends early
        self._idle_gap: float | None = None  # set_idle: the longest gap vision takes while idle; None = rate
        self._last_read = 0.0  # monotonic time the last paced read began
        self.frames = 0
        self.published = 0
        self.unread = 0  # frames read while nothing subscribed to the image (not published)
        self.handed = 0  # frames given to frame_sink (vision in this process)
        self.failures = 0
        self.repeats = 0
        # (stamp → frame read, stamp → published) of the last frames, s: where the capture time goes
        self._stage_times: deque[tuple[float, float]] = deque(maxlen=300)
        self._last_index: int | None = None
        self._repeats_in_row = 0  # the same X-Frame-Index again, in a row
        self._backoff = self.config.backoff_initial  # s before the next retry of a failing source
        self._next_time = 0.0  # monotonic time of the next read (paced sources)
        self.consecutive_failures = 0
        self.last_error = ''
        self._last_frame_time = 0.0
        self._diag_timer = self.create_timer(DIAGNOSTICS_PERIOD, self._diagnostics_callback)
        self._thread = threading.Thread(target=self._capture_main, name='camera-capture', daemon=True)
        self._thread.start()
        self.get_logger().info(f'camera: publishing {self.source.describe()} on {topics.IMAGE}')

    # ------------------------------------------------------------ capture thread
    def _capture_main(self) -> None:
        set_thread_name('camera-capture')  # bench/graph_cpu.py tells this thread's CPU from vision's
        reason = 'capture loop ended'
        try:
            self._capture_loop()
        except Exception as err:  # a bug or an unexpected error: say so, and let the owner know
            reason = f'capture thread failed: {type(err).__name__}: {err}'
            self.get_logger().fatal(reason)
        if not self._stop.is_set() and self._on_capture_end is not None:
            self._on_capture_end(reason)

    def _capture_loop(self) -> None:
        self._backoff = self.config.backoff_initial
        self._next_time = time.monotonic()
        try:
            while not self._stop.is_set():
                if self.source.paced:
                    self._wait_turn()
                got = self._read_new_frame()
                if got is not None:
                    self._deliver(*got)
        except _Stopped:
            pass
        self.source.close()

    def set_idle(self, longest: float | None) -> None:
        """Vision in this process: the arena is idle, a frame every ``longest`` s at most will do; None: it is not.

        While idle, frames come at ``idle_rate`` (at least every ``longest`` s, at most at ``rate``)
        and diagnostics every 5 s; None ends a wait at once, so the next frame comes at ``rate``
        after the last. Any thread.
        """
        self._idle_gap = longest
        self._wake.set()
        self._diag_timer.timer_period_ns = int(1e9 * (DIAGNOSTICS_PERIOD if longest is None
                                                      else IDLE_DIAGNOSTICS_PERIOD))

    def _wait_turn(self) -> None:
        """Until this frame's turn at ``rate``, or at the idle pace (raises _Stopped when asked to stop meanwhile)."""
        while True:
            due = self._next_time
            gap = self._idle_gap
            if gap is not None:
                due = max(due, self._last_read + min(gap, 1.0 / self.config.idle_rate))
            delay = due - time.monotonic()
            if delay <= 0:
                break
            woken = self._wake.wait(delay)
            if self._stop.is_set():
                raise _Stopped
            if not woken:
                break
            self._wake.clear()  # the pace changed: wait for the new turn
        now = time.monotonic()
        self._last_read = now
        self._next_time = max(self._next_time + 1.0 / self.config.rate, now)

    def _read_new_frame(self) -> tuple[np.ndarray, int, int] | None:
        """(frame, capture stamp ns, read ns) of a new frame; None for a failed read (after its backoff) or a repeat."""
        stamp_ns = time.time_ns()
        try:
            frame = self.source.read()
        except SourceReadError as err:
            self.failures += 1
            self.consecutive_failures += 1
            self.last_error = str(err)
            self.get_logger().warning(f'{err}; retrying in {self._backoff:.1f} s', throttle_duration_sec=5.0)
            if self._stop.wait(self._backoff):
                raise _Stopped from None
            self._backoff = min(self._backoff * 2.0, self.config.backoff_max)
            self._next_time = time.monotonic()
            return None
        if self.source.frame_index is not None and self.source.frame_index == self._last_index:
            # The camera has no new frame yet (or is frozen): nothing to publish. Ask again soon,
            # a few times, so a camera running at our rate but out of phase is not halved.
            self.repeats += 1
            self._repeats_in_row += 1
            if self._repeats_in_row <= 3:
                self._next_time = time.monotonic() + 0.25 / self.config.rate
                self._last_read = 0.0  # soon, idle or not
            return None
        self._repeats_in_row = 0
        self._last_index = self.source.frame_index
        # Trust the camera's own clock only when it agrees with ours (same host, or synced).
        capture = self.source.capture_ns
        if (self.config.use_capture_time and capture is not None
                and abs(capture - stamp_ns) < self.config.max_clock_offset * 1e9):
            stamp_ns = capture
        if self.consecutive_failures:
            self.get_logger().info(f'{self.source.describe()}: frames again after {self.consecutive_failures} '
                                   'failures')
        self.consecutive_failures = 0
        self._backoff = self.config.backoff_initial
        return frame, stamp_ns, time.time_ns()

    def _deliver(self, frame: np.ndarray, stamp_ns: int, read_ns: int) -> None:
        """A new frame to vision in this process, to the image topic and the JPEG one while they have readers."""
        with self._lock:
            self.frames += 1
            self._last_frame_time = time.monotonic()
        if self._sink is not None:
            # Before publishing: vision in this process waits for no copy into a message.
            self._sink(frame, stamp_ns, self.config.frame_id)
            self.handed += 1
        # The JPEG only while someone (vision on another host) subscribes: the count is a local
        # look-up, the encoding ~5-10 ms. It does not depend on a raw reader on this host.
        wanted = self._rcl('subscription count', lambda: (
            self._pub.get_subscription_count() > 0,
            self._jpeg_pub is not None and self._jpeg_pub.get_subscription_count() > 0))
        if wanted is _FAILED:
            return
        raw_wanted, jpeg_wanted = wanted
        if not raw_wanted and not jpeg_wanted:
            # No reader: the 2.7 MB copy into a message would be thrown away. The frame still
            # counts (the camera is alive); the first reader gets the next frame.
            self.unread += 1
            return
        if raw_wanted:
            # Published right here (rclpy publishers are thread-safe): handing the frame to the
            # executor thread cost a wake-up and a GIL hand-over per frame (docs/latency.md).
            # Depth-1 best-effort QoS: a reader that is behind gets the newest frame only.
            msg = image_cdr(frame, stamp_ns, self.config.frame_id)
            if self._rcl('publish', lambda: self._pub.publish(msg)) is _FAILED:
                return
            self.published += 1
            self._stage_times.append(((read_ns - stamp_ns) * 1e-9, (time.time_ns() - stamp_ns) * 1e-9))
        # After the raw image, so a reader on this host waits for no encoding.
        if jpeg_wanted:
            self._publish_jpeg(frame, stamp_ns)

    def _publish_jpeg(self, frame: np.ndarray, stamp_ns: int) -> None:
        """Encode and publish one JPEG."""
        t0 = time.perf_counter()
        try:
            jpeg = encode_jpeg(frame, self.config.jpeg_quality)
        except (ValueError, cv2.error) as err:
            self.failures += 1
            self.last_error = f'jpeg: {err}'
            return
        encoded = time.perf_counter() - t0
        if self._rcl('publish compressed',
                     lambda: self._jpeg_pub.publish(compressed_cdr(jpeg, stamp_ns, self.config.frame_id))) is _FAILED:
            return
        self.compressed += 1
        self._jpeg_stats.append((len(jpeg), encoded))

    def _rcl(self, what: str, call: Callable[[], T]) -> T | object:
        """``call()`` (an rcl call from the capture thread); ``_FAILED`` when it failed, counted as a failure.

        rclpy raises plain exceptions (RCLError) once the context is shut down, e.g. by Ctrl-C
        before destroy_node: then the capture loop ends (_Stopped) instead.
        """
        try:
            result = call()
        except Exception as err:
            if self._stop.is_set() or not self.context.ok():
                raise _Stopped from err
            self.failures += 1
            self.last_error = f'{what}: {err}'
            return _FAILED
        return result

    # ------------------------------------------------------------ executor side

    def _diagnostics_callback(self) -> None:
        status = DiagnosticStatus()
        status.name = 'smart/camera'
        status.hardware_id = self.source.describe()
        age = time.monotonic() - self._last_frame_time if self._last_frame_time else float('inf')
        if self.consecutive_failures:
            status.level = DiagnosticStatus.ERROR
            status.message = f'source failing: {self.last_error}'
        elif age > 2.0:
            status.level = DiagnosticStatus.WARN
            status.message = 'no frame yet' if not self.frames else f'no frame for {age:.1f} s'
        else:
            status.level = DiagnosticStatus.OK
            status.message = 'streaming'
        status.values = [
            KeyValue(key='frames', value=str(self.frames)),
            KeyValue(key='published', value=str(self.published)),
            KeyValue(key='unread_not_published', value=str(self.unread)),
            *([KeyValue(key='handed_to_vision', value=str(self.handed))] if self._sink is not None else []),
            KeyValue(key='repeated_frames_skipped', value=str(self.repeats)),
            KeyValue(key='failures', value=str(self.failures)),
            KeyValue(key='last_error', value=self.last_error),
            *self._stage_values(),
            *self._jpeg_values(),
        ]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [status]
        self._diag_pub.publish(arr)

    def _stage_values(self) -> list[KeyValue]:
        """Medians over the last frames of capture stamp → frame read and → published (ms)."""
        stages = list(self._stage_times)
        if not stages:
            return []
        return [KeyValue(key='capture_to_read_ms', value=f'{statistics.median(s[0] for s in stages) * 1000:.2f}'),
                KeyValue(key='capture_to_published_ms',
                         value=f'{statistics.median(s[1] for s in stages) * 1000:.2f}')]

    def _jpeg_values(self) -> list[KeyValue]:
        """JPEGs published, and the median size (bytes) and encoding time (ms) of the last ones."""
        stats = list(self._jpeg_stats)
        if self._jpeg_pub is None:
            return []
        values = [KeyValue(key='compressed_published', value=str(self.compressed))]
        if stats:
            values += [KeyValue(key='jpeg_bytes', value=str(int(statistics.median(s[0] for s in stats)))),
                       KeyValue(key='jpeg_encode_ms', value=f'{statistics.median(s[1] for s in stats) * 1000:.2f}')]
        return values

    def destroy_node(self) -> None:
        self._stop.set()
        self._wake.set()
        if self._thread.is_alive():
            self._thread.join(timeout=self.config.timeout + 1.0)
        super().destroy_node()


def set_thread_name(name: str) -> None:
    """Name the calling OS thread (Linux ``prctl(PR_SET_NAME)``, 15 characters) for /proc and top; else nothing."""
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(15, name.encode()[:15], 0, 0, 0)


def main(args: list[str] | None = None) -> int:
    return run_node('camera', CameraNode, (SourceConfigError, ParameterError), args=args)


if __name__ == '__main__':
    raise SystemExit(main())
