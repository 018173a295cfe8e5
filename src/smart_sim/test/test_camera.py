"""The simulated camera: pinhole geometry, markers detectable, options applied."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from smart_common.arena import load_arena
from smart_sim.bodies import SimObstacle
from smart_sim.camera import CameraModel, CameraOptions, Renderer, RobotLook, RobotView, SceneView

REPO = Path(__file__).resolve().parents[3]
ARENA = load_arena(REPO / 'config' / 'arena.yaml')
LOOK = RobotLook(1, 'robot4l', 0.08, 0.08, 0.12, ((0.05, 0.05, 0.08), (-0.05, 0.05, 0.08)))


def detect(img: np.ndarray) -> dict[int, np.ndarray]:
    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50),
                                  cv2.aruco.DetectorParameters())
    corners, ids, _ = det.detectMarkers(img)
    return {} if ids is None else {int(i): c.reshape(4, 2) for i, c in zip(ids.ravel(), corners, strict=True)}


def scene(n: int = 9) -> SceneView:
    robots = []
    for i in range(n):
        look = RobotLook(i + 1, 'robot4l' if i % 2 else 'robot3l', 0.08, 0.08, 0.12 if i % 2 else 0.11,
                         LOOK.legs_mount)
        robots.append(RobotView(look, 0.3 + 0.35 * (i % 5), 0.35 + 0.6 * (i // 5), 0.7 * i,
                                np.array([(0.1, 0.1, 0.0), (-0.1, 0.1, 0.0)])))
    return SceneView(0.0, robots, [SimObstacle(1, 1.0, 0.75, 0.3, 0.2, 0.1, height=0.06)])


def test_default_geometry_matches_the_contract():
    m = CameraModel.of(ARENA, CameraOptions())
    assert m.f == pytest.approx(720 * 2.0 / 1.7)
    uv = m.project(np.array([[1.0, 0.75, 0.0], [1.0, -0.1, 0.0], [1.0, 1.6, 0.0], [1.5, 0.75, 0.0]]))
    assert uv[0] == pytest.approx([639.5, 359.5])
    assert uv[1][1] == pytest.approx(359.5 + 360)  # y = -0.1 at the bottom edge
    assert uv[2][1] == pytest.approx(359.5 - 360)  # y = 1.6 at the top edge
    assert uv[3][0] > uv[0][0]  # +x is +u


def test_a_camera_is_built_from_its_parts_so_a_pose_the_product_does_not_know_is_an_argument():
    m = CameraModel.of(ARENA, CameraOptions())
    moved = CameraModel(m.width, m.height, m.f, m.centre + np.array([0.05, 0.0, 0.0]), m.R, m.dist)
    below = np.array([[1.0, 0.75, 0.0]])
    assert moved.project(below)[0] == pytest.approx([639.5 - 0.05 * m.f / 2.0, 359.5])
    assert np.array_equal(m.K, moved.K) and m.dist.tolist() == [0.0] * 5


def test_markers_are_detectable_at_the_default_resolution():
    r = Renderer(ARENA, CameraOptions())
    img = r.render(scene())
    assert img.shape == (720, 1280, 3) and img.dtype == np.uint8
    found = detect(img)
    assert set(found) == set(range(1, 10)) | {46, 47, 48, 49}


def test_marker_pose_and_parallax_are_true_3d():
    r = Renderer(ARENA, CameraOptions())
    view = RobotView(LOOK, 1.6, 1.2, math.radians(30), None)
    found = detect(r.render(SceneView(0.0, [view], [])))
    c = found[1]
    centre = c.mean(axis=0)
    expect = r.model.project(np.array([[1.6, 1.2, 0.12]]))[0]
    floor = r.model.project(np.array([[1.6, 1.2, 0.0]]))[0]
    assert np.linalg.norm(centre - expect) < 0.8  # px
    assert np.linalg.norm(centre - floor) > 10  # parallax of a 12 cm high marker off-centre
    # marker +x (corner 0 -> 1) along the heading; image v points to -y
    d = c[1] - c[0]
    assert math.degrees(math.atan2(-d[1], d[0])) == pytest.approx(30, abs=2)


def test_corner_markers_sit_on_the_arena_corners():
    r = Renderer(ARENA, CameraOptions())
    found = detect(r.background)
    for mid, (x, y) in ARENA.corner_positions.items():
        expect = r.model.project(np.array([[x, y, 0.0]]))[0]
        assert np.linalg.norm(found[mid].mean(axis=0) - expect) < 0.8


def test_options_change_the_image_and_markers_survive():
    base = Renderer(ARENA, CameraOptions()).render(scene())
    # (a pitch of 2 degrees would move the top corner markers out of the picture: roll instead)
    opts = CameraOptions(noise=4.0, blur=0.8, lighting=0.3, distortion=-0.05, tilt_x=0.3, tilt_y=2.0)
    img = Renderer(ARENA, opts).render(scene())
    assert np.mean(np.abs(img.astype(int) - base.astype(int))) > 2.0
    assert set(detect(img)) == set(range(1, 10)) | {46, 47, 48, 49}


def test_obstacles_are_dark_and_floor_light():
    r = Renderer(ARENA, CameraOptions())
    img = r.render(SceneView(0.0, [], [SimObstacle(1, 0.5, 0.5, 0.0, 0.2, 0.2, height=0.05)]))
    gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    u, v = r.model.project(np.array([[0.5, 0.5, 0.05], [1.5, 1.0, 0.0]])).round().astype(int)
    assert gray[u[1], u[0]] < 70
    assert gray[v[1], v[0]] > 180


def test_redrawing_only_what_moved_gives_the_full_frame_pixel_for_pixel():
    """Nine robots walking (some still), a box pushed and a robot moved at once: every frame equals a full redraw."""
    from smart_common.robot_config import load_robots
    from smart_sim.drive import move_bytes
    from smart_sim.runtime import SimConfig, Simulator
    from smart_sim.scenario import scenarios_dir

    robots = scenarios_dir() / 'robots9.yaml'
    sim = Simulator(SimConfig(scenario='nine', robots_file=str(robots), http_port=0))  # never started: no ports
    for rc in load_robots(robots).robots:
        if rc.id % 4:  # robots 4 and 8 stand still
            for _, data in move_bytes(rc, 'turn_left' if rc.id % 3 else 'forward', 3):
                sim.world.robots[rc.id].receive(data)
    incremental = sim.renderer
    redrawn = []
    for k in range(40):
        for _ in range(3):
            sim.world.step()
        if k == 20:
            box = next(iter(sim.world.boxes.values()))
            sim.world.place_obstacle(box.key, box.x + 0.05, box.y, box.theta + 0.2)
            sim.world.place_robot(4, 1.0, 0.2, 1.0)
        s = sim.world.scene()
        img = incremental.render(s)
        full = Renderer(sim.arena, sim.config.camera).render(s)  # a fresh renderer draws everything
        assert np.array_equal(img, full), (k, int((img != full).any(axis=2).sum()))
        redrawn.append(incremental.redrawn_px)
    assert max(redrawn[1:]) < 0.25 * 1280 * 720  # a frame redraws the moving robots' regions, not the frame
    out = np.zeros((720, 1280, 3), np.uint8)
    assert incremental.render(s, out=out) is out and np.array_equal(out, full)
