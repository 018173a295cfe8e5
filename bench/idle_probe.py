#!/usr/bin/env python3
"""Idle CPU of one node, beside the floor any ``/smart/world`` subscriber pays: pieces for the benches.

- :func:`cpu_seconds` of a process (utime + stime, ``/proc/<pid>/stat``);
- :class:`WorldPublisher`: ``/smart/world`` at 30 Hz from a thread of the bench, the same
  world every time but for the stamp and the frame number (an idle arena, as vision sees it);
- :func:`start_bare_subscriber`: a process that only subscribes to ``/smart/world`` (raw, as
  the dashboard and the gateway do) and spins: the same-run reference, the CPU a node cannot
  go under while it takes every world;
- :func:`cpu_percent` of several processes over one window (the same seconds for each).

Run alone it is the bare subscriber (``python bench/idle_probe.py --subscriber``).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import subprocess
import sys
import threading
import time

ROOT = Path(__file__).resolve().parent.parent


def cpu_seconds(pid: int) -> float:
    """utime + stime of process ``pid`` (its threads included), seconds."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def cpu_percent(pids: dict[str, int], seconds: float) -> dict[str, float]:
    """CPU of each process over the same ``seconds``, in % of one core."""
    c0 = {name: cpu_seconds(pid) for name, pid in pids.items()}
    t0 = time.monotonic()
    time.sleep(seconds)
    wall = time.monotonic() - t0
    return {name: 100.0 * (cpu_seconds(pid) - c0[name]) / wall for name, pid in pids.items()}


class WorldPublisher:
    """``/smart/world`` at ``rate`` Hz (reliable, depth 1) from a thread: robots standing still."""

    def __init__(self, robots: dict[int, tuple[float, float, float]], rate: float = 30.0) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        from smart_common import topics
        from smart_msgs.msg import WorldState

        self._robots = robots
        self._period = 1.0 / rate
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('idle_probe_world', context=self.context)
        self.pub = self.node.create_publisher(WorldState, topics.WORLD,
                                              QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
        self.sent = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='idle-probe-world', daemon=True)
        self._thread.start()

    def _message(self, frame: int):
        from smart_msgs.msg import RobotState, WorldState

        msg = WorldState()
        now = time.time()
        msg.header.stamp.sec, msg.header.stamp.nanosec = int(now), int((now % 1) * 1e9)
        msg.header.frame_id = 'arena'
        msg.arena_length, msg.arena_width, msg.frame_number = 2.0, 1.5, frame
        for rid, (x, y, theta) in sorted(self._robots.items()):
            r = RobotState(id=rid, marker_id=rid, visible=True)
            r.pose.x, r.pose.y, r.pose.theta = x, y, theta
            r.last_seen = msg.header.stamp
            msg.robots.append(r)
        return msg

    def _run(self) -> None:
        next_t = time.monotonic()
        while not self._stop.is_set():
            self.sent += 1
            self.pub.publish(self._message(self.sent))
            next_t += self._period
            self._stop.wait(max(0.0, next_t - time.monotonic()))

    def close(self) -> None:
        import rclpy

        self._stop.set()
        self._thread.join(5)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def start_bare_subscriber(env: dict[str, str] | None = None) -> subprocess.Popen:
    """This file as a process that only takes every ``/smart/world`` (raw) and spins; ready when it printed."""
    proc = subprocess.Popen([sys.executable, __file__, '--subscriber'], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    line = proc.stdout.readline() if proc.stdout is not None else ''
    if 'subscribed' not in line:
        proc.kill()
        raise RuntimeError(f'the bare subscriber did not start: {line!r}')
    return proc


def stop_process(proc: subprocess.Popen, timeout: float = 10.0) -> None:
    """SIGINT to its process group, SIGKILL if it is still there after ``timeout``."""
    import signal

    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout)


def _subscriber_main() -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from smart_common import topics
    from smart_msgs.msg import WorldState

    rclpy.init()
    node = rclpy.create_node('idle_probe_subscriber')
    count = [0]

    def taken(_data: bytes) -> None:
        count[0] += 1

    node.create_subscription(WorldState, topics.WORLD, taken,
                             QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE), raw=True)
    sys.stdout.write('subscribed\n')
    sys.stdout.flush()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--subscriber', action='store_true', help='run as the bare /smart/world subscriber')
    if ap.parse_args().subscriber:
        raise SystemExit(_subscriber_main())
    ap.error('this file is a helper of bench/gateway_bench.py and bench/dashboard_latency.py (or --subscriber)')
