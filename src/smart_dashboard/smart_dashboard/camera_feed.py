"""The camera feed for the pages: the newest frame (from the topic or a snapshot URL) as JPEG, at most ``rate``/s.

- Topic frames arrive through :meth:`CameraFeed.offer_frame` (any thread);
  only the newest is kept, and it is converted, shrunk to ``max_width`` and
  JPEG-encoded in a worker thread only when it is sent.
- With ``snapshot_url`` the feed fetches the frames itself and forwards
  JPEGs no wider than ``max_width`` untouched.
- A picture the same as the last one sent (a still arena under a noiseless
  camera, a frozen camera) is not encoded nor sent again: with nothing moving
  the pages get no frames. A page that connects gets the last one sent.
- On a frame being encoded anyway, the viewport's corner-marker detection
  runs when it is due (:class:`~.viewport.Viewport`).
- :meth:`CameraFeed.run` works only while a page is connected (it waits on
  ``pages_open``); with no page it does nothing at all.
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
from .render import RawFrame, SerializedImage, decode_to_jpeg, encode_jpeg, jpeg_size, same_picture, to_bgr
from .state import DashboardState
from .viewport import Viewport

Frame = RawFrame | SerializedImage | Callable[[], RawFrame]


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
        self._raw: Frame | None = None
        self._raw_seq = 0
        self._raw_done = 0
        self._last_picture: RawFrame | SerializedImage | None = None  # the last one encoded
        self._last_digest = b''
        self.unchanged = 0  # frames not sent: the same picture as the last one
        self._last_warning = 0.0
        self._session: ClientSession | None = None

    @property
    def source(self) -> str:
        return self.snapshot_url or 'topic'

    def offer_frame(self, frame: Frame) -> None:
        """A camera frame from the topic (any thread); only the newest is kept.

        ``frame`` may be a :class:`SerializedImage` (the message's bytes; compared with the last picture
        and decoded in a worker thread, only for the frames that are sent) or a callable that makes
        the :class:`RawFrame`.
        """
        with self._raw_lock:
            self._raw = frame
            self._raw_seq += 1
        if isinstance(frame, RawFrame):
            self.state.note_camera_frame(frame.width, frame.height)
        else:
            self.state.note_camera_frame()

    async def run(self, pages_open: asyncio.Event, deliver: Callable[[bytes], None]) -> None:
        """While ``pages_open`` is set, every 1/rate s: the next new frame as JPEG to ``deliver``. Until cancelled."""
        period = 1.0 / max(0.1, self.rate)
        loop = asyncio.get_running_loop()
        if self.snapshot_url:
            self._session = ClientSession(timeout=ClientTimeout(total=2.0))
        try:
            while True:
                await pages_open.wait()
                t0 = loop.time()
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
        done = await loop.run_in_executor(None, self._encode, frame, calibrator)
        if done is None:
            self.unchanged += 1
            return None
        jpeg, width, height, found = done
        self.viewport.frame_seen(width, height, found)
        self.state.set_camera_size(width, height)
        return jpeg

    def _encode(self, frame: Frame, calibrator: CornerCalibrator | None) -> tuple[bytes, int, int, tuple | None] | None:
        """Worker thread: the frame as JPEG (and the corner detection when due), or None: the same picture."""
        if isinstance(frame, SerializedImage):
            if same_picture(frame, self._last_picture):
                return None
            picture: RawFrame | SerializedImage = frame
            raw = frame.decode()
        else:
            raw = frame if isinstance(frame, RawFrame) else frame()
            if same_picture(raw, self._last_picture):
                return None
            picture = raw
        bgr = to_bgr(raw)
        found = calibrator.detect(bgr) if calibrator is not None else None
        jpeg = encode_jpeg(bgr, self.max_width, self.jpeg_quality)
        self._last_picture = picture
        return jpeg, raw.width, raw.height, found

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
            self.unchanged += 1
            return None  # the same picture (a still arena, a frozen camera): not a new frame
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
