"""Vision CPU per 1280×720 frame, 9 robots and 6 obstacles (the arena's `nine` scenario), 1 OpenCV thread.

    source scripts/env.sh && python bench/vision_bench.py [--frames 300]

Frames come from the simulated arena (noise 3, blur 0.7, lighting 0.3; robots
nudged 4 mm between frames, played back and forth so they never jump). For the
shipped setting (known markers tracked in small windows, a whole-image scan at
half size every 10th frame, at full size every 30th, obstacles segmented every
10th frame or when the image changed outside the robots), for a half-size scan
and segmentation on every frame (the step before tracking), and for a full-size
scan on every frame, it prints the median and p95 wall time of each stage, the
process CPU time (all threads) per frame for each kind of frame (tracking, scan,
full) and the mean over all frames, and OpenCV's ArUco detector alone on the same
frames (one thread, CPU time, as bench/graph_cpu.py times it) with the ratios:
CPU time is steadier than wall time on a loaded machine and the ratio scales
across machines.

Then the same for a walking scene comparable to ``graph_cpu.py --modes walking``:
the ``nine`` scenario rendered in this process by the simulator at 30 fps with all
nine robots walking (legs moving), ``--walking`` frames, the shipped setting and a
scan on every frame, with ArUco alone on those frames and the ratios.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import random
import sys
import tempfile
import time

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'src' / 'smart_vision'))
sys.path.insert(0, str(ROOT / 'src' / 'smart_common'))
sys.path.insert(0, str(ROOT / 'src' / 'smart_bt_bridge'))
sys.path.insert(0, str(ROOT / 'src' / 'smart_sim'))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from reference import aruco_times, reference_loop  # noqa: E402
from vision_arena import SCENARIOS, arena_with_free_ports  # noqa: E402

from smart_common.arena import load_arena  # noqa: E402
from smart_common.robot_config import load_robots  # noqa: E402
from smart_sim.camera import CameraOptions  # noqa: E402
from smart_sim.drive import move_bytes  # noqa: E402
from smart_sim.runtime import SimConfig, Simulator  # noqa: E402
from smart_vision.config import VisionNodeConfig  # noqa: E402
from smart_vision.pipeline import VisionPipeline  # noqa: E402
from smart_vision.robots import load_robot_infos  # noqa: E402


def stats(values: list[float]) -> tuple[float, float]:
    a = np.asarray(values) * 1e3
    return float(np.median(a)), float(np.percentile(a, 95))


CAMERA = {'noise': 3.0, 'blur': 0.7, 'lighting': 0.3}
#: The simulated camera's K (docs/sim.md: f = H * C_z / (W_arena + 0.2 m), the principal point at the centre).
SIM_K = np.array([[720 * 2.0 / 1.7, 0.0, 639.5], [0.0, 720 * 2.0 / 1.7, 359.5], [0.0, 0.0, 1.0]])


def walking_frames(robots: Path, n: int, still: bool = False, lens: float = 0.0) -> list[np.ndarray]:
    """``n`` frames of the ``nine`` scenario at 30 fps with all nine robots walking (legs moving).

    Rendered in this process by the simulator (its world stepped 3 x 10 ms a frame, as at
    30 fps): robots 1, 4, 7 walk forward, the others turn left or right, on and on, as in
    ``graph_cpu.py --modes walking``, where they walk to goals 15-30 cm away. ``still``:
    nobody moves (the camera's noise is new each frame). ``lens``: the camera's k1 (0: an ideal lens).
    """
    sim = Simulator(SimConfig(scenario='nine', robots_file=str(robots), http_port=0,
                              camera=CameraOptions(**CAMERA, distortion=lens)))
    moves = ('forward', 'turn_left', 'turn_right')
    for r in [] if still else load_robots(robots).robots:
        for _, b in move_bytes(r, moves[(r.id - 1) % 3], 200):
            sim.world.robots[r.id].receive(b)
    frames = []
    for _ in range(n + 10):
        for _ in range(3):
            sim.world.step()
        frames.append(sim.renderer.render(sim.world.scene()).copy())
    return frames[10:]  # the legs are in step by then


def aruco_alone(frames: list[np.ndarray], period: float = 0.0) -> float:
    """Median CPU of OpenCV's ArUco detector alone (``reference.aruco_times``) on the first 60 frames, grey.

    As bench/graph_cpu.py times it: the reference of the issue's target (vision ≤ 0.5× this).
    ``period`` > 0: one frame every ``period`` s, as the camera delivers them.
    """
    grays = [cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) for img in frames[:60]]
    cpu, _ = aruco_times(grays, len(grays), period)
    return float(np.median(cpu))


def run_setting(name: str, config: VisionNodeConfig, arena_cfg, infos, seq: list[np.ndarray]) -> float:
    """Print the stage times and CPU by kind of frame of one setting; return the mean CPU per frame."""
    pipe = VisionPipeline(arena_cfg, infos, config)
    pipe.calibrate_image(seq[0])
    timings = []
    recovered = segmented = changed = 0
    cpu = []
    by_mode: dict[str, list[float]] = {}
    for i, img in enumerate(seq):
        c0 = time.process_time()
        res = pipe.process(img, i / 30)
        used = time.process_time() - c0
        cpu.append(used)
        timings.append(res.timings)
        if i >= 5:
            by_mode.setdefault(res.mode, []).append(used)
            segmented += res.segmented
            changed += res.changed
        recovered += len(pipe.detector.last_recovered)
    timings = timings[5:]
    counts = ', '.join(f'{m} {len(v)}' for m, v in sorted(by_mode.items()))
    print(f'{name:<30} frames by marker search: {counts}; segmented {segmented}; changed outside the robots '
          f'{changed}; markers found in full-size windows: {recovered}')
    for stage in ('detect', 'calibrate', 'poses', 'segment', 'grid', 'total'):
        med, p95 = stats([t[stage] for t in timings])
        print(f'{name:<30} {stage:<10} {med:>10.2f} {p95:>8.2f}')
    for mode, values in sorted(by_mode.items()):
        print(f'{name:<30} CPU {mode:<6} {np.median(values) * 1e3:>10.2f}   (median over its frames)')
    mean = float(np.mean(cpu[5:]))
    print(f'{name:<30} {"CPU mean":<10} {mean * 1e3:>10.2f}   (all frames: what a frame costs)')
    return mean


def paced(config: VisionNodeConfig, arena_cfg, infos, seq: list[np.ndarray], period: float) -> list[float]:
    """Thread CPU per frame of the step with ``period`` s of sleep between frames (0: back to back)."""
    pipe = VisionPipeline(arena_cfg, infos, config)
    pipe.calibrate_image(seq[0])
    cpu = []
    for i, img in enumerate(seq):
        frame = img.copy()  # a new array each frame, as the camera hands them over
        t0, c0 = time.perf_counter(), time.thread_time()
        pipe.process(frame, i / 30)
        cpu.append(time.thread_time() - c0)
        if period > 0:  # one frame every period s, as graph_cpu.py paces ArUco alone
            time.sleep(max(0.0, period - (time.perf_counter() - t0)))
    return cpu[5:]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--frames', type=int, default=300)
    parser.add_argument('--distinct', type=int, default=40, help='distinct arena frames fetched (cycled)')
    parser.add_argument('--walking', type=int, default=300,
                        help='frames of the walking scene (nine robots walking, rendered in-process); 0 = none')
    args = parser.parse_args()
    cv2.setNumThreads(1)  # vision's opencv_threads default
    arena_cfg = load_arena(ROOT / 'config' / 'arena.yaml')
    with tempfile.TemporaryDirectory() as d:
        frames = []
        rng = random.Random(0)
        with arena_with_free_ports('nine', SCENARIOS / 'robots9.yaml', Path(d) / 'robots9.yaml',
                                   ['--noise', '3', '--blur', '0.7', '--lighting', '0.3']) as (arena, robots):
            infos = load_robot_infos(robots)
            start = {r['id']: r for r in arena.state()['robots']}
            for k in range(args.distinct):
                for rid, r in start.items():
                    arena.post('/place', {'robot': rid, 'x': r['x'] + 0.004 * k, 'y': r['y'],
                                          'theta': r['theta'] + rng.uniform(-0.05, 0.05)})
                frames.append(arena.frame(after=time.time() + 0.04))  # a frame rendered after the moves
        walk = walking_frames(robots, args.walking) if args.walking else []  # the arena has stopped: its ports are free
    # Back and forth through the fetched frames: the robots keep moving 4 mm a frame, never jump.
    cycle = frames + frames[-2:0:-1]
    seq = [cycle[i % len(cycle)] for i in range(args.frames)]
    print(f'vision step per 1280x720 frame, 9 robots, 6 obstacles, cv2 threads 1, {args.frames} frames')
    print(f'{"setting":<30} {"stage":<10} {"median ms":>10} {"p95 ms":>8}')
    settings = (('shipped (tracking)', VisionNodeConfig),
                ('scan every frame', lambda: VisionNodeConfig(scan_every=1, segment_every=1)),
                ('full-size scan every frame',
                 lambda: VisionNodeConfig(detect_scale=1.0, scan_every=1, segment_every=1)))
    cpu_results = {name: run_setting(name, make(), arena_cfg, infos, seq) for name, make in settings}
    aruco_cpu = aruco_alone(seq)
    print(f'{"ArUco alone (1 thread)":<30} {"CPU":<10} {aruco_cpu * 1e3:>10.2f}')
    for name, value in cpu_results.items():
        print(f'CPU per frame / ArUco alone, {name}: {value / aruco_cpu:.2f}')
    if walk:
        print(f'\nwalking scene: nine robots walking (legs moving), 30 fps, {len(walk)} frames')
        walk_results = {name: run_setting('walking: ' + name, make(), arena_cfg, infos, walk)
                        for name, make in settings[:2]}
        walk_aruco = aruco_alone(walk)
        print(f'{"walking: ArUco alone (1 thread)":<30} {"CPU":<10} {walk_aruco * 1e3:>10.2f}')
        for name, value in walk_results.items():
            print(f'walking: CPU per frame / ArUco alone, {name}: {value / walk_aruco:.2f}')
        # In the graph frames come 33 ms apart and the core cools between them (docs/latency.md).
        print('\nwalking scene, shipped setting: back to back and at the camera\'s pace (thread CPU per frame)')
        for label, period in (('back to back', 0.0), ('one frame per 33 ms', 1 / 30)):
            cpu = paced(VisionNodeConfig(), arena_cfg, infos, walk, period)
            ref = aruco_alone(walk, period)
            print(f'{label:<22} step median {np.median(cpu) * 1e3:.2f} ms, mean {np.mean(cpu) * 1e3:.2f} ms; '
                  f'ArUco alone {ref * 1e3:.2f} ms; ratio (means) {np.mean(cpu) / ref:.2f}')
    print(f'machine reference loop: {reference_loop() * 1e3:.0f} ms')


if __name__ == '__main__':
    main()
