"""The simulated robot's servo side, without sockets: decoding, servos, feet, body motion."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from smart_common import protocols
from smart_common.robot_config import load_description
from smart_sim.frames import bmp_bytes
from smart_sim.robot import SimRobot, _fit_motion, draw_servo_errors, model_from_description, stance_mask


@pytest.fixture(params=[('robot4l', 'pololu'), ('robot3l', 'mini_ssc'), ('robot4l', 'maestro')])
def robot(request):
    kind, proto = request.param
    return SimRobot(1, model_from_description(load_description(kind)), marker_id=1, protocol=proto, baud=9600)


def test_feet_match_the_leg_kinematics(robot):
    rng = np.random.default_rng(3)
    cal = robot.model.calibration
    for _ in range(20):
        robot.pulses = rng.uniform(1000, 2000, len(robot.pulses))
        feet = robot._feet()
        k = 0
        for i, lm in enumerate(robot.model.legs):
            q = []
            for j, c in enumerate(lm.channels):
                lo, hi = lm.leg.limits[j]
                q.append(min(max(cal.pulse_to_joint(c, robot.pulses[k]), lo), hi))
                k += 1
            assert feet[i] == pytest.approx(lm.leg.fk_body(q), abs=1e-12)


def test_stand_pose_has_every_foot_on_the_floor(robot):
    assert robot.feet[:, 2] == pytest.approx(0.0, abs=1e-9)
    assert robot.stance_count() == len(robot.model.legs)


def test_no_bytes_no_motion(robot):
    for _ in range(100):
        assert robot.step(0.01) is None
    assert not robot.busy


def test_all_feet_back_moves_the_body_forward(robot):
    vals = {}
    for lm, f in zip(robot.model.legs, robot.feet, strict=True):
        q = lm.leg.ik(f - np.array([0.01, 0.0, 0.0]), 'forward', frame='body')
        for c, qi in zip(lm.channels, q, strict=True):
            vals[c] = robot.model.calibration.joint_to_servo(c, qi, robot.protocol).value
    robot.receive(protocols.encode_pose(robot.protocol, vals))
    x = y = th = 0.0
    steps = 0
    while robot.busy and steps < 1000:
        m = robot.step(0.01)
        steps += 1
        if m:
            x, y, th = x + m[0], y + m[1], th + m[2]
    # bytes go at the line rate: a pose of 12 servos takes 37-75 ms at 9600 baud
    assert steps * 0.01 >= len(protocols.encode_pose(robot.protocol, vals)) / 960
    assert x == pytest.approx(0.01, abs=0.0015)
    assert abs(y) < 0.001 and abs(th) < 0.02


def test_pulses_are_clamped_to_the_servo_limits(robot):
    c = robot.model.legs[0].channels[0]
    lo = robot.model.calibration.channel(c).min_us
    value = protocols.pulse_to_value(robot.protocol, 600.0)
    robot.receive(protocols.encode_target(robot.protocol, c, max(value, protocols.value_range(robot.protocol)[0])))
    for _ in range(100):
        robot.step(0.01)
    assert robot.pulses[0] == pytest.approx(lo)


def test_garbage_is_counted_not_obeyed(robot):
    robot.receive(bytes([0x00, 0x7F, 0x13, 0x37]))
    while robot.busy:
        assert robot.step(0.01) is None
    assert robot.decode_errors >= 1 and robot.commands == 0


def test_fit_motion_recovers_a_rigid_motion():
    rng = np.random.default_rng(1)
    old = rng.uniform(-0.1, 0.1, (4, 2))
    phi, t = 0.1, np.array([0.02, -0.01])
    r = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    new = (old - t) @ r  # R @ new + t == old
    assert _fit_motion(new, old) == pytest.approx((t[0], t[1], phi))


def test_stance_is_the_lowest_feet():
    feet = np.array([[0.1, 0.1, 0.0], [-0.1, 0.1, 0.0003], [0.0, -0.1, 0.01]])
    assert stance_mask(feet, 0.0005).tolist() == [True, True, False]


def test_bmp_writer_matches_opencv():
    img = np.random.default_rng(0).integers(0, 255, (37, 53, 3), dtype=np.uint8)  # odd width: row padding
    back = cv2.imdecode(np.frombuffer(bmp_bytes(img), np.uint8), cv2.IMREAD_COLOR)
    assert np.array_equal(back, img)


def _walking_robots(errors: float = 0.0) -> list[SimRobot]:
    """Robots 1-3 of the nine-robot file (both kinds); 1 and 2 with gait cycles queued, 3 idle.

    ``errors``: robots 1 and 3 get servo neutral errors drawn in +- that many degrees.
    """
    from smart_common.robot_config import load_robots
    from smart_sim.drive import move_bytes
    from smart_sim.scenario import scenarios_dir

    cfg = load_robots(scenarios_dir() / 'robots9.yaml')
    out = []
    for rid, move in ((1, 'forward'), (2, 'turn_left'), (3, None)):
        rc = cfg.require(rid)
        r = SimRobot(rid, model_from_description(rc.description), marker_id=rid, protocol=rc.protocol, baud=rc.baud)
        r.theta = 0.3 * rid
        if errors and rid != 2:
            r.set_servo_errors(draw_servo_errors(r.model.channels, errors, 0, rid))
        if move is not None:
            for _, data in move_bytes(rc, move, 2):
                r.receive(data)
        out.append(r)
    return out


@pytest.mark.parametrize('errors', [0.0, 6.0])
def test_batch_step_equals_each_robots_own_step(errors):
    from smart_sim.robot import RobotBatch

    alone, batched = _walking_robots(errors), _walking_robots(errors)
    batch = RobotBatch(batched)
    moved = 0
    for _ in range(400):
        want = [r.step(0.01) for r in alone]
        got = batch.step(0.01)
        for a, b, ma, mb in zip(alone, batched, want, got, strict=True):
            assert (ma is None) == (mb is None)
            if ma is not None:
                moved += 1
                assert mb == pytest.approx(ma, abs=1e-12)
            assert b.moving == a.moving
            np.testing.assert_allclose(b.pulses, a.pulses, rtol=0, atol=1e-9)
            np.testing.assert_allclose(b.feet, a.feet, rtol=0, atol=1e-12)
            assert b.stance_count() == a.stance_count()
    assert moved > 300  # the walking robots did move (the idle one never does)
    for r in batched:  # a reset writes into the batch's arrays
        r.reset_servos()
    batch.sync()
    assert batch.step(0.01) == [None, None, None]
