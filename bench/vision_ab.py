#!/usr/bin/env python3
"""The vision step of another git revision against this tree's, in one process, frame by frame.

    source scripts/env.sh && python bench/vision_ab.py [--base REV] [--scene walking|still] [--period 0.033]
                                                      [--lens K1]

Both pipelines get the same frames, alternately (which one goes first alternates too), so a
machine whose speed drifts by 2-3x within minutes slows both alike. Frames: the ``nine``
scenario rendered in this process by the simulator at 30 fps, camera noise 3, blur 0.7,
lighting 0.3 (as ``vision_bench.py``); ``walking``: all nine robots walking with their legs
moving; ``still``: nobody moves (new noise each frame). ``--period``: each step starts
``period / 2`` after the other one (``--lens K1``: the camera has that radial distortion and
both pipelines get its intrinsics, the simulator's K and dist, so the corner points are
undistorted; the poses then differ by the camera pose this tree uses instead of the arena
file's position). The camera's pace: a core that idled between frames is
colder, and many small calls pay more for it); 0 = back to back. One OpenCV thread for both
(vision's ``opencv_threads`` default). Prints the thread CPU per frame of each (median,
mean), their ratios, the largest difference between their robot poses, and two references
timed in the same run: OpenCV's ArUco detector alone on the same frames at the same pace
(``vision_bench.aruco_alone``) and the pure-Python reference loop (``reference.py``).

The base revision's ``smart_vision`` is read with ``git show`` into a temporary package
``smart_vision_base`` (its other imports, ``smart_common``, are this tree's).
"""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path
import subprocess
import sys
import tempfile
import time

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))

from reference import reference_loop  # noqa: E402
import vision_bench  # noqa: E402  (its sys.path set-up and walking frames)

from smart_common.arena import load_arena  # noqa: E402

ROBOTS = ROOT / 'src' / 'smart_sim' / 'scenarios' / 'robots9.yaml'
PACKAGE = 'src/smart_vision/smart_vision'


def base_package(rev: str, into: Path) -> None:
    """``smart_vision`` of ``rev`` as the package ``smart_vision_base`` in ``into``."""
    out = into / 'smart_vision_base'
    out.mkdir()
    names = subprocess.run(['git', '-C', str(ROOT), 'ls-tree', '--name-only', f'{rev}:{PACKAGE}'],
                           capture_output=True, text=True, check=True).stdout.split()
    for name in names:
        if name.endswith('.py'):
            text = subprocess.run(['git', '-C', str(ROOT), 'show', f'{rev}:{PACKAGE}/{name}'],
                                  capture_output=True, text=True, check=True).stdout
            (out / name).write_text(text.replace('smart_vision.', 'smart_vision_base.'))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--base', default='HEAD', help='git revision to compare with (default HEAD)')
    ap.add_argument('--scene', choices=('walking', 'still'), default='walking')
    ap.add_argument('--frames', type=int, default=300)
    ap.add_argument('--period', type=float, default=1 / 30, help='s from one frame to the next (0: back to back)')
    ap.add_argument('--lens', type=float, default=0.0, help="the camera's k1, its intrinsics given to both (0: none)")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    with tempfile.TemporaryDirectory() as tmp:
        base_package(args.base, Path(tmp))
        sys.path.insert(0, tmp)
        old_pipe = importlib.import_module('smart_vision_base.pipeline')
        old_robots = importlib.import_module('smart_vision_base.robots')
        new_pipe = importlib.import_module('smart_vision.pipeline')
        new_robots = importlib.import_module('smart_vision.robots')
        arena = load_arena(ROOT / 'config' / 'arena.yaml')
        seq = vision_bench.walking_frames(ROBOTS, args.frames, still=args.scene == 'still', lens=args.lens)
        pipes = {}
        for name, mod, robots in (('base', old_pipe, old_robots), ('this tree', new_pipe, new_robots)):
            lens = None
            if args.lens:
                calib = importlib.import_module(mod.__name__.replace('pipeline', 'calibration'))
                lens = calib.Intrinsics(vision_bench.SIM_K, np.array([args.lens, 0.0, 0.0, 0.0, 0.0]))
            # the default parameters
            pipes[name] = mod.VisionPipeline(arena, robots.load_robot_infos(ROBOTS), intrinsics=lens)
            pipes[name].calibrate_image(seq[0])
        cpu: dict[str, list[float]] = {name: [] for name in pipes}
        worst = 0.0
        order = list(pipes)
        for i, img in enumerate(seq):
            poses = {}
            for name in (order if i % 2 == 0 else order[::-1]):
                frame = img.copy()  # a new array each frame, as the camera hands them over
                t0, c0 = time.perf_counter(), time.thread_time()
                result = pipes[name].process(frame, i / 30)
                cpu[name].append(time.thread_time() - c0)
                poses[name] = {o.info.id: (o.x, o.y, o.visible) for o in result.robots}
                if args.period > 0:
                    time.sleep(max(0.0, args.period / 2 - (time.perf_counter() - t0)))
            a, b = poses['base'], poses['this tree']
            if any(a[k][2] != b[k][2] for k in a):
                raise SystemExit(f'frame {i}: the two disagree on which robots are visible: {a} / {b}')
            worst = max(worst, max(max(abs(a[k][0] - b[k][0]), abs(a[k][1] - b[k][1])) for k in a))
    old, new = (np.array(cpu[n][5:]) * 1e3 for n in ('base', 'this tree'))
    aruco = vision_bench.aruco_alone(seq, args.period) * 1e3  # the same frames at the same pace
    lens = f', lens k1 {args.lens} with its intrinsics' if args.lens else ''
    print(f'vision step, {args.scene} scene{lens}, {len(seq)} frames, one every {args.period * 1e3:.0f} ms '
          f'(0 = back to back), thread CPU per frame:')
    print(f'  {args.base:<12} median {np.median(old):.3f} ms, mean {old.mean():.3f} ms')
    print(f'  {"this tree":<12} median {np.median(new):.3f} ms, mean {new.mean():.3f} ms')
    print(f'  ratio this tree / {args.base}: medians {np.median(new) / np.median(old):.3f}, '
          f'means {new.mean() / old.mean():.3f}; largest pose difference {worst * 1e3:.3f} mm')
    print(f'  references in this run: ArUco alone (1 thread) on these frames at this pace {aruco:.2f} ms '
          f'(this tree\'s mean {new.mean() / aruco:.2f}x that); machine reference loop {reference_loop() * 1e3:.0f} ms')


if __name__ == '__main__':
    main()
