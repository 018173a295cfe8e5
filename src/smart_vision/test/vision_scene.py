"""A synthetic overhead-camera renderer for the vision tests (tests and benches only, not product).

Pinhole camera at ``camera`` (arena frame), by default looking straight down
(image +u = arena +x, image +v = arena −y; ``rotation``: camera → arena, OpenCV
camera axes, to tilt it), focal length so that y ∈ [−0.1, 1.6] m fills the
image height at 2 m (``focal`` to set it); the scene is drawn at twice the
resolution and averaged down, then recorded through the lens ``dist`` (OpenCV
coefficients, applied to the whole image), then blur, lighting gradient and
noise are applied.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import cv2
import numpy as np

DICT = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)


@dataclass
class SceneRobot:
    marker_id: int
    x: float
    y: float
    theta: float
    marker_size: float = 0.06
    marker_height: float = 0.10
    body_radius: float = 0.07


@dataclass
class SceneObstacle:
    x: float
    y: float
    theta: float
    size_x: float
    size_y: float
    height: float = 0.0


@dataclass
class Scene:
    robots: list[SceneRobot] = field(default_factory=list)
    obstacles: list[SceneObstacle] = field(default_factory=list)
    length: float = 2.0
    width: float = 1.5
    corner_size: float = 0.10
    corners: dict[int, tuple[float, float]] = field(
        default_factory=lambda: {46: (0.0, 0.0), 47: (2.0, 0.0), 48: (2.0, 1.5), 49: (0.0, 1.5)}
    )
    camera: tuple[float, float, float] = (1.0, 0.75, 2.0)
    size: tuple[int, int] = (1280, 720)
    noise: float = 0.0  # gray-level sigma
    blur: float = 0.0  # Gaussian sigma, pixels
    gradient: float = 0.0  # brightness falls linearly by this fraction across the image width
    show_corners: tuple[int, ...] = (46, 47, 48, 49)
    seed: int = 0
    rotation: np.ndarray | None = None  # camera -> arena (OpenCV camera axes); None: straight down
    focal: float | None = None  # px; None: h / 1.7 * camera height (m)
    dist: tuple[float, ...] | None = None  # the lens (OpenCV k1, k2, p1, p2, k3); None: ideal

    @property
    def camera_matrix(self) -> np.ndarray:
        w, h = self.size
        f = self.focal or h / 1.7 * self.camera[2]
        return np.array([[f, 0.0, (w - 1) / 2.0], [0.0, f, (h - 1) / 2.0], [0.0, 0.0, 1.0]])


class Renderer:
    """Projects arena points and draws scenes."""

    def __init__(self, scene: Scene, supersample: int = 2) -> None:
        self.scene = scene
        self.ss = supersample
        w, h = scene.size
        self.f = scene.focal or h / 1.7 * scene.camera[2]
        self.cx, self.cy = (w - 1) / 2.0, (h - 1) / 2.0
        # arena -> camera axes
        self.r_ac = (np.diag([1.0, -1.0, -1.0]) if scene.rotation is None else np.asarray(scene.rotation)).T

    def project(self, pts: np.ndarray, z: float = 0.0) -> np.ndarray:
        """Arena (x, y) at height z → ideal pixel (u, v) of the output image (before the lens)."""
        pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        p = np.column_stack((pts, np.full(len(pts), float(z)))) - np.asarray(self.scene.camera, dtype=np.float64)
        pc = p @ self.r_ac.T
        return np.column_stack((self.cx + self.f * pc[:, 0] / pc[:, 2], self.cy + self.f * pc[:, 1] / pc[:, 2]))

    def image_point(self, pts: np.ndarray, z: float = 0.0) -> np.ndarray:
        """Arena (x, y) at height z → pixel of the recorded image (through the lens)."""
        ideal = self.project(pts, z)
        if self.scene.dist is None:
            return ideal
        k = np.array([[self.f, 0, self.cx], [0, self.f, self.cy], [0, 0, 1.0]])
        norm = np.column_stack(((ideal[:, 0] - self.cx) / self.f, (ideal[:, 1] - self.cy) / self.f,
                                np.ones(len(ideal))))
        out, _ = cv2.projectPoints(norm, np.zeros(3), np.zeros(3), k, np.asarray(self.scene.dist, np.float64))
        return out.reshape(-1, 2)

    def _big(self, pix: np.ndarray) -> np.ndarray:
        # Output pixel centre u maps to supersampled centre ss*u + (ss-1)/2.
        return pix * self.ss + (self.ss - 1) / 2.0

    def _poly(self, img: np.ndarray, pts: np.ndarray, z: float, value: int) -> None:
        p = self._big(self.project(pts, z))
        cv2.fillPoly(img, [np.round(p * 16).astype(np.int32)], value, lineType=cv2.LINE_8, shift=4)

    def _marker(self, img: np.ndarray, marker_id: int, corners_world: np.ndarray, z: float) -> None:
        n = 60
        m = cv2.aruco.generateImageMarker(DICT, marker_id, n)
        src = np.array([[-0.5, -0.5], [n - 0.5, -0.5], [n - 0.5, n - 0.5], [-0.5, n - 0.5]], np.float32)
        dst = self._big(self.project(corners_world, z)).astype(np.float32)
        hm = cv2.getPerspectiveTransform(src, dst)
        size = (img.shape[1], img.shape[0])
        warped = cv2.warpPerspective(m, hm, size, flags=cv2.INTER_LINEAR, borderValue=0)
        mask = cv2.warpPerspective(np.full_like(m, 255), hm, size, flags=cv2.INTER_NEAREST, borderValue=0)
        img[mask > 0] = warped[mask > 0]

    @staticmethod
    def square(cx: float, cy: float, theta: float, sx: float, sy: float) -> np.ndarray:
        """Corners TL, TR, BR, BL (OpenCV marker order) of a rectangle with +x along theta."""
        local = np.array([[-sx / 2, sy / 2], [sx / 2, sy / 2], [sx / 2, -sy / 2], [-sx / 2, -sy / 2]])
        c, s = math.cos(theta), math.sin(theta)
        rot = np.array([[c, -s], [s, c]])
        return local @ rot.T + np.array([cx, cy])

    def render(self) -> np.ndarray:
        sc = self.scene
        w, h = sc.size
        img = np.full((h * self.ss, w * self.ss), 70, np.uint8)
        self._poly(img, np.array([[0, 0], [sc.length, 0], [sc.length, sc.width], [0, sc.width]]), 0, 205)
        for mid in sc.show_corners:
            x, y = sc.corners[mid]
            self._poly(img, self.square(x, y, 0, sc.corner_size * 1.5, sc.corner_size * 1.5), 0, 250)
            self._marker(img, mid, self.square(x, y, 0, sc.corner_size, sc.corner_size), 0)
        for ob in sc.obstacles:
            base = self.square(ob.x, ob.y, ob.theta, ob.size_x, ob.size_y)
            pts = np.vstack((self._big(self.project(base, 0)), self._big(self.project(base, ob.height))))
            hull = cv2.convexHull(pts.astype(np.float32))
            cv2.fillPoly(img, [np.round(hull * 16).astype(np.int32)], 40, shift=4)
        for rb in sc.robots:
            zb = rb.marker_height - 0.01
            centre = self._big(self.project([[rb.x, rb.y]], zb))[0]
            r = rb.body_radius * self.f / (sc.camera[2] - zb) * self.ss
            cv2.circle(img, tuple(np.round(centre * 16).astype(int)), int(r * 16), 130, -1, shift=4)
            self._poly(img, self.square(rb.x, rb.y, rb.theta, rb.marker_size * 1.6, rb.marker_size * 1.6),
                       rb.marker_height, 250)
            self._marker(img, rb.marker_id, self.square(rb.x, rb.y, rb.theta, rb.marker_size, rb.marker_size),
                         rb.marker_height)
        img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
        if sc.dist is not None:  # the lens records the ideal image: each recorded pixel from its ideal place
            k = np.array([[self.f, 0, self.cx], [0, self.f, self.cy], [0, 0, 1.0]])
            uv = np.stack(np.mgrid[0:h, 0:w][::-1], axis=-1).reshape(-1, 1, 2).astype(np.float32)
            ideal = cv2.undistortPoints(uv, k, np.asarray(sc.dist, np.float64), P=k).reshape(h, w, 2)
            img = cv2.remap(img, ideal[..., 0], ideal[..., 1], cv2.INTER_LINEAR, borderValue=70)
        img = img.astype(np.float32)
        if sc.blur > 0:
            img = cv2.GaussianBlur(img, (0, 0), sc.blur)
        if sc.gradient > 0:
            ramp = 1.0 - sc.gradient * np.linspace(0, 1, w, dtype=np.float32)
            img *= ramp[None, :]
        if sc.noise > 0:
            img += np.random.default_rng(sc.seed).normal(0, sc.noise, img.shape).astype(np.float32)
        gray = np.clip(img, 0, 255).astype(np.uint8)
        return cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)

    def obstacle_truth(self, cell: float = 0.01) -> np.ndarray:
        """True obstacle footprints on the grid (rows along y), uint8 0/1, cell centres tested."""
        sc = self.scene
        rows, cols = round(sc.width / cell), round(sc.length / cell)
        gx, gy = np.meshgrid((np.arange(cols) + 0.5) * cell, (np.arange(rows) + 0.5) * cell)
        truth = np.zeros((rows, cols), np.uint8)
        for ob in sc.obstacles:
            c, s = math.cos(ob.theta), math.sin(ob.theta)
            dx, dy = gx - ob.x, gy - ob.y
            lx, ly = c * dx + s * dy, -s * dx + c * dy
            truth |= ((np.abs(lx) <= ob.size_x / 2) & (np.abs(ly) <= ob.size_y / 2)).astype(np.uint8)
        return truth


def nine_robot_scene(marker_size: float = 0.06, marker_height: float = 0.10, body_radius: float = 0.07,
                     **options) -> Scene:
    """9 robots and 6 obstacles spread over the arena (the benchmark's scene)."""
    robots = [
        SceneRobot(i + 1, 0.35 + 0.65 * (i % 3), 0.3 + 0.45 * (i // 3), -2.5 + 0.6 * i, marker_size, marker_height,
                   body_radius)
        for i in range(9)
    ]
    obstacles = [
        SceneObstacle(0.68, 0.52, 0.3, 0.12, 0.08, 0.05),
        SceneObstacle(1.35, 0.52, -0.2, 0.10, 0.10, 0.05),
        SceneObstacle(0.68, 0.98, 0.0, 0.15, 0.06, 0.04),
        SceneObstacle(1.35, 1.0, 0.7, 0.08, 0.08, 0.06),
        SceneObstacle(1.85, 0.75, 0.0, 0.06, 0.20, 0.05),
        SceneObstacle(0.10, 0.75, 0.0, 0.08, 0.14, 0.03),
    ]
    return Scene(robots=robots, obstacles=obstacles, **options)
