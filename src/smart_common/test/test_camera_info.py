"""smart_common.camera_info: the ROS camera_info YAML read, checked and written; a bad file names field and reason."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from smart_common.camera_info import CameraInfo, parse_camera_info, read_camera_info, write_camera_info
from smart_common.exceptions import ConfigError

K = [[847.06, 0.0, 639.5], [0.0, 847.06, 359.5], [0.0, 0.0, 1.0]]
D = [-0.25, 0.05, 0.0, 0.0, 0.0]

# What ROS camera_calibration writes (camera_calibration_parsers' format), key for key.
ROS_FILE = """image_width: 1280
image_height: 720
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [847.06, 0, 639.5, 0, 847.06, 359.5, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.25, 0.05, 0, 0, 0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [847.06, 0, 639.5, 0, 0, 847.06, 359.5, 0, 0, 0, 1, 0]
"""


def test_a_file_of_ros_camera_calibration_is_read(tmp_path):
    path = tmp_path / 'ost.yaml'
    path.write_text(ROS_FILE)
    info = read_camera_info(path)
    np.testing.assert_allclose(info.camera_matrix, K)
    np.testing.assert_allclose(info.dist_coeffs, D)
    assert info.image_size == (1280, 720) and info.camera_name == 'narrow_stereo'
    assert info.distortion_model == 'plumb_bob' and info.source == str(path)
    assert info.rms_reprojection_px is None and info.views is None and not info.coverage


def test_written_and_read_back_with_our_own_keys(tmp_path):
    info = CameraInfo.of(K, D, (1280, 720), rms_reprojection_px=0.21, views=32,
                         coverage={'x': 0.93, 'y': 0.88, 'size': 0.7, 'skew': 0.5}, camera_name='arena')
    path = tmp_path / 'lab' / 'camera_info.yaml'
    write_camera_info(info, path)
    doc = yaml.safe_load(path.read_text())
    assert list(doc)[:8] == ['image_width', 'image_height', 'camera_name', 'camera_matrix', 'distortion_model',
                             'distortion_coefficients', 'rectification_matrix', 'projection_matrix']
    assert doc['distortion_coefficients'] == {'rows': 1, 'cols': 5, 'data': D}
    assert doc['projection_matrix']['data'][:3] == [847.06, 0.0, 639.5] and doc['created']
    back = read_camera_info(path)
    np.testing.assert_allclose(back.camera_matrix, K)
    np.testing.assert_allclose(back.dist_coeffs, D)
    assert (back.rms_reprojection_px, back.views, back.coverage['x']) == (0.21, 32, 0.93)
    assert not list(path.parent.glob('.*tmp'))


def test_opencv_coefficients_choose_the_model():
    assert CameraInfo.of(K, D[:4], (1280, 720)).dist_coeffs.tolist() == [-0.25, 0.05, 0.0, 0.0, 0.0]
    assert CameraInfo.of(K, [*D, 0, 0, 0], (1280, 720)).distortion_model == 'rational_polynomial'
    with pytest.raises(ConfigError, match='distortion_coefficients'):
        CameraInfo.of(K, [0.1] * 14, (1280, 720))
    with pytest.raises(ConfigError, match='principal point'):  # checked as a file would be
        CameraInfo.of(K, D, (600, 300))


def _doc() -> dict:
    return yaml.safe_load(ROS_FILE)


def _set(path: str, value):
    def change(doc):
        node = doc
        keys = path.split('.')
        for k in keys[:-1]:
            node = node[k]
        if value is KeyError:
            del node[keys[-1]]
        else:
            node[keys[-1]] = value
    return change


@pytest.mark.parametrize('change, field, reason', [
    (_set('image_width', KeyError), 'image_width', 'missing'),
    (_set('image_height', 0), 'image_height', 'positive integer'),
    (_set('image_width', 12.5), 'image_width', 'positive integer'),
    (_set('camera_matrix', KeyError), 'camera_matrix', 'missing'),
    (_set('camera_matrix', [1, 2, 3]), 'camera_matrix', 'rows, cols, data'),
    (_set('camera_matrix.data', [1, 2, 3]), 'camera_matrix.data', 'expected 9 numbers'),
    (_set('camera_matrix.rows', 2), 'camera_matrix', 'expected 3 x 3'),
    (_set('camera_matrix.data', [847, 0, 639.5, 0, '.nan', 359.5, 0, 0, 1]), 'camera_matrix.data[4]', 'finite'),
    (_set('camera_matrix.data', [-847, 0, 639.5, 0, 847, 359.5, 0, 0, 1]), 'camera_matrix', 'focal lengths'),
    (_set('camera_matrix.data', [847, 0, 2000, 0, 847, 359.5, 0, 0, 1]), 'camera_matrix', 'principal point'),
    (_set('camera_matrix.data', [847, 0, 639.5, 0, 847, 359.5, 0, 0, 2]), 'camera_matrix', 'upper triangular'),
    (_set('distortion_model', 'equidistant'), 'distortion_model', 'plumb_bob, rational_polynomial'),
    (lambda d: d.update(distortion_coefficients={'rows': 1, 'cols': 4, 'data': [0.1, 0.2, 0, 0]}),
     'distortion_coefficients', 'plumb_bob has 5'),
    (_set('distortion_coefficients.cols', 4), 'distortion_coefficients.data', 'expected 4 numbers'),
    (_set('distortion_coefficients.data', []), 'distortion_coefficients.data', 'list of numbers'),
    (_set('rectification_matrix.data', [1, 0, 0]), 'rectification_matrix.data', 'expected 9'),
    (_set('projection_matrix.cols', 3), 'projection_matrix', 'expected 3 x 4'),
    (_set('camera_name', 7), 'camera_name', 'text'),
    (_set('rms_reprojection_px', -1), 'rms_reprojection_px', '>= 0'),
    (_set('views', 'many'), 'views', 'integer'),
    (_set('coverage', {'x': 'lots'}), 'coverage.x', 'number'),
    (_set('distorsion_model', 'plumb_bob'), 'distorsion_model', 'did you mean distortion_model'),
    (_set('camera_matrix.date', [1]), 'camera_matrix.date', 'unknown field'),
])
def test_a_bad_file_names_the_field_and_the_reason(tmp_path, change, field, reason):
    doc = _doc()
    change(doc)
    path = tmp_path / 'camera_info.yaml'
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ConfigError) as err:
        read_camera_info(path)
    assert err.value.field == field and reason in err.value.reason, str(err.value)
    assert err.value.file == str(path)


def test_not_a_mapping_and_not_yaml(tmp_path):
    with pytest.raises(ConfigError, match='expected a camera_info mapping'):
        parse_camera_info([1, 2], 'x.yaml')
    path = tmp_path / 'broken.yaml'
    path.write_text('camera_matrix: [\n')
    with pytest.raises(ConfigError, match='not valid YAML'):
        read_camera_info(path)
    with pytest.raises(ConfigError, match='cannot read'):
        read_camera_info(tmp_path / 'absent.yaml')


def test_nothing_is_written_that_would_be_refused(tmp_path):
    bad = CameraInfo(1280, 720, np.array(K), 'plumb_bob', np.zeros(4))
    with pytest.raises(ConfigError, match='plumb_bob has 5'):
        write_camera_info(bad, tmp_path / 'c.yaml')
    assert not list(tmp_path.iterdir())
