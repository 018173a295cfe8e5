"""Kinematics of the SMART 3-DoF leg (no ROS): screw-displacement FK, closed-form IK, twists.

The leg (paper, Table 1, as restated in PAPER-NOTES.md) in its own *leg frame*:
origin O at the hip, z up, and the leg pointing along **-y** when the hip angle
q1 is 0. Joints:

=========  ==========  ======================================  ======================
joint      kind        axis direction at q = 0                 through point
=========  ==========  ======================================  ======================
hip  q1    revolute    (0, 0, 1)                               O = (0, 0, 0)
knee q2    revolute    (1, 0, 0)                               (0, -l1, -l2)
ext  q3    prismatic   (0, 0, -1)                              –
=========  ==========  ======================================  ======================

The foot reference point is P0 = (0, -l1, -l2 - l3) and the foot is
``A1(q1) · A2(q2) · A3(q3) · P0`` with A_i the screw displacement about axis i
(:func:`screw_displacement`). Closed form: with L = l3 + q3,
``foot = Rz(q1) · (0, -l1 + L sin q2, -l2 - L cos q2)``. Positive q2 swings the
shank inward (towards the hip's vertical axis), negative q2 outward.

Inverse kinematics (:meth:`Leg.ik`) has two configurations, the paper's
*forward knee* (``'forward'``: the foot lies on the knee's side of the hip's
vertical axis, q1 = atan2(x, -y)) and *backward knee* (``'backward'``: the foot
lies behind the hip axis, q1 = atan2(-x, y), differing by pi). Within the joint
ranges q1 in [-pi/3, pi/3] they reach disjoint regions except near the hip's
vertical axis: the *blind gap* (horizontal distance of the foot from the hip
axis < ``Leg.blind_gap``), where q1 is ill-determined (a tiny foot motion flips
it). IK refuses points in the gap with :class:`BlindGapError` unless asked
(``allow_blind_gap=True``; then exactly on the axis q1 = ``q1_hint``).

Leg frame -> body frame: ``p_body = mount + Rz(yaw + pi/2) · p_leg``, where
``mount`` is the hip position in the body frame (origin = robot centre on the
floor, x = heading, y left, z up) and ``yaw`` the direction the leg points to
in the body frame (so the leg's -y axis maps to (cos yaw, sin yaw, 0)).

Instantaneous kinematics: :meth:`Leg.twists` gives J = [$1, $2, $3] with unit
twists ``$ = (s; s0 x s)`` (revolute) and ``(0; s)`` (prismatic) in the current
configuration (eq. 13); the velocity of a point p moving with the foot is
``v_p = v_0 + w x p`` (eq. 14-16): :func:`point_velocity`, and
:meth:`Leg.foot_jacobian` gives d(foot)/dq (3 x 3) from the twists.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
import math

import numpy as np

from smart_common.exceptions import BlindGapError, KinematicsError

CONFIGURATIONS = ('forward', 'backward')
"""Knee configurations of :meth:`Leg.ik`."""

JOINT_NAMES = ('hip', 'knee', 'ext')

DEFAULT_LIMITS = ((-math.pi / 3, math.pi / 3), (-math.pi / 3, math.pi / 3), (0.0, 0.10))
"""Joint ranges of the paper's Table 2: q1, q2 in rad, q3 in m."""

LIMIT_TOLERANCE = 1e-12


def rot_z(angle: float) -> np.ndarray:
    """3 x 3 rotation about z."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def screw_displacement(direction: Sequence[float], point: Sequence[float], q: float, prismatic: bool) -> np.ndarray:
    """4 x 4 homogeneous screw displacement about (or along) an axis.

    A revolute axis turns by ``q`` rad about the line through ``point`` with unit
    ``direction`` (Rodrigues); a prismatic axis translates by ``q`` m along
    ``direction`` (``point`` unused).
    """
    s = np.asarray(direction, dtype=float)
    s = s / np.linalg.norm(s)
    a = np.eye(4)
    if prismatic:
        a[:3, 3] = q * s
        return a
    k = np.array([[0.0, -s[2], s[1]], [s[2], 0.0, -s[0]], [-s[1], s[0], 0.0]])
    r = np.eye(3) + math.sin(q) * k + (1.0 - math.cos(q)) * (k @ k)
    p = np.asarray(point, dtype=float)
    a[:3, :3] = r
    a[:3, 3] = p - r @ p
    return a


def point_velocity(twist_velocity: Sequence[float], point: Sequence[float]) -> np.ndarray:
    """Velocity of ``point`` for a body moving with twist ``(w; v0)``: v_p = v0 + w x p (eq. 14-16)."""
    t = np.asarray(twist_velocity, dtype=float)
    return t[3:] + np.cross(t[:3], np.asarray(point, dtype=float))


@dataclass(frozen=True)
class Leg:
    """Geometry of one leg: link lengths (m), joint limits, and its mount on the body.

    ``l1``: horizontal offset hip -> knee (along the leg), ``l2``: vertical drop
    hip -> knee, ``l3``: shank length knee -> foot at q3 = 0.
    """

    l1: float
    l2: float
    l3: float
    limits: tuple[tuple[float, float], tuple[float, float], tuple[float, float]] = DEFAULT_LIMITS
    mount: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = -math.pi / 2
    blind_gap: float = 0.002
    name: str = 'leg'

    # ----------------------------------------------------------- screw axes
    def home_axes(self) -> list[tuple[np.ndarray, np.ndarray, bool]]:
        """(direction, point, prismatic) of the three joint axes at q = 0 (Table 1)."""
        return [
            (np.array([0.0, 0.0, 1.0]), np.zeros(3), False),
            (np.array([1.0, 0.0, 0.0]), np.array([0.0, -self.l1, -self.l2]), False),
            (np.array([0.0, 0.0, -1.0]), np.zeros(3), True),
        ]

    def p0(self) -> np.ndarray:
        """Foot reference point at q = 0."""
        return np.array([0.0, -self.l1, -self.l2 - self.l3])

    # ------------------------------------------------------------------ FK
    def fk(self, q: Sequence[float]) -> np.ndarray:
        """Foot position in the leg frame, by successive screw displacements A1·A2·A3·P0."""
        a = np.eye(4)
        for (s, p, prismatic), qi in zip(self.home_axes(), q, strict=True):
            a = a @ screw_displacement(s, p, float(qi), prismatic)
        return (a @ np.append(self.p0(), 1.0))[:3]

    def fk_closed(self, q: Sequence[float]) -> np.ndarray:
        """The same foot position from the closed form (faster; used by the gait and simulator)."""
        q1, q2, q3 = (float(v) for v in q)
        length = self.l3 + q3
        y = -self.l1 + length * math.sin(q2)
        z = -self.l2 - length * math.cos(q2)
        return np.array([-y * math.sin(q1), y * math.cos(q1), z])

    def knee(self, q: Sequence[float]) -> np.ndarray:
        """Knee point (on the knee axis) in the leg frame."""
        return rot_z(float(q[0])) @ np.array([0.0, -self.l1, -self.l2])

    # ------------------------------------------------------------ frames
    def mount_rotation(self) -> np.ndarray:
        """Rotation leg frame -> body frame."""
        return rot_z(self.yaw + math.pi / 2)

    def to_body(self, p_leg: Sequence[float]) -> np.ndarray:
        """A point of the leg frame in the body frame."""
        return np.asarray(self.mount, dtype=float) + self.mount_rotation() @ np.asarray(p_leg, dtype=float)

    def to_leg(self, p_body: Sequence[float]) -> np.ndarray:
        """A point of the body frame in the leg frame."""
        return self.mount_rotation().T @ (np.asarray(p_body, dtype=float) - np.asarray(self.mount, dtype=float))

    def fk_body(self, q: Sequence[float]) -> np.ndarray:
        """Foot position in the body frame."""
        return self.to_body(self.fk_closed(q))

    # ------------------------------------------------------------------ IK
    def within_limits(self, q: Sequence[float]) -> bool:
        """True when every joint value lies within its range."""
        return all(lo - LIMIT_TOLERANCE <= v <= hi + LIMIT_TOLERANCE
                   for v, (lo, hi) in zip(q, self.limits, strict=True))

    def ik(
        self,
        p: Sequence[float],
        config: str = 'forward',
        *,
        frame: str = 'leg',
        allow_blind_gap: bool = False,
        q1_hint: float = 0.0,
    ) -> np.ndarray:
        """Joint values (q1, q2, q3) that put the foot at ``p``.

        ``config`` is ``'forward'`` or ``'backward'`` knee; ``frame`` is
        ``'leg'`` or ``'body'``. Raises :class:`KinematicsError` naming the
        joint and its value when the point needs a joint beyond its range (or
        is unreachable), :class:`BlindGapError` for a point in the blind gap
        unless ``allow_blind_gap``.
        """
        if config not in CONFIGURATIONS:
            raise KinematicsError(f'unknown knee configuration {config!r}; expected one of {CONFIGURATIONS}')
        if frame not in ('leg', 'body'):
            raise KinematicsError(f"unknown frame {frame!r}; expected 'leg' or 'body'")
        x, y, z = (float(v) for v in (self.to_leg(p) if frame == 'body' else p))
        if not all(math.isfinite(v) for v in (x, y, z)):
            raise KinematicsError(f'foot point {(x, y, z)} is not finite')
        rho = math.hypot(x, y)
        if rho < self.blind_gap and not allow_blind_gap:
            raise BlindGapError(
                f'{self.name}: foot point ({x:.4f}, {y:.4f}, {z:.4f}) is {rho * 1000:.2f} mm from the hip axis, '
                f'inside the blind gap of {self.blind_gap * 1000:.1f} mm where the knee configuration is undetermined'
            )
        if config == 'forward':
            yy = -rho
            q1 = math.atan2(x, -y) if rho > 1e-12 else q1_hint
        else:
            yy = rho
            q1 = math.atan2(-x, y) if rho > 1e-12 else q1_hint
        a = yy + self.l1
        b = -(z + self.l2)
        length = math.hypot(a, b)
        q2 = math.atan2(a, b)
        q3 = length - self.l3
        q = np.array([q1, q2, q3])
        for name, v, (lo, hi) in zip(JOINT_NAMES, q, self.limits, strict=True):
            if not lo - LIMIT_TOLERANCE <= v <= hi + LIMIT_TOLERANCE:
                raise KinematicsError(
                    f'{self.name}: foot point ({x:.4f}, {y:.4f}, {z:.4f}) unreachable with the {config} knee: '
                    f'{name} would be {v:.4f}, outside [{lo:.4f}, {hi:.4f}]'
                )
        return q

    def ik_all(self, p: Sequence[float], *, frame: str = 'leg') -> dict[str, np.ndarray]:
        """Every configuration that reaches ``p`` within the limits (possibly none), by name."""
        out: dict[str, np.ndarray] = {}
        for config in CONFIGURATIONS:
            try:
                out[config] = self.ik(p, config, frame=frame)
            except KinematicsError:
                continue
        return out

    # ----------------------------------------------------------- twists
    def twists(self, q: Sequence[float]) -> np.ndarray:
        """6 x 3 matrix J = [$1, $2, $3] of unit joint twists (w; v) at configuration ``q`` (leg frame)."""
        q1, q2, _ = (float(v) for v in q)
        r1 = rot_z(q1)
        s1 = np.array([0.0, 0.0, 1.0])
        s2 = r1 @ np.array([1.0, 0.0, 0.0])
        p2 = r1 @ np.array([0.0, -self.l1, -self.l2])
        c, s = math.cos(q2), math.sin(q2)
        s3 = r1 @ np.array([0.0, s, -c])
        j = np.zeros((6, 3))
        j[:3, 0] = s1
        j[3:, 0] = np.cross(np.zeros(3), s1)
        j[:3, 1] = s2
        j[3:, 1] = np.cross(p2, s2)
        j[3:, 2] = s3
        return j

    def foot_jacobian(self, q: Sequence[float]) -> np.ndarray:
        """3 x 3 d(foot)/dq in the leg frame: column i = v0_i + w_i x foot."""
        j = self.twists(q)
        foot = self.fk_closed(q)
        return np.column_stack([point_velocity(j[:, i], foot) for i in range(3)])

    # --------------------------------------------------------- workspace
    def workspace(self, config: str = 'forward', step: float = 0.01, box: Iterable[float] | None = None) -> np.ndarray:
        """Foot points (N x 3, leg frame) on a ``step`` grid whose IK with ``config`` is within limits.

        ``box`` = (xmin, xmax, ymin, ymax, zmin, zmax); by default the box
        around everything the leg can reach. Points in the blind gap are left out.
        """
        reach = self.l1 + self.l3 + self.limits[2][1]
        if box is None:
            box = (-reach, reach, -reach, reach, -self.l2 - reach, -self.l2 + reach)
        xmin, xmax, ymin, ymax, zmin, zmax = box

        def axis(lo: float, hi: float) -> np.ndarray:
            return np.arange(math.ceil(lo / step), math.floor(hi / step) + 1) * step

        xs, ys, zs = axis(xmin, xmax), axis(ymin, ymax), axis(zmin, zmax)
        gx, gy, gz = np.meshgrid(xs, ys, zs, indexing='ij')
        pts = np.column_stack([gx.ravel(), gy.ravel(), gz.ravel()])
        q = self._ik_vectorised(pts, config)
        lo = np.array([lim[0] for lim in self.limits]) - LIMIT_TOLERANCE
        hi = np.array([lim[1] for lim in self.limits]) + LIMIT_TOLERANCE
        ok = np.all((q >= lo) & (q <= hi), axis=1) & (np.hypot(pts[:, 0], pts[:, 1]) >= self.blind_gap)
        return pts[ok]

    def _ik_vectorised(self, pts: np.ndarray, config: str) -> np.ndarray:
        x, y, z = pts[:, 0], pts[:, 1], pts[:, 2]
        rho = np.hypot(x, y)
        if config == 'forward':
            yy, q1 = -rho, np.arctan2(x, -y)
        else:
            yy, q1 = rho, np.arctan2(-x, y)
        a = yy + self.l1
        b = -(z + self.l2)
        return np.column_stack([q1, np.arctan2(a, b), np.hypot(a, b) - self.l3])

