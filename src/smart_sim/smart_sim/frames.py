"""Camera frames over time: rendering at the frame rate, caching, drops, latency, freezes.

A :class:`FrameSource` serves snapshots rendered on request, at most one per
frame period (so a polled frame is at most ``1 / fps`` old and nobody
watching costs nothing). While an MJPEG stream is open, or an added latency
needs a history of frames, a frame clock renders every ``1 / fps``
wall-clock seconds instead. Each frame is encoded at most once per format (BMP, JPEG), on
request, and cached with the frame.

Imperfections that depend on time live here (the renderer does the image
ones): ``drop`` (probability that a tick produces no new frame: the previous
one is served again), ``latency`` (the served frame is the newest one at
least that old), and the camera-freeze fault (the same old frame for N s).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
import json
import struct
import threading
import time

import cv2
import numpy as np

from .camera import CameraOptions, Renderer, SceneView

ACTIVE_FOR = 2.0  # s a request keeps the camera rendering
# A snapshot request renders a new frame once the newest is this fraction of a frame period
# old. Not 1.0: a client polling at the frame rate asks a little less than one period after
# the frame was stamped (the frame is stamped after its request arrived), so with 1.0 every
# other poll got the previous frame again and a 30 Hz camera node saw ~23 new frames a second.
RENDER_AFTER = 0.75


def bmp_bytes(image: np.ndarray) -> memoryview:
    """A 24-bit top-down BMP of a BGR image: :func:`bmp_buffer`'s, the pixels copied in (treat it as read-only).

    Top-down (negative height, as the BMP format allows): the rows are in image order, so a
    reader gets the pixels as one contiguous block (the camera node publishes them with one copy).
    """
    h, w = image.shape[:2]
    buf, pixels = bmp_buffer(w, h)
    pixels[:] = image.reshape(h, w, 3)
    return buf


def bmp_buffer(width: int, height: int) -> tuple[memoryview, np.ndarray]:
    """An uninitialised 24-bit top-down BMP (header written) and a writable BGR view of its pixels.

    The renderer writes a frame straight into the view, so the BMP costs no copy of its own.
    """
    row = (3 * width + 3) & ~3
    size = 54 + row * height
    buf = np.empty(size, np.uint8)
    struct.pack_into('<2sIHHI', buf, 0, b'BM', size, 0, 0, 54)
    struct.pack_into('<IiiHHIIiiII', buf, 14, 40, width, -height, 1, 24, 0, row * height, 2835, 2835, 0, 0)
    if row != 3 * width:
        buf[54:].reshape(height, row)[:, 3 * width:] = 0  # row padding
    pixels = buf[54:].reshape(height, row)[:, :3 * width].reshape(height, width, 3)
    return memoryview(buf), pixels


@dataclass
class Frame:
    """One rendered frame; ``index`` counts from 1."""

    index: int
    sim_time: float
    wall_time: float  # time.time() at capture
    mono_time: float
    image: np.ndarray
    _encoded: dict[str, bytes | memoryview] = field(default_factory=dict, repr=False)
    truth: str = ''  # JSON [[id, x, y, theta], ...] of the robots at capture
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def encoded(self, fmt: str, jpeg_quality: int = 90) -> bytes | memoryview:
        """The frame as ``'bmp'`` or ``'jpg'`` bytes (encoded once, then cached)."""
        with self._lock:
            data = self._encoded.get(fmt)
            if data is None and fmt == 'bmp':
                data = self._encoded[fmt] = bmp_bytes(self.image)
            if data is None:
                params = [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)] if fmt == 'jpg' else []
                ok, buf = cv2.imencode(f'.{fmt}', self.image, params)
                if not ok:  # pragma: no cover - OpenCV always encodes a uint8 BGR image
                    raise RuntimeError(f'OpenCV could not encode a frame as {fmt}')
                data = buf.tobytes()
                self._encoded[fmt] = data
            return data


class FrameSource:
    """Renders frames at the camera's rate while watched; see the module docstring."""

    def __init__(self, renderer: Renderer, scene: Callable[[], SceneView], options: CameraOptions,
                 seed: int = 0) -> None:
        self.renderer = renderer
        self.options = options
        self._scene = scene
        self._rng = np.random.default_rng(seed)
        self._lock = threading.Condition()
        self._render_lock = threading.RLock()
        self._frames: deque[Frame] = deque()
        self._index = 0
        self._last_request = -1e9
        self._streams = 0
        self._frozen: Frame | None = None
        self._frozen_until = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.rendered = 0
        self.reused = 0
        self._last_version = -2
        self.render_seconds = 0.0

    # ---------------------------------------------------------- lifecycle
    def start(self) -> None:
        """Start the frame clock."""
        self._thread = threading.Thread(target=self._run, name='camera', daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the frame clock and wake every stream."""
        self._stop.set()
        with self._lock:
            self._lock.notify_all()
        if self._thread is not None:
            self._thread.join(2.0)

    @property
    def stopped(self) -> bool:
        return self._stop.is_set()

    # ------------------------------------------------------------- frames
    def _render(self) -> Frame:
        with self._render_lock:  # re-entrant: latest() may hold it already
            t0 = time.perf_counter()
            scene = self._scene()
            wall, mono = time.time(), time.monotonic()
            last = self._frames[-1] if self._frames else None
            same = (last is not None and scene.version >= 0 and scene.version == self._last_version
                    and not self.renderer.random_per_frame)
            if same:
                # nothing moved: the same picture (and its encodings) with a new index and stamp
                image, encoded = last.image, last._encoded
                self.reused += 1
            else:
                # rendered straight into a BMP: the frame's one copy of the pixels, and its BMP encoding
                bmp, image = bmp_buffer(self.options.width, self.options.height)
                self.renderer.render(scene, out=image)
                encoded = {'bmp': bmp}
                self.rendered += 1
            self._last_version = scene.version
            self.render_seconds += time.perf_counter() - t0
            with self._lock:
                self._index += 1
                truth = json.dumps([[r.robot_id, round(r.x, 5), round(r.y, 5), round(r.theta, 5)]
                                    for r in scene.robots], separators=(',', ':'))
                frame = Frame(self._index, scene.time, wall, mono, image, encoded, truth)
                self._frames.append(frame)
                keep = max(2, int(self.options.latency * self.options.fps) + 3)
                while len(self._frames) > keep:
                    self._frames.popleft()
                self._lock.notify_all()
            return frame

    def _ticking(self, now: float) -> bool:
        """Whether the frame clock renders: streams want every frame, added latency needs a history."""
        return self._streams > 0 or (self.options.latency > 0.0 and now - self._last_request < ACTIVE_FOR)

    def _run(self) -> None:
        period = 1.0 / self.options.fps
        next_t = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            if now < next_t:
                self._stop.wait(next_t - now)
                continue
            next_t += period
            if next_t < now:  # fell behind (loaded machine): skip ticks, never queue them
                next_t = now + period
            if not self._ticking(now):
                continue
            if self.options.drop > 0.0 and self._rng.random() < self.options.drop:
                continue  # a dropped tick: the previous frame stays the newest
            self._render()

    def _served(self, now: float) -> Frame | None:
        if self._frozen is not None and now < self._frozen_until:
            return self._frozen
        self._frozen = None
        if not self._frames:
            return None
        if self.options.latency <= 0.0:
            return self._frames[-1]
        for f in reversed(self._frames):
            if now - f.mono_time >= self.options.latency:
                return f
        return self._frames[0]

    def latest(self) -> Frame:
        """The frame a snapshot request gets now.

        With the frame clock ticking (streams, added latency) that is the
        clock's newest frame; otherwise snapshots are rendered on request,
        at most one per ``RENDER_AFTER`` frame period (requests within that
        share a frame), so a polled frame is never older than one period and
        a client polling at the frame rate gets a new frame each time.
        """
        period = RENDER_AFTER / self.options.fps
        now = time.monotonic()
        with self._lock:
            self._last_request = now
            frame = self._served(now)
            if self._frozen is not None or (frame is not None and self._ticking(now)):
                return frame
            if frame is not None and now - frame.mono_time < period:
                return frame
        with self._render_lock:  # one render per period, whoever asks first
            with self._lock:
                frame = self._served(time.monotonic())
            if frame is not None and time.monotonic() - frame.mono_time < period:
                return frame
            if frame is not None and self.options.drop > 0.0 and self._rng.random() < self.options.drop:
                return frame  # dropped: the previous frame again
            return self._render()

    def wait_next(self, after: int, timeout: float = 1.0) -> Frame | None:
        """For streams: the next served frame with an index above ``after`` (``None`` on timeout or stop)."""
        deadline = time.monotonic() + timeout
        with self._lock:
            while not self._stop.is_set():
                now = time.monotonic()
                f = self._served(now)
                if f is not None and f.index > after:
                    return f
                if now >= deadline:
                    return None
                self._lock.wait(min(deadline - now, 0.05))
        return None

    def open_stream(self) -> None:
        with self._lock:
            self._streams += 1

    def close_stream(self) -> None:
        with self._lock:
            self._streams = max(0, self._streams - 1)

    def set_renderer(self, renderer: Renderer) -> None:
        """Draw with ``renderer`` from the next frame on (a bumped camera, a covered marker, another lens).

        Waits for a frame being rendered; the next snapshot is rendered anew even if nothing moved.
        """
        with self._render_lock:
            self.renderer = renderer
            self._last_version = -2

    def freeze(self, seconds: float) -> None:
        """Serve the current frame for ``seconds`` (camera-freeze fault)."""
        now = time.monotonic()
        frame = self.latest()
        with self._lock:
            self._frozen = frame
            self._frozen_until = now + seconds

    def stats(self) -> dict:
        """Counters for ``/state``."""
        with self._lock:
            now = time.monotonic()
            return {
                'frames_rendered': self.rendered,
                'frames_reused': self.reused,
                'last_frame': self._index,
                'frozen_for': max(0.0, self._frozen_until - now) if self._frozen is not None else 0.0,
                'frame_ms_mean': 1000.0 * self.render_seconds / self._index if self._index else None,
                'width': self.options.width, 'height': self.options.height, 'fps': self.options.fps,
            }
