"""Gait model (no ROS): foot paths of the basic moves, sampled into keyframes with IK.

Every leg follows the same foot path, shifted by a fixed phase gap
(``1 / n_legs`` of the cycle, in the order ``gait.phase_order`` of the robot
description). In the body frame, for a leg with neutral foot point ``n`` (on the
floor, ``stand_reach`` from the hip axis along the leg):

- **stance** (fraction ``1 - swing_fraction`` of the cycle): the foot is on the
  floor (z = 0) and moves at constant speed from ``p_ini`` to ``p_end`` — a
  straight line ``n + h·d -> n - h·d`` for FORWARD (d = +x) and BACKWARD
  (d = -x), with ``2h = step_length · (1 - swing_fraction)``, so the body
  advances ``step_length`` per cycle; for TURN_LEFT/RIGHT the stance feet
  rotate about the body centre by ``-/+ turn_angle`` per cycle (the arc keeps the
  stance feet a rigid set, so nothing slips; the chord differs by < 2 mm);
- **swing** (fraction ``swing_fraction``): from ``p_end`` back to ``p_ini`` on
  half an ellipse in the vertical plane through both points,
  ``c - a cos(phi) u + lift_height sin(phi) z``, phi from 0 to pi, whose tangent
  is vertical (normal to the ground) at lift-off and touch-down. phi follows the
  cycloidal time law ``phi = pi (s - sin(2 pi s) / (2 pi))`` (s = swing
  progress), so the swing's velocity and acceleration are continuous and zero at
  lift-off and touch-down (continuous second derivative).

Legs swing one at a time (``swing_fraction <= 1 / n_legs``): a robot4l always
has at least 3 feet on the floor (4 at the hand-over instants), a robot3l at
least 2 (3 during ``1 - 3 · swing_fraction`` of the cycle).

Keyframes: the cycle (starting at phase ``gait.start_phase`` of the leg
timing, chosen so that a move started from the stand pose drags the body as
little as possible, see :func:`entry_slide`) is sampled at ``t_k = k · T / N``, k = 1..N
(``N = keyframes_per_cycle``); keyframe k is the pose to reach at ``t_k``, held
for ``T / N``. The pose at ``t_N = T`` equals the pose at 0, so cycles chain.
Each keyframe's foot points go through IK (the description's ``gait.knee``
configuration) and must lie within the joint limits (:class:`GaitError`
otherwise). The STOP pose (``'stand'``) puts every foot at its neutral point.

API: :func:`stand_feet`, :func:`stand_joints`, :func:`feet_at` (body-frame foot
points at time t), :func:`swinging` (which legs are in swing at t),
:func:`generate` -> :class:`GaitCycle` (times, feet, joints, swing flags).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from smart_common.enums import WALKING
from smart_common.exceptions import GaitError, KinematicsError
from smart_common.kinematics import rot_z
from smart_common.robot_config import RobotDescription

PRIMITIVES = tuple(p.move_name for p in WALKING)
"""Walking primitives, as named in basic-move files (MotionCommand FORWARD..TURN_RIGHT)."""

STAND = 'stand'
"""The STOP pose's file name."""

PRIMITIVE_CODES = {int(p): p.move_name for p in WALKING}
"""smart_msgs/MotionCommand primitive constants -> primitive names (0 = STOP)."""


@dataclass(frozen=True)
class GaitCycle:
    """One sampled gait cycle: N keyframes for n legs.

    ``times[k]`` (s) is when keyframe k is reached, ``durations[k]`` its
    duration, ``feet[k]`` (n x 3) the body-frame foot points, ``joints[k]``
    (n x 3) their joint values (legs in description order), ``swing[k]``
    (n,) whether each leg is in swing at that instant.
    """

    kind: str
    primitive: str
    times: np.ndarray
    durations: np.ndarray
    feet: np.ndarray
    joints: np.ndarray
    swing: np.ndarray


def stand_feet(desc: RobotDescription) -> np.ndarray:
    """Neutral foot points (n x 3, body frame, z = 0): ``stand_reach`` from each hip axis along its leg."""
    out = []
    for leg in desc.legs:
        d = np.array([math.cos(leg.yaw), math.sin(leg.yaw), 0.0])
        p = np.array([leg.mount[0], leg.mount[1], 0.0]) + desc.gait.stand_reach * d
        out.append(p)
    return np.array(out)


def _ik_all_legs(desc: RobotDescription, feet: np.ndarray, what: str) -> np.ndarray:
    q = []
    for leg, p in zip(desc.leg_models(), feet, strict=True):
        try:
            q.append(leg.ik(p, desc.gait.knee, frame='body'))
        except KinematicsError as err:
            raise GaitError(f'{desc.kind} {what}: {err}') from err
    return np.array(q)


def stand_joints(desc: RobotDescription) -> np.ndarray:
    """Joint values (n x 3) of the stand (STOP) pose."""
    return _ik_all_legs(desc, stand_feet(desc), 'stand pose')


def _phase_offsets(desc: RobotDescription) -> list[float]:
    order = list(desc.gait.phase_order)
    n = len(desc.legs)
    return [order.index(leg.name) / n for leg in desc.legs]


def _stroke_ends(desc: RobotDescription, primitive: str, neutral: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(p_ini, p_end) of the stance of a leg with neutral point ``neutral``."""
    g = desc.gait
    stance = 1.0 - g.swing_fraction
    if primitive in ('forward', 'backward'):
        h = g.step_length * stance / 2.0
        d = np.array([1.0 if primitive == 'forward' else -1.0, 0.0, 0.0])
        return neutral + h * d, neutral - h * d
    if primitive in ('turn_left', 'turn_right'):
        a = g.turn_angle * stance / 2.0
        sign = 1.0 if primitive == 'turn_left' else -1.0
        # The body turns +sign·angle, so in the body frame the stance feet turn the other way.
        return rot_z(sign * a) @ neutral, rot_z(-sign * a) @ neutral
    raise GaitError(f'unknown primitive {primitive!r}; expected one of {PRIMITIVES}')


def _stance_point(desc: RobotDescription, primitive: str, neutral: np.ndarray, sigma: float) -> np.ndarray:
    g = desc.gait
    p_ini, p_end = _stroke_ends(desc, primitive, neutral)
    if primitive in ('forward', 'backward'):
        return p_ini + sigma * (p_end - p_ini)
    a = g.turn_angle * (1.0 - g.swing_fraction) / 2.0
    sign = 1.0 if primitive == 'turn_left' else -1.0
    return rot_z(sign * a * (1.0 - 2.0 * sigma)) @ neutral


def swing_point(p_end: np.ndarray, p_ini: np.ndarray, lift: float, s: float) -> np.ndarray:
    """Swing foot point at swing progress ``s`` in [0, 1] (elliptical path, cycloidal time law)."""
    phi = math.pi * (s - math.sin(2.0 * math.pi * s) / (2.0 * math.pi))
    c = (p_end + p_ini) / 2.0
    half = (p_ini - p_end) / 2.0  # a·u
    return c - math.cos(phi) * half + np.array([0.0, 0.0, lift * math.sin(phi)])


def _leg_state(desc: RobotDescription, offset: float, t: float) -> tuple[bool, float]:
    """(in swing, progress in that phase) of a leg with phase ``offset`` at time ``t``."""
    g = desc.gait
    tau = (t / g.cycle_time - offset) % 1.0
    if tau < g.swing_fraction - 1e-12:
        return True, tau / g.swing_fraction
    return False, min(max((tau - g.swing_fraction) / (1.0 - g.swing_fraction), 0.0), 1.0)


def swinging(desc: RobotDescription, t: float) -> np.ndarray:
    """Which legs (description order) are in swing at time ``t`` of the cycle (lift-off instant counts as stance)."""
    t = t + desc.gait.start_phase * desc.gait.cycle_time
    out = []
    for off in _phase_offsets(desc):
        sw, s = _leg_state(desc, off, t)
        out.append(sw and s > 0.0)
    return np.array(out)


def feet_at(desc: RobotDescription, primitive: str, t: float) -> np.ndarray:
    """Body-frame foot points (n x 3) at time ``t`` (s) of a ``primitive`` cycle (t = 0: the cycle's start)."""
    if primitive not in PRIMITIVES:
        raise GaitError(f'unknown primitive {primitive!r}; expected one of {PRIMITIVES}')
    neutral = stand_feet(desc)
    t = t + desc.gait.start_phase * desc.gait.cycle_time
    out = []
    for n, off in zip(neutral, _phase_offsets(desc), strict=True):
        sw, s = _leg_state(desc, off, t)
        if sw:
            p_ini, p_end = _stroke_ends(desc, primitive, n)
            out.append(swing_point(p_end, p_ini, desc.gait.lift_height, s))
        else:
            out.append(_stance_point(desc, primitive, n, s))
    return np.array(out)


def generate(desc: RobotDescription, primitive: str) -> GaitCycle:
    """Sample one cycle of ``primitive`` into keyframes with IK; GaitError if any keyframe is unreachable."""
    if primitive not in PRIMITIVES:
        raise GaitError(f'unknown primitive {primitive!r}; expected one of {PRIMITIVES}')
    g = desc.gait
    n = g.keyframes_per_cycle
    times = np.arange(1, n + 1) * (g.cycle_time / n)
    feet = np.array([feet_at(desc, primitive, t) for t in times])
    joints = np.array([_ik_all_legs(desc, f, f'{primitive} keyframe {k + 1} (t = {t:.3f} s)')
                       for k, (t, f) in enumerate(zip(times, feet, strict=True))])
    swing = np.array([swinging(desc, t) for t in times])
    return GaitCycle(desc.kind, primitive, times, np.full(n, g.cycle_time / n), feet, joints, swing)


def entry_slide(desc: RobotDescription, primitive: str, t: float = 0.0) -> float:
    """How far (m) the jump from the stand pose to the pose at ``t`` drags the body.

    The rigid-body part (least-squares 2-D fit) of the stance feet's jump:
    translation + rotation x 0.11 m (a foot's distance from the centre). A
    move that starts from the stand pose jumps to its first keyframe; the
    descriptions' ``gait.start_phase`` is the keyframe-grid phase that keeps
    this smallest (test_gait.py's ``best_start_phase`` checks the shipped ones).
    """
    feet = feet_at(desc, primitive, t)
    stand = stand_feet(desc)
    idx = [i for i in range(len(feet)) if feet[i][2] < 1e-9]
    a, b = stand[idx, :2], feet[idx, :2]
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    h = (a - ca).T @ (b - cb)
    ang = math.atan2(h[0, 1] - h[1, 0], h[0, 0] + h[1, 1])
    r = np.array([[math.cos(ang), -math.sin(ang)], [math.sin(ang), math.cos(ang)]])
    return float(np.linalg.norm(cb - r @ ca) + 0.11 * abs(ang))

