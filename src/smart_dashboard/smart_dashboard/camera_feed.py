"""The camera feed for the pages: the newest frame (from the topic or a snapshot URL) as JPEG, at most ``rate``/s.

- Topic frames arrive through :meth:`CameraFeed.offer_frame` (any thread);
  only the newest is kept, and it is converted, shrunk to ``max_width`` and
  JPEG-encoded in a worker thread only when it is sent.
- With ``snapshot_url`` the feed fetches the frames itself and forwards
  JPEGs no wider than ``max_width`` untouched; the same bytes again (a frozen
  camera) count as no new frame.
- On a frame being encoded anyway, the viewport's corner-marker detection
  runs when it is due (:class:`~.viewport.Viewport`).
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
import hashlib
import logging
import threading
import time

from aiohttp import ClientSession, ClientTimeout
import cv2
import numpy as np

from .calibration import CornerCalibrator
from .exceptions import DashboardError, ImageError
from .model import DashboardState
from .render import RawFrame, decode_to_jpeg, encode_jpeg, jpeg_size, to_bgr
from .viewport import Viewport


class CameraFeed:
    """Frames for the pages; :meth:`run` is its loop in the server's asyncio loop."""

    def __init__(
        self,
        state: DashboardState,
        viewport: Viewport,
        *,
        rate: float = 5.0,
        max_width: int = 960,
        jpeg_quality: int = 70,
        snapshot_url: str = '',
        logger: logging.Logger | None = None,
    ) -> None:
        self.state = state
        self.viewport = viewport
        self.rate = rate
        self.max_width = max_width
        self.jpeg_quality = jpeg_quality
        self.snapshot_url = snapshot_url
        self.log = logger or logging.getLogger(__name__)
        self.last_jpeg: bytes | None = None
        self.frames = 0
        self._raw_lock = threading.Lock()
        self._raw: RawFrame | Callable[[], RawFrame] | None = None
        self._raw_seq = 0
        self._raw_done = 0
        self._last_digest = b''
        self._last_warning = 0.0
        self._session: ClientSession | None = None

    @property
    def source(self) -> str:
        return self.snapshot_url or 'topic'

    def offer_frame(self, frame: RawFrame | Callable[[], RawFrame]) -> None:
        """A camera frame from the topic (any thread); only the newest is kept.

        ``frame`` may be a callable that makes the :class:`RawFrame` (e.g. deserialises the message):
        it is called in a worker thread, and only for the frames that are sent to a page.
        """
        with self._raw_lock:
            self._raw = frame
            self._raw_seq += 1
        if isinstance(frame, RawFrame):
            self.state.note_camera_frame(frame.width, frame.height)
        else:
            self.state.note_camera_frame()

    async def run(self, wanted: Callable[[], bool], deliver: Callable[[bytes], None]) -> None:
        """Every 1/rate s while ``wanted()``: the next new frame as JPEG to ``deliver``. Runs until cancelled."""
        period = 1.0 / max(0.1, self.rate)
        loop = asyncio.get_running_loop()
        if self.snapshot_url:
            self._session = ClientSession(timeout=ClientTimeout(total=2.0))
        try:
            while True:
                t0 = loop.time()
                if wanted():
                    try:
                        jpeg = await self.next_jpeg()
                    except (ImageError, DashboardError) as err:
                        jpeg = None
                        self._warn(f'camera frame dropped: {err}')
                    if jpeg is not None:
                        self.last_jpeg = jpeg
                        self.frames += 1
                        deliver(jpeg)
                await asyncio.sleep(max(0.0, period - (loop.time() - t0)))
        finally:
            if self._session is not None:
                await self._session.close()
                self._session = None

    async def next_jpeg(self) -> bytes | None:
        """The next new frame as JPEG, or None when there is none."""
        return await (self._fetch_snapshot() if self.snapshot_url else self._encode_raw())

    async def _encode_raw(self) -> bytes | None:
        with self._raw_lock:
            if self._raw is None or self._raw_seq == self._raw_done:
                return None
            frame, self._raw_done = self._raw, self._raw_seq
        loop = asyncio.get_running_loop()
        calibrator = self.viewport.detector_due()
        max_width, quality = self.max_width, self.jpeg_quality

        def work() -> tuple[bytes, int, int, tuple | None]:
            raw = frame if isinstance(frame, RawFrame) else frame()
            bgr = to_bgr(raw)
            found = calibrator.detect(bgr) if calibrator is not None else None
            return encode_jpeg(bgr, max_width, quality), raw.width, raw.height, found

        jpeg, width, height, found = await loop.run_in_executor(None, work)
        self.viewport.frame_seen(width, height, found)
        self.state.set_camera_size(width, height)
        return jpeg

    async def _fetch_snapshot(self) -> bytes | None:
        if self._session is None:
            raise DashboardError('the camera feed is not running (no HTTP session)')
        try:
            async with self._session.get(self.snapshot_url) as resp:
                if resp.status != 200:
                    self._warn(f'{self.snapshot_url} answered HTTP {resp.status}')
                    return None
                data = await resp.read()
        except Exception as err:  # connection refused, timeout, bad response: the next try may work
            self._warn(f'cannot fetch {self.snapshot_url}: {err}')
            return None
        digest = hashlib.blake2b(data, digest_size=16).digest()
        if digest == self._last_digest:
            return None  # a frozen camera serves the same frame: not a new one
        self._last_digest = digest
        size = jpeg_size(data)
        loop = asyncio.get_running_loop()
        calibrator = self.viewport.detector_due()
        if size is not None and size[0] <= self.max_width:
            w, h = size
            jpeg = data
            found = None
            if calibrator is not None:
                found = await loop.run_in_executor(None, _detect_in_file, calibrator, data)
        else:
            jpeg, w, h, found = await loop.run_in_executor(
                None, decode_to_jpeg, data, self.max_width, self.jpeg_quality, calibrator)
        self.viewport.frame_seen(w, h, found)
        self.state.note_camera_frame(w, h)
        return jpeg

    def _warn(self, text: str) -> None:
        now = time.monotonic()
        if now - self._last_warning > 10.0:
            self._last_warning = now
            self.log.warning(text)


def _detect_in_file(calibrator: CornerCalibrator, data: bytes) -> tuple | None:
    img = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_GRAYSCALE)
    return None if img is None else calibrator.detect(img)
