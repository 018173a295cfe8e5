"""The closed-loop walking controller on an ideal and a noisy kinematic model."""

from __future__ import annotations

import math
import random

from hypothesis import given, settings
from hypothesis import strategies as st
import pytest

from smart_control.supervisor.exceptions import ConfigurationError
from smart_control.supervisor.model import Pose, Primitive, wrap_angle
from smart_control.supervisor.walking import (
    GaitParams,
    Verdict,
    WalkParams,
    apply_step,
    decide,
    heading_tolerance,
)

ROBOT4L = GaitParams(0.05, 0.35)
ROBOT3L = GaitParams(0.04, 0.30)


def walk(pose: Pose, target, gait, params=WalkParams(), noise=0.0, seed=0, limit=400, reverse=False):
    """Closed loop on the kinematic model; returns (final pose, decisions, primitives)."""
    rng = random.Random(seed)
    prims = []
    for n in range(limit):
        d = decide(pose, target, gait, params, reverse=reverse)
        if d.verdict is Verdict.ARRIVED:
            return pose, n, prims
        prims.append(d.primitive)
        g = gait
        if noise:
            k = 1.0 + rng.uniform(-noise, noise)
            g = GaitParams(gait.step_length * k, gait.turn_angle * k)
        pose = apply_step(pose, d.primitive, g, d.steps)
    raise AssertionError(f'no arrival after {limit} decisions, at {pose}')


def test_turns_towards_the_target_the_shorter_way():
    left = decide(Pose(0, 0, 0), (0.0, 1.0), ROBOT4L, WalkParams())
    right = decide(Pose(0, 0, 0), (0.0, -1.0), ROBOT4L, WalkParams())
    assert (left.verdict, left.primitive) == (Verdict.MOVE, Primitive.TURN_LEFT)
    assert right.primitive == Primitive.TURN_RIGHT
    ahead = decide(Pose(0, 0, 0), (1.0, 0.05), ROBOT4L, WalkParams())
    assert (ahead.primitive, ahead.steps) == (Primitive.FORWARD, 1)


def test_heading_tolerance_comes_from_the_turn_angle():
    p = WalkParams()
    tol = heading_tolerance(ROBOT4L, p)
    assert tol == pytest.approx(0.35 / 2 + p.heading_slack)
    just_in = decide(Pose(0, 0, 0), (math.cos(tol - 0.01), math.sin(tol - 0.01)), ROBOT4L, p)
    just_out = decide(Pose(0, 0, 0), (math.cos(tol + 0.01), math.sin(tol + 0.01)), ROBOT4L, p)
    assert just_in.primitive == Primitive.FORWARD
    assert just_out.primitive == Primitive.TURN_LEFT


def test_arrival_tolerance_and_final_step():
    # Within 3 cm, facing the goal, a step that gets clearly closer is still taken...
    d = decide(Pose(0, 0, 0), (0.0299, 0.0), ROBOT4L, WalkParams())
    assert d.primitive == Primitive.FORWARD
    # ...but not one that overshoots.
    assert decide(Pose(0, 0, 0), (0.024, 0.0), ROBOT4L, WalkParams()).verdict is Verdict.ARRIVED
    # Not facing it, within tolerance: turn to face it when a step would then get closer...
    assert decide(Pose(0, 0, 1.5), (0.029, 0.0), ROBOT4L, WalkParams()).primitive == Primitive.TURN_RIGHT
    # ...else arrived without turning.
    assert decide(Pose(0, 0, 1.5), (0.02, 0.0), ROBOT4L, WalkParams()).verdict is Verdict.ARRIVED
    # Intermediate waypoints are passed with the looser tolerance (one step length).
    assert decide(Pose(0, 0, 0), (0.045, 0.0), ROBOT4L, WalkParams(), final=False).verdict is Verdict.PASSED


def test_reverse_walks_backwards_with_the_tail_first():
    d = decide(Pose(0, 0, 0), (-0.5, 0.0), ROBOT4L, WalkParams(), reverse=True)
    assert d.primitive == Primitive.BACKWARD
    end, _n, prims = walk(Pose(0.5, 0.5, 0.0), (0.3, 0.5), ROBOT4L, reverse=True)
    assert Primitive.FORWARD not in prims
    assert end.distance_to(0.3, 0.5) <= 0.03


@pytest.mark.parametrize('gait', [ROBOT4L, ROBOT3L], ids=['robot4l', 'robot3l'])
@pytest.mark.parametrize('noise', [0.0, 0.15])
def test_converges_within_3_cm_from_many_starts(gait, noise):
    rng = random.Random(7)
    for k in range(60):
        start = Pose(rng.uniform(0, 2), rng.uniform(0, 1.5), rng.uniform(-math.pi, math.pi))
        target = (rng.uniform(0, 2), rng.uniform(0, 1.5))
        end, n, _ = walk(start, target, gait, noise=noise, seed=k)
        assert end.distance_to(*target) <= 0.03 + 1e-9
        if not noise:  # facing the goal at the end, whole steps get within about half a step
            assert end.distance_to(*target) <= 0.6 * gait.step_length
        # No dithering: distance/step forward moves, half a turn of turn steps, a few final corrections.
        dist = start.distance_to(*target)
        assert n <= dist / (gait.step_length * (1 - noise)) + math.pi / gait.turn_angle + 16


@settings(max_examples=200, deadline=None)
@given(x=st.floats(-1, 1), y=st.floats(-1, 1), th=st.floats(-math.pi, math.pi))
def test_every_decision_is_a_valid_move_or_arrival(x, y, th):
    d = decide(Pose(x, y, th), (0.0, 0.0), ROBOT3L, WalkParams())
    if d.verdict is Verdict.ARRIVED:
        assert math.hypot(x, y) <= 0.03 or math.hypot(x, y) <= ROBOT3L.step_length / 2 / math.cos(0.17) + 1e-9
    else:
        assert d.primitive in (Primitive.FORWARD, Primitive.TURN_LEFT, Primitive.TURN_RIGHT)
        assert d.steps == 1
        if d.primitive == Primitive.FORWARD:
            after = apply_step(Pose(x, y, th), d.primitive, ROBOT3L)
            assert math.hypot(after.x, after.y) < math.hypot(x, y)
        else:
            err = wrap_angle(math.atan2(-y, -x) - th)
            assert (err > 0) == (d.primitive == Primitive.TURN_LEFT)


def test_several_forward_steps_when_far_and_aligned():
    p = WalkParams(max_forward_steps=3)
    d = decide(Pose(0, 0, 0), (1.0, 0.0), ROBOT4L, p)
    assert (d.primitive, d.steps) == (Primitive.FORWARD, 3)
    near = decide(Pose(0, 0, 0), (0.09, 0.0), ROBOT4L, p)
    assert near.steps == 1


def test_bad_gait_and_params_are_refused():
    with pytest.raises(ConfigurationError, match='step_length'):
        GaitParams(0.0, 0.3)
    with pytest.raises(ConfigurationError, match='turn_angle'):
        GaitParams(0.05, 4.0)
    with pytest.raises(ConfigurationError, match='arrival_tolerance'):
        WalkParams(arrival_tolerance=0.0)
