"""Vision step time per 1280×720 frame, 9 robots and 6 obstacles (the arena's `nine` scenario), 2 threads.

    source scripts/env.sh && python bench/vision_bench.py [--frames 200]

The CPU lines are process CPU time (all threads) per frame, steadier than wall
time on a loaded machine, and their ratio to the detector alone's.

Frames come from the simulated arena (noise 3, blur 0.7, lighting 0.3; robots
nudged between frames so the tracker has to follow). Prints median and p95 of
the whole step and of its stages, for the shipped setting (markers found on the
half-size image, corners refined at full size, a marker the small image misses
looked for at full size around its last place, a whole full-size scan every 30th
frame) and for a full-size scan on every frame, plus
OpenCV's ArUco detector alone on the full frame as a reference.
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
sys.path.insert(0, str(Path(__file__).resolve().parent))

from vision_arena import SCENARIOS, arena_with_free_ports  # noqa: E402

from smart_common.arena import load_arena  # noqa: E402
from smart_vision.pipeline import VisionConfig, VisionPipeline  # noqa: E402
from smart_vision.robots import load_robot_infos  # noqa: E402


def stats(values: list[float]) -> tuple[float, float]:
    a = np.asarray(values) * 1e3
    return float(np.median(a)), float(np.percentile(a, 95))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--frames', type=int, default=200)
    parser.add_argument('--distinct', type=int, default=40, help='distinct arena frames fetched (cycled)')
    args = parser.parse_args()
    cv2.setNumThreads(2)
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
    seq = [frames[i % len(frames)] for i in range(args.frames)]
    print(f'vision step per 1280x720 frame, 9 robots, 6 obstacles, cv2 threads 2, {args.frames} frames')
    print(f'{"setting":<26} {"stage":<10} {"median ms":>10} {"p95 ms":>8}')
    results = {}
    cpu_results = {}
    settings = (('shipped (half-size scan)', VisionConfig()),
                ('full-size scan', VisionConfig(detect_scale=1.0)))
    for name, config in settings:
        pipe = VisionPipeline(arena_cfg, infos, config)
        pipe.calibrate_image(seq[0])
        timings = []
        full_scans = recovered = 0
        cpu = []
        for i, img in enumerate(seq):
            c0 = time.process_time()
            res = pipe.process(img, i / 30)
            cpu.append(time.process_time() - c0)
            timings.append(res.timings)
            full_scans += res.full_scan
            recovered += len(pipe.detector.last_recovered)
        timings = timings[5:]
        print(f'{name:<26} whole-image full-size scans: {full_scans} of {len(seq)} frames; markers found only '
              f'in their full-size window: {recovered}')
        for stage in ('detect', 'calibrate', 'poses', 'segment', 'grid', 'total'):
            med, p95 = stats([t[stage] for t in timings])
            print(f'{name:<26} {stage:<10} {med:>10.2f} {p95:>8.2f}')
        results[name] = stats([t['total'] for t in timings])[0]
        cpu_results[name] = float(np.median(cpu[5:]))
        print(f'{name:<26} {"CPU":<10} {cpu_results[name] * 1e3:>10.2f}')
    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50),
                                  cv2.aruco.DetectorParameters())
    raw, raw_cpu = [], []
    for img in seq[:60]:
        gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        t0, c0 = time.perf_counter(), time.process_time()
        det.detectMarkers(gray)
        raw.append(time.perf_counter() - t0)
        raw_cpu.append(time.process_time() - c0)
    med, p95 = stats(raw)
    print(f'{"ArUco detector alone":<26} {"detect":<10} {med:>10.2f} {p95:>8.2f}')
    aruco_cpu = float(np.median(raw_cpu))
    print(f'{"ArUco detector alone":<26} {"CPU":<10} {aruco_cpu * 1e3:>10.2f}')
    for name, value in cpu_results.items():
        print(f'CPU per frame / ArUco alone CPU, {name}: {value / aruco_cpu:.2f}')
    shipped, full = results['shipped (half-size scan)'], results['full-size scan']
    print(f'ratio total full-size / shipped: {full / shipped:.2f}; '
          f'shipped / detector alone: {shipped / med:.2f}')


if __name__ == '__main__':
    main()
