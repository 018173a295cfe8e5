"""smart_common.camera_pose: the camera pose file read, checked and written; the roll-pitch-yaw convention."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from smart_common.camera_pose import (
    PLUMB,
    CameraPose,
    angle_between,
    read_camera_pose,
    rotation_of,
    rpy_of,
    tilt_deg,
    write_camera_pose,
)
from smart_common.exceptions import ConfigError


def test_rpy_round_trip_and_meaning():
    assert np.allclose(rotation_of(0, 0, 0), PLUMB)
    for rpy in [(3.0, -2.0, 0.5), (-1.0, 4.0, 90.0), (0.0, 0.0, -170.0)]:
        assert rpy_of(rotation_of(*rpy)) == pytest.approx(rpy, abs=1e-9)
    # A roll about arena x tips the optical axis (camera z, plumb = arena -z) toward arena +y.
    axis = rotation_of(5.0, 0.0, 0.0) @ np.array([0.0, 0.0, 1.0])
    assert axis[1] > 0 and abs(axis[0]) < 1e-12
    axis = rotation_of(0.0, 5.0, 0.0) @ np.array([0.0, 0.0, 1.0])  # a pitch about arena y: toward arena -x
    assert axis[0] < 0 and abs(axis[1]) < 1e-12
    assert tilt_deg(rotation_of(3.0, 4.0, 20.0)) == pytest.approx(math.degrees(math.acos(
        math.cos(math.radians(3.0)) * math.cos(math.radians(4.0)))))
    assert angle_between(rotation_of(1, 2, 3), rotation_of(1, 2, 3.5)) == pytest.approx(0.5, abs=1e-9)


def test_written_and_read_back(tmp_path):
    pose = CameraPose((1.002, 0.751, 2.049), rotation_of(-3.0, 2.0, 0.1), 0.118, (46, 47, 48, 49),
                      'camera_info.yaml')
    path = tmp_path / 'lab' / 'camera_pose.yaml'
    write_camera_pose(pose, path)
    doc = yaml.safe_load(path.read_text())
    assert list(doc) == ['position', 'rotation', 'rpy_deg', 'reprojection_px', 'markers', 'intrinsics_file',
                         'created']
    assert doc['rpy_deg'] == pytest.approx([-3.0, 2.0, 0.1], abs=1e-4) and doc['created']
    back = read_camera_pose(path)
    assert back.position == (1.002, 0.751, 2.049) and back.markers == (46, 47, 48, 49)
    assert np.allclose(back.rotation, pose.rotation) and back.reprojection_px == 0.118
    assert back.rpy_deg == pytest.approx((-3.0, 2.0, 0.1), abs=1e-9) and back.source == str(path)


def _doc() -> dict:
    return CameraPose((1.0, 0.75, 2.0), rotation_of(1.0, 2.0, 3.0), 0.2, (46, 47, 48, 49)).to_dict()


@pytest.mark.parametrize('key, value, field, reason', [
    ('position', None, 'position', 'missing'),
    ('position', [1, 2], 'position', '3 numbers'),
    ('position', [1, 'x', 2], 'position[1]', 'finite'),
    ('position', [1, 1, -2], 'position[2]', 'above the floor'),
    ('rotation', [[1, 0, 0], [0, 1, 0]], 'rotation', '3 rows'),
    ('rotation', [[1, 0, 0], [0, 1, 0], [0, 0, 2]], 'rotation', 'not a rotation'),
    ('rotation', [[1, 0, 0], [0, 1, 0], [0, 0, -1]], 'rotation', 'determinant'),
    ('rotation', [[1, 0, 0], [0, 1, 0], [0, 0, 'one']], 'rotation[2][2]', 'finite'),
    ('rpy_deg', [1.0, 2.0, 4.0], 'rpy_deg', 'does not match rotation'),
    ('reprojection_px', -0.5, 'reprojection_px', '>= 0'),
    ('markers', [46, 'x'], 'markers', 'marker ids'),
    ('intrinsics_file', 3, 'intrinsics_file', 'path'),
    ('postion', [1, 1, 2], 'postion', 'did you mean position'),
])
def test_a_bad_file_names_the_field_and_the_reason(tmp_path, key, value, field, reason):
    doc = _doc()
    if value is None:
        del doc[key]
    else:
        doc[key] = value
    path = tmp_path / 'camera_pose.yaml'
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ConfigError) as err:
        read_camera_pose(path)
    assert err.value.field == field and reason in err.value.reason, str(err.value)


def test_rpy_may_be_left_out_and_is_then_computed(tmp_path):
    doc = _doc()
    del doc['rpy_deg']
    path = tmp_path / 'p.yaml'
    path.write_text(yaml.safe_dump(doc))
    assert read_camera_pose(path).rpy_deg == pytest.approx((1.0, 2.0, 3.0), abs=1e-9)


def test_nothing_is_written_that_would_be_refused(tmp_path):
    with pytest.raises(ConfigError, match='above the floor'):
        write_camera_pose(CameraPose((1.0, 1.0, -1.0), PLUMB), tmp_path / 'p.yaml')
    assert not list(tmp_path.iterdir())
