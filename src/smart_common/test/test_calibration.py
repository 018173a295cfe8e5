"""Joint value <-> servo value, clamping."""

import math

import pytest

from smart_common import protocols as proto
from smart_common.calibration import Calibration, ChannelCalibration
from smart_common.exceptions import CalibrationError


def make() -> Calibration:
    return Calibration({
        0: ChannelCalibration(0, 'a.hip', 1500, 2000 / math.pi, 1, 0.0, 800, 2200),
        1: ChannelCalibration(1, 'a.knee', 1510, 2000 / math.pi, -1, 0.0, 800, 2200),
        2: ChannelCalibration(2, 'a.ext', 1000, 10000, 1, 0.0, 1000, 2000),
    })


@pytest.mark.parametrize('protocol', proto.PROTOCOLS)
def test_round_trip_within_resolution(protocol):
    cal = make()
    step = {'mini_ssc': 2000 / 254, 'pololu': 0.5, 'maestro': 0.25}[protocol]
    for ch, q in ((0, 0.7), (1, -0.9), (2, 0.063)):
        t = cal.joint_to_servo(ch, q, protocol)
        assert not t.clamped
        back = cal.servo_to_joint(ch, t.value, protocol)
        tol = step / 2 / cal.channel(ch).scale + 1e-12
        assert abs(back - q) <= tol


def test_known_values():
    cal = make()
    assert cal.joint_to_servo(0, 0.0, 'pololu').value == 3000
    assert cal.joint_to_servo(0, math.pi / 4, 'maestro').value == 8000  # 2000 us
    assert cal.joint_to_servo(1, math.pi / 4, 'maestro').value == 4040  # mirrored: 1010 us
    assert cal.joint_to_servo(2, 0.05, 'mini_ssc').value == 127


def test_clamping_is_reported():
    cal = make()
    t = cal.joint_to_servo(0, 2.0, 'pololu')
    assert t.clamped and t.pulse_us == 2200 and t.value == 4400 and t.requested_us > 2200
    t = cal.joint_to_servo(2, -0.01, 'maestro')
    assert t.clamped and t.value == 4000
    t = cal.joint_to_servo(2, 0.2, 'mini_ssc')
    assert t.clamped and proto.value_to_pulse('mini_ssc', t.value) <= 2000
    assert cal.clamp_count == 3 and 'channel 2' in cal.last_clamp


def test_bad_calibrations():
    with pytest.raises(CalibrationError):
        ChannelCalibration(0, 'x', direction=2)
    with pytest.raises(CalibrationError):
        ChannelCalibration(0, 'x', min_us=2000, max_us=1000)
    with pytest.raises(CalibrationError):
        make().channel(9)
