"""What publishing one world costs the vision process, by number of subscribers and Fast DDS mode.

    source scripts/env.sh && python bench/world_publish.py [--seconds 10] [--readers 0,1,3,5]

In the graph the vision node publishes ``/smart/world`` (``smart_msgs/WorldState``, reliable,
depth 1, ~1 KB for nine robots and six obstacles) 30 times a second to every node that
follows the world (supervisor, planner, gateway, dashboard, recorder). This bench publishes
the same bytes (``smart_vision.world_cdr``, a nine-robot world) at 30 Hz from one process to
``--readers`` subscriber processes (raw subscriptions, as cheap as a reader can be) and
prints, per publish: the publishing thread's CPU (median), the wall time of ``publish()``
(median, p95), and the CPU of the publisher's other threads (Fast DDS's receive and event
threads: heartbeats, acknowledgements), from ``/proc/self/task``. Each case is run with
``RMW_FASTRTPS_PUBLICATION_MODE`` SYNCHRONOUS (the write sends from the calling thread) and
ASYNCHRONOUS (a Fast DDS thread sends). The pure-Python reference loop is timed in the same
run (bench/reference.py).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import signal
import statistics
import subprocess
import sys
import time

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
TOPIC = '/bench/world'


def _thread_cpu() -> dict[int, float]:
    """CPU seconds of each thread of this process (utime + stime)."""
    tick = os.sysconf('SC_CLK_TCK')
    out = {}
    for task in Path('/proc/self/task').iterdir():
        try:
            fields = (task / 'stat').read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue
        out[int(task.name)] = (int(fields[11]) + int(fields[12])) / tick
    return out


def _world_bytes() -> bytes:
    from smart_common.records import Obstacle
    from smart_vision.world_cdr import RobotFields, WorldEncoder

    enc = WorldEncoder([(i, 'quadruped' if i % 2 else 'tripod', 10 + i) for i in range(1, 10)], 2.0, 1.5)
    enc.set_obstacles([Obstacle(i, 0.2 * i, 0.5, 0.0, 0.1, 0.2, 0.02,
                                tuple((0.2 * i + dx, 0.5 + dy) for dx in (-0.05, 0.05) for dy in (-0.1, 0.1)))
                       for i in range(6)])
    robots = [RobotFields(0.1 * i, 0.2, 0.0, True, 1, 0) for i in range(1, 10)]
    return enc.encode((1, 0), robots, 1, 0.001)


def reader(ready: str) -> None:
    """A subscriber process: a raw subscription to the topic, until SIGTERM or its parent is gone."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions

    from smart_msgs.msg import WorldState

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    # Ended at once: a reader left behind (its bench killed) kept a core busy for an hour.
    signal.signal(signal.SIGTERM, lambda *_: os._exit(0))
    parent = os.getppid()
    node = rclpy.create_node(f'world_reader_{os.getpid()}')
    node.create_timer(0.5, lambda: os._exit(0) if os.getppid() != parent else None)
    count = [0]
    node.create_subscription(WorldState, TOPIC, lambda _b: count.__setitem__(0, count[0] + 1),
                             QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE), raw=True)
    Path(ready).write_text('up')
    rclpy.spin(node)


def writer(readers: int, seconds: float) -> None:
    """The publishing process: waits for ``readers`` matches, publishes at 30 Hz, prints JSON."""
    import threading

    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from smart_msgs.msg import WorldState

    rclpy.init()
    node = rclpy.create_node('world_writer')
    pub = node.create_publisher(WorldState, TOPIC, QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
    deadline = time.monotonic() + 30.0
    while pub.get_subscription_count() < readers and time.monotonic() < deadline:
        time.sleep(0.05)
    data = _world_bytes()
    me = threading.get_native_id()
    for _ in range(30):  # warm-up: every reader has its first sample and acknowledged it
        pub.publish(data)
        time.sleep(1 / 30)
    before = _thread_cpu()
    cpu, wall = [], []
    t_next = time.monotonic()
    n = int(seconds * 30)
    for _ in range(n):
        t_next += 1 / 30
        c0, w0 = time.thread_time(), time.perf_counter()
        pub.publish(data)
        wall.append(time.perf_counter() - w0)
        cpu.append(time.thread_time() - c0)
        time.sleep(max(0.0, t_next - time.monotonic()))
    after = _thread_cpu()
    others = sum(v - before.get(t, 0.0) for t, v in after.items() if t != me)
    wall.sort()
    print(json.dumps({'readers': pub.get_subscription_count(), 'bytes': len(data), 'n': n,
                      'thread_cpu_ms': statistics.median(cpu) * 1e3, 'wall_ms': statistics.median(wall) * 1e3,
                      'wall_p95_ms': wall[int(0.95 * (n - 1))] * 1e3, 'other_threads_ms': others / n * 1e3}))
    node.destroy_node()
    rclpy.try_shutdown()


def run_case(readers: int, mode: str, seconds: float, tmp: Path) -> dict:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    procs = []
    try:
        for k in range(readers):
            flag = tmp / f'reader{k}'
            flag.unlink(missing_ok=True)
            procs.append(subprocess.Popen([sys.executable, __file__, '--reader', str(flag)], env=env))
        deadline = time.monotonic() + 60
        while not all((tmp / f'reader{k}').exists() for k in range(readers)):
            if time.monotonic() > deadline:
                raise SystemExit('world_publish: the reader processes did not come up in 60 s')
            time.sleep(0.05)
        out = subprocess.run([sys.executable, __file__, '--writer', str(readers), '--seconds', str(seconds)],
                             env=dict(env, RMW_FASTRTPS_PUBLICATION_MODE=mode), capture_output=True, text=True,
                             timeout=seconds + 90)
        if out.returncode != 0:
            raise SystemExit(f'world_publish: the writer failed:\n{out.stderr}')
        return json.loads(out.stdout.strip().splitlines()[-1])
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            p.wait(10)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--readers', default='0,1,3,5')
    parser.add_argument('--modes', default='SYNCHRONOUS,ASYNCHRONOUS')
    parser.add_argument('--reader', help=argparse.SUPPRESS)
    parser.add_argument('--writer', type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.reader:
        reader(args.reader)
        return
    if args.writer is not None:
        writer(args.writer, args.seconds)
        return
    import tempfile

    from reference import reference_loop

    print(f'reference loop (pure Python, bench/reference.py): {reference_loop() * 1e3:.0f} ms; '
          f'load average {" ".join(f"{v:.1f}" for v in os.getloadavg())}', flush=True)
    print(f'{"readers":>7} {"mode":<13} {"bytes":>6} {"thread CPU ms":>13} {"wall ms":>8} {"wall p95":>8} '
          f'{"other threads ms":>16} {"total ms":>8}', flush=True)
    with tempfile.TemporaryDirectory() as d:
        for readers in (int(r) for r in args.readers.split(',')):
            for mode in args.modes.split(','):
                r = run_case(readers, mode, args.seconds, Path(d))
                print(f'{r["readers"]:>7} {mode:<13} {r["bytes"]:>6} {r["thread_cpu_ms"]:>13.3f} {r["wall_ms"]:>8.3f} '
                      f'{r["wall_p95_ms"]:>8.3f} {r["other_threads_ms"]:>16.3f} '
                      f'{r["thread_cpu_ms"] + r["other_threads_ms"]:>8.3f}', flush=True)
    print(f'reference loop again: {reference_loop() * 1e3:.0f} ms')


if __name__ == '__main__':
    main()
