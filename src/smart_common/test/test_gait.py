"""Gait: every keyframe IK-valid, support sets, stance strokes, the body really walks."""

from dataclasses import replace
import math

import numpy as np
import pytest

from smart_common import gait
from smart_common.exceptions import GaitError
from smart_common.robot_config import load_description

KINDS = ['robot4l', 'robot3l']


def fit_rigid_2d(a: np.ndarray, b: np.ndarray) -> tuple[float, np.ndarray]:
    """Rotation angle and translation mapping points a -> b (least squares, 2-D)."""
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    h = (a - ca).T @ (b - cb)
    ang = math.atan2(h[0, 1] - h[1, 0], h[0, 0] + h[1, 1])
    r = np.array([[math.cos(ang), -math.sin(ang)], [math.sin(ang), math.cos(ang)]])
    return ang, cb - r @ ca


def best_start_phase(desc) -> float:
    """The keyframe-grid start phase (fraction of the cycle) with the smallest worst-case ``entry_slide``.

    How the descriptions' ``gait.start_phase`` was chosen; a changed gait must pick it again.
    """
    n = desc.gait.keyframes_per_cycle
    base = replace(desc, gait=replace(desc.gait, start_phase=0.0))
    costs = [max(gait.entry_slide(base, p, k * desc.gait.cycle_time / n) for p in gait.PRIMITIVES)
             for k in range(n)]
    return int(np.argmin(costs)) / n


def walk(desc, primitive: str, cycles: int = 1, substeps: int = 4):
    """Move a body the way a simulator would: the lowest feet stay put on the floor.

    Returns the body pose (x, y, theta) after ``cycles`` cycles.
    """
    x = y = th = 0.0
    n = desc.gait.keyframes_per_cycle * substeps
    dt = desc.gait.cycle_time / n
    need = 3 if len(desc.legs) == 4 else 2
    prev = gait.feet_at(desc, primitive, 0.0)
    for k in range(1, cycles * n + 1):
        cur = gait.feet_at(desc, primitive, k * dt)
        stance = [i for i in range(len(desc.legs)) if prev[i][2] < 1e-9 and cur[i][2] < 1e-9]
        assert len(stance) >= need, (k, prev[:, 2], cur[:, 2])
        # Stance feet are fixed in the world: body motion maps cur -> prev in body coordinates.
        ang, t = fit_rigid_2d(cur[stance, :2], prev[stance, :2])
        c, s = math.cos(th), math.sin(th)
        x, y = x + c * t[0] - s * t[1], y + s * t[0] + c * t[1]
        th += ang
        prev = cur
    return x, y, th


@pytest.mark.parametrize('kind', KINDS)
@pytest.mark.parametrize('primitive', gait.PRIMITIVES)
def test_every_keyframe_is_reachable_and_within_limits(kind, primitive):
    desc = load_description(kind)
    cyc = gait.generate(desc, primitive)
    assert len(cyc.times) == desc.gait.keyframes_per_cycle
    assert cyc.times[-1] == pytest.approx(desc.gait.cycle_time)
    for joints, feet in zip(cyc.joints, cyc.feet, strict=True):
        for leg, q, p in zip(desc.leg_models(), joints, feet, strict=True):
            assert leg.within_limits(q)
            np.testing.assert_allclose(leg.fk_body(q), p, atol=1e-12)
            # Feet and knees stay inside the footprint circle.
            assert math.hypot(p[0], p[1]) < desc.footprint_radius
            knee = leg.to_body(leg.knee(q))
            assert math.hypot(knee[0], knee[1]) < desc.footprint_radius


@pytest.mark.parametrize('kind', KINDS)
@pytest.mark.parametrize('primitive', gait.PRIMITIVES)
def test_support_and_swing_heights(kind, primitive):
    desc = load_description(kind)
    need = 3 if kind == 'robot4l' else 2
    n_swing = round(desc.gait.swing_fraction * desc.gait.keyframes_per_cycle)
    cyc = gait.generate(desc, primitive)
    ground = np.abs(cyc.feet[:, :, 2]) < 1e-12
    assert np.all(ground.sum(axis=1) >= need)
    assert np.all(cyc.feet[:, :, 2] >= -1e-12)
    # Each leg: stance keyframes exactly on the floor; swing above it, and while a swing foot is
    # below 5 mm it is within 1 mm (horizontally) of its lift-off or touch-down point.
    n = len(cyc.times)
    for i in range(len(desc.legs)):
        assert np.count_nonzero(~ground[:, i]) == n_swing - 1
        # The swing as one cyclic run of keyframes (it may wrap around the cycle's end).
        k0 = next(k for k in range(n) if ground[k, i] and not ground[(k + 1) % n, i])  # lift-off keyframe
        lifted = [(k0 + 1 + j) % n for j in range(n_swing - 1)]
        assert ground[(lifted[-1] + 1) % n, i]
        heights = cyc.feet[lifted, i, 2]
        assert np.all(heights > 0)
        assert heights.max() == pytest.approx(desc.gait.lift_height, abs=2e-3)
        lift_off = cyc.feet[k0, i, :2]
        touch_down = cyc.feet[(lifted[-1] + 1) % n, i, :2]
        for k in lifted:
            if cyc.feet[k, i, 2] < 0.005:
                d = min(np.linalg.norm(cyc.feet[k, i, :2] - lift_off), np.linalg.norm(cyc.feet[k, i, :2] - touch_down))
                assert d < 0.001
    # The cycle closes: the pose at T equals the pose at 0.
    np.testing.assert_allclose(gait.feet_at(desc, primitive, 0.0), cyc.feet[-1], atol=1e-12)


@pytest.mark.parametrize('kind', KINDS)
def test_swing_is_normal_to_ground_at_lift_off_and_touch_down(kind):
    desc = load_description(kind)
    p_end, p_ini = np.array([0.0, 0.0, 0.0]), np.array([0.04, 0.0, 0.0])
    eps = 1e-4
    for s0, s1 in ((0.0, eps), (1.0 - eps, 1.0)):
        d = gait.swing_point(p_end, p_ini, desc.gait.lift_height, s1) - gait.swing_point(
            p_end, p_ini, desc.gait.lift_height, s0)
        assert abs(d[0]) < 1e-3 * abs(d[2]) + 1e-15
    # Continuous second derivative: the acceleration goes to zero at both ends (cycloidal law),
    # matching the stance's zero acceleration; compare with mid-swing.
    def acc(s: float, h: float = 1e-4) -> float:
        f = gait.swing_point
        return float(np.linalg.norm(
            (f(p_end, p_ini, 0.02, s + h) - 2 * f(p_end, p_ini, 0.02, s) + f(p_end, p_ini, 0.02, s - h)) / h ** 2))

    peak = max(acc(s) for s in np.linspace(0.05, 0.95, 19))
    assert acc(0.0005) < 0.01 * peak and acc(0.9995) < 0.01 * peak


@pytest.mark.parametrize('kind', KINDS)
def test_stance_feet_move_back_by_step_length_per_cycle(kind):
    desc = load_description(kind)
    g = desc.gait
    dt = 1e-4
    for primitive, sign in (('forward', 1), ('backward', -1)):
        for t in np.linspace(0.05, g.cycle_time - 0.05, 17):
            a, b = gait.feet_at(desc, primitive, t), gait.feet_at(desc, primitive, t + dt)
            for i in range(len(desc.legs)):
                if a[i][2] == 0 and b[i][2] == 0:
                    v = (b[i] - a[i]) / dt
                    np.testing.assert_allclose(v, [-sign * g.step_length / g.cycle_time, 0, 0], atol=1e-9)


@pytest.mark.parametrize('kind', KINDS)
def test_the_body_walks(kind):
    desc = load_description(kind)
    g = desc.gait
    x, y, th = walk(desc, 'forward', cycles=2)
    assert x == pytest.approx(2 * g.step_length, abs=1e-6) and abs(y) < 1e-6 and abs(th) < 1e-6
    x, y, th = walk(desc, 'backward')
    assert x == pytest.approx(-g.step_length, abs=1e-6) and abs(y) < 1e-6
    x, y, th = walk(desc, 'turn_left')
    assert th == pytest.approx(g.turn_angle, abs=1e-6) and math.hypot(x, y) < 1e-6
    x, y, th = walk(desc, 'turn_right')
    assert th == pytest.approx(-g.turn_angle, abs=1e-6) and math.hypot(x, y) < 1e-6


def test_stand_pose_and_errors():
    desc = load_description('robot4l')
    q = gait.stand_joints(desc)
    feet = np.array([leg.fk_body(qi) for leg, qi in zip(desc.leg_models(), q, strict=True)])
    np.testing.assert_allclose(feet[:, 2], 0.0, atol=1e-12)
    with pytest.raises(GaitError):
        gait.generate(desc, 'jump')


@pytest.mark.parametrize('kind', KINDS)
def test_start_phase_keeps_the_entry_slide_small(kind):
    desc = load_description(kind)
    assert desc.gait.start_phase == pytest.approx(best_start_phase(desc), abs=1e-6)
    worst = max(gait.entry_slide(desc, p) for p in gait.PRIMITIVES)
    assert worst < 0.006  # a move from stand drags the body by less than 6 mm
