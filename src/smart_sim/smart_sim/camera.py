"""The simulated overhead camera: a true 3-D pinhole model and a fast renderer.

Camera model (documented in docs/sim.md; the vision node only sees images):

- Optical centre ``C`` = ``camera.position`` of the arena YAML (default
  (1.0, 0.75, 2.0) m) plus the true camera's offset (``--camera-offset``: the
  product is told only the file's position). Looking straight down: image +u =
  arena +x, image +v = arena -y, so world -> camera is ``p_c = R (p_w - C)``
  with ``R = Rx(pitch) Ry(roll) Rz(yaw) diag(1, -1, -1)`` (:func:`tilt_rotation`;
  the tilt angles turn the camera about its own x axis, y axis and optical axis,
  0 by default). A bump at run time (``POST /camera``) turns it further in its
  own axes: ``R' = Rx Ry Rz (bump) R``, ``C' = C + d``.
- Intrinsics ``K``: focal length ``f = H * C_z / (W_arena + 0.2 m)`` pixels
  (``C_z`` the arena file's height: the lens does not change when the camera
  sits elsewhere), so that the floor band y in [-0.1, W + 0.1] fills the image
  height (f = 847.06 px at 720 rows, 2 m, 1.5 m arena); principal point =
  centre of the pixel grid, ``((w - 1) / 2, (h - 1) / 2)`` in OpenCV's
  pixel-centre convention.
- Lens distortion (option): OpenCV's plumb-bob model ``dist = (k1, k2, p1, p2,
  k3)`` (:mod:`smart_sim.lens`); the image is what a lens with these
  coefficients records.

Scene: light floor inside the arena, darker surroundings; corner markers
(printed with a one-cell white margin) flat on the floor, unless covered by a
floor-coloured sheet (``POST /cover``); boxes as dark prisms; robots as
medium-tone cylinders with dark legs and, on a white top at ``marker_height``,
their ArUco marker (one-cell white quiet zone); the ChArUco board when shown
(``POST /board``, :mod:`smart_sim.board`), over everything (it is held between
the camera and the arena). Planes are drawn through their exact homography on
the ideal (pinhole) canvas, so perspective and parallax are true; edges are
anti-aliased; the lens then records the canvas (:class:`~smart_sim.lens.LensMap`).

Speed: the floor and the corner markers are rendered once (background). The
renderer keeps the previous frame and redraws only the regions of the robots
and boxes that moved (old and new place), each region grown until it holds
every body it touches whole, so the frame is pixel for pixel the one a full
redraw gives (a test checks it); only the image effects run on the whole frame
(the lens's remap, then lighting, blur and noise on the recorded frame).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
import math

import cv2
import numpy as np

from smart_common.arena import ArenaConfig
from smart_common.records import rect_corners

from .board import BACK_BGR, BoardView, board_texture, paper_corners
from .bodies import SimObstacle
from .exceptions import SimError
from .lens import LensMap, distort, distortion_coefficients

FLOOR_BGR = (206, 210, 212)
SURROUND_BGR = (78, 74, 70)
BOX_TOP_BGR = (52, 50, 48)
BOX_SIDE_BGR = (36, 34, 33)
LEG_BGR = (70, 72, 76)
BODY_BGR = {'robot4l': (150, 132, 118), 'robot3l': (92, 160, 178)}
BODY_DEFAULT_BGR = (140, 140, 140)
QUIET_CELLS = 1
ARUCO_CELLS = 6  # 4x4 data + 1-cell black border each side
SUPERSAMPLE = 4  # subpixels per pixel side of a plane drawn by area (the board, the corner markers)
COVER_EXTRA = 0.01  # m the sheet over a covered corner marker reaches beyond its printed square, each side
MAX_TILT = 45.0  # deg: the largest tilt or bump angle the options or a request may ask for
DOWN = np.diag([1.0, -1.0, -1.0])  # arena -> camera axes of a camera looking straight down


@dataclass(frozen=True)
class CameraOptions:
    """Image size and the imperfections of the simulated camera."""

    width: int = 1280
    height: int = 720
    fps: float = 30.0
    focal: float | None = None  # px; None = the default rule of the module docstring
    noise: float = 0.0  # sensor noise, standard deviation in grey levels
    blur: float = 0.0  # Gaussian blur sigma, px
    distortion: float | tuple[float, ...] = 0.0  # OpenCV's (k1, k2, p1, p2, k3); k1 alone or 2 or 4 of them
    lighting: float = 0.0  # uneven lighting: brightness drop (0..0.9) from the bright spot to the far corner
    drop: float = 0.0  # probability that a frame is dropped (the previous frame is served again)
    latency: float = 0.0  # s, added delay between capture and serving
    tilt_x: float = 0.0  # deg, pitch: rotation about the camera's x axis (the view moves along v, arena y)
    tilt_y: float = 0.0  # deg, roll: rotation about the camera's y axis (the view moves along u, arena x)
    tilt_z: float = 0.0  # deg, yaw: rotation about the optical axis
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m, true optical centre - the arena file's
    jpeg_quality: int = 90

    def __post_init__(self) -> None:
        """Normalise the lens to OpenCV's five coefficients; refuse a tilt or offset that is no camera."""
        object.__setattr__(self, 'distortion', distortion_coefficients(self.distortion))
        for name in ('tilt_x', 'tilt_y', 'tilt_z'):
            v = getattr(self, name)
            if not math.isfinite(v) or abs(v) > MAX_TILT:
                raise SimError(f'camera {name} must be within +-{MAX_TILT:g} degrees, not {v}')
        off = tuple(float(v) for v in self.offset)
        if len(off) != 3 or not all(math.isfinite(v) and abs(v) <= 1.0 for v in off):
            raise SimError(f'camera offset must be three numbers within +-1 m, not {self.offset!r}')
        object.__setattr__(self, 'offset', off)


@dataclass(frozen=True)
class RobotLook:
    """What the camera needs of one robot's description."""

    marker_id: int
    kind: str
    body_radius: float
    marker_size: float
    marker_height: float
    legs_mount: tuple[tuple[float, float, float], ...] = ()


@dataclass
class RobotView:
    """One robot in a scene snapshot."""

    look: RobotLook
    x: float
    y: float
    theta: float
    feet: np.ndarray | None = None  # n_legs x 3 in the body frame
    robot_id: int = 0


@dataclass
class SceneView:
    """Everything that moves, copied out of the world under its lock."""

    time: float
    robots: list[RobotView] = field(default_factory=list)
    boxes: list[SimObstacle] = field(default_factory=list)
    version: int = -1  # the world's change counter; -1 = unknown (always render)
    board: BoardView | None = None  # the ChArUco board, when shown


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def tilt_rotation(pitch: float, roll: float, yaw: float = 0.0) -> np.ndarray:
    """``Rx(pitch) Ry(roll) Rz(yaw)`` (degrees): a turn in the camera's own axes, applied before the axes change."""
    return _rot_x(math.radians(pitch)) @ _rot_y(math.radians(roll)) @ _rot_z(math.radians(yaw))


def tilt_of(rotation: np.ndarray) -> tuple[float, float, float]:
    """(pitch, roll, yaw) in degrees of an arena -> camera rotation ``tilt_rotation(...) @ DOWN``."""
    m = np.asarray(rotation, dtype=float) @ DOWN
    roll = math.degrees(math.asin(max(-1.0, min(1.0, m[0, 2]))))
    return math.degrees(math.atan2(-m[1, 2], m[2, 2])), roll, math.degrees(math.atan2(-m[0, 1], m[0, 0]))


class CameraModel:
    """Pinhole projection of arena points (metres) to ideal (undistorted) pixels, and the lens that distorts them.

    Built from its parts (image size, focal length, optical centre, rotation,
    OpenCV distortion coefficients, principal point), so that a camera pose or a
    lens the product is not told about is just other arguments; :meth:`of` is the
    simulator's camera from the arena file and the options.
    """

    def __init__(self, width: int, height: int, focal: float, centre: np.ndarray, rotation: np.ndarray,
                 dist: np.ndarray | tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0),
                 principal: tuple[float, float] | None = None) -> None:
        self.width, self.height = width, height
        self.f = float(focal)
        self.centre = np.asarray(centre, dtype=float)  # optical centre in the arena frame, m
        self.R = np.asarray(rotation, dtype=float)  # arena -> camera axes
        self.cx, self.cy = principal if principal is not None else ((self.width - 1) / 2.0, (self.height - 1) / 2.0)
        self.K = np.array([[self.f, 0.0, self.cx], [0.0, self.f, self.cy], [0.0, 0.0, 1.0]])
        self.dist = np.asarray(distortion_coefficients(tuple(np.ravel(dist))), dtype=float)  # (k1, k2, p1, p2, k3)

    @classmethod
    def of(cls, arena: ArenaConfig, options: CameraOptions) -> CameraModel:
        """The module docstring's camera: at ``camera.position`` + offset, looking down, tilted, with its lens."""
        configured = np.array(arena.camera_position, dtype=float)
        focal = options.focal or options.height * configured[2] / (arena.width + 0.2)
        rotation = tilt_rotation(options.tilt_x, options.tilt_y, options.tilt_z) @ DOWN
        return cls(options.width, options.height, focal, configured + np.array(options.offset), rotation,
                   options.distortion)

    def bumped(self, d_centre: tuple[float, float, float], pitch: float, roll: float, yaw: float) -> CameraModel:
        """This camera moved by ``d_centre`` (m, arena frame) and turned in its own axes (degrees)."""
        return CameraModel(self.width, self.height, self.f, self.centre + np.asarray(d_centre, dtype=float),
                           tilt_rotation(pitch, roll, yaw) @ self.R, self.dist, (self.cx, self.cy))

    def pinhole(self, width: int, height: int, origin: tuple[int, int]) -> CameraModel:
        """The ideal camera of a ``width`` x ``height`` canvas whose pixel (0, 0) is ``origin`` of this image."""
        return CameraModel(width, height, self.f, self.centre, self.R, principal=(self.cx - origin[0],
                                                                                  self.cy - origin[1]))

    def same_lens(self, other: CameraModel) -> bool:
        """Whether ``other`` has this image size, intrinsics and distortion (its pose may differ)."""
        return (self.width, self.height) == (other.width, other.height) and np.array_equal(self.K, other.K) \
            and np.array_equal(self.dist, other.dist)

    def depth(self, pts: np.ndarray) -> np.ndarray:
        """Distance in front of the camera (along the optical axis) of N x 3 arena points."""
        return ((np.asarray(pts, dtype=float) - self.centre) @ self.R.T)[:, 2]

    def project(self, pts: np.ndarray) -> np.ndarray:
        """N x 3 arena points -> N x 2 ideal (pinhole) pixel coordinates (float)."""
        pc = (np.asarray(pts, dtype=float) - self.centre) @ self.R.T
        z = np.maximum(pc[:, 2], 1e-6)
        return np.column_stack([self.f * pc[:, 0] / z + self.cx, self.f * pc[:, 1] / z + self.cy])

    def image_points(self, pts: np.ndarray) -> np.ndarray:
        """N x 3 arena points -> N x 2 pixels of the recorded image (through the lens), as cv2.projectPoints."""
        pc = (np.asarray(pts, dtype=float) - self.centre) @ self.R.T
        z = np.maximum(pc[:, 2], 1e-6)
        xd, yd = distort(pc[:, 0] / z, pc[:, 1] / z, self.dist)
        return np.column_stack([self.f * xd + self.cx, self.f * yd + self.cy])

    def truth(self) -> dict:
        """The true camera for ``GET /state``: pose (camera -> arena rotation, OpenCV camera axes) and lens."""
        pitch, roll, yaw = tilt_of(self.R)
        return {'position': self.centre.tolist(), 'rotation': self.R.T.tolist(), 'rpy_deg': [roll, pitch, yaw],
                'tilt_deg': {'pitch': pitch, 'roll': roll, 'yaw': yaw}, 'K': self.K.tolist(),
                'dist': self.dist.tolist(), 'width': self.width, 'height': self.height}


def marker_texture(dictionary: int, marker_id: int, cell_px: int, quiet: int = QUIET_CELLS) -> np.ndarray:
    """BGR texture of an ArUco marker with a white margin of ``quiet`` cells, ``cell_px`` px per cell."""
    d = cv2.aruco.getPredefinedDictionary(dictionary)
    cells = cv2.aruco.generateImageMarker(d, marker_id, ARUCO_CELLS)
    n = ARUCO_CELLS + 2 * quiet
    grid = np.full((n, n), 255, np.uint8)
    grid[quiet:quiet + ARUCO_CELLS, quiet:quiet + ARUCO_CELLS] = cells
    big = cv2.resize(grid, (n * cell_px, n * cell_px), interpolation=cv2.INTER_NEAREST)
    return cv2.cvtColor(big, cv2.COLOR_GRAY2BGR)


# A drawn thing: what it covers (x0, y0, x1, y1: the pixels it may touch) and its primitives:
# ('poly', points x16 int32, colour), ('line', p1 x16, p2 x16, colour, thickness), ('tex', texture, corners).
_Prim = tuple
_AA = 2  # px an anti-aliased edge may reach beyond the shape (OpenCV's LINE_AA: 1; one more to be safe)


@dataclass
class _Item:
    key: tuple
    signature: tuple  # equal signatures draw the same pixels
    bbox: tuple[int, int, int, int]
    prims: list


class Renderer:
    """Draws scene snapshots: the static background once, then only what moved (module docstring).

    ``model`` is the true camera (default :meth:`CameraModel.of` the options);
    ``covered`` the corner markers under a floor-coloured sheet. The picture is
    drawn on the lens map's ideal canvas (``self.view``, the same camera with a
    wider frame when the lens brings in rays from beyond the image), then recorded.
    """

    CIRCLE_SEGMENTS = 28
    MAX_TEXTURES = 64

    def __init__(self, arena: ArenaConfig, options: CameraOptions, dictionary: int = cv2.aruco.DICT_4X4_50,
                 seed: int = 0, model: CameraModel | None = None, covered: frozenset[int] = frozenset()) -> None:
        self.arena = arena
        self.options = options
        self.model = model or CameraModel.of(arena, options)
        self.lens = LensMap.build(self.model.width, self.model.height, self.model.K, tuple(self.model.dist))
        self.view = self.model.pinhole(*self.lens.canvas_size, self.lens.origin)
        self.covered = frozenset(covered)
        self.dictionary = dictionary
        self._textures: dict[tuple, np.ndarray] = {}
        self._circle = np.array([
            (math.cos(a), math.sin(a)) for a in np.linspace(0.0, 2 * math.pi, self.CIRCLE_SEGMENTS, endpoint=False)
        ])
        self._rng = np.random.default_rng(seed)
        self._prepare_effects()
        self._fresh_picture()

    def moved(self, model: CameraModel, covered: frozenset[int] | None = None) -> Renderer:
        """A renderer of the same lens from another pose (a bumped camera) or with other markers covered.

        Shares the lens map, the effects and the textures (a new lens needs a new
        :class:`Renderer`); redraws the background.
        """
        if not model.same_lens(self.model):
            raise SimError('a moved camera keeps its lens: build a new Renderer for another one')
        new = copy.copy(self)
        new.model = model
        new.view = model.pinhole(*self.lens.canvas_size, self.lens.origin)
        new.covered = self.covered if covered is None else frozenset(covered)
        new._fresh_picture()
        return new

    def _fresh_picture(self) -> None:
        self.background = self._render_background()
        self._canvas: np.ndarray | None = None  # the previous frame before effects
        self._items: list[_Item] = []  # what it shows, in drawing order
        self._cache: dict[tuple, tuple[tuple, object]] = {}  # (kind, index) -> (pose signature, its items)
        self.redrawn_px = 0  # pixels redrawn by the last render (for benchmarks)

    # ----------------------------------------------------------- helpers
    def _texture(self, marker_id: int, cell_px: int) -> np.ndarray:
        key = (marker_id, cell_px)
        tex = self._textures.get(key)
        if tex is None:
            tex = marker_texture(self.dictionary, marker_id, cell_px)
            self._textures[key] = tex
        return tex

    def _cell_px(self, side: float, height: float) -> int:
        """Texture resolution: about twice the projected cell size (bilinear sampling stays sharp)."""
        n = ARUCO_CELLS + 2 * QUIET_CELLS
        px = self.view.f * side / max(self.view.centre[2] - height, 0.05) / n
        return int(min(max(math.ceil(2 * px), 4), 64))

    def _square_corners(self, x: float, y: float, theta: float, side: float, z: float) -> np.ndarray:
        """World corners TL, TR, BR, BL of a flat square whose +x is along ``theta`` and 'up' to its left."""
        ccw = rect_corners(x, y, theta, side, side)  # (+, +), (-, +), (-, -), (+, -) in the square's frame
        return np.array([(*ccw[k], z) for k in (1, 0, 3, 2)])

    @staticmethod
    def _poly(img: np.ndarray, pts: np.ndarray, color: tuple[int, int, int]) -> None:
        cv2.fillConvexPoly(img, np.round(pts * 16).astype(np.int32), color, cv2.LINE_AA, 4)

    # -------------------------------------------------------- background
    def _render_background(self) -> np.ndarray:
        a, view = self.arena, self.view
        img = np.empty((view.height, view.width, 3), np.uint8)
        img[:] = SURROUND_BGR
        floor = view.project(np.array([[0, 0, 0], [a.length, 0, 0], [a.length, a.width, 0], [0, a.width, 0]]))
        self._poly(img, floor, FLOOR_BGR)
        n = ARUCO_CELLS + 2 * QUIET_CELLS
        side = a.corner_size * n / ARUCO_CELLS
        for mid, (x, y) in sorted(a.corner_positions.items()):
            if mid in self.covered:  # a sheet of floor-coloured paper over the printed square
                self._poly(img, view.project(self._square_corners(x, y, 0.0, side + 2 * COVER_EXTRA, 0.0)),
                           FLOOR_BGR)
                continue
            tex = self._texture(mid, SUPERSAMPLE * self._cell_px(side, 0.0) // 2)
            prim = self._area_prim(tex, view.project(self._square_corners(x, y, 0.0, side, 0.0)))
            if prim is not None:
                self._draw(img, prim[0], 0, 0, np.zeros(2, np.int32))
        return img

    def _prepare_effects(self) -> None:
        o = self.options
        h, w = self.model.height, self.model.width  # lighting, blur and noise act on the recorded frame
        self._gain = None
        if o.lighting > 0.0:
            yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
            u0, v0 = 0.3 * w, 0.3 * h
            r2 = ((xx - u0) ** 2 + (yy - v0) ** 2) / ((w - u0) ** 2 + (h - v0) ** 2)
            gain = 1.0 - min(o.lighting, 0.9) * np.clip(r2, 0.0, 1.0)
            g = np.round(gain * 255).astype(np.uint8)
            self._gain = cv2.merge([g, g, g])
        self._noise = None
        if o.noise > 0.0:
            pad = 32
            self._noise = []
            for _ in range(2):
                n = self._rng.normal(0.0, o.noise, (h + pad, w + pad, 3))
                self._noise.append((np.clip(n, 0, 255).astype(np.uint8), np.clip(-n, 0, 255).astype(np.uint8)))
            self._pad = pad

    # ------------------------------------------------------------- frame
    @property
    def random_per_frame(self) -> bool:
        """True when two renders of the same scene differ (sensor noise)."""
        return self._noise is not None

    def render(self, scene: SceneView, out: np.ndarray | None = None) -> np.ndarray:
        """One BGR frame of ``scene`` with the camera options applied (written into ``out`` if given)."""
        items = self._scene_items(scene)
        self.redrawn_px = 0
        old = self._items
        canvas = self._canvas
        if canvas is None or [i.key for i in items] != [i.key for i in old]:
            canvas = self._canvas = self.background.copy()
            self._redraw(canvas, items, (0, 0, canvas.shape[1], canvas.shape[0]))
        else:
            boxes = np.array([i.bbox for i in items]).reshape(-1, 4)
            regions: list[tuple[int, int, int, int]] = []
            for a, b in zip(old, items, strict=True):
                if a.signature == b.signature:
                    continue
                r = self._closure(boxes, _union(a.bbox, b.bbox))
                k = 0
                while k < len(regions):  # overlapping regions become one, so nothing is drawn twice
                    q = regions[k]
                    if q[0] < r[2] and r[0] < q[2] and q[1] < r[3] and r[1] < q[3]:
                        r = self._closure(boxes, _union(q, r))
                        regions.pop(k)
                        k = 0
                    else:
                        k += 1
                regions.append(r)
            for r in regions:
                self._redraw(canvas, items, r, boxes)
        self._items = items
        img = self._effects(canvas, out)
        if out is not None:
            if img is not out:
                np.copyto(out, img)
            return out
        return img.copy() if img is canvas else img

    def _closure(self, boxes: np.ndarray, r: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
        """``r`` grown until every item it touches lies inside it."""
        while True:
            hit = (boxes[:, 0] < r[2]) & (boxes[:, 2] > r[0]) & (boxes[:, 1] < r[3]) & (boxes[:, 3] > r[1])
            sel = boxes[hit]
            g = (min(r[0], int(sel[:, 0].min())), min(r[1], int(sel[:, 1].min())),
                 max(r[2], int(sel[:, 2].max())), max(r[3], int(sel[:, 3].max()))) if len(sel) else r
            if g == r:
                return r
            r = g

    def _redraw(self, canvas: np.ndarray, items: list[_Item], r: tuple[int, int, int, int],
                boxes: np.ndarray | None = None) -> None:
        """Region ``r`` from the background up: every item touching it, in drawing order."""
        x0, y0, x1, y1 = r
        if x1 <= x0 or y1 <= y0:
            return
        view = canvas[y0:y1, x0:x1]
        if boxes is not None:  # the whole frame already starts as the background
            view[:] = self.background[y0:y1, x0:x1]
        self.redrawn_px += (x1 - x0) * (y1 - y0)
        off = np.array([16 * x0, 16 * y0], np.int32)
        for it in items:
            b = it.bbox
            if b[0] < x1 and b[2] > x0 and b[1] < y1 and b[3] > y0:
                for prim in it.prims:
                    self._draw(view, prim, x0, y0, off)

    def _draw(self, view: np.ndarray, prim: _Prim, x0: int, y0: int, off: np.ndarray) -> None:
        kind = prim[0]
        if kind == 'poly':
            cv2.fillConvexPoly(view, prim[1] - off, prim[2], cv2.LINE_AA, 4)
        elif kind == 'line':
            p1, p2 = prim[1] - off, prim[2] - off
            cv2.line(view, (int(p1[0]), int(p1[1])), (int(p2[0]), int(p2[1])), prim[3], prim[4], cv2.LINE_AA, 4)
        elif kind == 'tex':
            _, tex, m, (wx0, wy0, wx1, wy1) = prim
            roi = view[wy0 - y0:wy1 - y0, wx0 - x0:wx1 - x0]
            cv2.warpPerspective(tex, m, (wx1 - wx0, wy1 - wy0), dst=roi, flags=cv2.INTER_LINEAR,
                                borderMode=cv2.BORDER_TRANSPARENT)
        else:  # 'area': a patch copied where it covers its pixels whole, blended at its edges
            _, patch, inside, (ys, xs, alpha, edge), (wx0, wy0, wx1, wy1) = prim
            roi = view[wy0 - y0:wy1 - y0, wx0 - x0:wx1 - x0]
            np.copyto(roi, patch, where=inside)
            roi[ys, xs] = (roi[ys, xs] * (1.0 - alpha) + edge * alpha + 0.5).astype(np.uint8)

    def _scene_items(self, scene: SceneView) -> list[_Item]:
        """Everything to draw, in order: every robot's legs, then boxes and robots from low to high."""
        robots = []
        cache = self._cache
        for i, r in enumerate(scene.robots):  # a robot that did not move keeps its items: nothing recomputed
            sig = (r.x, r.y, r.theta, r.look, None if r.feet is None else r.feet.tobytes())
            hit = cache.get(('robot', i))
            if hit is None or hit[0] != sig:
                hit = cache[('robot', i)] = (sig, self._robot_items(i, r))
            robots.append(hit[1])
        items = [legs for legs, _ in robots]
        order: list[tuple[float, int, object]] = []
        for i, b in enumerate(scene.boxes):
            order.append((b.height, i, b))
        for i, r in enumerate(scene.robots):
            order.append((r.look.marker_height, 1000 + i, r))
        for _, i, obj in sorted(order, key=lambda t: (t[0], t[1])):
            if isinstance(obj, SimObstacle):
                sig = (obj.x, obj.y, obj.theta, obj.size_x, obj.size_y, obj.height)
                hit = cache.get(('box', i))
                if hit is None or hit[0] != sig:
                    hit = cache[('box', i)] = (sig, self._box_item(i, obj))
                items.append(hit[1])
            else:
                items.append(robots[i - 1000][1])
        if scene.board is not None:  # held between the camera and the arena: drawn last
            hit = cache.get(('board', 0))
            if hit is None or hit[0] != scene.board:
                hit = cache[('board', 0)] = (scene.board, self._board_item(scene.board))
            items.append(hit[1])
        return [it for it in items if it.prims]

    def _effects(self, canvas: np.ndarray, out: np.ndarray | None) -> np.ndarray:
        """The recorded frame of ``canvas``: the lens, then lighting, blur and noise (into ``out`` when it can)."""
        o = self.options
        last = self._gain is None and o.blur <= 0.0 and self._noise is None
        img = canvas if self.lens.maps is None else self.lens.record(canvas, out if last else None)
        if self._gain is not None:
            img = cv2.multiply(img, self._gain, scale=1.0 / 255.0)
        if o.blur > 0.0:
            img = cv2.GaussianBlur(img, (0, 0), o.blur)
        if self._noise is not None:
            pos, neg = self._noise[int(self._rng.integers(0, len(self._noise)))]
            dy, dx = (int(v) for v in self._rng.integers(0, self._pad, 2))
            h, w = img.shape[:2]
            img = cv2.subtract(cv2.add(img, pos[dy:dy + h, dx:dx + w]), neg[dy:dy + h, dx:dx + w])
        return img

    def _poly_prim(self, pts: np.ndarray, color: tuple[int, int, int]) -> tuple[_Prim, tuple[int, int, int, int]]:
        p16 = np.round(pts * 16).astype(np.int32)
        lo, hi = p16.min(axis=0).tolist(), p16.max(axis=0).tolist()
        return ('poly', p16, color), self._clip(lo[0] // 16 - _AA, lo[1] // 16 - _AA,
                                                -(-hi[0] // 16) + _AA + 1, -(-hi[1] // 16) + _AA + 1)

    def _clip(self, x0: int, y0: int, x1: int, y1: int) -> tuple[int, int, int, int]:
        w, h = self.view.width, self.view.height
        return max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)

    def _tex_prim(self, tex: np.ndarray, corners_img: np.ndarray) -> tuple[_Prim, tuple[int, int, int, int]] | None:
        """Warp of ``tex`` onto the image quad ``corners_img`` (TL, TR, BR, BL), only inside its bounding box."""
        x0, y0, x1, y1 = self._clip(math.floor(corners_img[:, 0].min()) - 1, math.floor(corners_img[:, 1].min()) - 1,
                                    math.ceil(corners_img[:, 0].max()) + 2, math.ceil(corners_img[:, 1].max()) + 2)
        if x1 <= x0 or y1 <= y0:
            return None
        th, tw = tex.shape[:2]
        src = np.array([[-0.5, -0.5], [tw - 0.5, -0.5], [tw - 0.5, th - 0.5], [-0.5, th - 0.5]], np.float32)
        dst = (corners_img - np.array([x0, y0])).astype(np.float32)
        m = cv2.getPerspectiveTransform(src, dst)
        return ('tex', tex, m, (x0, y0, x1, y1)), (x0, y0, x1, y1)

    def _area_prim(self, tex: np.ndarray, corners_img: np.ndarray) -> tuple[_Prim, tuple[int, int, int, int]] | None:
        """``tex`` on the image quad ``corners_img`` by area: each pixel the mean of its 4 x 4 subpixels.

        What a sensor records (a pixel integrates the light over its area): a plane's edges
        land where they are to a few hundredths of a pixel, where a texture sampled once per
        pixel puts them on its texel grid (a quarter pixel at 2:1). Used for the planes whose
        corners are measured (the ChArUco board, the corner markers), drawn once per pose.
        """
        x0, y0, x1, y1 = self._clip(math.floor(corners_img[:, 0].min()) - 1, math.floor(corners_img[:, 1].min()) - 1,
                                    math.ceil(corners_img[:, 0].max()) + 2, math.ceil(corners_img[:, 1].max()) + 2)
        if x1 <= x0 or y1 <= y0:
            return None
        n = SUPERSAMPLE
        th, tw = tex.shape[:2]
        src = np.array([[-0.5, -0.5], [tw - 0.5, -0.5], [tw - 0.5, th - 0.5], [-0.5, th - 0.5]], np.float32)
        dst = ((corners_img - np.array([x0, y0]) + 0.5) * n - 0.5).astype(np.float32)  # subpixel centres
        m = cv2.getPerspectiveTransform(src, dst)
        size = (n * (x1 - x0), n * (y1 - y0))
        big = cv2.warpPerspective(tex, m, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        cover = cv2.warpPerspective(np.full((th, tw), 255, np.uint8), m, size, flags=cv2.INTER_LINEAR,
                                    borderMode=cv2.BORDER_CONSTANT)
        patch = cv2.resize(big, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA).astype(np.float32)
        alpha = cv2.resize(cover, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
        # the patch is premultiplied by the coverage (black outside the quad): un-premultiply it
        patch /= np.maximum(alpha, 1e-6)[..., None]
        inside = alpha >= 1.0 - 1e-6
        ys, xs = np.nonzero((alpha > 1e-6) & ~inside)
        edge = (ys, xs, alpha[ys, xs][:, None], patch[ys, xs])
        patch = np.clip(patch + 0.5, 0, 255).astype(np.uint8)
        return ('area', patch, inside[..., None], edge, (x0, y0, x1, y1)), (x0, y0, x1, y1)

    @staticmethod
    def _item(key: tuple, signature: tuple, parts: list) -> _Item:
        parts = [p for p in parts if p is not None]
        if not parts:
            return _Item(key, signature, (0, 0, 0, 0), [])
        bbox = _union(*(b for _, b in parts))
        return _Item(key, signature, bbox, [p for p, _ in parts])

    def _box_item(self, i: int, b: SimObstacle) -> _Item:
        base = b.corners()
        bottom = self.view.project(np.array([(x, y, 0.0) for x, y in base]))
        top = self.view.project(np.array([(x, y, b.height) for x, y in base]))
        hull = cv2.convexHull(np.vstack([bottom, top]).astype(np.float32)).reshape(-1, 2)
        sig = (b.x, b.y, b.theta, b.size_x, b.size_y, b.height)
        return self._item(('box', i), sig, [self._poly_prim(hull, BOX_SIDE_BGR), self._poly_prim(top, BOX_TOP_BGR)])

    def _robot_items(self, i: int, r: RobotView) -> tuple[_Item, _Item]:
        """The legs and the body (cylinder, top, marker) of robot ``i``, from one projection of all their points."""
        look = r.look
        h = look.marker_height
        c, s = math.cos(r.theta), math.sin(r.theta)
        n = ARUCO_CELLS + 2 * QUIET_CELLS
        sq = look.marker_size * n / ARUCO_CELLS
        k = len(self._circle)
        has_legs = r.feet is not None and bool(look.legs_mount)
        pts = np.empty((2 * k + 4 + (2 * len(look.legs_mount) if has_legs else 0), 3))
        pts[:k, :2] = pts[k:2 * k, :2] = self._circle * look.body_radius + np.array([r.x, r.y])
        pts[:k, 2] = 0.0
        pts[k:2 * k, 2] = h
        pts[2 * k:2 * k + 4] = self._square_corners(r.x, r.y, r.theta, sq, h)
        if has_legs:
            legs = []
            for (mx, my, mz), (fx, fy, fz) in zip(look.legs_mount, r.feet, strict=False):
                legs.append((r.x + c * mx - s * my, r.y + s * mx + c * my, max(mz, 0.0)))
                legs.append((r.x + c * fx - s * fy, r.y + s * fx + c * fy, max(fz, 0.0)))
            pts[2 * k + 4:] = legs
        uv = self.view.project(pts)
        top, corners = uv[k:2 * k], uv[2 * k:2 * k + 4]
        color = BODY_BGR.get(look.kind, BODY_DEFAULT_BGR)
        side = tuple(int(v * 0.75) for v in color)
        hull = cv2.convexHull(uv[:2 * k].astype(np.float32)).reshape(-1, 2)
        tex = self._texture(look.marker_id, self._cell_px(sq, h))
        body = self._item(('robot', i), (r.x, r.y, r.theta, look),
                          [self._poly_prim(hull, side), self._poly_prim(top, color), self._tex_prim(tex, corners)])
        legs_sig = (r.x, r.y, r.theta, None if r.feet is None else r.feet.tobytes())
        if not has_legs:
            return _Item(('legs', i), legs_sig, (0, 0, 0, 0), []), body
        luv = np.round(uv[2 * k + 4:] * 16).astype(np.int32)
        thick = max(2, round(self.view.f * 0.008 / self.view.centre[2]))
        reach = (thick + 1) // 2 + _AA
        lo, hi = luv.min(axis=0).tolist(), luv.max(axis=0).tolist()
        bbox = self._clip(lo[0] // 16 - reach, lo[1] // 16 - reach,
                          -(-hi[0] // 16) + reach + 1, -(-hi[1] // 16) + reach + 1)
        prims = [('line', luv[j], luv[j + 1], LEG_BGR, thick) for j in range(0, len(luv), 2)]
        return _Item(('legs', i), legs_sig, bbox, prims), body

    def _board_item(self, board: BoardView) -> _Item:
        """The ChArUco board's paper through its homography (OpenCV's picture), or its grey back."""
        corners = paper_corners(board.spec, board.pose)
        uv = self.view.project(corners)
        normal = board.pose.rotation[:, 2]
        if float(normal @ (self.view.centre - corners.mean(axis=0))) <= 0.0:
            return self._item(('board',), board, [self._poly_prim(uv, BACK_BGR)])
        near = max(float(self.view.depth(corners).min()), 0.05)
        px = int(min(max(8 * math.ceil(SUPERSAMPLE * self.view.f * board.spec.square_size / near / 8), 16), 256))
        key = ('board', board.spec, px)
        tex = self._textures.get(key)
        if tex is None:
            if len(self._textures) > self.MAX_TEXTURES:
                self._textures.clear()
            tex = self._textures[key] = board_texture(board.spec, px)
        return self._item(('board',), board, [self._area_prim(tex, uv)])


def _union(*boxes: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
    """The smallest box holding every non-empty one of ``boxes``."""
    real = [b for b in boxes if b[2] > b[0] and b[3] > b[1]]
    if not real:
        return (0, 0, 0, 0)
    return (min(b[0] for b in real), min(b[1] for b in real), max(b[2] for b in real), max(b[3] for b in real))
