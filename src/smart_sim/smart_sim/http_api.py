"""HTTP interface of the simulator (stdlib ``http.server``, one thread per connection).

=====  ==================  ===================================================
GET    /snapshot.bmp       the camera frame as BMP (``?`` parameters ignored)
GET    /snapshot.jpg       the camera frame as JPEG
GET    /stream.mjpg        MJPEG stream (multipart/x-mixed-replace)
GET    /state              ground truth (JSON)
GET    /scenarios          names of the shipped scenarios (JSON)
POST   /reset              ``{"scenario": name}`` (optional: the current one)
POST   /place              ``{"robot": id | "obstacle": id, "x": m, "y": m, "theta": rad}``
POST   /faults/link        ``{"robot": id, "seconds": N}``: endpoint closed for N s
POST   /faults/camera      ``{"seconds": N}``: camera serves the same frame for N s
POST   /faults/frames      ``{"seconds": N, "probability": p}``: each new frame skipped with p (0.5) for N s
POST   /faults/latency     ``{"seconds": N, "ms": D}``: snapshots D ms late (D <= 2000) for N s
POST   /board              ``{"x", "y", "z": m, "roll", "pitch", "yaw": deg}`` or ``{"visible": false}``: the board
POST   /camera             ``{"dx", "dy", "dz": m, "pitch", "roll", "yaw": deg}``: the camera bumped from its start pose
POST   /cover              ``{"marker_id": id, "covered": bool}``: a corner marker under floor-coloured paper
POST   /servo_errors       ``{"robot": id, "errors_deg": {channel: deg}}`` or ``{"robot": id, "random_deg": D}``
=====  ==================  ===================================================

Image responses carry ``X-Frame-Index``, ``X-Capture-Time`` (simulated s),
``X-Capture-Wall-Time`` (UNIX s) and ``X-Robots`` (ground truth at capture:
JSON ``[[id, x, y, theta], ...]``, for vision tests). Bad requests get a 4xx with
``{"error": reason}``; the world keeps running whatever a client sends.
"""

from __future__ import annotations

from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
import json
import math
import sys
from typing import Any, Protocol
from urllib.parse import urlsplit

from .exceptions import RequestError, SimError
from .frames import Frame, FrameSource
from .rig import CameraRig
from .scenario import Scenario, scenario_names

MAX_BODY = 64 * 1024
BOUNDARY = 'smartframe'
#: POST paths the camera rig answers, and its method for each (they take the body and return the answer).
_RIG_POSTS = {'/board': 'place_board', '/camera': 'bump_camera', '/cover': 'cover'}


class SimulatorAPI(Protocol):
    """What the HTTP handlers ask of the simulator (:class:`smart_sim.runtime.Simulator` is one).

    The server knows this interface, not the runtime: the runtime starts the
    server, so the lower file (this one) never imports the upper one.
    """

    frames: FrameSource
    scenario: Scenario
    rig: CameraRig

    @property
    def jpeg_quality(self) -> int: ...

    def snapshot(self) -> Frame: ...

    def state(self) -> dict[str, Any]: ...

    def reset(self, scenario: str | None) -> None: ...

    def place(self, body: dict[str, Any]) -> None: ...

    def fault_link(self, body: dict[str, Any]) -> float: ...

    def fault_camera(self, body: dict[str, Any]) -> float: ...

    def fault_frames(self, body: dict[str, Any]) -> tuple[float, float]: ...

    def fault_latency(self, body: dict[str, Any]) -> tuple[float, float]: ...

    def servo_errors(self, body: dict[str, Any]) -> dict[str, Any]: ...


def _json_safe(value: Any) -> Any:
    """Replace non-finite floats (not valid JSON) by None."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, addr: tuple[str, int], handler: type, sim: SimulatorAPI) -> None:
        self.sim = sim
        super().__init__(addr, handler)

    def handle_error(self, request: Any, client_address: Any) -> None:
        # A client that went away (a camera node killed mid-request resets the connection while
        # http.server reads the next request line) is not an error of the simulator.
        if isinstance(sys.exc_info()[1], (ConnectionResetError, BrokenPipeError, ConnectionAbortedError)):
            return
        super().handle_error(request, client_address)


class _Handler(BaseHTTPRequestHandler):
    protocol_version = 'HTTP/1.1'
    server: _Server
    server_version = 'smart-sim/0.1'

    def log_message(self, format: str, *args: Any) -> None:
        pass  # quiet: 30 snapshots a second would flood the log

    # ------------------------------------------------------------ replies
    def _send(self, status: int, body: bytes | memoryview, ctype: str, headers: dict[str, str] | None = None) -> None:
        self.send_response(status)
        self.send_header('Content-Type', ctype)
        self.send_header('Content-Length', str(len(body)))
        self.send_header('Cache-Control', 'no-store')
        for k, v in (headers or {}).items():
            self.send_header(k, v)
        self.end_headers()
        if self.command != 'HEAD':
            self.wfile.write(body)

    def _json(self, status: int, obj: Any) -> None:
        self._send(status, json.dumps(_json_safe(obj)).encode(), 'application/json')

    def _error(self, status: int, reason: str) -> None:
        self._json(status, {'error': reason})

    # ---------------------------------------------------------------- GET
    def do_GET(self) -> None:
        path = urlsplit(self.path).path
        sim = self.server.sim
        try:
            if path in ('/snapshot.bmp', '/snapshot.jpg'):
                fmt = path.rsplit('.', 1)[1]
                frame = sim.snapshot()
                data = frame.encoded(fmt, sim.jpeg_quality)
                self._send(200, data, 'image/bmp' if fmt == 'bmp' else 'image/jpeg', self._frame_headers(frame))
            elif path == '/stream.mjpg':
                self._stream()
            elif path == '/state':
                self._json(200, sim.state())
            elif path == '/scenarios':
                self._json(200, {'scenarios': scenario_names(), 'current': sim.scenario.name})
            elif path in ('/', '/index.html'):
                self._json(200, {'camera': '/snapshot.bmp', 'jpeg': '/snapshot.jpg', 'stream': '/stream.mjpg',
                                 'state': '/state', 'post': ['/reset', '/place', '/faults/link', '/faults/camera',
                                                             '/faults/frames', '/faults/latency', '/board',
                                                             '/camera', '/cover', '/servo_errors']})
            else:
                self._error(404, f'no such resource {path!r}')
        except (BrokenPipeError, ConnectionResetError):
            pass

    def do_HEAD(self) -> None:
        self.do_GET()

    @staticmethod
    def _frame_headers(frame: Any) -> dict[str, str]:
        return {'X-Frame-Index': str(frame.index), 'X-Capture-Time': f'{frame.sim_time:.6f}',
                'X-Capture-Wall-Time': f'{frame.wall_time:.6f}', 'X-Robots': frame.truth}

    def _stream(self) -> None:
        sim = self.server.sim
        self.send_response(200)
        self.send_header('Content-Type', f'multipart/x-mixed-replace; boundary={BOUNDARY}')
        self.send_header('Cache-Control', 'no-store')
        self.send_header('Connection', 'close')
        self.end_headers()
        self.close_connection = True
        sim.frames.open_stream()
        try:
            last = 0
            frame = sim.frames.latest()
            while not sim.frames.stopped:
                if frame is not None and frame.index != last:
                    last = frame.index
                    jpg = frame.encoded('jpg', sim.jpeg_quality)
                    head = [f'--{BOUNDARY}', 'Content-Type: image/jpeg', f'Content-Length: {len(jpg)}']
                    head += [f'{k}: {v}' for k, v in self._frame_headers(frame).items()]
                    self.wfile.write(('\r\n'.join(head) + '\r\n\r\n').encode() + jpg + b'\r\n')
                    self.wfile.flush()
                frame = sim.frames.wait_next(last, timeout=1.0)
        except (BrokenPipeError, ConnectionResetError, OSError):
            pass
        finally:
            sim.frames.close_stream()

    # --------------------------------------------------------------- POST
    def _body(self) -> dict[str, Any]:
        try:
            n = int(self.headers.get('Content-Length') or 0)
        except ValueError:
            raise RequestError('Content-Length is not a number') from None
        if n < 0 or n > MAX_BODY:
            raise RequestError(f'request body must be at most {MAX_BODY} bytes', 413)
        raw = self.rfile.read(n) if n else b''
        if not raw.strip():
            return {}
        try:
            body = json.loads(raw)
        except (UnicodeDecodeError, json.JSONDecodeError) as err:
            raise RequestError(f'request body is not valid JSON: {err}') from None
        if not isinstance(body, dict):
            raise RequestError('request body must be a JSON object')
        return body

    def do_POST(self) -> None:
        path = urlsplit(self.path).path
        sim = self.server.sim
        try:
            body = self._body()
            if path == '/reset':
                name = body.get('scenario')
                if name is not None and (not isinstance(name, str) or not name):
                    raise RequestError(f'field "scenario" must be a scenario name, not {name!r}')
                sim.reset(name)
                self._json(200, {'ok': True, 'scenario': sim.scenario.name})
            elif path == '/place':
                sim.place(body)
                self._json(200, {'ok': True})
            elif path == '/faults/link':
                seconds = sim.fault_link(body)
                self._json(200, {'ok': True, 'robot': body['robot'], 'seconds': seconds})
            elif path == '/faults/camera':
                seconds = sim.fault_camera(body)
                self._json(200, {'ok': True, 'seconds': seconds})
            elif path == '/faults/frames':
                seconds, probability = sim.fault_frames(body)
                self._json(200, {'ok': True, 'seconds': seconds, 'probability': probability})
            elif path == '/faults/latency':
                seconds, ms = sim.fault_latency(body)
                self._json(200, {'ok': True, 'seconds': seconds, 'ms': ms})
            elif path in _RIG_POSTS:
                self._json(200, getattr(sim.rig, _RIG_POSTS[path])(body))
            elif path == '/servo_errors':
                self._json(200, sim.servo_errors(body))
            else:
                self._error(404, f'no such resource {path!r}')
        except RequestError as err:
            self._error(err.status, str(err))
        except SimError as err:
            self._error(HTTPStatus.UNPROCESSABLE_ENTITY, str(err))
        except (BrokenPipeError, ConnectionResetError):
            pass


def make_server(sim: SimulatorAPI, host: str, port: int) -> _Server:
    """A bound (not yet serving) HTTP server for ``sim``."""
    return _Server((host, port), _Handler, sim)
