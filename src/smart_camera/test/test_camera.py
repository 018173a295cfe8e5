"""Tests of the camera sources and of the camera node (in-process, local HTTP server on port 0)."""

from __future__ import annotations

from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
import itertools
import statistics
import threading
import time

import cv2
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import CompressedImage, Image

from smart_camera.camera_node import JPEG_FORMAT, CameraNode, compressed_cdr, encode_jpeg, image_cdr
from smart_camera.exceptions import SourceConfigError, SourceReadError
from smart_camera.sources import (
    FolderSource,
    HttpSnapshotSource,
    VideoCaptureSource,
    bmp_view,
    decode_image,
    make_source,
)
from smart_common import topics


def frame(value: int, w: int = 64, h: int = 48) -> np.ndarray:
    img = np.zeros((h, w, 3), np.uint8)
    img[:, :, 0] = value
    img[:, :, 2] = np.arange(w, dtype=np.uint8)[None, :]
    return img


class SnapshotServer:
    """Serves BMP snapshots whose blue channel counts requests; can be told to fail."""

    def __init__(self) -> None:
        self.count = 0
        self.fail = False
        self.frozen = False
        self.capture_time: float | None = None
        outer = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = 'HTTP/1.1'

            def do_GET(self):
                if outer.fail:
                    self.send_response(503)
                    self.send_header('Content-Length', '0')
                    self.end_headers()
                    return
                if not outer.frozen:
                    outer.count += 1
                _ok, data = cv2.imencode('.bmp', frame(outer.count % 256))
                body = data.tobytes()
                self.send_response(200)
                self.send_header('Content-Type', 'image/bmp')
                self.send_header('Content-Length', str(len(body)))
                self.send_header('X-Frame-Index', str(outer.count))
                if outer.capture_time is not None:
                    self.send_header('X-Capture-Wall-Time', f'{outer.capture_time:.6f}')
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, *args):
                return

        self.server = ThreadingHTTPServer(('127.0.0.1', 0), Handler)
        self.url = f'http://127.0.0.1:{self.server.server_address[1]}/snapshot.bmp'
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()


@pytest.fixture
def server():
    s = SnapshotServer()
    yield s
    s.close()


def test_make_source_kinds_and_bad_values(tmp_path):
    cv2.imwrite(str(tmp_path / 'a.png'), frame(1))
    assert isinstance(make_source('http://127.0.0.1:1/x.bmp'), HttpSnapshotSource)
    assert isinstance(make_source(str(tmp_path)), FolderSource)
    assert isinstance(make_source(f'folder:{tmp_path}'), FolderSource)
    assert isinstance(make_source('0'), VideoCaptureSource)
    with pytest.raises(SourceConfigError, match='empty'):
        make_source('  ')
    with pytest.raises(SourceConfigError, match='no such file'):
        make_source(str(tmp_path / 'nothing.avi'))
    with pytest.raises(SourceConfigError, match='host'):
        make_source('http:///x.bmp')
    with pytest.raises(SourceConfigError, match='unsupported URL scheme'):
        make_source('gopher://x/y')
    empty = tmp_path / 'empty'
    empty.mkdir()
    with pytest.raises(SourceConfigError, match='no images'):
        make_source(str(empty))


def test_folder_source_replays_in_order(tmp_path):
    for i in (3, 1, 2):
        cv2.imwrite(str(tmp_path / f'{i:03d}.png'), frame(i))
    src = FolderSource(tmp_path, loop=False)
    assert [int(src.read()[0, 0, 0]) for _ in range(3)] == [1, 2, 3]
    with pytest.raises(SourceReadError, match='replayed'):
        src.read()


def test_http_source_reads_and_reports_failure(server):
    src = HttpSnapshotSource(server.url)
    a, b = src.read(), src.read()
    assert a.shape == (48, 64, 3) and int(b[0, 0, 0]) == int(a[0, 0, 0]) + 1
    assert src.frame_index == server.count and src.capture_ns is None
    server.fail = True
    with pytest.raises(SourceReadError, match='503'):
        src.read()
    dead = HttpSnapshotSource('http://127.0.0.1:9/none.bmp', timeout=0.5)
    with pytest.raises(SourceReadError, match='GET'):
        dead.read()


def test_video_file_source(tmp_path):
    path = tmp_path / 'clip.avi'
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*'MJPG'), 10, (64, 48))
    if not writer.isOpened():
        pytest.skip('this OpenCV build cannot write MJPG AVI files')
    for i in range(5):
        writer.write(frame(40 * i))
    writer.release()
    src = make_source(str(path))
    assert isinstance(src, VideoCaptureSource)
    got = [int(src.read()[10, 10, 0]) for _ in range(5)]
    assert all(abs(g - 40 * i) < 12 for i, g in enumerate(got)), got
    with pytest.raises(SourceReadError, match='no frame'):
        src.read()


@pytest.mark.parametrize(('h', 'w', 'frame_id'), [(720, 1280, 'camera'), (17, 63, 'cam'), (5, 7, '')])
def test_image_cdr_is_what_rclpy_serializes(h, w, frame_id):
    img = np.random.default_rng(w).integers(0, 255, (h, w, 3), dtype=np.uint8)
    data = image_cdr(img, 1_500_000_123, frame_id)
    msg = Image(height=h, width=w, encoding='bgr8', is_bigendian=0, step=3 * w, data=img.tobytes())
    msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id = 1, 500_000_123, frame_id
    ref = serialize_message(msg)  # its alignment padding bytes are not zeroed: compare the fields
    assert len(data) == len(ref) and data[:4] == ref[:4] and data[-img.size:] == ref[-img.size:]
    back = deserialize_message(data, Image)
    assert (back.header.stamp.sec, back.header.stamp.nanosec, back.header.frame_id) == (1, 500_000_123, frame_id)
    assert (back.height, back.width, back.encoding, back.is_bigendian, back.step) == (h, w, 'bgr8', 0, 3 * w)
    assert np.array_equal(np.frombuffer(back.data, np.uint8).reshape(h, w, 3), img)
    # a strided view (bottom-up BMP rows) gives the same bytes as its contiguous copy
    assert image_cdr(img[::-1], 0, frame_id) == image_cdr(np.ascontiguousarray(img[::-1]), 0, frame_id)
    with pytest.raises(ValueError, match='bgr8'):
        image_cdr(img[:, :, 0], 0, frame_id)


@pytest.mark.parametrize('w', [64, 63])  # 63: rows padded to 4 bytes
def test_bmp_fast_path_matches_opencv(w, tmp_path):
    img = np.random.default_rng(w).integers(0, 255, (17, w, 3), dtype=np.uint8)
    ok, enc = cv2.imencode('.bmp', img)
    assert ok
    data = enc.tobytes()
    view = bmp_view(data)
    assert view is not None and np.array_equal(view, img)
    assert np.array_equal(view, cv2.imdecode(enc, cv2.IMREAD_COLOR))
    # a top-down BMP (negative height) is read the right way up too
    top_down = bytearray(data)
    top_down[22:26] = (-17).to_bytes(4, 'little', signed=True)
    assert np.array_equal(bmp_view(bytes(top_down)), img[::-1])
    # the message gets exactly the pixels, from the strided view
    msg = deserialize_message(image_cdr(decode_image(data, 'x'), 0, 'camera'), Image)
    assert np.array_equal(np.frombuffer(msg.data, np.uint8).reshape(17, w, 3), img)
    # anything else goes to OpenCV (PNG) or is refused
    ok, png = cv2.imencode('.png', img)
    assert bmp_view(png.tobytes()) is None and np.array_equal(decode_image(png.tobytes(), 'x'), img)
    assert bmp_view(data[:60]) is None
    with pytest.raises(SourceReadError):
        decode_image(b'BM' + bytes(10), 'x')


def test_camera_node_publishes_retries_and_diagnoses(ros, server):
    node = CameraNode(context=ros.context, parameter_overrides=[
        Parameter('source', value=server.url), Parameter('rate', value=50.0),
        Parameter('backoff_initial', value=0.05), Parameter('backoff_max', value=0.2),
    ])
    ros.add(node)
    images: list[Image] = []
    diags: list[DiagnosticArray] = []
    ros.node.create_subscription(Image, topics.IMAGE, images.append, qos_profile_sensor_data)
    ros.node.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 10)
    ros.spin_until(lambda: len(images) >= 3, what='three images')
    img = images[-1]
    assert (img.width, img.height, img.encoding) == (64, 48, 'bgr8')
    stamp = img.header.stamp.sec + img.header.stamp.nanosec * 1e-9
    assert abs(stamp - time.time()) < 5.0
    server.fail = True

    def error_reported():
        return any(s.name == 'smart/camera' and s.level == DiagnosticStatus.ERROR for d in diags for s in d.status)

    ros.spin_until(error_reported, timeout=10, what='an ERROR diagnostic while the source fails')
    assert node.failures > 0
    server.fail = False
    n = len(images)
    ros.spin_until(lambda: len(images) > n + 2, timeout=10, what='images again after the source recovered')
    # A frozen camera (same X-Frame-Index) publishes nothing new.
    server.frozen = True
    ros.spin_until(lambda: node.repeats > 5, timeout=10, what='repeated frames skipped')
    n = len(images)
    repeats = node.repeats
    ros.spin_until(lambda: node.repeats > repeats + 10, timeout=10, what='more repeated frames')
    assert len(images) <= n + 1  # at most the one already in flight
    # The camera's capture time header is used when it agrees with our clock.
    server.capture_time = time.time() - 0.25
    server.frozen = False
    ros.spin_until(lambda: len(images) > n + 2, timeout=10, what='images after the freeze')
    last = images[-1].header.stamp
    assert abs(last.sec + last.nanosec * 1e-9 - server.capture_time) < 1e-3


def test_camera_node_rejects_bad_source(ros):
    with pytest.raises(SourceConfigError):
        CameraNode(context=ros.context, parameter_overrides=[Parameter('source', value='/no/such/video.mp4')])


@pytest.mark.parametrize('frame_id', ['camera', 'cam', ''])
def test_compressed_cdr_is_a_compressed_image_rclpy_reads(frame_id):
    img = frame(90, 64, 48)
    jpeg = encode_jpeg(img, 85)
    data = compressed_cdr(jpeg, 2_000_000_007, frame_id)
    back = deserialize_message(data, CompressedImage)
    assert (back.header.stamp.sec, back.header.stamp.nanosec, back.header.frame_id) == (2, 7, frame_id)
    assert back.format == JPEG_FORMAT
    assert bytes(back.data) == bytes(jpeg)
    ref = CompressedImage(format=JPEG_FORMAT, data=bytes(jpeg))
    ref.header.stamp.sec, ref.header.stamp.nanosec, ref.header.frame_id = 2, 7, frame_id
    assert len(serialize_message(ref)) == len(data)
    decoded = cv2.imdecode(np.frombuffer(back.data, np.uint8), cv2.IMREAD_COLOR)
    assert decoded.shape == img.shape and np.abs(decoded.astype(int) - img).mean() < 3


def test_camera_node_encodes_jpeg_only_while_subscribed(ros, server):
    node = CameraNode(context=ros.context, parameter_overrides=[
        Parameter('source', value=server.url), Parameter('rate', value=50.0),
        Parameter('publish_compressed', value=True), Parameter('jpeg_quality', value=70),
    ])
    ros.add(node)
    images: list[Image] = []
    ros.node.create_subscription(Image, topics.IMAGE, images.append, qos_profile_sensor_data)
    ros.spin_until(lambda: len(images) >= 5, what='five raw images')
    assert node.compressed == 0  # nobody subscribed to the JPEG yet: nothing encoded
    jpegs: list[CompressedImage] = []
    ros.node.create_subscription(CompressedImage, topics.IMAGE_COMPRESSED, jpegs.append,
                                 qos_profile_sensor_data)
    ros.spin_until(lambda: len(jpegs) >= 3, what='three JPEG images')
    msg = jpegs[-1]
    assert msg.format == JPEG_FORMAT and msg.header.frame_id == 'camera'
    decoded = cv2.imdecode(np.frombuffer(msg.data, np.uint8), cv2.IMREAD_COLOR)
    assert decoded.shape == (48, 64, 3)
    # the same frame as a raw image of the same stamp (the raw one is published first)
    ros.spin_until(lambda: any(i.header.stamp == msg.header.stamp for i in images), what='the raw twin')
    raw = next(i for i in images if i.header.stamp == msg.header.stamp)
    pixels = np.frombuffer(raw.data, np.uint8).reshape(48, 64, 3)
    assert np.abs(decoded.astype(int) - pixels).mean() < 4
    assert node._jpeg_values()[0].value != '0'


def test_camera_without_publish_compressed_offers_no_jpeg_topic(ros, server):
    node = CameraNode(context=ros.context, parameter_overrides=[Parameter('source', value=server.url)])
    ros.add(node)
    images: list[Image] = []
    ros.node.create_subscription(Image, topics.IMAGE, images.append, qos_profile_sensor_data)
    ros.spin_until(lambda: len(images) >= 2, what='two raw images')
    assert ros.node.count_publishers(topics.IMAGE_COMPRESSED) == 0


def test_camera_node_publishes_only_while_someone_subscribes(ros, server):
    node = CameraNode(context=ros.context, parameter_overrides=[
        Parameter('source', value=server.url), Parameter('rate', value=50.0)])
    ros.add(node)
    ros.spin_until(lambda: node.unread >= 5, timeout=10, what='frames read with no subscriber')
    assert node.published == 0
    images: list[Image] = []
    ros.node.create_subscription(Image, topics.IMAGE, images.append, qos_profile_sensor_data)
    ros.spin_until(lambda: len(images) >= 3, timeout=10, what='images once subscribed')
    assert node.frames >= node.unread + node.published


def test_jpeg_is_published_for_a_remote_reader_without_a_raw_reader(ros, server):
    # The camera host of a two-host set-up: vision (and so the raw reader) is on the other host.
    node = CameraNode(context=ros.context, parameter_overrides=[
        Parameter('source', value=server.url), Parameter('rate', value=50.0),
        Parameter('publish_compressed', value=True)])
    ros.add(node)
    jpegs: list[CompressedImage] = []
    ros.node.create_subscription(CompressedImage, topics.IMAGE_COMPRESSED, jpegs.append,
                                 qos_profile_sensor_data)
    ros.spin_until(lambda: len(jpegs) >= 3, timeout=10, what='JPEG images with no raw reader')
    assert node.published == 0 and node.compressed >= 3


def test_the_capture_thread_ends_quietly_when_the_context_shuts_down_first(server):
    # Ctrl-C: rclpy's signal handler shuts the context down while the capture thread still runs;
    # destroy_node comes later. The thread used to die with RCLError "publisher's context is
    # invalid" from get_subscription_count (found by bench/soak.py in the camera's log).
    import rclpy
    from rclpy.context import Context

    errors = []
    previous = threading.excepthook
    threading.excepthook = lambda args: errors.append(args.exc_value)
    context = Context()
    rclpy.init(context=context)
    node = CameraNode(context=context, parameter_overrides=[
        Parameter('source', value=server.url), Parameter('rate', value=50.0)])
    try:
        deadline = time.monotonic() + 10
        while node.frames < 3:
            assert time.monotonic() < deadline, 'the camera read no frames'
            time.sleep(0.02)
        rclpy.shutdown(context=context)
        node._thread.join(timeout=10)
        assert not node._thread.is_alive(), 'the capture thread did not end after the context shut down'
        assert errors == []
    finally:
        threading.excepthook = previous
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_idle_pace_while_vision_says_so_and_the_full_rate_at_once_when_not(ros, server):
    stamps: list[float] = []  # monotonic time each frame reached the sink (vision in this process)
    node = CameraNode(context=ros.context, frame_sink=lambda *_: stamps.append(time.monotonic()),
                      parameter_overrides=[Parameter('source', value=server.url), Parameter('rate', value=40.0),
                                           Parameter('idle_rate', value=5.0)])
    try:
        def gaps(since: float) -> list[float]:
            t = [s for s in stamps if s >= since]
            return [b - a for a, b in itertools.pairwise(t)]

        ros.spin_until(lambda: len(stamps) > 10, what='frames at the full rate')
        node.set_idle(0.5)  # vision: idle, it can take 0.5 s between frames; idle_rate (5/s) is sooner
        assert node._diag_timer.timer_period_ns == 5_000_000_000  # diagnostics every 5 s while idle
        idle_from = time.monotonic() + 0.3  # the frame under way may still come at the full rate
        ros.spin_until(lambda: len(gaps(idle_from)) >= 4, timeout=10, what='frames at the idle pace')
        assert 0.17 <= statistics.median(gaps(idle_from)) <= 0.35, gaps(idle_from)  # idle_rate's 0.2 s, not 0.5
        node.set_idle(0.1)  # a gap shorter than idle_rate's: vision's bound wins
        short_from = time.monotonic() + 0.3
        ros.spin_until(lambda: len(gaps(short_from)) >= 4, timeout=10, what='frames at vision\'s longest gap')
        assert min(gaps(short_from)) >= 0.045 and sorted(gaps(short_from))[1] < 0.15, gaps(short_from)
        # Idle at 1 frame/s; just after a frame, something moves: the next one comes at once, not in 1 s.
        assert node.set_parameters([Parameter('idle_rate', value=1.0)])[0].successful
        node.set_idle(5.0)
        n = len(stamps)
        ros.spin_until(lambda: len(stamps) > n + 1, timeout=10, what='a frame at the slow idle pace')
        n = len(stamps)
        woken = time.monotonic()
        node.set_idle(None)
        ros.spin_until(lambda: len(stamps) > n, timeout=5, what='a frame once no longer idle')
        assert node._diag_timer.timer_period_ns == 1_000_000_000
        assert stamps[n] - woken < 0.3, stamps[n] - woken
        busy_from = time.monotonic()
        ros.spin_until(lambda: len(gaps(busy_from)) >= 8, timeout=10, what='frames at the full rate again')
        assert statistics.median(gaps(busy_from)) < 0.07, gaps(busy_from)  # rate (40/s, or as fast as it reads)
    finally:
        node.destroy_node()
