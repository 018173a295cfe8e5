#!/usr/bin/env python3
"""Robot poses against the simulator's truth under the bring-up issue's camera, with and without calibration.

    source scripts/env.sh && python bench/bringup_accuracy.py [--frames 60] [--views 80] [--noise 2]

The simulated arena runs the ``bringup`` scenario (issue 26's lab): the true camera has a
lens k1 = -0.25, k2 = 0.05, is tilted 3° (pitch) and 2° (roll) and sits 5 cm above the
arena file's ``camera.position``, all four corner markers in view; sensor noise ``--noise``.
The product is told none of it. Then:

1. **Lens calibration from simulated ChArUco views**: the arena file's ``lens_board`` is
   shown at ``--views`` poses (``POST /board``: :func:`board_poses`, as a person holds it under
   the camera: over a 4 x 3 grid of the arena, 0.3-1.4 m up, tilted up to 45°, turned any
   way), each view detected with OpenCV's ``CharucoDetector`` (views with fewer than 10
   corners dropped: the board seen from behind, or mostly out of view), its corners matched
   to the board (``matchImagePoints``) and all calibrated together (``calibrateCamera``,
   plumb_bob with k3 fixed at 0, as ROS ``camera_calibration`` does by default); written as
   camera_info (``smart_common.camera_info``).
   ``smart calibrate lens`` (smart_bringup) is not on main yet: this is the same OpenCV
   calibration, done here.
2. **Camera pose**: vision's calibration from the corner markers with those intrinsics
   (``solvePnP`` + ``solvePnPRefineLM``), against the camera's truth (``GET /state``).
3. **Robots**: ``--frames`` frames; before each, the 9 robots are put at new random poses over
   the whole arena (corners included, 0.25 m apart: ``POST /place``), and the same frame goes
   through one vision pipeline per condition (each keeps its state from frame to frame):

   - ``uncalibrated``: the product as shipped, no intrinsics: what it publishes (its verdict:
     robots not placed), and the error of the poses it would have had (the calibration's
     10 mm fit limit lifted for this one);
   - ``calibrated``: the ChArUco intrinsics and the pose from the corner markers;
   - ``lens only``: the same intrinsics, the arena file's camera position (no pose);
   - ``true lens``: the simulator's own K and dist with the pose (the best this pipeline does).

   Per condition: robot position error median / p95, heading error median / p95, robots placed
   (visible in a world whose reason is OK) out of those in view.

Reference figures of the same run: OpenCV's ArUco detector alone on these frames (CPU ms a
frame, as the other vision benches) and the pure-Python reference loop (``reference.py``).
Targets (issue 26): calibrated median ≤ 1 mm, p95 ≤ 3 mm, heading ≤ 0.5°; pose within 1 cm and 0.5°.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import random
import sys
import tempfile
import time

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
for pkg in ('smart_vision', 'smart_common', 'smart_sim'):
    sys.path.insert(0, str(ROOT / 'src' / pkg))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from reference import aruco_times, reference_loop  # noqa: E402
from vision_arena import SCENARIOS, arena_with_free_ports  # noqa: E402

from smart_common.arena import load_arena  # noqa: E402
from smart_common.camera_info import CameraInfo, write_camera_info  # noqa: E402
from smart_common.camera_pose import angle_between, rpy_of  # noqa: E402
from smart_common.reasons import Reason  # noqa: E402
from smart_vision import pipeline as pipeline_module  # noqa: E402
from smart_vision.calibration import Intrinsics, load_intrinsics  # noqa: E402
from smart_vision.exceptions import CalibrationError  # noqa: E402
from smart_vision.pipeline import VisionPipeline  # noqa: E402
from smart_vision.robots import load_robot_infos  # noqa: E402

ROBOTS = SCENARIOS / 'robots9.yaml'
MARGIN = 0.12  # m: robot centres this far inside the arena's edges at least (corners included)
SPACING = 0.25  # m between robot centres
MIN_CORNERS = 10  # ChArUco corners a view needs to count


def board_poses(n: int, length: float, width: float, seed: int = 5) -> list[dict]:
    """``n`` board poses over a 4 x 3 grid of the arena, 0.3-1.4 m up, tilted up to 45°, turned any way."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        gx, gy = k % 4, (k // 4) % 3
        out.append({'x': float((gx + rng.uniform(0.1, 0.9)) * length / 4),
                    'y': float((gy + rng.uniform(0.1, 0.9)) * width / 3), 'z': float(rng.uniform(0.3, 1.4)),
                    'roll': float(rng.uniform(-45, 45)), 'pitch': float(rng.uniform(-45, 45)),
                    'yaw': float(rng.uniform(-180, 180))})
    return out


def calibrate_lens(arena, arena_cfg, views: int, out: Path) -> tuple[CameraInfo, int]:
    """The lens from ChArUco views of the simulated board; (camera_info, views used)."""
    board_spec = arena_cfg.lens_board
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, board_spec.dictionary))
    board = cv2.aruco.CharucoBoard(tuple(board_spec.squares), board_spec.square_size, board_spec.marker_size, d)
    detector = cv2.aruco.CharucoDetector(board)
    objects, images, size = [], [], None
    for pose in board_poses(views, arena_cfg.length, arena_cfg.width):
        status, _ = arena.post('/board', pose)
        if status != 200:  # a pose the simulator refuses (the board into the floor): skipped
            continue
        gray = cv2.cvtColor(arena.frame(after=time.time() + 0.04), cv2.COLOR_BGR2GRAY)
        size = (gray.shape[1], gray.shape[0])
        corners, ids, _, _ = detector.detectBoard(gray)
        if ids is None or len(ids) < MIN_CORNERS:
            continue
        obj, img = board.matchImagePoints(corners, ids)
        objects.append(obj)
        images.append(img)
    arena.show_board(None)
    if len(objects) < 10:
        raise SystemExit(f'only {len(objects)} usable board views of {views}')
    rms, k, dist, _, _ = cv2.calibrateCamera(objects, images, size, None, None, flags=cv2.CALIB_FIX_K3)
    info = CameraInfo.of(k, dist.ravel()[:5], size, rms_reprojection_px=float(rms), views=len(objects))
    write_camera_info(info, out)
    return info, len(objects)


def place_robots(arena, ids: list[int], length: float, width: float, rng: random.Random) -> None:
    """Every robot at a new random pose, none closer than SPACING to another."""
    placed: list[tuple[float, float]] = []
    for rid in ids:
        for _ in range(200):
            x, y = rng.uniform(MARGIN, length - MARGIN), rng.uniform(MARGIN, width - MARGIN)
            if all(math.hypot(x - px, y - py) >= SPACING for px, py in placed):
                break
        placed.append((x, y))
        arena.post('/place', {'robot': rid, 'x': x, 'y': y, 'theta': rng.uniform(-math.pi, math.pi)})


class Condition:
    """One vision pipeline and what it measured."""

    def __init__(self, name: str, pipe: VisionPipeline, forced: bool = False) -> None:
        self.name, self.pipe, self.forced = name, pipe, forced
        self.pos: list[float] = []
        self.head: list[float] = []
        self.robot_frames = self.placed = 0
        self.verdict = ''

    def frame(self, image: np.ndarray, stamp: float, truth: dict) -> None:
        res = self.pipe.process(image, stamp)
        for obs in res.robots:
            t = truth.get(obs.info.id)
            if t is None:
                continue
            self.robot_frames += 1
            published = obs.visible and res.reason == Reason.OK
            self.placed += published
            if obs.visible and (published or self.forced):
                self.pos.append(math.hypot(obs.x - t['x'], obs.y - t['y']))
                self.head.append(abs(math.atan2(math.sin(obs.theta - t['theta']), math.cos(obs.theta - t['theta']))))
        self.verdict = self.pipe.health.status().message

    def row(self) -> str:
        pos, head = np.asarray(self.pos) * 1e3, np.degrees(self.head)

        def f(a: np.ndarray, q: float) -> str:
            return f'{np.percentile(a, q):8.2f}' if a.size else '     n/a'

        placed = 100.0 * self.placed / max(self.robot_frames, 1)
        return (f'{self.name:<14} {f(pos, 50)} {f(pos, 95)} {f(head, 50)} {f(head, 95)} {placed:9.1f} %'
                + ('   (poses it would have had: not published)' if self.forced else ''))


def pose_line(name: str, calib, truth: dict) -> str:
    if calib is None or calib.pose is None:
        return f'{name:<14} no pose'
    p = np.asarray(calib.pose.position)
    err = 1000 * np.linalg.norm(p - truth['position'])
    ang = angle_between(calib.pose.rotation, truth['rotation'])
    rpy = ', '.join(f'{v:+.3f}' for v in rpy_of(calib.pose.rotation))
    return (f'{name:<14} position ({p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f}) m  error {err:5.2f} mm   rotation error '
            f'{ang:.3f} deg (rpy {rpy})   reprojection {calib.pose.reprojection_px:.3f} px')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--frames', type=int, default=60)
    parser.add_argument('--views', type=int, default=80, help='ChArUco board poses for the lens calibration')
    parser.add_argument('--noise', default='2', help='sensor noise of the simulated camera (grey levels)')
    parser.add_argument('--seed', type=int, default=1)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    arena_cfg = load_arena(ROOT / 'config' / 'arena.yaml')
    rng = random.Random(args.seed)
    options = ['--noise', args.noise, '--seed', str(args.seed)]
    with tempfile.TemporaryDirectory() as d, arena_with_free_ports('bringup', ROBOTS, Path(d) / 'robots.yaml',
                                                                   options) as (arena, robots):
        infos = load_robot_infos(robots)
        truth_cam = arena.camera_truth()
        t0 = time.perf_counter()
        info, used = calibrate_lens(arena, arena_cfg, args.views, Path(d) / 'camera_info.yaml')
        lens_s = time.perf_counter() - t0
        lens = load_intrinsics(Path(d) / 'camera_info.yaml')
        true_lens = Intrinsics(truth_cam['K'], truth_cam['dist'], (info.image_width, info.image_height), 'truth')
        pipeline_module.CALIBRATION_MAX_RMS = 1.0  # the uncalibrated condition's poses are measured, not refused
        conditions = [Condition('uncalibrated', VisionPipeline(arena_cfg, infos), forced=True),
                      Condition('calibrated', VisionPipeline(arena_cfg, infos, intrinsics=lens)),
                      Condition('lens only', VisionPipeline(arena_cfg, infos, intrinsics=lens)),
                      Condition('true lens', VisionPipeline(arena_cfg, infos, intrinsics=true_lens))]
        first = arena.frame(after=time.time() + 0.04)
        for c in conditions:
            try:
                c.pipe.calibrate_image(first)
            except CalibrationError as err:
                print(f'{c.name}: calibration refused: {err}')
        pipeline_module.CALIBRATION_MAX_RMS = 0.01
        no_pose = conditions[2].pipe.calibration
        no_pose.pose = None
        conditions[2].pipe.set_calibration(no_pose)
        unverdict = conditions[0].pipe.health.status().message
        ids = [r['id'] for r in arena.state()['robots']]
        frames = []
        for k in range(args.frames):
            place_robots(arena, ids, arena_cfg.length, arena_cfg.width, rng)
            image = arena.frame(after=time.time() + 0.05)
            truth = {r['id']: r for r in arena.state()['robots']}
            frames.append(image)
            for c in conditions:
                c.frame(image, k / 30, truth)
    grays = [cv2.cvtColor(f, cv2.COLOR_BGR2GRAY) for f in frames]
    aruco_cpu, _ = aruco_times(grays, len(grays))
    ref = reference_loop()
    print(f'lens: {used} ChArUco views of {args.views}, RMS {info.rms_reprojection_px:.3f} px, {lens_s:.1f} s; '
          f'fx {info.camera_matrix[0, 0]:.2f} fy {info.camera_matrix[1, 1]:.2f} (true {truth_cam["K"][0, 0]:.2f}), '
          f'dist {np.round(info.dist_coeffs, 4).tolist()} (true {np.round(truth_cam["dist"], 4).tolist()})')
    print('camera pose (truth: position ({:.4f}, {:.4f}, {:.4f}) m):'.format(*truth_cam['position']))
    for c in (conditions[1], conditions[3]):
        print('  ' + pose_line(c.name, c.pipe.calibration, truth_cam))
    print(f'\n{args.frames} frames, 9 robots at random poses over the whole arena, noise {args.noise}')
    print(f'{"condition":<14} {"pos med":>8} {"pos p95":>8} {"head med":>8} {"head p95":>8}   placed   (mm, deg)')
    for c in conditions:
        print(c.row())
    print(f'\nuncalibrated, the verdict: {unverdict}')
    print(f'calibrated, the verdict: {conditions[1].verdict}')
    print(f'\nreference: ArUco detector alone {1000 * float(np.median(aruco_cpu)):.2f} ms CPU a frame (median), '
          f'reference loop {ref * 1000:.0f} ms')


if __name__ == '__main__':
    main()
