"""The simulated camera's lens and true pose: OpenCV's model, an exact inverse, a renderer that records through it."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from smart_common.arena import load_arena
from smart_sim.arena import config_from_args, parse_args
from smart_sim.camera import (
    CameraModel,
    CameraOptions,
    Renderer,
    RobotLook,
    RobotView,
    SceneView,
    tilt_of,
    tilt_rotation,
)
from smart_sim.exceptions import SimError
from smart_sim.lens import LensMap, distort, distortion_coefficients, undistort_normalised

REPO = Path(__file__).resolve().parents[3]
ARENA = load_arena(REPO / 'config' / 'arena.yaml')
WIDE = (-0.25, 0.05, 0.0, 0.0, 0.0)  # the bring-up issue's lens
TANGENTIAL = (-0.25, 0.05, 0.002, -0.0015, 0.01)
LOOK = RobotLook(1, 'robot4l', 0.08, 0.08, 0.12)


def refined_corners(img: np.ndarray) -> dict[int, np.ndarray]:
    """ArUco corners refined to subpixel, as the vision node does."""
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    params.cornerRefinementWinSize = 3
    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50), params)
    corners, ids, _ = det.detectMarkers(img)
    return {} if ids is None else {int(i): c.reshape(4, 2) for i, c in zip(ids.ravel(), corners, strict=True)}


def marker_corners(x: float, y: float, side: float, z: float = 0.0, theta: float = 0.0) -> np.ndarray:
    """Arena corners of a marker's black square in ArUco's corner order (TL, TR, BR, BL seen from above)."""
    c, s, h = math.cos(theta), math.sin(theta), side / 2
    local = [(-h, h), (h, h), (h, -h), (-h, -h)]
    return np.array([(x + c * u - s * v, y + s * u + c * v, z) for u, v in local])


@pytest.mark.parametrize('dist', [WIDE, TANGENTIAL, (0.1, -0.02, 0.0, 0.0, 0.0)])
def test_distortion_is_opencvs_model(dist):
    rng = np.random.default_rng(1)
    pts = np.column_stack([rng.uniform(-0.8, 0.8, 500), rng.uniform(-0.45, 0.45, 500), np.ones(500)])
    K = np.array([[847.0, 0.0, 639.5], [0.0, 847.0, 359.5], [0.0, 0.0, 1.0]])
    expect, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), K, np.array(dist))
    xd, yd = distort(pts[:, 0], pts[:, 1], dist)
    assert np.abs(np.column_stack([847.0 * xd + 639.5, 847.0 * yd + 359.5]) - expect.reshape(-1, 2)).max() < 1e-9
    x, y, ok = undistort_normalised(xd, yd, dist)
    assert ok.all() and np.abs(x - pts[:, 0]).max() < 1e-9 and np.abs(y - pts[:, 1]).max() < 1e-9


def test_a_lens_that_folds_back_leaves_the_image_corners_unseen():
    # k1 = -0.3 alone: r (1 - 0.3 r^2) never exceeds 0.70, the image corners are at 0.87
    xd = np.array([0.3, 0.69, 0.75, 0.86])
    x, _, ok = undistort_normalised(xd, np.zeros(4), (-0.3, 0, 0, 0, 0))
    assert ok.tolist() == [True, True, False, False]
    assert distort(x[:2], np.zeros(2), (-0.3, 0, 0, 0, 0))[0] == pytest.approx(xd[:2], abs=1e-12)
    lens = LensMap.build(1280, 720, CameraModel.of(ARENA, CameraOptions()).K, (-0.3, 0, 0, 0, 0))
    assert 0 < lens.outside < 0.2 * 1280 * 720


def test_coefficients_are_one_two_four_or_five_finite_numbers():
    assert distortion_coefficients(-0.2) == (-0.2, 0.0, 0.0, 0.0, 0.0)
    assert distortion_coefficients([-0.25, 0.05]) == WIDE
    assert distortion_coefficients((1, 2, 3, 4)) == (1.0, 2.0, 3.0, 4.0, 0.0)
    for bad in ((1, 2, 3), (float('nan'),), (1, 2, 3, 4, 5, 6), (20.0,)):
        with pytest.raises(SimError):
            distortion_coefficients(bad)
    args = parse_args(['--distortion', '-0.25,0.05', '--tilt', '3,2,1', '--camera-offset',
                                      '0,0.01,0.05', '--servo-errors', '6'])
    cfg = config_from_args(args)
    assert cfg.camera.distortion == WIDE and (cfg.camera.tilt_x, cfg.camera.tilt_y, cfg.camera.tilt_z) == (3, 2, 1)
    assert cfg.camera.offset == (0.0, 0.01, 0.05) and cfg.servo_errors == 6.0
    assert cfg.camera_given == {'distortion', 'tilt', 'offset'}
    for bad in (['--distortion', '1,2,3'], ['--tilt', '1,2,3,4'], ['--camera-offset', '0,0'], ['--tilt', 'up']):
        with pytest.raises(SystemExit):
            parse_args(bad)
    with pytest.raises(SimError, match='tilt_x'):
        CameraOptions(tilt_x=60.0)
    with pytest.raises(SimError, match='offset'):
        CameraOptions(offset=(0.0, 0.0))


def test_the_lens_map_inverts_the_lens_for_every_pixel_it_records():
    model = CameraModel.of(ARENA, CameraOptions(distortion=TANGENTIAL))
    lens = LensMap.build(1280, 720, model.K, TANGENTIAL)
    cw, ch = lens.canvas_size
    assert cw > 1280 and ch > 720 and lens.origin[0] < 0 and lens.origin[1] < 0 and lens.outside == 0
    # where the remap reads each recorded pixel from (ideal canvas pixels), back through the lens
    xy = cv2.convertMaps(lens.maps[0], lens.maps[1], cv2.CV_32FC2)[0]
    rng = np.random.default_rng(2)
    v, u = rng.integers(0, 720, 400), rng.integers(0, 1280, 400)
    ideal = xy[v, u].astype(float) + np.array(lens.origin)
    xd, yd = distort((ideal[:, 0] - model.cx) / model.f, (ideal[:, 1] - model.cy) / model.f, TANGENTIAL)
    back = np.column_stack([model.f * xd + model.cx, model.f * yd + model.cy])
    assert np.abs(back - np.column_stack([u, v])).max() < 0.05  # the map's own 1/32 px steps


def test_markers_are_recorded_where_the_lens_puts_them():
    opts = CameraOptions(distortion=WIDE, tilt_x=3.0, tilt_y=2.0, offset=(0.0, 0.0, 0.05))
    r = Renderer(ARENA, opts)
    robots = [RobotView(RobotLook(i, 'robot4l', 0.08, 0.08, 0.12), x, y, th)
              for i, (x, y, th) in enumerate([(0.3, 0.22, 0.3), (1.72, 1.3, -2.0), (1.0, 0.75, 1.0)], start=1)]
    found = refined_corners(r.render(SceneView(0.0, robots, [])))
    assert set(found) == {1, 2, 3, 46, 47, 48, 49}, 'all four corner markers in view (the issue: 3 deg, 2 deg)'
    errors = []
    for mid, (x, y) in ARENA.corner_positions.items():
        errors += list(np.linalg.norm(found[mid] - r.model.image_points(marker_corners(x, y, 0.1)), axis=1))
    for rv in robots:
        truth = r.model.image_points(marker_corners(rv.x, rv.y, 0.08, 0.12, rv.theta))
        errors += list(np.linalg.norm(found[rv.look.marker_id] - truth, axis=1))
    assert np.median(errors) < 0.3 and max(errors) < 0.6, np.round(errors, 3)
    # and cv2.undistortPoints with the true K and dist gives the pinhole image
    ideal = cv2.undistortPoints(found[48].reshape(-1, 1, 2), r.model.K, r.model.dist, P=r.model.K).reshape(4, 2)
    x, y = ARENA.corner_positions[48]
    assert np.abs(ideal - r.model.project(marker_corners(x, y, 0.1))).max() < 0.6


def test_undistorting_the_recorded_image_gives_the_pinhole_picture():
    scene = SceneView(0.0, [RobotView(LOOK, 1.4, 0.5, 0.4)], [])
    pinhole = Renderer(ARENA, CameraOptions()).render(scene)
    recorded = Renderer(ARENA, CameraOptions(distortion=WIDE)).render(scene)
    model = CameraModel.of(ARENA, CameraOptions(distortion=WIDE))
    restored = cv2.undistort(recorded, model.K, model.dist)
    diff = np.abs(restored.astype(int) - pinhole.astype(int))[40:-40, 60:-60]
    assert diff.mean() < 1.0 and np.percentile(diff, 99) < 40  # edges resampled twice; nothing displaced
    assert np.abs(recorded.astype(int) - pinhole.astype(int)).mean() > 5 * diff.mean()


def test_the_true_camera_sits_at_the_offset_and_tilt_the_product_is_not_told():
    m = CameraModel.of(ARENA, CameraOptions(tilt_x=3.0, tilt_y=-2.0, tilt_z=1.5, offset=(0.02, -0.01, 0.05)))
    assert m.centre == pytest.approx([1.02, 0.74, 2.05])
    assert m.f == pytest.approx(720 * 2.0 / 1.7), 'the lens is the one for the configured height'
    assert tilt_of(m.R) == pytest.approx((3.0, -2.0, 1.5))
    truth = m.truth()
    rot = np.array(truth['rotation'])  # camera -> arena
    assert rot @ rot.T == pytest.approx(np.eye(3)) and rot[:, 2] @ [0, 0, 1] < -0.99  # looks down
    assert truth['rpy_deg'] == pytest.approx([-2.0, 3.0, 1.5]) and truth['position'] == pytest.approx(m.centre)
    # the optical axis meets the floor where the rotation says
    axis = rot[:, 2]
    floor = m.centre - axis * m.centre[2] / axis[2]
    assert m.project(floor[None])[0] == pytest.approx([m.cx, m.cy], abs=1e-6)
    bumped = m.bumped((0.01, 0.0, 0.0), 0.5, 0.0, 0.0)
    assert tilt_of(bumped.R)[0] == pytest.approx(3.5, abs=0.01) and bumped.centre[0] == pytest.approx(1.03)
    assert np.allclose(tilt_rotation(0, 0, 0), np.eye(3))
