"""The shared floor homography: fit, apply, inverse, corner markers, bad input."""

import math

import numpy as np
import pytest

from smart_common.floor import (
    Homography,
    HomographyError,
    fit_corner_markers,
    fit_homography,
    marker_floor_corners,
)

# A camera looking down, a little tilted: floor (m) -> pixels.
TRUE = np.array([[610.0, 12.0, 30.0], [-8.0, -600.0, 980.0], [0.004, -0.01, 1.0]])
POSITIONS = {46: (0.0, 0.0), 47: (2.0, 0.0), 48: (2.0, 1.5), 49: (0.0, 1.5)}


def _project(m, pts):
    pts = np.asarray(pts, dtype=float)
    h = np.column_stack((pts, np.ones(len(pts)))) @ m.T
    return h[:, :2] / h[:, 2:]


def test_fit_recovers_a_known_map_from_many_points():
    rng = np.random.default_rng(1)
    floor = rng.uniform([0, 0], [2, 1.5], size=(40, 2))
    fitted = fit_homography(floor, _project(TRUE, floor))
    assert np.allclose(fitted / fitted[2, 2], TRUE / TRUE[2, 2], rtol=1e-7, atol=1e-9)


def test_apply_and_its_inverse_round_trip():
    h = Homography(TRUE)
    pts = np.array([[0.1, 0.2], [1.9, 1.4], [1.0, 0.75]])
    assert np.allclose(h.apply_inverse(h.apply(pts)), pts, atol=1e-12)
    assert np.allclose(h.inverse().apply(h.apply(pts)), pts, atol=1e-12)
    u, v = h.project(1.0, 0.75)
    assert np.allclose([u, v], h.apply([[1.0, 0.75]])[0])


def test_marker_corners_in_opencv_order():
    c = marker_floor_corners((1.0, 2.0), 0.1)
    assert np.allclose(c, [[0.95, 2.05], [1.05, 2.05], [1.05, 1.95], [0.95, 1.95]])


def test_corner_fit_with_noise_reports_its_residual():
    rng = np.random.default_rng(2)
    det = {m: _project(TRUE, marker_floor_corners(p, 0.1)) + rng.normal(0, 0.3, (4, 2))
           for m, p in POSITIONS.items()}
    det[7] = np.zeros((4, 2))  # a robot marker: ignored
    fit = fit_corner_markers(det, POSITIONS, 0.1)
    assert fit.markers == (46, 47, 48, 49)
    assert 0 < fit.rms_m <= fit.max_m < 0.005
    centre = fit.homography.apply(_project(TRUE, [[1.0, 0.75]]))[0]
    assert math.hypot(*(centre - [1.0, 0.75])) < 0.005


def test_too_few_corner_markers_names_the_missing():
    det = {46: _project(TRUE, marker_floor_corners(POSITIONS[46], 0.1))}
    with pytest.raises(HomographyError, match=r'\[47, 48, 49\]'):
        fit_corner_markers(det, POSITIONS, 0.1)


@pytest.mark.parametrize('bad', [np.zeros((3, 3)), np.full((3, 3), np.nan), np.eye(2),
                                 [[1, 2, 3], [2, 4, 6], [0, 0, 1]]])
def test_bad_matrices_are_refused(bad):
    with pytest.raises(HomographyError):
        Homography(bad)


def test_degenerate_points_are_refused():
    line = np.array([[0, 0], [1, 1], [2, 2], [3, 3], [4, 4]], dtype=float)
    with pytest.raises(HomographyError, match='degenerate'):
        fit_homography(line, line * 2)
    with pytest.raises(HomographyError, match='at least 4'):
        fit_homography(line[:3], line[:3])
