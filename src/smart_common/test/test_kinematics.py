"""Leg kinematics: FK by screws vs closed form, IK round trip, limits, blind gap, Jacobian."""

import math

import numpy as np
import pytest

from smart_common.exceptions import BlindGapError, KinematicsError
from smart_common.kinematics import Leg, point_velocity
from smart_common.robot_config import load_description


@pytest.fixture(params=['robot4l', 'robot3l'])
def leg(request) -> Leg:
    return load_description(request.param).legs[0].kinematics


def random_q(rng: np.random.Generator, leg: Leg, n: int) -> np.ndarray:
    lo = np.array([lim[0] for lim in leg.limits])
    hi = np.array([lim[1] for lim in leg.limits])
    return lo + (hi - lo) * rng.random((n, 3))


def test_screw_fk_matches_closed_form(leg):
    rng = np.random.default_rng(1)
    for q in random_q(rng, leg, 200):
        np.testing.assert_allclose(leg.fk(q), leg.fk_closed(q), atol=1e-12)


def test_fk_home_is_p0(leg):
    np.testing.assert_allclose(leg.fk([0, 0, 0]), leg.p0(), atol=1e-15)


@pytest.mark.parametrize('config', ['forward', 'backward'])
def test_ik_round_trip_over_sampled_workspace(leg, config):
    pts = leg.workspace(config, step=0.01)
    assert len(pts) > 100
    worst = 0.0
    for p in pts:
        q = leg.ik(p, config)
        assert leg.within_limits(q)
        worst = max(worst, float(np.max(np.abs(leg.fk(q) - p))))
    assert worst < 1e-9


def test_ik_gives_back_joint_values(leg):
    rng = np.random.default_rng(2)
    for q in random_q(rng, leg, 200):
        p = leg.fk(q)
        if math.hypot(p[0], p[1]) < leg.blind_gap:
            continue
        sols = leg.ik_all(p)
        assert any(np.allclose(s, q, atol=1e-9) for s in sols.values()), (q, sols)


def test_ik_in_body_frame(leg):
    q = np.array([0.2, -0.1, 0.04])
    np.testing.assert_allclose(leg.ik(leg.fk_body(q), 'forward', frame='body'), q, atol=1e-12)


def test_ik_refuses_points_outside_workspace(leg):
    with pytest.raises(KinematicsError, match='outside'):
        leg.ik([0.0, -0.5, -0.1])  # too far: ext beyond 0.10 m
    with pytest.raises(KinematicsError, match='hip'):
        leg.ik([0.05, 0.01, -0.07], 'forward')  # beside the hip: q1 beyond pi/3
    with pytest.raises(KinematicsError, match='knee'):
        leg.ik([0.0, -0.12, -0.02])  # shank almost horizontal
    with pytest.raises(KinematicsError):
        leg.ik([0.0, -0.04, -0.02])  # closer to the knee than the shank's minimum length
    with pytest.raises(KinematicsError):
        leg.ik([math.nan, 0.0, -0.05])
    assert leg.ik_all([0.0, -0.5, -0.1]) == {}


def test_blind_gap_is_explicit(leg):
    p = [0.0005, 0.0003, -0.09]
    with pytest.raises(BlindGapError):
        leg.ik(p)
    q = leg.ik(p, 'backward', allow_blind_gap=True)
    np.testing.assert_allclose(leg.fk(q), p, atol=1e-12)
    on_axis = leg.ik([0.0, 0.0, -0.09], 'backward', allow_blind_gap=True, q1_hint=0.3)
    assert on_axis[0] == pytest.approx(0.3)
    np.testing.assert_allclose(leg.fk(on_axis), [0, 0, -0.09], atol=1e-12)


def test_configurations_reach_different_sides(leg):
    fwd = leg.ik([0.0, -0.06, -0.07], 'forward')
    assert fwd[1] < 0  # shank out beyond the knee
    bwd = leg.ik([0.0, 0.02, -0.07], 'backward')
    assert bwd[1] > 0  # shank swung back under and past the hip axis
    with pytest.raises(KinematicsError):
        leg.ik([0.0, -0.06, -0.07], 'backward')


def test_jacobian_matches_finite_differences(leg):
    rng = np.random.default_rng(3)
    h = 1e-6
    for q in random_q(rng, leg, 50):
        j = leg.foot_jacobian(q)
        num = np.zeros((3, 3))
        for i in range(3):
            dq = np.zeros(3)
            dq[i] = h
            num[:, i] = (leg.fk(q + dq) - leg.fk(q - dq)) / (2 * h)
        assert np.max(np.abs(j - num)) < 1e-6


def test_twists_match_paper_eq13(leg):
    q1, q2 = 0.4, -0.3
    j = leg.twists([q1, q2, 0.02])
    np.testing.assert_allclose(j[:, 0], [0, 0, 1, 0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(j[:, 1], [math.cos(q1), math.sin(q1), 0, leg.l2 * math.sin(q1),
                                         -leg.l2 * math.cos(q1), leg.l1], atol=1e-15)
    np.testing.assert_allclose(j[:, 2], [0, 0, 0, -math.sin(q1) * math.sin(q2), math.cos(q1) * math.sin(q2),
                                         -math.cos(q2)], atol=1e-15)


def test_point_velocity():
    np.testing.assert_allclose(point_velocity([0, 0, 1, 1, 0, 0], [1, 0, 0]), [1, 1, 0])


def test_feet_at_zero_joints_point_along_each_legs_yaw():
    d = load_description('robot4l')
    legs = d.leg_models()
    feet = np.array([leg.fk_body(np.zeros(3)) for leg in legs])
    for leg, foot in zip(legs, feet, strict=True):
        np.testing.assert_allclose(foot, leg.to_body(leg.p0()))
    # The leg points along its yaw: foot of front_left is at +x, +y.
    assert feet[0][0] > 0 and feet[0][1] > 0
