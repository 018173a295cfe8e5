#!/usr/bin/env python3
"""Camera freeze → STOP latency, idle and with a busy loop on every core (issue 21, item 2).

Starts ``scripts/run.sh --scenario empty`` with two robots (separate processes,
a private DDS domain), then repeats ``--trials`` times, first on an idle
machine, then with one ``python -c 'while True: pass'`` per core:

1. both robots walk (``/smart/move_to`` 0.5 m ahead);
2. once both move (ground truth, ``GET /state``), the camera freezes
   (``POST /faults/camera``, 2 s) — t0 is taken just before the request;
3. per robot: t0 → the first STOP on ``/smart/robot_<id>/motion`` (received
   here), and t0 → the robot standing still per ``/state`` (its pose is the
   same, within 1 mm, for the next 0.4 s); per trial also t0 → the last fresh
   world received here before the STOP (the pipeline's lag) and t0 → vision's
   first stale world;
4. stop all, put the robots back, wait for a fresh world.

Prints median, p99 and max of each, with the trials that exceeded the 0.5 s
bound, and a reference: the time of a fixed pure-Python loop in the same
conditions (how much slower this process runs under the load).

    source scripts/env.sh && python bench/stop_latency.py [--trials 20] [--skip-idle]
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import threading
import time
import urllib.request

from reference import reference_loop
from system_latency import free_port

ROOT = Path(__file__).resolve().parent.parent
BOUND = 0.5
STARTS = {1: (0.35, 0.45, 0.0), 2: (0.35, 1.05, 0.0)}


def pct(values: list[float], q: float) -> float:
    if not values:
        return float('nan')
    values = sorted(values)
    return values[min(len(values) - 1, math.ceil(q / 100 * len(values)) - 1)]


def http_json(url: str, body: dict | None = None) -> dict:
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(url, data=data, headers={'Content-Type': 'application/json'})
    with urllib.request.urlopen(req, timeout=5) as resp:
        return json.loads(resp.read())


def summary(name: str, values: list[float]) -> str:
    ms = [v * 1000 for v in values]
    over = sum(v > BOUND for v in values)
    return (f'  {name:<30} n={len(ms):>3}  median {pct(ms, 50):6.0f} ms  p99 {pct(ms, 99):6.0f} ms  '
            f'max {max(ms, default=float("nan")):6.0f} ms  over {BOUND * 1000:.0f} ms: {over}')


class Bench:
    def __init__(self, base: str) -> None:
        import rclpy
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        from smart_common import topics
        from smart_msgs.msg import MotionCommand, WorldState
        from smart_msgs.srv import MoveTo, Stop

        self.base = base
        self.MotionCommand, self.MoveTo, self.Stop = MotionCommand, MoveTo, Stop
        rclpy.init()
        self.node = rclpy.create_node('smart_stop_latency_bench')
        self.lock = threading.Lock()
        self.stops: list[tuple[float, int]] = []
        self.worlds: list[tuple[float, bool]] = []  # (arrival, stale)
        self.world_fresh_at = 0.0
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        for rid in STARTS:
            self.node.create_subscription(MotionCommand, topics.robot_topic(rid, topics.MOTION), self._motion, reliable)
        self.node.create_subscription(WorldState, topics.WORLD, self._world, reliable)
        self.move = self.node.create_client(MoveTo, topics.MOVE_TO)
        self.stop = self.node.create_client(Stop, topics.STOP)
        self.executor = rclpy.executors.SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self._spin = threading.Thread(target=self.executor.spin, daemon=True)
        self._spin.start()

    def _motion(self, m) -> None:
        if m.primitive == self.MotionCommand.STOP:
            with self.lock:
                self.stops.append((time.monotonic(), m.robot_id))

    def _world(self, m) -> None:
        with self.lock:
            self.worlds.append((time.monotonic(), bool(m.stale)))
        if not m.stale and all(r.visible for r in m.robots if r.id in STARTS):
            self.world_fresh_at = time.monotonic()

    def call(self, client, request, timeout: float = 10.0):
        future = client.call_async(request)
        deadline = time.monotonic() + timeout
        while not future.done():
            if time.monotonic() > deadline:
                client.remove_pending_request(future)
                return None
            time.sleep(0.01)
        return future.result()

    def truth(self) -> dict[int, tuple[float, float]]:
        return {r['id']: (r['x'], r['y']) for r in http_json(f'{self.base}/state')['robots']}

    def wait(self, predicate, timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                raise TimeoutError(f'timed out after {timeout:.0f} s waiting for {what}')
            time.sleep(0.02)

    def reset(self) -> None:
        self.call(self.stop, self.Stop.Request(robot_id=0))
        for rid, (x, y, theta) in STARTS.items():
            http_json(f'{self.base}/place', {'robot': rid, 'x': x, 'y': y, 'theta': theta})
        placed = time.monotonic()
        self.wait(lambda: self.world_fresh_at > placed + 0.5, 30, 'a fresh world with both robots')

    def trial(self) -> tuple[dict[int, float], dict[int, float], tuple[float, float]]:
        self.reset()
        start = self.truth()
        deadline = time.monotonic() + 60
        for rid, (x, y, _theta) in STARTS.items():
            while True:
                res = self.call(self.move, self.MoveTo.Request(robot_id=rid, x=x + 0.5, y=y))
                if res is not None and res.accepted:
                    break
                if time.monotonic() > deadline:
                    raise TimeoutError(f'robot {rid}: move_to refused: {res.message if res else "no answer"}')
                time.sleep(0.5)

        def walking() -> bool:
            now = self.truth()
            return all(math.dist(now[r], start[r]) > 0.02 for r in STARTS)

        self.wait(walking, 60, 'both robots to walk')
        t0 = time.monotonic()
        http_json(f'{self.base}/faults/camera', {'seconds': 2})
        # poll the truth until each robot stands still for 0.4 s
        samples: list[tuple[float, dict[int, tuple[float, float]]]] = []
        end = t0 + 3.0
        while time.monotonic() < end:
            samples.append((time.monotonic(), self.truth()))
            time.sleep(0.02)
        with self.lock:
            stops = {r: min((t for t, rr in self.stops if rr == r and t > t0), default=math.inf) - t0
                     for r in STARTS}
            first_stop = min(stops.values()) + t0
            last_fresh = max((t for t, stale in self.worlds if not stale and t < first_stop), default=t0) - t0
            vision_stale = min((t for t, stale in self.worlds if stale and t > t0), default=math.inf) - t0
        still: dict[int, float] = {}
        for rid in STARTS:
            for i, (t, poses) in enumerate(samples):
                later = [p for tt, p in samples[i:] if tt <= t + 0.4]
                if samples[-1][0] >= t + 0.4 and all(math.dist(p[rid], poses[rid]) < 0.001 for p in later):
                    still[rid] = t - t0
                    break
            else:
                still[rid] = math.inf
        return stops, still, (last_fresh, vision_stale)


def run_trials(bench: Bench, n: int, label: str) -> dict:
    stop_lat: list[float] = []
    still_lat: list[float] = []
    last_fresh: list[float] = []
    vision_stale: list[float] = []
    refs = [reference_loop()]
    for i in range(n):
        try:
            stops, still, (fresh, stale) = bench.trial()
        except TimeoutError as err:
            print(f'  [{label}] trial {i + 1}: {err}', flush=True)
            continue
        stop_lat += stops.values()
        still_lat += still.values()
        last_fresh.append(fresh)
        vision_stale.append(stale)
        refs.append(reference_loop())
        shown = '  '.join(f'robot {r}: STOP {stops[r] * 1000:.0f} ms, still {still[r] * 1000:.0f} ms'
                          for r in sorted(stops))
        print(f'  [{label}] trial {i + 1:>2}: {shown}; last fresh world {fresh * 1000:.0f} ms, '
              f'vision stale {stale * 1000:.0f} ms', flush=True)
    return {'stop': stop_lat, 'still': still_lat, 'fresh': last_fresh, 'vision': vision_stale,
            'ref': sorted(refs)[len(refs) // 2]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--trials', type=int, default=20, help='freezes per condition (each robot gives one sample)')
    ap.add_argument('--skip-idle', action='store_true', help='only the loaded condition')
    ap.add_argument('--busy', type=int, default=os.cpu_count() or 2, help='busy loops (default: one per core)')
    args = ap.parse_args()
    os.environ['ROS_DOMAIN_ID'] = os.environ.get('SMART_BENCH_DOMAIN_ID', str(random.SystemRandom().randint(100, 200)))
    print(f'load average at start: {" ".join(f"{v:.2f}" for v in os.getloadavg())}, {os.cpu_count()} cores '
          f'(ROS_DOMAIN_ID {os.environ["ROS_DOMAIN_ID"]})', flush=True)

    sys.path.insert(0, str(ROOT / 'test'))
    from smart_harness import write_robots

    tmp = Path(f'/tmp/smart-stop-bench-{time.time_ns()}')
    tmp.mkdir()
    robots = write_robots(tmp / 'robots.yaml')
    arena_port = free_port()
    cmd = [str(ROOT / 'scripts/run.sh'), '--scenario', 'empty', '--robots', str(robots), '--arena-port',
           str(arena_port), '--gateway-port', str(free_port()), '--dashboard-port', str(free_port()),
           '--log-dir', str(tmp / 'logs')]
    print('starting:', ' '.join(cmd), flush=True)
    run = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    lines: list[str] = []
    threading.Thread(target=lambda: lines.extend(run.stdout), daemon=True).start()
    busy: list[subprocess.Popen] = []
    bench = None
    try:
        deadline = time.monotonic() + 180
        while not any('SMART is up' in ln for ln in lines):
            if run.poll() is not None or time.monotonic() > deadline:
                print(''.join(lines), file=sys.stderr)
                return 1
            time.sleep(0.2)
        bench = Bench(f'http://127.0.0.1:{arena_port}')
        results = {}
        if not args.skip_idle:
            print('idle:', flush=True)
            results['idle'] = run_trials(bench, args.trials, 'idle')
        busy = [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(args.busy)]
        print(f'with {len(busy)} busy loops (pids {" ".join(str(p.pid) for p in busy)}):', flush=True)
        results['busy'] = run_trials(bench, args.trials, 'busy')
        print(f'\ncamera freeze -> STOP ({args.trials} trials x 2 robots per condition; bound {BOUND * 1000:.0f} ms '
              'at p99)')
        for label, r in results.items():
            print(f'{label}: reference loop {r["ref"] * 1000:.0f} ms')
            print(summary('freeze -> STOP received', r['stop']))
            print(summary('freeze -> robot still (/state)', r['still']))
            print(summary('freeze -> last fresh world here', r['fresh']))
            print(summary("freeze -> vision's stale world", r['vision']))
        return 0
    finally:
        for p in busy:
            p.kill()
            p.wait(5)
        if bench is not None:
            bench.executor.shutdown(1)
        os.killpg(run.pid, signal.SIGINT)
        try:
            run.wait(30)
        except subprocess.TimeoutExpired:
            os.killpg(run.pid, signal.SIGKILL)


if __name__ == '__main__':
    sys.exit(main())
