"""Issue 26 in the vision core: intrinsics files, the camera pose, the lens check, the corner markers watched."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from vision_scene import Renderer, nine_robot_scene

from smart_common.arena import load_arena
from smart_common.camera_info import CameraInfo, write_camera_info
from smart_common.camera_pose import angle_between, rotation_of
from smart_common.reasons import Reason
from smart_vision.calibration import Intrinsics, load_intrinsics, parallax_correct
from smart_vision.calibration_health import ERROR, OK, WARN
from smart_vision.exceptions import CalibrationError, ConfigError
from smart_vision.pipeline import VisionPipeline
from smart_vision.robots import RobotInfo

ARENA_FILE = Path(__file__).resolve().parents[3] / 'config' / 'arena.yaml'
LENS = (-0.25, 0.05, 0.0, 0.0, 0.0)
FOCAL = 700.0  # px: a wider view than the default, so that a tilted camera keeps the four corner markers


@pytest.fixture(scope='module')
def arena():
    return load_arena(ARENA_FILE)


def infos(n: int = 9) -> list[RobotInfo]:
    return [RobotInfo(i + 1, 'robot4l', i + 1, 0.06, 0.10, 0.09, 0.07) for i in range(n)]


def errors_mm(result, scene) -> list[float]:
    return [1000 * math.hypot(o.x - t.x, o.y - t.y) for o, t in zip(result.robots, scene.robots, strict=True)
            if o.visible]


def intrinsics_of(scene) -> Intrinsics:
    return Intrinsics(scene.camera_matrix, np.asarray(scene.dist or (0.0,) * 5, dtype=np.float64), scene.size)


# ------------------------------------------------------------------ intrinsics files
def test_intrinsics_from_camera_info_and_from_opencv_files(tmp_path):
    k = np.array([[700.0, 0, 639.5], [0, 701.0, 359.5], [0, 0, 1]])
    info_file = tmp_path / 'camera_info.yaml'
    write_camera_info(CameraInfo.of(k, LENS, (1280, 720)), info_file)
    a = load_intrinsics(info_file)
    np.testing.assert_allclose(a.camera_matrix, k)
    np.testing.assert_allclose(a.dist_coeffs, LENS)
    assert a.image_size == (1280, 720) and a.source == str(info_file)
    cv_file = tmp_path / 'opencv.yaml'
    fs = cv2.FileStorage(str(cv_file), cv2.FILE_STORAGE_WRITE)
    fs.write('image_width', 1280)
    fs.write('image_height', 720)
    fs.write('camera_matrix', k)
    fs.write('distortion_coefficients', np.array(LENS).reshape(1, 5))
    fs.release()
    b = load_intrinsics(cv_file)
    np.testing.assert_allclose(b.camera_matrix, k)
    assert b.image_size == (1280, 720)
    bad = tmp_path / 'bad.yaml'
    bad.write_text(info_file.read_text().replace('plumb_bob', 'fisheye'))
    with pytest.raises(ConfigError, match='distortion_model'):
        load_intrinsics(bad)


def test_intrinsics_for_another_image_size_are_refused(arena):
    scene = nine_robot_scene(focal=FOCAL)
    image = Renderer(scene).render()
    other = Intrinsics(scene.camera_matrix, np.zeros(5), (1920, 1080), 'lab/camera_info.yaml')
    with pytest.raises(CalibrationError, match='1920x1080 images, the camera sends 1280x720'):
        VisionPipeline(arena, infos(), intrinsics=other).calibrate_image(image)


def test_undistortion_converges_at_the_corners_of_a_wide_lens():
    intr = Intrinsics(np.array([[700.0, 0, 639.5], [0, 700.0, 359.5], [0, 0, 1]]), np.array(LENS))
    ideal = np.array([[0.0, 0.0], [1279.0, 719.0], [640.0, 360.0], [100.0, 650.0]])
    np.testing.assert_allclose(intr.undistort(intr.distort(ideal)), ideal, atol=1e-4)


# ------------------------------------------------------------------ camera pose
def test_the_camera_pose_from_the_corner_markers_replaces_the_measured_one(arena):
    # The true camera 5 cm above the arena file's, tilted, behind a wide lens whose intrinsics are known.
    rotation = rotation_of(-3.0, 2.0, 0.5)
    scene = nine_robot_scene(noise=3.0, blur=0.7, camera=(1.01, 0.74, 2.05), rotation=rotation, focal=FOCAL,
                             dist=LENS)
    image = Renderer(scene).render()
    pipe = VisionPipeline(arena, infos(), intrinsics=intrinsics_of(scene))
    calib = pipe.calibrate_image(image)
    pose = calib.pose
    assert pose is not None and pose.markers == (46, 47, 48, 49)
    assert math.dist(pose.position, scene.camera) < 0.01
    assert angle_between(pose.rotation, rotation) < 0.5
    assert pose.reprojection_px < 1.5
    assert calib.camera_position(arena.camera_position) == pose.position
    result = pipe.process(image, 0.0)
    assert result.reason == Reason.OK and all(o.visible for o in result.robots)
    err = errors_mm(result, scene)
    assert np.median(err) < 1.5 and max(err) < 3.5, err
    # The same image with the arena file's camera (no pose): the 5 cm and the tilt cost more.
    calib.pose = None
    pipe.set_calibration(calib)
    assert max(errors_mm(pipe.process(image, 0.1), scene)) > max(err)


def test_the_height_correction_is_the_projection_of_the_markers_plane():
    # A tilted camera: a pixel's ray meets the floor at F; the plane z = h, seen through the camera's own
    # plane-to-image map K [r1 r2 h r3 + t], gives the same point as F moved along the ray to z = h.
    rng = np.random.default_rng(4)
    k = np.array([[700.0, 0, 639.5], [0, 700.0, 359.5], [0, 0, 1]])
    r_ca = rotation_of(-3.0, 2.0, 0.5)  # camera -> arena
    centre = np.array([1.01, 0.74, 2.05])
    r_ac = r_ca.T
    t = -r_ac @ centre
    floor_h = k @ np.column_stack((r_ac[:, 0], r_ac[:, 1], t))
    pixels = rng.uniform([0, 0], [1280, 720], (20, 2))
    floor = cv2.perspectiveTransform(pixels.reshape(-1, 1, 2), np.linalg.inv(floor_h)).reshape(-1, 2)
    for h in (0.05, 0.12, 0.3):
        plane_h = k @ np.column_stack((r_ac[:, 0], r_ac[:, 1], h * r_ac[:, 2] + t))
        exact = cv2.perspectiveTransform(pixels.reshape(-1, 1, 2), np.linalg.inv(plane_h)).reshape(-1, 2)
        np.testing.assert_allclose(parallax_correct(floor, h, tuple(centre)), exact, atol=1e-9)


# ------------------------------------------------------------------ lens check
def test_a_wide_lens_without_intrinsics_is_reported_not_placed(arena):
    scene = nine_robot_scene(noise=3.0, blur=0.7, dist=(-0.2, 0.0, 0.0, 0.0, 0.0))
    image = Renderer(scene).render()
    pipe = VisionPipeline(arena, infos())
    calib = pipe.calibrate_image(image)  # the corner fit alone passes (< 10 mm)...
    assert calib.rms_error < 0.01
    result = pipe.process(image, 0.0)
    assert max(errors_mm(result, scene)) > 25  # ...and every pose would be centimetres off
    assert result.reason == Reason.CAMERA_NOT_CALIBRATED  # so the world says so
    status = pipe.health.status()
    values = dict(status.values)
    assert status.level == ERROR and 'lens uncalibrated' in status.message
    assert values['lens'] == 'uncalibrated' and float(values['implied_error_mm']) > 25
    assert values['reason'] == 'CAMERA_NOT_CALIBRATED'
    # Its true intrinsics: calibrated, placed, within a few millimetres.
    lens = VisionPipeline(arena, infos(), intrinsics=intrinsics_of(scene))
    lens.calibrate_image(image)
    result = lens.process(image, 0.0)
    assert result.reason == Reason.OK and max(errors_mm(result, scene)) < 3
    assert dict(lens.health.status().values)['lens'] == 'calibrated'


def test_an_ideal_lens_without_intrinsics_passes_the_check(arena):
    scene = nine_robot_scene(noise=3.0, blur=0.7)
    pipe = VisionPipeline(arena, infos())
    pipe.calibrate_image(Renderer(scene).render())
    status = pipe.health.status()
    values = dict(status.values)
    assert status.level == OK and values['lens'] == 'no intrinsics' and float(values['implied_error_mm']) < 5
    assert values['camera_position_from'] == 'arena file' and 'camera_rpy_deg' not in values
    assert pipe.health.reason() == Reason.OK


def test_a_lens_too_strong_for_the_fit_is_refused_with_what_the_lens_check_says(arena):
    image = Renderer(nine_robot_scene(dist=(-0.3, 0.0, 0.0, 0.0, 0.0))).render()
    with pytest.raises(CalibrationError, match=r'exceeds 10.0 mm .*implied floor error \d+\.\d mm'):
        VisionPipeline(arena, infos()).calibrate_image(image)


# ------------------------------------------------------------------ corner markers watched
def run(pipe: VisionPipeline, image: np.ndarray, start: float, seconds: float, fps: float = 10.0):
    result = None
    for k in range(round(seconds * fps)):
        result = pipe.process(image, start + k / fps)
    return result


def test_a_covered_corner_marker_is_named_at_once_and_the_calibration_kept(arena):
    scene = nine_robot_scene(noise=2.0)
    pipe = VisionPipeline(arena, infos())
    first = run(pipe, Renderer(scene).render(), 0.0, 0.3)
    assert first.calibrated and pipe.health.status().level == OK
    version = first.health_version
    scene.show_corners = (46, 48, 49)  # 47 covered
    result = run(pipe, Renderer(scene).render(), 1.0, 0.6)
    status = pipe.health.status()
    assert result.health_version != version  # a change the node sends at once
    assert status.level == WARN and 'corner markers not seen: [47]' in status.message
    assert dict(status.values)['missing'] == '[47]' and result.reason == Reason.OK
    assert all(o.visible for o in result.robots)
    scene.show_corners = (46, 47, 48, 49)
    run(pipe, Renderer(scene).render(), 2.0, 0.6)
    assert pipe.health.status().level == OK and dict(pipe.health.status().values)['missing'] == '[]'


def test_before_a_calibration_the_missing_corner_markers_are_named(arena):
    scene = nine_robot_scene(show_corners=(46, 49))
    pipe = VisionPipeline(arena, infos())
    result = run(pipe, Renderer(scene).render(), 0.0, 0.3)
    status = pipe.health.status()
    assert not result.calibrated and result.reason == Reason.CAMERA_NOT_CALIBRATED
    assert status.level == ERROR and 'corner markers not seen: [47, 48]' in status.message
    assert dict(status.values)['missing'] == '[47, 48]' and dict(status.values)['camera_moved'] == ''


def test_a_bumped_camera_stops_the_world_until_recalibrated(arena):
    scene = nine_robot_scene(noise=2.0)
    pipe = VisionPipeline(arena, infos())
    run(pipe, Renderer(scene).render(), 0.0, 0.3)
    scene.rotation = rotation_of(0.4, 0.0, 0.0)  # a 0.4° knock: ~6 px at the corners
    bumped = Renderer(scene).render()
    result = run(pipe, bumped, 1.0, 1.2)
    status = pipe.health.status()
    assert result.reason == Reason.CAMERA_NOT_CALIBRATED, status.message
    assert status.level == ERROR and 'camera moved' in status.message
    assert dict(status.values)['camera_moved'] == 'true'
    pipe.calibrate_image(bumped)  # ~/calibrate
    result = run(pipe, bumped, 3.0, 1.2)
    assert result.reason == Reason.OK and dict(pipe.health.status().values)['camera_moved'] == 'false'
    assert max(errors_mm(result, scene)) < 5


def test_camera_noise_never_counts_as_a_move(arena):
    frames = [Renderer(nine_robot_scene(noise=4.0, blur=0.8, seed=k)).render() for k in range(4)]
    pipe = VisionPipeline(arena, infos())
    for k in range(40):  # 4 s: 8 looks at the corner markers, each through other noise
        result = pipe.process(frames[k % 4], k * 0.1)
    assert result.reason == Reason.OK and dict(pipe.health.status().values)['camera_moved'] == 'false'
