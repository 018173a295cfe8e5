"""Vision accuracy against the simulated arena's ground truth (GET /state), across scenarios and camera conditions.

    source scripts/env.sh && python bench/vision_accuracy.py [--frames 30] [--scenarios example1,example2,crossing,nine]

For every scenario and condition (clean; noise 4 + blur 1.0 + lighting 0.4;
a wide lens, k1 = -0.12, with its intrinsics given to vision; a camera tilted
0.5° about both axes) the
arena runs, robots are nudged to new random poses between frames (POST /place,
refused moves skipped), and each frame goes through the vision pipeline (state
kept from frame to frame as in the node). Per condition it prints:

- position error (m) median / p95 and heading error median (deg) over visible robot-frames;
- phantom robots: a robot reported visible more than 5 cm from its true place;
- detection rate: visible robot-frames / robot-frames;
- obstacle area marked: true obstacle cells marked / true obstacle cells (footprints of the boxes);
- false area: marked cells outside every true box / arena cells outside every true box
  (the free arena area is the denominator, robots' footprints included).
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
sys.path.insert(0, str(ROOT / 'src' / 'smart_vision'))
sys.path.insert(0, str(ROOT / 'src' / 'smart_common'))
sys.path.insert(0, str(ROOT / 'src' / 'smart_bt_bridge'))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from vision_arena import SCENARIOS, arena_with_free_ports, obstacle_truth  # noqa: E402

from smart_common.arena import load_arena  # noqa: E402
from smart_vision.calibration import load_intrinsics  # noqa: E402
from smart_vision.pipeline import VisionPipeline  # noqa: E402
from smart_vision.robots import load_robot_infos  # noqa: E402

CONDITIONS = {
    'clean': [],
    'noisy': ['--noise', '4', '--blur', '1.0', '--lighting', '0.4'],
    # A wide lens (radial k1) with its intrinsics given to vision (the simulator's K, docs/sim.md).
    'lens': ['--noise', '3', '--blur', '0.7', '--distortion', '-0.12'],
    # A camera tilted by 0.5° about both axes (1° + 1° already pushes corner marker 48 out of the view).
    'tilted': ['--noise', '3', '--blur', '0.7', '--tilt', '0.5,0.5'],
}
LENS_K1 = -0.12


def write_intrinsics(path: Path, width: int = 1280, height: int = 720, k1: float = LENS_K1) -> Path:
    """OpenCV camera YAML of the simulated camera (f = H * C_z / (W_arena + 0.2), centred principal point)."""
    f = height * 2.0 / 1.7
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write('camera_matrix', np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1]]))
    fs.write('distortion_coefficients', np.array([[k1, 0, 0, 0, 0]], dtype=np.float64))
    fs.release()
    return path


def run(scenario: str, condition: str, frames: int, tmp: Path, rng: random.Random, verbose: bool = False) -> dict:
    arena_cfg = load_arena(ROOT / 'config' / 'arena.yaml')
    src = SCENARIOS / ('robots9.yaml' if scenario == 'nine' else '../../../config/robots.yaml')
    out = {'pos': [], 'head': [], 'phantom': 0, 'robot_frames': 0, 'visible': 0, 'marked': 0, 'true': 0,
           'false': 0, 'free': 0}
    with arena_with_free_ports(scenario, src.resolve(), tmp / f'robots-{scenario}.yaml',
                               CONDITIONS[condition]) as (arena, robots):
        infos = load_robot_infos(robots)
        intrinsics = load_intrinsics(write_intrinsics(tmp / 'lens.yaml')) if condition == 'lens' else None
        pipe = VisionPipeline(arena_cfg, infos, intrinsics=intrinsics)
        home = {r['id']: r for r in arena.state()['robots']}
        for k in range(frames):
            if k:
                for rid, r in home.items():
                    arena.post('/place', {'robot': rid, 'x': r['x'] + rng.uniform(-0.05, 0.05),
                                          'y': r['y'] + rng.uniform(-0.05, 0.05),
                                          'theta': rng.uniform(-math.pi, math.pi)})
            moved_at = time.time()
            image = arena.frame(after=moved_at + 0.04)  # a frame surely rendered after the moves
            state = arena.state()
            res = pipe.process(image, k / 30)
            if not res.calibrated:
                raise RuntimeError(f'{scenario}/{condition}: not calibrated from the first frame')
            truth = {r['id']: r for r in state['robots']}
            for obs in res.robots:
                t = truth.get(obs.info.id)
                if t is None:
                    continue
                out['robot_frames'] += 1
                if not obs.visible:
                    continue
                err = math.hypot(obs.x - t['x'], obs.y - t['y'])
                if err > 0.05:
                    out['phantom'] += 1
                    if verbose:
                        print(f'  phantom: {scenario}/{condition} frame {k} robot {obs.info.id} seen at '
                              f'({obs.x:.3f}, {obs.y:.3f}), true ({t["x"]:.3f}, {t["y"]:.3f})')
                        cv2.imwrite(f'/tmp/phantom-{scenario}-{condition}-{k}.png', image)
                    continue
                out['visible'] += 1
                out['pos'].append(err)
                out['head'].append(abs(math.atan2(math.sin(obs.theta - t['theta']), math.cos(obs.theta - t['theta']))))
            rows, cols = res.grid.shape
            true_grid = obstacle_truth(state, rows, cols, arena_cfg.cell)
            out['marked'] += int((res.grid & true_grid).sum())
            out['true'] += int(true_grid.sum())
            out['false'] += int((res.grid & (1 - true_grid)).sum())
            out['free'] += int((1 - true_grid).sum())
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--frames', type=int, default=30)
    parser.add_argument('--scenarios', default='example1,example2,crossing,nine')
    parser.add_argument('--verbose', action='store_true', help='print each phantom (and save its frame in /tmp)')
    args = parser.parse_args()
    cv2.setNumThreads(2)
    rng = random.Random(1)
    print(f'{"scenario":<10} {"condition":<8} {"pos med mm":>10} {"pos p95 mm":>10} {"head med deg":>12} '
          f'{"phantoms":>8} {"detected %":>10} {"marked %":>9} {"false %":>8}')
    totals: dict[str, dict] = {}
    with tempfile.TemporaryDirectory() as d:
        for condition in CONDITIONS:
            for scenario in args.scenarios.split(','):
                r = run(scenario, condition, args.frames, Path(d), rng, args.verbose)
                tot = totals.setdefault(condition, {k: ([] if isinstance(v, list) else 0) for k, v in r.items()})
                for key, value in r.items():
                    tot[key] = tot[key] + value
                report(scenario, condition, r)
        for condition, tot in totals.items():
            report('ALL', condition, tot)


def report(scenario: str, condition: str, r: dict) -> None:
    pos = np.asarray(r['pos']) * 1e3
    head = np.degrees(np.asarray(r['head']))
    med = float(np.median(pos)) if pos.size else math.nan
    p95 = float(np.percentile(pos, 95)) if pos.size else math.nan
    hmed = float(np.median(head)) if head.size else math.nan
    det = 100.0 * r['visible'] / r['robot_frames'] if r['robot_frames'] else math.nan
    marked = 100.0 * r['marked'] / r['true'] if r['true'] else math.nan
    false = 100.0 * r['false'] / r['free'] if r['free'] else math.nan
    print(f'{scenario:<10} {condition:<8} {med:>10.2f} {p95:>10.2f} {hmed:>12.2f} {r["phantom"]:>8d} {det:>10.2f} '
          f'{marked:>9.2f} {false:>8.3f}', flush=True)


if __name__ == '__main__':
    main()
