"""Tracking frames (markers in windows), the change test and the lower segmentation rate (no ROS)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from vision_scene import Renderer, Scene, SceneObstacle, SceneRobot

from smart_common.arena import load_arena
from smart_vision.config import VisionNodeConfig
from smart_vision.pipeline import VisionPipeline
from smart_vision.robots import RobotInfo

ARENA_FILE = Path(__file__).resolve().parents[3] / 'config' / 'arena.yaml'


def infos(n: int) -> list[RobotInfo]:
    return [RobotInfo(i + 1, 'robot4l', i + 1, 0.06, 0.10, 0.09, 0.07) for i in range(n)]


def render(robots: list[SceneRobot], obstacles: list[SceneObstacle] = (), seed: int = 0):
    return Renderer(Scene(robots=list(robots), obstacles=list(obstacles), noise=3.0, blur=0.7, seed=seed)).render()


def pipeline(n: int, **config) -> VisionPipeline:
    pipe = VisionPipeline(load_arena(ARENA_FILE), infos(n), VisionNodeConfig(**config))
    pipe.calibrate_image(render([]))
    return pipe


def test_still_robots_keep_their_corners_and_are_not_scanned_for():
    robots = [SceneRobot(1, 0.5, 0.5, 0.3), SceneRobot(2, 1.4, 1.0, -2.0)]
    pipe = pipeline(2)
    results = [pipe.process(render(robots, seed=k), k / 30) for k in range(25)]
    assert results[0].mode == 'full'
    # Both robots tracked: no whole-image scan until the check every full_scan_every (30) frames.
    assert [r.mode for r in results[1:]] == ['tracking'] * 24
    assert pipe.detector.last_unchanged == [1, 2]  # new noise, same pixels: corners kept
    for r in results:
        for obs, truth in zip(r.robots, robots, strict=True):
            assert obs.visible
            assert math.hypot(obs.x - truth.x, obs.y - truth.y) < 0.005
    assert sum(r.segmented for r in results) == 3  # frames 0, 10, 20: nothing changed


def test_while_every_robot_is_tracked_the_whole_image_is_scanned_every_check_every_frames():
    robots = [SceneRobot(1, 0.5, 0.5, 0.3)]
    for check_every, scans in ((6, [6, 12, 18]), (0, [])):
        pipe = pipeline(1, check_every=check_every, full_scan_every=4)  # full_scan_every: only while missing
        modes = [pipe.process(render(robots, seed=k), k / 30).mode for k in range(20)]
        assert modes[0] == 'full'
        assert [k for k, m in enumerate(modes) if m == 'scan'] == scans, modes
        assert all(m == 'tracking' for k, m in enumerate(modes[1:], 1) if k not in scans)


@pytest.mark.parametrize('change_every', [1, 2, 3])
def test_robot_put_into_the_arena_is_found_within_change_every_frames(change_every):
    # Put in on each frame of the change test's cycle: found on the first tested frame.
    for put_in in range(4, 4 + change_every):
        robots = [SceneRobot(1, 0.5, 0.5, 0.3)]
        pipe = pipeline(2, scan_every=50, change_every=change_every)  # the periodic scan: only on frame 50
        for k in range(put_in):
            pipe.process(render(robots, seed=k), k / 30)
        robots.append(SceneRobot(2, 1.3, 0.9, 1.0))
        seen = []  # per frame: (changed, mode, robot 2 visible, its position); the observations are reused
        for k in range(put_in, put_in + change_every):
            r = pipe.process(render(robots, seed=k), k / 30)
            seen.append((r.changed, r.mode, r.robots[1].visible, (r.robots[1].x, r.robots[1].y)))
        found = next(i for i, f in enumerate(seen) if f[2])
        assert seen[found][:2] == (True, 'scan')
        assert all(f[:3] == (False, 'tracking', False) for f in seen[:found])
        assert math.hypot(seen[found][3][0] - 1.3, seen[found][3][1] - 0.9) < 0.005
        assert pipe.process(render(robots, seed=9), 9 / 30).mode == 'tracking'


def test_box_is_mapped_at_once_and_a_walking_robot_never_becomes_an_obstacle():
    pipe = pipeline(1, segment_every=100)
    robot = SceneRobot(1, 0.4, 0.4, 0.0)
    segmented = 0
    for k in range(40):  # 1.5 cm a frame, turning: its body is cleared wherever it is segmented
        robot = SceneRobot(1, 0.4 + 0.015 * k, 0.4 + 0.005 * k, 0.05 * k)
        result = pipe.process(render([robot], seed=k), k / 30)
        assert result.robots[0].visible
        assert result.grid.sum() == 0, f'frame {k}: {result.grid.sum()} cells'
        segmented += result.segmented
    assert segmented < 40
    box = SceneObstacle(1.5, 1.1, 0.0, 0.2, 0.1)
    k = 40
    first = pipe.process(render([robot], [box], seed=k), k / 30)
    while not first.changed and k < 40 + pipe.config.change_every - 1:  # noticed on the next change test
        assert not first.segmented
        k += 1
        first = pipe.process(render([robot], [box], seed=k), k / 30)
    assert first.changed and first.segmented and first.grid.sum() == 0  # one frame is not enough
    second = pipe.process(render([robot], [box], seed=k + 1), (k + 1) / 30)
    assert second.segmented and second.grid_changed and second.grid.sum() > 150 and len(second.obstacles) == 1
    third = pipe.process(render([robot], [box], seed=k + 2), (k + 2) / 30)
    assert not third.segmented and len(third.obstacles) == 1 and third.grid.sum() == second.grid.sum()


def test_blobs_are_found_again_only_when_the_occupancy_changed(monkeypatch):
    import smart_vision.pipeline as pipeline_module

    calls = []
    real = pipeline_module.find_blobs
    monkeypatch.setattr(pipeline_module, 'find_blobs', lambda *a, **k: calls.append(1) or real(*a, **k))
    pipe = pipeline(1, segment_every=1, map_confirm_frames=1)
    robot = SceneRobot(1, 0.4, 0.4, 0.0)
    box = SceneObstacle(1.5, 1.1, 0.0, 0.2, 0.1)
    results = [pipe.process(render([robot], [box], seed=k), k / 30) for k in range(6)]
    assert all(r.segmented for r in results)
    assert len(calls) == 1  # the same occupancy on every frame: its blobs once
    assert all(len(r.obstacles) == 1 and r.obstacles[0].id == results[0].obstacles[0].id for r in results)
    assert not any(r.grid_changed for r in results[1:])
    moved = SceneObstacle(1.2, 0.9, 0.5, 0.2, 0.1)
    after = pipe.process(render([robot], [moved], seed=6), 6 / 30)
    assert len(calls) == 2 and after.grid_changed
    assert math.hypot(after.obstacles[0].blob.x - 1.2, after.obstacles[0].blob.y - 0.9) < 0.02
    # Taken away: the track is dropped after track_max_missed segmentations without its blob.
    gone = [pipe.process(render([robot], seed=k), k / 30) for k in range(7, 15)]
    assert gone[0].obstacles == [] and gone[-1].grid.sum() == 0


def test_a_kept_marker_keeps_its_pose_until_the_calibration_changes():
    from dataclasses import replace

    import numpy as np

    robots = [SceneRobot(1, 0.6, 0.7, 0.5)]
    pipe = pipeline(1)
    for k in range(4):  # measured on frames 1 and 2 (the full scan's corners are refined otherwise), kept on 3
        still = pipe.process(render(robots, seed=k), k / 30)
    assert pipe.detector.last_unchanged == [1]  # corners kept: the pose is the last one, not computed again
    x, y = still.robots[0].x, still.robots[0].y
    assert math.hypot(x - 0.6, y - 0.7) < 0.005
    # The floor moved 10 cm along x in the new calibration: the same pixels give a new pose.
    shift = np.array([[1.0, 0.0, 0.1], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    calib = pipe.calibration
    pipe.set_calibration(replace(calib, homography=shift @ calib.homography))
    moved = pipe.process(render(robots, seed=4), 4 / 30)
    assert moved.robots[0].visible
    along = 0.1 * (1 - 0.1 / pipe.arena.camera_position[2])  # the marker 10 cm up: parallax-corrected
    assert abs(moved.robots[0].x - (x + along)) < 0.001 and abs(moved.robots[0].y - y) < 0.001


def test_the_arena_is_idle_after_still_frames_and_not_once_a_robot_walks():
    from smart_vision.idle import STILL_FRAMES

    robots = [SceneRobot(1, 0.5, 0.5, 0.3), SceneRobot(2, 1.4, 1.0, -2.0)]
    pipe = pipeline(2, check_every=20)  # a check scan on frame 20: re-detected corners, the same poses
    idle = [pipe.process(render(robots, seed=k), k / 30).idle for k in range(STILL_FRAMES + 6)]
    first = idle.index(True)
    assert STILL_FRAMES <= first <= STILL_FRAMES + 2 and all(idle[first:]), idle
    # Robot 1 walks 3 mm a frame (under a pixel): not idle from its first step on.
    walked = []
    for k in range(8):
        robots[0] = SceneRobot(1, 0.5 + 0.003 * (k + 1), 0.5, 0.3)
        walked.append(pipe.process(render(robots, seed=100 + k), (100 + k) / 30).idle)
    assert walked.index(False) <= 1 and not any(walked[2:]), walked
    # Standing again: idle after STILL_FRAMES; then a box put down: not idle from the frame it is seen.
    again = [pipe.process(render(robots, seed=300 + k), (300 + k) / 30).idle for k in range(STILL_FRAMES + 3)]
    assert again[-1] and not again[0]
    box = [SceneObstacle(1.0, 0.3, 0.0, 0.2, 0.1)]
    boxed = [pipe.process(render(robots, box, seed=400 + k), (400 + k) / 30) for k in range(2)]
    assert any(r.changed for r in boxed) and not boxed[-1].idle


def test_frames_farther_apart_than_slow_frame_each_get_a_change_test():
    from smart_vision.pipeline import SLOW_FRAME

    robots = [SceneRobot(1, 0.5, 0.5, 0.3)]
    pipe = pipeline(2, change_every=3, scan_every=50)
    gap = 2 * SLOW_FRAME  # an idle camera's pace
    for k in range(5):
        pipe.process(render(robots, seed=k), k * gap)
    robots.append(SceneRobot(2, 1.3, 0.9, 1.0))
    r = pipe.process(render(robots, seed=5), 5 * gap)  # change_every says not yet; the gap says test
    assert r.changed and r.mode == 'scan' and r.robots[1].visible
    assert math.hypot(r.robots[1].x - 1.3, r.robots[1].y - 0.9) < 0.005
