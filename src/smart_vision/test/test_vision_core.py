"""Core tests of smart_vision on synthetic overhead images (no ROS)."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from vision_scene import Renderer, Scene, SceneObstacle, SceneRobot, nine_robot_scene

from smart_common.arena import load_arena, parse_arena
from smart_common.exceptions import ConfigError as ArenaConfigError
from smart_vision.calibration import Calibration, Intrinsics, calibrate, load_intrinsics, parallax_correct
from smart_vision.config import VisionNodeConfig
from smart_vision.exceptions import CalibrationError, ConfigError
from smart_vision.markers import MarkerDetector, marker_poses
from smart_vision.obstacles import find_blobs
from smart_vision.pipeline import VisionPipeline
from smart_vision.robots import RobotInfo
from smart_vision.tracking import BlobTracker

ARENA_FILE = Path(__file__).resolve().parents[3] / 'config' / 'arena.yaml'


@pytest.fixture(scope='module')
def arena():
    return load_arena(ARENA_FILE)


def infos(n: int = 9, height: float = 0.10) -> list[RobotInfo]:
    return [RobotInfo(i + 1, 'robot4l', i + 1, 0.06, height, 0.09, 0.07) for i in range(n)]


def angle_diff(a: float, b: float) -> float:
    return abs(math.atan2(math.sin(a - b), math.cos(a - b)))


@pytest.fixture(scope='module')
def nine():
    scene = nine_robot_scene(noise=4.0, blur=0.8, gradient=0.3)
    renderer = Renderer(scene)
    return scene, renderer, renderer.render()


def test_arena_file_errors_name_field(tmp_path):
    with pytest.raises(ArenaConfigError, match=r'arena\.length'):
        parse_arena({'arena': {'length': -1, 'width': 1}, 'corner_markers': {}, 'camera': {}}, 'a.yaml')
    bad = tmp_path / 'arena.yaml'
    bad.write_text('arena: {length: 2, width: 1.5}\ncorner_markers: {size: 0.1, positions: {46: [0, 0]}}\n'
                   'camera: {position: [1, 1, 2]}\n')
    with pytest.raises(ArenaConfigError, match=r'arena.yaml.*corner_markers.positions'):
        load_arena(bad)
    with pytest.raises(ArenaConfigError, match='cannot read'):
        load_arena(tmp_path / 'missing.yaml')


def test_calibration_maps_corner_markers_and_roundtrips(arena, nine, tmp_path):
    _, _, image = nine
    pipeline = VisionPipeline(arena, infos())
    calib = pipeline.calibrate_image(image)
    assert calib.rms_error < 0.002
    floor = calib.pixels_to_floor(calib.floor_to_pixels(np.array([[0.3, 0.4], [1.9, 1.2]])))
    np.testing.assert_allclose(floor, [[0.3, 0.4], [1.9, 1.2]], atol=1e-9)
    path = tmp_path / 'calib' / 'homography.yaml'
    calib.save(path)
    again = Calibration.load(path)
    np.testing.assert_allclose(again.homography, calib.homography)
    assert again.image_size == (1280, 720)
    assert again.markers == [46, 47, 48, 49]
    path.write_text('homography: [[1, 0], [0, 1]]\nimage_width: 10\nimage_height: 10\n')
    with pytest.raises(CalibrationError, match='homography'):
        Calibration.load(path)


def test_calibration_needs_all_corners(arena):
    scene = Scene(show_corners=(46, 47, 48))
    image = Renderer(scene).render()
    pipeline = VisionPipeline(arena, infos(0))
    with pytest.raises(CalibrationError, match=r'\[49\]'):
        pipeline.calibrate_image(image)


def test_parallax_correction_pulls_toward_nadir():
    cam = (1.0, 0.75, 2.0)
    out = parallax_correct(np.array([[2.0, 0.75], [1.0, 0.75]]), 0.2, cam)
    np.testing.assert_allclose(out, [[1.9, 0.75], [1.0, 0.75]])


def pose_from_floor_corners(c: np.ndarray) -> tuple[float, float, float]:
    """One marker's pose from its four corners in its own plane, written out (the reference of marker_poses)."""
    x, y = c.mean(axis=0)
    v = (c[1] - c[0]) + (c[2] - c[3])
    u = (c[0] - c[3]) + (c[1] - c[2])  # the y-parallel sides, turned by -90°: two more estimates of +x
    v = v + np.array([u[1], -u[0]])
    return float(x), float(y), math.atan2(v[1], v[0])


def test_parallax_of_many_points_at_their_own_heights():
    cam = (1.0, 0.75, 2.0)
    pts = np.array([[2.0, 0.75], [1.0, 1.75], [0.0, 0.0]])
    heights = np.array([0.2, 1.0, 0.0])
    together = parallax_correct(pts, heights, cam)
    for k in range(3):
        np.testing.assert_allclose(together[k], parallax_correct(pts[k], heights[k], cam)[0])
    np.testing.assert_allclose(together, [[1.9, 0.75], [1.0, 1.25], [0.0, 0.0]])


def test_all_markers_posed_at_once_as_one_by_one():
    rng = np.random.default_rng(3)
    cam = (1.0, 0.75, 2.2)
    centres = rng.uniform(0.1, 1.9, (7, 1, 2))
    angles = rng.uniform(-math.pi, math.pi, 7)
    square = np.array([[-1, 1], [1, 1], [1, -1], [-1, -1]]) * 0.03  # TL, TR, BR, BL, +x = heading
    rot = np.stack([np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]) for a in angles])
    floor = centres + np.einsum('nij,kj->nki', rot, square) + rng.normal(0, 0.002, (7, 4, 2))  # uneven squares
    heights = rng.uniform(0.0, 0.2, 7)
    together = marker_poses(floor, heights, cam)
    for k in range(7):
        one = pose_from_floor_corners(parallax_correct(floor[k], heights[k], cam))
        assert np.allclose(together[k], one, atol=1e-12), (k, together[k], one)
        assert abs(math.remainder(one[2] - angles[k], 2 * math.pi)) < 0.1


def test_poses_of_nine_robots_within_a_few_millimetres(arena, nine):
    scene, _, image = nine
    pipeline = VisionPipeline(arena, infos())
    pipeline.calibrate_image(image)
    result = pipeline.process(image, 1.0)
    assert [o.info.id for o in result.robots] == list(range(1, 10))
    for obs, truth in zip(result.robots, scene.robots, strict=True):
        assert obs.visible
        assert math.hypot(obs.x - truth.x, obs.y - truth.y) < 0.004, (obs.info.id, obs.x, obs.y)
        assert angle_diff(obs.theta, truth.theta) < math.radians(2.5)
        assert obs.last_seen == 1.0


def test_height_correction_matters(arena):
    """Without the marker-height correction a tall robot far from the nadir is centimetres off."""
    robot = SceneRobot(3, 1.8, 1.3, 0.5, marker_height=0.25)
    image = Renderer(Scene(robots=[robot])).render()
    right = VisionPipeline(arena, [RobotInfo(1, 'robot3l', 3, 0.06, 0.25, 0.09)])
    wrong = VisionPipeline(arena, [RobotInfo(1, 'robot3l', 3, 0.06, 0.0, 0.09)])
    for p in (right, wrong):
        p.calibrate_image(image)
    a = right.process(image, 0.0).robots[0]
    b = wrong.process(image, 0.0).robots[0]
    assert math.hypot(a.x - 1.8, a.y - 1.3) < 0.004
    assert math.hypot(b.x - 1.8, b.y - 1.3) > 0.08


def test_unknown_and_duplicate_markers_reported(arena):
    scene = Scene(robots=[SceneRobot(1, 0.5, 0.5, 0.0), SceneRobot(1, 1.5, 1.0, 1.0), SceneRobot(7, 1.0, 0.4, 0.0)])
    image = Renderer(scene).render()
    pipeline = VisionPipeline(arena, infos(2))
    pipeline.calibrate_image(image)
    result = pipeline.process(image, 0.0)
    assert result.unknown_ids == [7]
    assert result.duplicate_ids == [1]
    assert result.robots[0].visible and not result.robots[1].visible


def test_fast_scan_matches_full_resolution(arena, nine):
    _, _, image = nine
    # The shipped robots' 0.08 m markers: the fast scan finds them all, corners as exact as at full size.
    big = Renderer(nine_robot_scene(0.08, 0.12, 0.08, noise=4.0, blur=0.8, gradient=0.3)).render()
    gray = cv2.cvtColor(big, cv2.COLOR_BGR2GRAY)
    detector = MarkerDetector(detect_scale=0.5)
    full = {d.marker_id: d.corners for d in detector.detect_full(gray)}
    fast = {d.marker_id: d.corners for d in detector._detect_small(gray)}
    assert len(full) == 13 and set(fast) == set(full)
    diffs = [np.abs(corners - full[marker_id]).max() for marker_id, corners in fast.items()]
    assert np.median(diffs) < 0.2 and max(diffs) < 0.5, diffs
    # 0.06 m markers are near the small image's limit: misses are looked for at full size.
    pipeline = VisionPipeline(arena, infos(), VisionNodeConfig(detect_scale=0.5, full_scan_every=0))
    pipeline.calibrate_image(image)
    results = [pipeline.process(image, 0.1 * k) for k in range(3)]
    assert results[0].full_scan  # the first frame is always a full-resolution scan
    for r in results:
        assert all(o.visible for o in r.robots)  # a marker the fast scan misses is looked for at full size


def test_lost_marker_triggers_full_resolution_scan(arena):
    """A marker too small for the half-size image: found by the first full scan, then in its full-size window."""
    small = SceneRobot(1, 0.8, 0.6, 0.3, marker_size=0.035, marker_height=0.05)
    image = Renderer(Scene(robots=[small])).render()
    gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    detector = MarkerDetector(detect_scale=0.5)
    assert [d.marker_id for d in detector._detect_small(gray) if d.marker_id == 1] == []
    pipeline = VisionPipeline(arena, [RobotInfo(1, 'robot3l', 1, 0.035, 0.05, 0.09)],
                              VisionNodeConfig(detect_scale=0.5, full_scan_every=0))
    pipeline.calibrate_image(image)
    results = [pipeline.process(image, 0.1 * k) for k in range(4)]
    assert all(r.robots[0].visible for r in results)
    assert results[0].full_scan and not any(r.full_scan for r in results[1:])
    assert pipeline.detector.last_recovered == [1]  # found again in its full-resolution window
    assert math.hypot(results[-1].robots[0].x - 0.8, results[-1].robots[0].y - 0.6) < 0.004
    with pytest.raises(ConfigError, match='detect_scale'):
        VisionPipeline(arena, [], VisionNodeConfig(detect_scale=0.1))


def test_obstacles_marked_and_robots_removed(arena, nine):
    scene, renderer, image = nine
    pipeline = VisionPipeline(arena, infos())
    pipeline.calibrate_image(image)
    result = pipeline.process(image, 0.0)
    truth = renderer.obstacle_truth(arena.cell)
    grid = result.grid
    assert grid.shape == (150, 200)
    marked = (grid & truth).sum() / truth.sum()
    false = (grid & (1 - truth)).sum() / (1 - truth).sum()
    assert marked >= 0.95, marked
    assert false <= 0.02, false
    assert len(result.obstacles) == len(scene.obstacles)
    for ob in scene.obstacles:
        nearest = min(result.obstacles, key=lambda t: math.hypot(t.blob.x - ob.x, t.blob.y - ob.y))
        assert math.hypot(nearest.blob.x - ob.x, nearest.blob.y - ob.y) < 0.03


def test_hsv_mode_finds_coloured_obstacle(arena):
    scene = Scene(obstacles=[SceneObstacle(1.0, 0.7, 0.0, 0.2, 0.1)])
    renderer = Renderer(scene)
    gray = renderer.render()
    # Paint the obstacle red: HSV mode must find it by colour.
    image = gray.copy()
    dark = gray[:, :, 0] < 60
    inside = np.zeros_like(dark)
    inside[250:450, 400:900] = True
    image[dark & inside] = (30, 30, 200)
    cfg = VisionNodeConfig(segmentation_mode='hsv', hsv_lower=(0, 120, 80), hsv_upper=(10, 255, 255))
    pipeline = VisionPipeline(arena, [], cfg)
    pipeline.calibrate_image(image)
    result = pipeline.process(image, 0.0)
    truth = renderer.obstacle_truth()
    assert (result.grid & truth).sum() / truth.sum() > 0.9
    assert len(result.obstacles) == 1


def test_config_rejects_bad_values():
    with pytest.raises(ConfigError, match='segmentation_mode'):
        VisionNodeConfig(segmentation_mode='bright')
    with pytest.raises(ConfigError, match='dark_ratio'):
        VisionNodeConfig(dark_ratio=1.5)
    with pytest.raises(ConfigError, match='change_every'):
        VisionNodeConfig(change_every=0)
    with pytest.raises(ConfigError, match='hsv_upper'):
        VisionNodeConfig(hsv_upper=(180, 255))


def test_blob_tracker_keeps_ids_stable():
    mask = np.zeros((150, 200), np.uint8)
    mask[20:30, 20:40] = 1
    mask[100:120, 150:160] = 1
    tracker = BlobTracker()
    first = tracker.update(find_blobs(mask, 0.01)[0])
    assert [t.id for t in first] == [1, 2]
    moved = np.roll(mask, 2, axis=1)
    second = tracker.update(find_blobs(moved, 0.01)[0])
    assert {t.id for t in second} == {1, 2}
    by_id = {t.id: t.blob for t in second}
    assert abs(by_id[1].x - 0.32) < 0.011 or abs(by_id[2].x - 0.32) < 0.011
    gone = tracker.update([])
    assert gone == []
    back = tracker.update(find_blobs(moved, 0.01)[0])
    assert {t.id for t in back} == {1, 2}
    new = np.zeros_like(mask)
    new[60:70, 90:100] = 1
    assert [t.id for t in tracker.update(find_blobs(new, 0.01)[0])] == [3]


def test_blob_geometry():
    mask = np.zeros((150, 200), np.uint8)
    mask[50:60, 100:130] = 1  # x 1.00-1.30, y 0.50-0.60
    blobs, _ = find_blobs(mask, 0.01)
    (b,) = blobs
    assert abs(b.x - 1.15) < 1e-6 and abs(b.y - 0.55) < 1e-6
    assert abs(b.size_x - 0.30) < 1e-6 and abs(b.size_y - 0.10) < 1e-6
    assert abs(b.theta) < 1e-6 or abs(abs(b.theta) - math.pi) < 1e-6
    assert abs(b.area - 0.03) < 1e-9
    x, y = b.outline[:, 0], b.outline[:, 1]
    assert 0.5 * (np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) > 0  # counter-clockwise
    small = np.zeros_like(mask)
    small[5, 5] = 1
    assert find_blobs(small, 0.01, min_cells=4)[0] == []


def test_intrinsics_yaml_and_distorted_calibration(arena, nine, tmp_path):
    _, _, image = nine
    k = np.array([[847.0, 0, 639.5], [0, 847.0, 359.5], [0, 0, 1]])
    d = np.array([-0.12, 0.02, 0, 0, 0])
    path = tmp_path / 'intr.yaml'
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write('camera_matrix', k)
    fs.write('distortion_coefficients', d.reshape(1, 5))
    fs.release()
    intr = load_intrinsics(path)
    np.testing.assert_allclose(intr.camera_matrix, k)
    # Distort the synthetic image with the lens model: map each output pixel to its ideal pixel.
    h, w = image.shape[:2]
    uu, vv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    ideal = intr.undistort(np.column_stack((uu.ravel(), vv.ravel()))).astype(np.float32)
    distorted = cv2.remap(image, ideal[:, 0].reshape(h, w), ideal[:, 1].reshape(h, w), cv2.INTER_LINEAR)
    scene = nine[0]
    plain = VisionPipeline(arena, infos())
    lens = VisionPipeline(arena, infos(), intrinsics=intr)
    lens.calibrate_image(distorted)
    errors = {}
    try:
        plain.calibrate_image(distorted)
    except CalibrationError:
        pipelines = {'lens': lens}
    else:
        pipelines = {'lens': lens, 'plain': plain}
    for name, pipeline in pipelines.items():
        result = pipeline.process(distorted, 0.0)
        errors[name] = max(
            math.hypot(o.x - t.x, o.y - t.y) for o, t in zip(result.robots, scene.robots, strict=True) if o.visible
        )
        assert sum(o.visible for o in result.robots) >= 8
    assert errors['lens'] < 0.006
    if 'plain' in errors:
        assert errors['plain'] > 2 * errors['lens']
    bad = tmp_path / 'bad.yaml'
    bad.write_text('image_width: 1280\nimage_height: 720\ncamera_matrix: {rows: 3, cols: 3, data: [1, 2, 3]}\n'
                   'distortion_model: plumb_bob\ndistortion_coefficients: {rows: 1, cols: 5, data: [0, 0, 0, 0, 0]}\n')
    with pytest.raises(ConfigError, match='camera_matrix'):
        load_intrinsics(bad)
    assert isinstance(intr, Intrinsics)


def test_automatic_calibration_accumulates_corner_markers(arena):
    scene_a = Scene(show_corners=(46, 47), robots=[SceneRobot(1, 1.0, 0.7, 0.0)])
    scene_b = Scene(show_corners=(48, 49), robots=[SceneRobot(1, 1.0, 0.7, 0.0)])
    pipeline = VisionPipeline(arena, infos(1), VisionNodeConfig(detect_scale=1.0))
    first = pipeline.process(Renderer(scene_a).render(), 0.0)
    assert not first.calibrated and first.grid is None and not first.robots[0].visible
    second = pipeline.process(Renderer(scene_b).render(), 0.1)
    assert second.calibrated and 'calibrated' in second.calibration_event
    assert second.robots[0].visible
    assert calibrate is not None


def test_map_hysteresis_needs_two_frames_to_change(arena):
    empty = Renderer(Scene()).render()
    boxed = Renderer(Scene(obstacles=[SceneObstacle(1.0, 0.7, 0.0, 0.2, 0.1)])).render()
    pipeline = VisionPipeline(arena, [], VisionNodeConfig(map_confirm_frames=2, change_every=1))  # a change each frame
    pipeline.calibrate_image(empty)
    assert pipeline.process(empty, 0.0).grid.sum() == 0
    one = pipeline.process(boxed, 0.1)
    assert one.grid.sum() == 0 and not one.grid_changed  # a single frame is not enough
    two = pipeline.process(boxed, 0.2)
    assert two.grid.sum() > 150 and two.grid_changed and len(two.obstacles) == 1
    blip = pipeline.process(empty, 0.3)
    assert blip.grid.sum() == two.grid.sum()  # one empty frame does not clear it
    assert pipeline.process(boxed, 0.4).grid.sum() == two.grid.sum()


def test_new_image_size_recalibrates(arena):
    robot = SceneRobot(1, 1.2, 0.5, 0.7)
    big = Renderer(Scene(robots=[robot])).render()
    small = Renderer(Scene(robots=[robot], size=(960, 540))).render()
    pipeline = VisionPipeline(arena, infos(1))
    pipeline.calibrate_image(big)
    first = pipeline.process(small, 0.0)
    assert 'image size changed' in first.calibration_event or first.calibrated
    result = pipeline.process(small, 0.1)
    assert result.calibrated and pipeline.calibration.image_size == (960, 540)
    assert result.robots[0].visible
    assert math.hypot(result.robots[0].x - 1.2, result.robots[0].y - 0.5) < 0.005
