"""Frame sources of the camera node: HTTP snapshots, OpenCV VideoCapture, a folder of images.

A source is chosen from one string (``make_source``):

- ``http://host:port/path`` or ``https://…``: one GET per frame (BMP, JPEG, PNG…),
  over a persistent connection;
- ``folder:PATH`` or an existing directory: the images in it (sorted by name),
  replayed at ``rate`` frames per second, looping;
- anything else goes to OpenCV's ``VideoCapture``: a device index (``0``),
  ``/dev/video0``, a video file, or a stream URL (``rtsp://…``; an MJPEG URL
  can be forced into VideoCapture with the prefix ``cv:``).

``read()`` returns a BGR ``uint8`` image or raises SourceReadError; the
caller retries with backoff. Constructors only validate (no I/O that blocks).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from pathlib import Path
import struct
import urllib.parse

import cv2
import numpy as np

from smart_camera.exceptions import ClosedBeforeResponse, HttpError, SourceConfigError, SourceReadError
from smart_camera.http_snapshot import SnapshotConnection

IMAGE_SUFFIXES = ('.bmp', '.png', '.jpg', '.jpeg', '.tif', '.tiff', '.ppm', '.pgm')
STREAM_SCHEMES = ('rtsp', 'rtsps', 'rtmp', 'udp', 'tcp', 'gst')


class FrameSource(ABC):
    """One camera: ``read()`` blocks until the next image (BGR) and raises SourceReadError on failure."""

    kind = 'source'
    paced = True  # True: the node paces reads at ``rate``; False: the source paces itself

    def __init__(self, spec: str) -> None:
        self.spec = spec
        # Set by sources that know them, after each read: the camera's own capture
        # time (UNIX ns) and frame counter. None = unknown.
        self.capture_ns: int | None = None
        self.frame_index: int | None = None

    @abstractmethod
    def read(self) -> np.ndarray:
        """The next image (H, W, 3) uint8 BGR."""

    def close(self) -> None:
        """Release the device or connection (a later ``read`` reopens); nothing to do by default."""
        return

    def describe(self) -> str:
        return f'{self.kind} {self.spec}'


def bmp_view(data: bytes | bytearray | memoryview) -> np.ndarray | None:
    """An uncompressed 24-bit BMP as a BGR (H, W, 3) view of ``data`` (no copy); ``None`` for any other file.

    The rows of a bottom-up BMP are returned as a reversed view (negative stride): whoever
    needs contiguous pixels copies once (``camera_node.image_cdr`` copies straight into the serialized message).
    ``cv2.imdecode`` would copy the 2.7 MB of a 720p frame once more and take ~2 ms.
    """
    if len(data) < 54 or data[:2] != b'BM':
        return None
    offset, header_size = struct.unpack_from('<II', data, 10)
    if header_size < 40:
        return None
    width, height, planes, bpp, compression = struct.unpack_from('<iiHHI', data, 18)
    if planes != 1 or bpp != 24 or compression != 0 or width <= 0 or height == 0:
        return None
    rows = abs(height)
    stride = (3 * width + 3) & ~3
    if offset + stride * rows > len(data):
        return None
    pixels = np.frombuffer(data, np.uint8, stride * rows, offset).reshape(rows, stride)[:, : 3 * width]
    pixels = pixels.reshape(rows, width, 3)
    return pixels[::-1] if height > 0 else pixels


def decode_image(data: bytes | bytearray | memoryview, what: str) -> np.ndarray:
    """Decode an encoded image (BMP, JPEG, PNG…) to BGR; raise SourceReadError when it is not one.

    24-bit BMPs (the simulator's and many IP cameras' snapshots) come back as a view of
    ``data`` (see ``bmp_view``), everything else through ``cv2.imdecode``.
    """
    view = bmp_view(data)
    if view is not None:
        return view
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise SourceReadError(f'{what}: the {len(data)} bytes received are not an image OpenCV can decode')
    return image


class HttpSnapshotSource(FrameSource):
    """GET ``url`` once per frame on a kept-alive connection (the paper's IP camera; ``http_snapshot``)."""

    kind = 'http'

    def __init__(self, url: str, timeout: float = 2.0) -> None:
        super().__init__(url)
        parts = urllib.parse.urlsplit(url)
        if parts.scheme not in ('http', 'https') or not parts.hostname:
            raise SourceConfigError(f'source {url!r}: an HTTP source needs http(s)://host[:port]/path')
        try:
            port = parts.port
        except ValueError as err:
            raise SourceConfigError(f'source {url!r}: bad port ({err})') from err
        path = (parts.path or '/') + (f'?{parts.query}' if parts.query else '')
        self._conn = SnapshotConnection(parts.hostname, port, path, parts.scheme == 'https', timeout)

    def read(self) -> np.ndarray:
        for attempt in range(2):  # a kept-alive connection the server closed: reconnect once
            try:
                resp = self._conn.get()
            except (ClosedBeforeResponse, BrokenPipeError, ConnectionResetError) as err:
                if attempt == 0:
                    continue
                raise SourceReadError(f'GET {self.spec}: {type(err).__name__}: {err}') from err
            except (OSError, HttpError) as err:
                raise SourceReadError(f'GET {self.spec}: {type(err).__name__}: {err}') from err
            if resp.status != 200:
                raise SourceReadError(f'GET {self.spec}: HTTP {resp.status} {resp.reason}')
            self.capture_ns, self.frame_index = self._frame_headers(resp.headers)
            return decode_image(resp.body, f'GET {self.spec}')
        raise SourceReadError(f'GET {self.spec}: connection closed by the server')  # pragma: no cover

    @staticmethod
    def _frame_headers(headers: dict[str, str]) -> tuple[int | None, int | None]:
        """``X-Capture-Wall-Time`` (UNIX s) and ``X-Frame-Index`` of the response, when the camera sends them."""
        capture = index = None
        try:
            value = headers.get('x-capture-wall-time')
            if value is not None:
                capture = int(float(value) * 1e9)
            value = headers.get('x-frame-index')
            if value is not None:
                index = int(value)
        except ValueError:
            return None, None
        return capture, index

    def close(self) -> None:
        self._conn.close()


class FolderSource(FrameSource):
    """The images of a folder, sorted by name, replayed in a loop (or once)."""

    kind = 'folder'

    def __init__(self, folder: str | Path, loop: bool = True) -> None:
        super().__init__(str(folder))
        path = Path(folder)
        if not path.is_dir():
            raise SourceConfigError(f'source {str(folder)!r}: not a folder')
        self.files = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not self.files:
            raise SourceConfigError(
                f'source {str(folder)!r}: the folder holds no images ({", ".join(IMAGE_SUFFIXES)})'
            )
        self.loop = loop
        self._index = 0

    def read(self) -> np.ndarray:
        if self._index >= len(self.files):
            if not self.loop:
                raise SourceReadError(f'folder {self.spec}: all {len(self.files)} images replayed (loop is off)')
            self._index = 0
        path = self.files[self._index]
        self._index += 1
        try:
            data = path.read_bytes()
        except OSError as err:
            raise SourceReadError(f'{path}: {err.strerror}') from err
        return decode_image(data, str(path))


class VideoCaptureSource(FrameSource):
    """Any OpenCV VideoCapture source: device index, device path, video file, stream URL."""

    kind = 'opencv'
    paced = False

    def __init__(self, spec: str) -> None:
        super().__init__(spec)
        self._target: int | str = int(spec) if spec.isdigit() else spec
        if isinstance(self._target, str):
            scheme = urllib.parse.urlsplit(spec).scheme
            if scheme in ('', 'file') and not spec.startswith('/dev/') and not Path(spec).exists():
                raise SourceConfigError(
                    f'source {spec!r}: no such file; expected an http(s) snapshot URL, a folder of images, '
                    'a device index, a video file or a stream URL'
                )
            if scheme not in ('', 'file', 'http', 'https', *STREAM_SCHEMES) and len(scheme) > 1:
                raise SourceConfigError(f'source {spec!r}: unsupported URL scheme {scheme!r}')
        self._cap: cv2.VideoCapture | None = None

    def read(self) -> np.ndarray:
        if self._cap is None:
            cap = cv2.VideoCapture(self._target)
            if not cap.isOpened():
                cap.release()
                raise SourceReadError(f'VideoCapture({self.spec!r}) could not be opened')
            self._cap = cap
        ok, frame = self._cap.read()
        if not ok or frame is None:
            self.close()
            raise SourceReadError(f'VideoCapture({self.spec!r}) gave no frame (end of stream or device gone)')
        if frame.ndim == 2:
            frame = cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
        return frame

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None


def make_source(spec: str, timeout: float = 2.0, loop: bool = True) -> FrameSource:
    """The source named by ``spec`` (see the module docstring); raise SourceConfigError when it is bad."""
    spec = spec.strip()
    if not spec:
        raise SourceConfigError(
            'parameter source is empty: give an http(s) snapshot URL, a folder of images, '
            'a device index or a VideoCapture URL/file'
        )
    if spec.startswith('folder:'):
        return FolderSource(spec[len('folder:'):], loop)
    if spec.startswith('cv:'):
        return VideoCaptureSource(spec[len('cv:'):])
    scheme = urllib.parse.urlsplit(spec).scheme.lower()
    if scheme in ('http', 'https'):
        return HttpSnapshotSource(spec, timeout)
    if scheme in ('', 'file') and Path(spec).is_dir():
        return FolderSource(spec, loop)
    return VideoCaptureSource(spec)
