"""The ChArUco board a person holds under the camera for a lens calibration (``POST /board``).

The board is the arena file's ``lens_board`` section (squares, square size,
marker size, dictionary; docs/sim.md): the same board ``smart markers`` prints
and ``smart calibrate lens`` detects. Its picture is OpenCV's own
(``cv2.aruco.CharucoBoard(...).generateImage``) on white paper with a margin of
half a square, a rigid plane at any pose in the arena frame:

- the board frame: origin at the board's centre, x along its columns (the
  printed picture's rows run along x), y towards the picture's top row, z out
  of the printed face;
- the pose ``{x, y, z, roll, pitch, yaw}``: the centre in the arena frame (m)
  and the board frame's orientation as ROS roll-pitch-yaw in degrees
  (``R = Rz(yaw) Ry(pitch) Rx(roll)``, board -> arena): all zero is the board
  lying face up, its columns along arena x, as the overhead camera sees it
  unmirrored; a board held tilted towards the camera is a roll or pitch of a
  few tens of degrees.

OpenCV's board coordinates (``getChessboardCorners``: origin at the picture's
top-left corner, x right, y down) are the board frame's ``(x - W/2, H/2 - y)``.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

import cv2
import numpy as np

from .exceptions import RequestError

DEFAULT_SQUARES = (7, 5)
DEFAULT_SQUARE_SIZE = 0.04
DEFAULT_MARKER_SIZE = 0.03
DEFAULT_DICTIONARY = 'DICT_5X5_100'
MARGIN_SQUARES = 0.5  # white paper around the squares, in squares
MAX_ANGLE = 89.0  # deg: |roll| and |pitch| of a board request
MIN_DEPTH = 0.05  # m: every point of the board at least this far in front of the camera
BACK_BGR = (176, 180, 182)  # the back of the board (grey card)


@dataclass(frozen=True)
class BoardSpec:
    """A ChArUco board: squares (columns, rows), their side and the markers' (m), the ArUco dictionary."""

    squares: tuple[int, int] = DEFAULT_SQUARES
    square_size: float = DEFAULT_SQUARE_SIZE
    marker_size: float = DEFAULT_MARKER_SIZE
    dictionary: str = DEFAULT_DICTIONARY

    @property
    def size(self) -> tuple[float, float]:
        """(width, height) of the squares, m."""
        return self.squares[0] * self.square_size, self.squares[1] * self.square_size

    def board(self) -> cv2.aruco.CharucoBoard:
        """OpenCV's board object of this spec."""
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard(self.squares, self.square_size, self.marker_size, d)

    def state(self) -> dict[str, Any]:
        return {'squares': list(self.squares), 'square_size': self.square_size, 'marker_size': self.marker_size,
                'dictionary': self.dictionary}


def board_spec_of(arena: Any) -> BoardSpec:
    """The arena file's ``lens_board``, or the defaults (7 x 5, 0.04 m, 0.03 m, DICT_5X5_100).

    ``smart_common.arena`` parses the section (the fields of bringup's contract:
    ``squares``, ``square_size``, ``marker_size``, ``dictionary``); an arena
    config without it (an older parser, or a file without the section) gets the
    same defaults.
    """
    lb = getattr(arena, 'lens_board', None)
    if lb is None:
        return BoardSpec()
    return BoardSpec(tuple(int(v) for v in lb.squares), float(lb.square_size), float(lb.marker_size),
                     str(lb.dictionary))


def _rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """ROS roll-pitch-yaw (degrees) -> rotation matrix ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    r, p, y = (math.radians(v) for v in (roll, pitch, yaw))
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


@dataclass(frozen=True)
class BoardPose:
    """Where the board is: centre (m, arena frame) and roll, pitch, yaw (deg; the module docstring)."""

    x: float
    y: float
    z: float
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0

    @property
    def rotation(self) -> np.ndarray:
        """Board frame -> arena frame."""
        return _rotation(self.roll, self.pitch, self.yaw)

    def to_arena(self, pts: np.ndarray) -> np.ndarray:
        """N x 3 board-frame points -> arena frame."""
        return np.asarray(pts, dtype=float) @ self.rotation.T + np.array([self.x, self.y, self.z])

    def state(self) -> dict[str, float]:
        return {'x': self.x, 'y': self.y, 'z': self.z, 'roll': self.roll, 'pitch': self.pitch, 'yaw': self.yaw}


@dataclass(frozen=True)
class BoardView:
    """The board in a scene snapshot."""

    spec: BoardSpec
    pose: BoardPose


def paper_corners(spec: BoardSpec, pose: BoardPose) -> np.ndarray:
    """Arena corners TL, TR, BR, BL of the board's paper (squares and margin), as the picture's corners."""
    w, h = spec.size
    m = MARGIN_SQUARES * spec.square_size
    x, y = w / 2 + m, h / 2 + m
    return pose.to_arena(np.array([[-x, y, 0.0], [x, y, 0.0], [x, -y, 0.0], [-x, -y, 0.0]]))


def chessboard_corners(spec: BoardSpec, pose: BoardPose) -> np.ndarray:
    """Arena positions of the board's ChArUco corners, in OpenCV's corner-id order (N x 3)."""
    obj = np.asarray(spec.board().getChessboardCorners(), dtype=float).reshape(-1, 3)
    w, h = spec.size
    return pose.to_arena(np.column_stack([obj[:, 0] - w / 2, h / 2 - obj[:, 1], np.zeros(len(obj))]))


def board_texture(spec: BoardSpec, px_per_square: int) -> np.ndarray:
    """BGR picture of the board (OpenCV's ``generateImage``) with its white paper margin."""
    cols, rows = spec.squares
    s = int(px_per_square)
    img = spec.board().generateImage((cols * s, rows * s), marginSize=0, borderBits=1)
    m = round(MARGIN_SQUARES * s)
    img = cv2.copyMakeBorder(img, m, m, m, m, cv2.BORDER_CONSTANT, value=255)
    return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)


def _angle(body: dict[str, Any], name: str, limit: float) -> float:
    value = body.get(name, 0.0)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or abs(value) > limit:
        raise RequestError(f'field "{name}" must be an angle in degrees within +-{limit:g}, not {value!r}')
    return float(value)


def board_request(body: dict[str, Any]) -> BoardPose | None:
    """A ``POST /board`` body -> the pose, or ``None`` for ``{"visible": false}``; RequestError when malformed."""
    known = ('x', 'y', 'z', 'roll', 'pitch', 'yaw', 'visible')
    for key in body:
        if key not in known:
            raise RequestError(f'unknown field {key!r}; a board request has {", ".join(known)}')
    visible = body.get('visible', True)
    if not isinstance(visible, bool):
        raise RequestError(f'field "visible" must be true or false, not {visible!r}')
    if not visible:
        if any(k in body for k in known[:6]):
            raise RequestError('a hidden board takes no pose: send {"visible": false} alone')
        return None
    xyz = []
    for name in ('x', 'y', 'z'):
        if name not in body:
            raise RequestError(f'field "{name}" (the board centre in the arena frame, m) is missing')
        v = body[name]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise RequestError(f'field "{name}" must be a number in metres, not {v!r}')
        xyz.append(float(v))
    return BoardPose(*xyz, _angle(body, 'roll', MAX_ANGLE), _angle(body, 'pitch', MAX_ANGLE),
                     _angle(body, 'yaw', 180.0))
