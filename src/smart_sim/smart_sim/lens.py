"""The simulated camera's lens: OpenCV's plumb-bob distortion, and the map a renderer records it through.

OpenCV's model (``k1, k2, p1, p2, k3``), on normalised image coordinates
``(x, y) = (X / Z, Y / Z)`` of a point in the camera's axes::

    r2 = x^2 + y^2,   g = 1 + k1 r2 + k2 r2^2 + k3 r2^3
    xd = x g + 2 p1 x y + p2 (r2 + 2 x^2)
    yd = y g + p1 (r2 + 2 y^2) + 2 p2 x y
    u = f xd + cx,    v = f yd + cy

:func:`distort` is that formula (a test checks it against ``cv2.projectPoints``).
A renderer draws the ideal pinhole picture (planes through their exact
homographies) and then looks up, for every pixel of the recorded image, the
ideal point whose ray the lens bends onto it: :func:`undistort_normalised`
inverts the formula by Newton's method, per pixel, to 1e-12 (normalised units)
instead of OpenCV's fixed five fixed-point steps, which leave tenths of a pixel
at the edges of a wide lens. A pixel with no such point (a strong barrel lens
folds back: with ``k1 = -0.3`` alone nothing maps onto the image's corners) is
outside the lens's field and recorded black.

Barrel distortion brings in rays from beyond the ideal image's frame, so the
ideal picture is drawn on a larger canvas (:class:`LensMap`), big enough for
every ray the recorded image sees; its principal point moves by the margin.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import cv2
import numpy as np

from .exceptions import SimError

N_COEFFS = 5
MAX_COEFF = 10.0  # |k| or |p| beyond this is no lens
NEWTON_STEPS = 40
NEWTON_TOL = 1e-12  # normalised units (1e-9 px at f = 1000)
CANVAS_PAD = 3  # px of canvas kept around every ray, so bilinear reads stay inside
MAX_CANVAS_SCALE = 3.0  # the canvas is at most this many image sizes across; rays beyond are black
OUTSIDE = -1000.0  # map value of a pixel outside the lens's field (read as black)


def distortion_coefficients(values: float | tuple[float, ...] | list[float] | np.ndarray) -> tuple[float, ...]:
    """The five plumb-bob coefficients from ``k1``, ``(k1, k2)``, ``(k1, k2, p1, p2)`` or all five.

    Raises :class:`SimError` on another count or a coefficient that is not a finite
    number within +-:data:`MAX_COEFF`.
    """
    if isinstance(values, (int, float)) and not isinstance(values, bool):
        values = (values,)
    try:
        vals = [float(v) for v in values]
    except (TypeError, ValueError) as err:
        raise SimError(f'lens distortion must be numbers k1[, k2[, p1, p2[, k3]]], not {values!r}') from err
    if len(vals) not in (1, 2, 4, 5):
        raise SimError(f'lens distortion is k1, k1,k2, k1,k2,p1,p2 or k1,k2,p1,p2,k3; got {len(vals)} numbers')
    for name, v in zip(('k1', 'k2', 'p1', 'p2', 'k3'), vals, strict=False):
        if not math.isfinite(v) or abs(v) > MAX_COEFF:
            raise SimError(f'lens distortion {name} must be a finite number within +-{MAX_COEFF:g}, not {v}')
    return tuple(vals + [0.0] * (N_COEFFS - len(vals)))


def distort(x: np.ndarray, y: np.ndarray, dist: tuple[float, ...] | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Normalised ideal coordinates -> normalised distorted ones (the module docstring's formula)."""
    k1, k2, p1, p2, k3 = (float(v) for v in dist)
    r2 = x * x + y * y
    g = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xy = x * y
    return x * g + 2.0 * p1 * xy + p2 * (r2 + 2.0 * x * x), y * g + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * xy


def _radial_guess(rd: np.ndarray, dist: tuple[float, ...]) -> tuple[np.ndarray, float]:
    """Per distorted radius, the ideal radius of the radial part alone (a table, inverted by interpolation).

    The radial curve ``r g(r^2)`` is tabulated up to where it first turns back (a barrel
    lens's fold) or r = 4; returns the guess and the largest distorted radius it reaches.
    """
    k1, k2, _, _, k3 = dist
    r = np.linspace(0.0, 4.0, 40001)
    r2 = r * r
    f = r * (1.0 + r2 * (k1 + r2 * (k2 + r2 * k3)))
    turns = np.flatnonzero(np.diff(f) <= 0.0)
    n = int(turns[0]) + 1 if len(turns) else len(r)
    return np.interp(rd, f[:n], r[:n]), float(f[n - 1])


def _jacobian(x: np.ndarray, y: np.ndarray, dist: tuple[float, ...]) -> tuple[np.ndarray, ...]:
    """The radial gain and the 2 x 2 Jacobian (a, b; b, d) of :func:`distort` at ``(x, y)``."""
    k1, k2, p1, p2, k3 = dist
    r2 = x * x + y * y
    g = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    dg = 2.0 * k1 + r2 * (4.0 * k2 + 6.0 * k3 * r2)  # d g / d(x or y) = dg * (x or y)
    a = g + dg * x * x + 2.0 * p1 * y + 6.0 * p2 * x
    b = dg * x * y + 2.0 * p1 * x + 2.0 * p2 * y
    d = g + dg * y * y + 6.0 * p1 * y + 2.0 * p2 * x
    return g, a, b, d


def _undistort_radial(xd: np.ndarray, yd: np.ndarray, rd: np.ndarray, r: np.ndarray, reach: float,
                      dist: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`undistort_normalised` of a radial lens: Newton on the radius from the table's guess."""
    k1, k2, _, _, k3 = dist
    with np.errstate(over='ignore', invalid='ignore'):  # rays beyond the fold: not finite, then refused
        return _polish_radial(xd, yd, rd, r, reach, (k1, k2, k3))


def _polish_radial(xd: np.ndarray, yd: np.ndarray, rd: np.ndarray, r: np.ndarray, reach: float,
                   k: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    k1, k2, k3 = k
    for _ in range(3):
        r2 = r * r
        f = r * (1.0 + r2 * (k1 + r2 * (k2 + r2 * k3)))
        df = 1.0 + r2 * (3.0 * k1 + r2 * (5.0 * k2 + 7.0 * k3 * r2))
        r = r - (f - rd) / np.where(df > 1e-12, df, 1e-12)
    r2 = r * r
    g = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    ok = (rd <= reach) & (np.abs(r * g - rd) < 1e-9) & (g > 0.0) & np.isfinite(r)
    scale = np.where(rd > 0.0, r / np.where(rd > 0.0, rd, 1.0), 1.0)
    return xd * scale, yd * scale, ok


def undistort_normalised(xd: np.ndarray, yd: np.ndarray,
                         dist: tuple[float, ...] | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Invert :func:`distort`: the ideal ``(x, y)`` each distorted point comes from, and which exist.

    Starts from the radial part's exact inverse (:func:`_radial_guess`), then Newton's
    method on the whole model, only on the points not yet converged. A point is valid
    when the iteration converged to a solution on the lens's unfolded part (the
    Jacobian's determinant and the radial gain positive there): the ray really reaches
    that pixel.
    """
    dist = tuple(float(v) for v in dist)
    xd, yd = np.asarray(xd, dtype=float).ravel(), np.asarray(yd, dtype=float).ravel()
    rd = np.hypot(xd, yd)
    r, reach = _radial_guess(rd, dist)
    if dist[2] == 0.0 and dist[3] == 0.0:  # radial only: a 1-D problem per pixel, the table's value polished
        return _undistort_radial(xd, yd, rd, r, reach, dist)
    scale = np.where(rd > 0.0, r / np.where(rd > 0.0, rd, 1.0), 1.0)
    x, y = xd * scale, yd * scale
    active = np.arange(len(xd))
    for _ in range(NEWTON_STEPS):
        ax, ay = x[active], y[active]
        fx, fy = distort(ax, ay, dist)
        ex, ey = fx - xd[active], fy - yd[active]
        todo = np.abs(ex) + np.abs(ey) >= NEWTON_TOL
        if not todo.any():
            active = active[:0]
            break
        active, ax, ay, ex, ey = active[todo], ax[todo], ay[todo], ex[todo], ey[todo]
        _, a, b, d = _jacobian(ax, ay, dist)
        det = a * d - b * b
        det = np.where(np.abs(det) > 1e-12, det, 1e-12)
        sx, sy = (d * ex - b * ey) / det, (a * ey - b * ex) / det
        step = np.maximum(np.hypot(sx, sy) / 0.25, 1.0)  # at most a quarter of a unit per step
        x[active] = ax - sx / step
        y[active] = ay - sy / step
    fx, fy = distort(x, y, dist)
    g, a, b, d = _jacobian(x, y, dist)
    ok = ((np.abs(fx - xd) + np.abs(fy - yd) < 1e-9) & (a * d - b * b > 0.0) & (g > 0.0)
          & np.isfinite(x) & np.isfinite(y))
    return x, y, ok


@dataclass
class LensMap:
    """How a renderer records an ideal picture through a lens: the canvas to draw on and the remap tables.

    ``origin`` is the canvas's pixel (0, 0) in the ideal image's pixel frame (negative
    when the canvas reaches beyond the image); ``maps`` are ``cv2.remap``'s fixed-point
    tables (1/32 px steps) from recorded pixels to canvas pixels, ``None`` for an ideal
    lens (the canvas is then the image). ``outside`` counts the recorded pixels that no
    ray reaches (drawn black).
    """

    width: int
    height: int
    canvas_size: tuple[int, int]  # (w, h)
    origin: tuple[int, int]  # (x0, y0)
    maps: tuple[np.ndarray, np.ndarray] | None
    outside: int = 0

    @classmethod
    def build(cls, width: int, height: int, K: np.ndarray, dist: tuple[float, ...]) -> LensMap:
        """The map of an image ``width`` x ``height`` with intrinsics ``K`` through a lens ``dist``."""
        if not any(dist):
            return cls(width, height, (width, height), (0, 0), None)
        fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
        xn = np.broadcast_to((np.arange(width) - cx) / fx, (height, width))
        yn = np.broadcast_to(((np.arange(height) - cy) / fy)[:, None], (height, width))
        x, y, ok = undistort_normalised(xn, yn, dist)
        iu, iv = (fx * x + cx).reshape(height, width), (fy * y + cy).reshape(height, width)
        ok = ok.reshape(height, width)
        lo_u, hi_u = -MAX_CANVAS_SCALE / 2 * width, (1 + MAX_CANVAS_SCALE / 2) * width
        lo_v, hi_v = -MAX_CANVAS_SCALE / 2 * height, (1 + MAX_CANVAS_SCALE / 2) * height
        ok &= (iu > lo_u) & (iu < hi_u) & (iv > lo_v) & (iv < hi_v)
        if ok.sum() < 0.5 * width * height:
            raise SimError(f'lens distortion {tuple(dist)}: more than half of the image would see nothing '
                           '(the model folds back); not a lens')
        x0 = min(0, math.floor(float(iu[ok].min())) - CANVAS_PAD)
        y0 = min(0, math.floor(float(iv[ok].min())) - CANVAS_PAD)
        x1 = max(width, math.ceil(float(iu[ok].max())) + CANVAS_PAD + 1)
        y1 = max(height, math.ceil(float(iv[ok].max())) + CANVAS_PAD + 1)
        mx = np.where(ok, iu - x0, OUTSIDE).astype(np.float32)
        my = np.where(ok, iv - y0, OUTSIDE).astype(np.float32)
        maps = cv2.convertMaps(mx, my, cv2.CV_16SC2)
        return cls(width, height, (x1 - x0, y1 - y0), (x0, y0), maps, int(width * height - ok.sum()))

    def record(self, canvas: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """The recorded image of an ideal ``canvas`` (written into ``out`` if given)."""
        if self.maps is None:
            if out is not None:
                np.copyto(out, canvas)
                return out
            return canvas
        return cv2.remap(canvas, self.maps[0], self.maps[1], cv2.INTER_LINEAR, dst=out,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0))
