"""Tracking over a frame sequence: a fast robot, a covered one, one that leaves (no ROS).

Each robot must be reported where it is on every frame it shows its marker, reported not
visible within 2 frames once its marker is gone, found again within 2 frames when it is
back, and no robot may ever be reported where there is none (no phantom).
"""

from __future__ import annotations

from dataclasses import replace
import math
from pathlib import Path

import pytest
from vision_scene import Renderer, Scene, SceneObstacle, SceneRobot

from smart_common.arena import load_arena
from smart_vision.pipeline import VisionPipeline
from smart_vision.robots import RobotInfo

ARENA_FILE = Path(__file__).resolve().parents[3] / 'config' / 'arena.yaml'
FPS = 30.0


def infos(n: int) -> list[RobotInfo]:
    return [RobotInfo(i + 1, 'robot4l', i + 1, 0.06, 0.10, 0.09, 0.07) for i in range(n)]


class Sequence:
    """Renders the scene frame by frame and checks every world the pipeline gives back."""

    def __init__(self, robots: list[SceneRobot]) -> None:
        self.robots = {r.marker_id: r for r in robots}
        self.covers: list[SceneObstacle] = []
        self.pipeline = VisionPipeline(load_arena(ARENA_FILE), infos(5))  # 4 and 5 never appear
        self.frame = 0
        self.pipeline.calibrate_image(self.render())

    def render(self):
        return Renderer(Scene(robots=list(self.robots.values()), obstacles=list(self.covers),
                              noise=3.0, blur=0.7, seed=self.frame)).render()

    def step(self) -> dict[int, tuple[float, float, float]]:
        """One frame: the visible robots' poses, after the no-phantom and accuracy checks."""
        self.frame += 1
        result = self.pipeline.process(self.render(), self.frame / FPS)
        seen = {o.info.id: (o.x, o.y, o.theta) for o in result.robots if o.visible}
        for rid, (x, y, theta) in seen.items():
            truth = self.robots.get(rid)
            assert truth is not None, f'frame {self.frame}: robot {rid} reported visible but not in the arena'
            err = math.hypot(x - truth.x, y - truth.y)
            assert err <= 0.01, f'frame {self.frame}: robot {rid} {err * 1000:.1f} mm off'
            dtheta = abs(math.atan2(math.sin(theta - truth.theta), math.cos(theta - truth.theta)))
            assert dtheta <= math.radians(2), \
                f'frame {self.frame}: robot {rid} heading {math.degrees(dtheta):.1f} deg off'
        return seen


@pytest.fixture
def seq():
    return Sequence([SceneRobot(1, 0.4, 0.4, 0.0), SceneRobot(2, 1.0, 1.0, 1.0), SceneRobot(3, 1.6, 0.5, -2.0)])


def frames_until(seq: Sequence, condition, limit: int = 2) -> int:
    """Step until ``condition(seen)``; the number of frames it took (fails after ``limit``)."""
    for n in range(1, limit + 1):
        if condition(seq.step()):
            return n
    raise AssertionError(f'frame {seq.frame}: not within {limit} frames')


def test_fast_robot_covered_robot_and_leaving_robot(seq):
    assert set(seq.step()) == {1, 2, 3}
    # Robot 1 runs 6 cm a frame (1.8 m/s, ten times a walking robot), turning: seen on every frame.
    for _ in range(12):
        r = seq.robots[1]
        seq.robots[1] = replace(r, x=r.x + 0.06, theta=r.theta + 0.15)
        assert 1 in seq.step()
    # Robot 2 is covered by a box (its marker hidden): not visible within 2 frames, and a box.
    r2 = seq.robots.pop(2)
    seq.covers.append(SceneObstacle(r2.x, r2.y, 0.0, 0.2, 0.2, 0.15))
    frames_until(seq, lambda seen: 2 not in seen)
    # Robot 3 is lifted off the arena.
    del seq.robots[3]
    frames_until(seq, lambda seen: 3 not in seen)
    for _ in range(5):  # they stay unseen; 1 stays seen
        seen = seq.step()
        assert 1 in seen and 2 not in seen and 3 not in seen
    # Robot 2 uncovered, robot 3 put back elsewhere: found again within 2 frames.
    seq.covers.clear()
    seq.robots[2] = r2
    seq.robots[3] = SceneRobot(3, 0.6, 1.1, 2.5)
    frames_until(seq, lambda seen: {1, 2, 3} <= set(seen))
