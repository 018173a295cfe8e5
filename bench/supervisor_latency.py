"""Supervisor benchmark: decision time of the core (world in → motions out) and net loading.

Runs the supervisor core on its kinematic stand-in (src/smart_control/test/kinematic_world.py, no ROS): N robots walk to
goals while WorldStates arrive at 15 Hz; the wall-clock time of each
``Supervisor.on_world`` call that published a motion is a decision latency
(world received → motion published, without ROS transport). Also times the
walking controller alone and loading + soundness-checking the task nets, and the cost of a
world taken while no robot has a task (the idle graph's share in the core).

    python bench/supervisor_latency.py [--robots 1 2 9] [--seconds 120]

Prints median and p95 per robot count and the ratio to the 1-robot case.
The whole-graph decision latency (through DDS, with vision) is printed by
``pytest -s test/test_supervisor_graph.py`` (see docs/supervisor.md).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import statistics
import sys
import time

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'src' / 'smart_control'))
sys.path.insert(0, str(ROOT / 'src' / 'smart_petri'))
sys.path.insert(0, str(ROOT / 'src' / 'smart_common'))
sys.path.insert(0, str(ROOT / 'src' / 'smart_planner'))
sys.path.insert(0, str(ROOT / 'src' / 'smart_control' / 'test'))  # kinematic_world: test support

from kinematic_world import KinematicWorld, grid_planner  # noqa: E402

from smart_control.supervisor.builtin_nets import default_nets_dir, load_builtin_nets  # noqa: E402
from smart_control.supervisor.config import RobotSpec, SupervisorConfig  # noqa: E402
from smart_control.supervisor.model import Pose  # noqa: E402
from smart_control.supervisor.walking import GaitParams, WalkParams, decide  # noqa: E402


def pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, math.ceil(q * len(xs)) - 1)]


SPOTS = [(0.35 + 0.65 * (k % 3), 0.3 + 0.45 * (k // 3)) for k in range(9)]  # robots on a 3 x 3 grid


def fleet(n: int) -> KinematicWorld:
    specs = {i: RobotSpec(i, 'robot4l' if i % 2 else 'robot3l', 0.14,
                          GaitParams(0.05, 0.35) if i % 2 else GaitParams(0.04, 0.30), 1.9) for i in range(1, n + 1)}
    poses = {i: Pose(*SPOTS[i - 1], 0.0) for i in specs}
    world = KinematicWorld(specs, poses, config=SupervisorConfig(), frame_period=1 / 15, planner=grid_planner)
    world.advance(0.3)
    return world


def idle(n: int, seconds: float) -> list[float]:
    """The time of every world taken while no robot has a task (the idle graph's per-world cost in the core)."""
    world = fleet(n)
    times: list[float] = []
    orig = world.sup.on_world

    def timed(w):
        t0 = time.perf_counter()
        orig(w)
        times.append(time.perf_counter() - t0)

    world.sup.on_world = timed
    world.advance(seconds)
    return times


def run(n: int, seconds: float) -> list[float]:
    world = fleet(n)
    # Each robot walks 0.35 m in its own direction (a few goals may be refused).
    for i in world.sup.robots:
        x, y = SPOTS[i - 1]
        a = 2 * math.pi * (i - 1) / 9
        gx, gy = min(1.8, max(0.2, x + 0.35 * math.cos(a))), min(1.3, max(0.2, y + 0.35 * math.sin(a)))
        world.sup.move_to(i, gx, gy, lambda _r: None)
    times: list[float] = []
    orig = world.sup.on_world

    def timed(w):
        before = len(world.motions)
        t0 = time.perf_counter()
        orig(w)
        dt = time.perf_counter() - t0
        if len(world.motions) > before:
            times.append(dt)

    world.sup.on_world = timed
    world.advance(seconds)
    return times


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--robots', type=int, nargs='+', default=[1, 2, 9])
    ap.add_argument('--seconds', type=float, default=120.0, help='simulated seconds per run')
    args = ap.parse_args()

    t0 = time.perf_counter()
    nets = load_builtin_nets(default_nets_dir())
    load_ms = (time.perf_counter() - t0) * 1000
    print(f'load + soundness check of {len(nets)} task nets: {load_ms:.1f} ms')

    gait, params = GaitParams(0.05, 0.35), WalkParams()
    xs = []
    for k in range(20000):
        a = k * 0.001
        t = time.perf_counter()
        decide(Pose(0.3, 0.4, a), (1.2, 0.9), gait, params)
        xs.append(time.perf_counter() - t)
    print(f'walking.decide: median {statistics.median(xs) * 1e6:.1f} us, p95 {pct(xs, 0.95) * 1e6:.1f} us')

    for n in (9,):
        xs = idle(n, min(args.seconds, 30.0))
        print(f'{n} robots idle (no task): {len(xs)} worlds, world in median {statistics.median(xs) * 1e6:.1f} us, '
              f'p95 {pct(xs, 0.95) * 1e6:.1f} us')

    base = None
    for n in args.robots:
        times = run(n, args.seconds)
        if not times:
            print(f'{n} robots: no decisions')
            continue
        med, p95 = statistics.median(times), pct(times, 0.95)
        base = base or med
        print(f'{n} robot(s): {len(times)} decisions, world in -> motion out median {med * 1000:.3f} ms, '
              f'p95 {p95 * 1000:.3f} ms, median x{med / base:.2f} of the first')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
