#!/usr/bin/env python3
"""Whole-graph latency: image capture → the motion command it causes, with 9 robots walking.

Starts ``scripts/run.sh --scenario nine`` (arena, camera, vision, planner,
supervisor, bt_bridge, gateway, dashboard: separate processes) on free ports,
sends the nine robots to goals across the arena (and again whenever one
arrives), and listens for ``--seconds`` to:

- ``/smart/world``: capture stamp, vision's processing time, frame number;
- ``/smart/robot_<id>/motion``: decision time (header.stamp) and arrival;
- ``/smart/robot_<id>/link``: when the bridge starts playing a command.

The supervisor writes one line per walking command decided on a world
(``--param supervisor:decision_log:=…``: robot, sequence, the world's frame
number and capture stamp, the decision stamp, which is the command's
header.stamp set just before ``publish()``). So each command is attributed to
the very world it was decided on, and the headline is exactly what issue 11
asks for: **capture stamp → the command being published** (target ≤ 25 ms
median, ≤ 50 ms p95). Also printed: capture → world received here, vision
time, capture → command received here, command → bridge playing, the share of
commands decided on the newest world, and frames processed per second with the
latency of the first and last third of the run (no backlog: they stay equal).

    source scripts/env.sh && python bench/system_latency.py [--seconds 60] [--fps 30]

The pieces (:func:`start_graph`, :class:`LatencyProbe`, :func:`latencies`) are
also used by ``bench/graph_cpu.py``, which adds each process's CPU.
"""

from __future__ import annotations

import argparse
import bisect
from dataclasses import dataclass, field
import math
import os
from pathlib import Path
import random
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from typing import Any

import yaml

ROOT = Path(__file__).resolve().parent.parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def pct(values: list[float], q: float) -> float:
    if not values:
        return float('nan')
    values = sorted(values)
    return values[min(len(values) - 1, round(q / 100 * (len(values) - 1)))]


def line(name: str, values_s: list[float]) -> str:
    ms = [v * 1000 for v in values_s]
    return f'  {name:<34} n={len(ms):>5}  median {pct(ms, 50):7.2f} ms  p95 {pct(ms, 95):7.2f} ms'


def private_domain() -> str:
    """A private DDS domain: other graphs on this machine (tests, colleagues' runs on domain 0)
    must neither see our 2.7 MB images nor feed us their worlds."""
    os.environ['ROS_DOMAIN_ID'] = os.environ.get('SMART_BENCH_DOMAIN_ID',
                                                 str(random.SystemRandom().randint(100, 200)))
    return os.environ['ROS_DOMAIN_ID']


def load_average() -> str:
    return ' '.join(f'{v:.2f}' for v in os.getloadavg())


@dataclass
class GraphRun:
    """One ``scripts/run.sh`` graph started by :func:`start_graph`."""

    popen: subprocess.Popen
    tmp: Path  # robots file, decision log, logs/
    ids: list[int]
    decision_log: Path
    arena_port: int
    output: list[str] = field(default_factory=list)

    @property
    def log_dir(self) -> Path:
        return self.tmp / 'logs'

    def stop(self) -> None:
        self.popen.send_signal(signal.SIGINT)
        try:
            self.popen.wait(30)
        except subprocess.TimeoutExpired:
            self.popen.kill()


def start_graph(scenario: str, robots_template: Path, fps: float, extra: list[str] | None = None,
                timeout: float = 180.0, arena: Path | None = None) -> GraphRun | None:
    """Start ``scripts/run.sh`` on free ports (serial ports too) and wait until it says it is up.

    None (with its output on stderr) when it exits or is not up within ``timeout``.
    """
    robots = yaml.safe_load(robots_template.read_text())
    for r in robots['robots']:
        r['serial_url'] = f'socket://127.0.0.1:{free_port()}'
    tmp = Path(f'/tmp/smart-bench-{time.time_ns()}')
    tmp.mkdir()
    robots_file = tmp / robots_template.name
    robots_file.write_text(yaml.safe_dump(robots))
    decision_log = tmp / 'decisions.csv'
    arena_port = free_port()
    cmd = [str(ROOT / 'scripts/run.sh'), '--scenario', scenario, '--robots', str(robots_file),
           '--arena-port', str(arena_port), '--gateway-port', str(free_port()),
           '--dashboard-port', str(free_port()), '--log-dir', str(tmp / 'logs'), '--camera-rate', str(fps),
           '--param', f'supervisor:decision_log:={decision_log}',
           *(['--arena', str(arena)] if arena else []), *(extra or [])]
    print('starting:', ' '.join(cmd), flush=True)
    popen = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                             start_new_session=True)
    run = GraphRun(popen, tmp, [r['id'] for r in robots['robots']], decision_log, arena_port)

    def pump() -> None:
        for ln in popen.stdout:
            run.output.append(ln)

    threading.Thread(target=pump, daemon=True).start()
    deadline = time.monotonic() + timeout
    while not any('SMART is up' in ln for ln in run.output):
        if popen.poll() is not None or time.monotonic() > deadline:
            print(''.join(run.output), file=sys.stderr)
            run.stop()
            return None
        time.sleep(0.2)
    return run


class LatencyProbe:
    """A node that listens to worlds, motion commands, links and diagnostics, and sends robots walking.

    Needs ``rclpy.init()`` first (in the graph's ROS_DOMAIN_ID).
    """

    def __init__(self, ids: list[int], size: tuple[float, float] = (2.0, 1.5)) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        import rclpy
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        from smart_msgs.msg import MotionCommand, RobotLink, TaskState, WorldState
        from smart_msgs.srv import MoveTo

        self._rclpy = rclpy
        self._move_to = MoveTo
        self.ids = ids
        self._size = size  # arena length, width (m): goals stay 0.2 m inside
        self.node = rclpy.create_node('smart_latency_bench')
        self.worlds: list[tuple[float, float, float, int]] = []  # (received, capture stamp, processing, frame)
        self.motions: list[tuple[float, float, int, int, int]] = []  # (received, decided, robot, seq, primitive)
        self.link_start: dict[tuple[int, int], float] = {}
        self.tasks: dict[str, Any] = {}
        self.poses: dict[int, tuple[float, float]] = {}
        self.stage_samples: dict[str, list[float]] = {}  # camera / vision stage medians, one per diagnostics message
        self.camera_published: list[tuple[float, int]] = []  # (received, the camera's published count)
        self.vision_values: dict[str, str] = {}  # the newest smart/vision diagnostics values
        self.repeats = 0
        self.measuring_from: float | None = None
        self._seen_commands: set[tuple[int, int]] = set()
        self._active: dict[int, str] = {}
        self._refused: dict[int, int] = {}
        self._rng = random.Random(1)
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        node = self.node
        node.create_subscription(WorldState, '/smart/world', self._on_world, reliable)
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 50)
        node.create_subscription(TaskState, '/smart/tasks', lambda m: self.tasks.__setitem__(m.task_id, m), reliable)
        for rid in ids:
            node.create_subscription(MotionCommand, f'/smart/robot_{rid}/motion', self._on_motion, reliable)
            node.create_subscription(RobotLink, f'/smart/robot_{rid}/link', self._on_link,
                                     QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                                                durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self._client = node.create_client(MoveTo, '/smart/move_to')

    def close(self) -> None:
        self.node.destroy_node()

    @staticmethod
    def _stamp(h) -> float:
        return h.stamp.sec + h.stamp.nanosec * 1e-9

    def _on_world(self, m) -> None:
        self.worlds.append((time.time(), self._stamp(m.header), m.processing_time, m.frame_number))
        for r in m.robots:
            if r.visible:
                self.poses[r.id] = (r.pose.x, r.pose.y)

    def _on_diag(self, m) -> None:
        if self.measuring_from is None:
            return
        for st in m.status:
            if st.name == 'smart/camera':
                # The frames vision can get: published on the topic, or handed to it in camera_vision.
                values = {kv.key: kv.value for kv in st.values}
                count = values.get('handed_to_vision', values.get('published', ''))
                if count.isdigit():
                    self.camera_published.append((time.time(), int(count)))
            if st.name == 'smart/vision':
                self.vision_values = {kv.key: kv.value for kv in st.values}
            if st.name in ('smart/camera', 'smart/vision'):
                for kv in st.values:
                    if kv.key.startswith('capture_to_') and kv.value:
                        self.stage_samples.setdefault(kv.key, []).append(float(kv.value))

    def _on_motion(self, m) -> None:
        # The supervisor republishes a playing walking command every keepalive_period (the bridge's
        # keep-alive) with the same sequence: a repeat, not a decision, so only the first one counts.
        key = (m.robot_id, m.sequence)
        if m.sequence and key in self._seen_commands:
            self.repeats += 1
            return
        self._seen_commands.add(key)
        self.motions.append((time.time(), self._stamp(m.header), m.robot_id, m.sequence, m.primitive))

    def _on_link(self, m) -> None:
        if m.busy and (m.robot_id, m.sequence) not in self.link_start:
            self.link_start[(m.robot_id, m.sequence)] = self._stamp(m.header)

    def _send(self, rid: int) -> None:
        # A goal near the robot (the nine-robot arena is crowded: far goals are often cut off).
        # A refused goal is retried with another direction next second, shorter each time
        # (down to 10 cm), so that every robot walks.
        px, py = self.poses.get(rid, (1.0, 0.75))
        shrink = 0.8 ** min(self._refused.get(rid, 0), 5)
        angle, dist = self._rng.uniform(-3.1416, 3.1416), self._rng.uniform(0.15, 0.3) * shrink + 0.1 * (1 - shrink)
        x = min(self._size[0] - 0.2, max(0.2, px + dist * math.cos(angle)))
        y = min(self._size[1] - 0.2, max(0.2, py + dist * math.sin(angle)))
        self._ask(rid, x, y)

    def _ask(self, rid: int, x: float, y: float) -> None:
        """Send robot ``rid`` a move_to; its answer marks it active (the task id) or counts a refusal."""
        fut = self._client.call_async(self._move_to.Request(robot_id=rid, x=x, y=y))

        def done(f, rid=rid) -> None:
            self._answered(rid)
            res = f.result()
            if res is not None and res.accepted:
                self._active[rid] = res.task_id
                self._refused[rid] = 0
            else:
                self._active.pop(rid, None)
                self._refused[rid] = self._refused.get(rid, 0) + 1

        fut.add_done_callback(done)

    def _answered(self, rid: int) -> None:
        """A move_to for ``rid`` was answered (before its answer is taken); for subclasses."""

    def run(self, seconds: float, walk: bool = True, walk_timeout: float = 90.0, settle: float = 5.0,
            on_start=None) -> float:
        """Spin; measure for ``seconds`` once every robot walks (``walk``) or after ``settle`` s (idle).

        Walking keeps every robot busy with goals near it. ``on_start()`` is called when the
        measurement starts. Returns the wall time it started at.
        """
        if walk:
            self._client.wait_for_service(timeout_sec=30)
        t_start = time.monotonic()
        next_check = 0.0
        while True:
            self._rclpy.spin_once(self.node, timeout_sec=0.01)
            now = time.monotonic()
            if now > next_check:
                next_check = now + 1.0
                if walk:
                    for rid in self.ids:
                        tid = self._active.get(rid)
                        if tid is None or (tid in self.tasks and self.tasks[tid].state in (2, 3, 4)):
                            self._active[rid] = 'pending'
                            self._send(rid)
                walking = {m[2] for m in self.motions if m[4] != 0 and m[0] > time.time() - 10}
                ready = (len(walking) >= len(self.ids) or now - t_start > walk_timeout) if walk \
                    else now - t_start > settle
                if self.measuring_from is None and ready:
                    self.measuring_from = time.time()
                    if on_start is not None:
                        on_start()
                    print(f'{len(walking)} robots walking; measuring for {seconds:.0f} s', flush=True)
            if self.measuring_from is not None and time.time() - self.measuring_from > seconds:
                return self.measuring_from


def latencies(probe: LatencyProbe, decision_log: Path) -> dict[str, Any]:
    """The latency figures of the measurement window (``probe.measuring_from`` on), lists in seconds."""
    t0 = probe.measuring_from
    worlds = probe.worlds
    w = [x for x in worlds if x[0] >= t0]
    ms = [x for x in probe.motions if x[0] >= t0 and x[4] != 0]
    rx_times = [x[0] for x in worlds]
    # (robot, sequence) -> (world frame, capture stamp, decision stamp), from the supervisor
    decided_on: dict[tuple[int, int], tuple[int, float, float]] = {}
    rows = decision_log.read_text().splitlines()[1:] if decision_log.exists() else []
    for row in rows:
        rid_s, seq_s, _prim, _steps, frame_s, cap_s, dec_s = row.split(',')
        decided_on[(int(rid_s), int(seq_s))] = (int(frame_s), float(cap_s), float(dec_s))
    out: dict[str, Any] = {
        'worlds': w, 'cap_to_world': [x[0] - x[1] for x in w], 'vision': [x[2] for x in w],
        'cap_to_published': [], 'cap_to_rx': [], 'published_to_rx': [], 'to_bridge': [],
        'on_newest': 0, 'unattributed': 0, 'walked': sorted({x[2] for x in ms}), 'commands': len(ms)}
    for rx, decided, rid, seq, _prim in ms:
        src = decided_on.get((rid, seq))
        if src is None:  # e.g. a free ride (no world): not a reaction to an image
            out['unattributed'] += 1
            continue
        frame, cap, dec = src
        out['cap_to_published'].append(dec - cap)
        out['cap_to_rx'].append(rx - cap)
        out['published_to_rx'].append(rx - decided)
        i = bisect.bisect_right(rx_times, decided) - 1
        if i >= 0 and worlds[i][3] <= frame:
            out['on_newest'] += 1  # no newer world had reached this process when the command was decided
        if (rid, seq) in probe.link_start:
            out['to_bridge'].append(probe.link_start[(rid, seq)] - decided)
    out['duration'] = w[-1][0] - w[0][0] if len(w) > 1 else float('nan')
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--seconds', type=float, default=60.0, help='measurement time once all robots walk')
    ap.add_argument('--scenario', default='nine')
    ap.add_argument('--fps', type=float, default=30.0, help='camera rate')
    ap.add_argument('--walk-timeout', type=float, default=90.0,
                    help='s to wait for every robot to walk before measuring anyway')
    args = ap.parse_args()

    domain = private_domain()
    print(f'load average at start: {load_average()} (ROS_DOMAIN_ID {domain})', flush=True)
    import rclpy

    run = start_graph(args.scenario, ROOT / 'src/smart_sim/scenarios/robots9.yaml', args.fps)
    if run is None:
        return 1
    print(''.join(run.output), flush=True)
    rclpy.init()
    probe = LatencyProbe(run.ids)
    try:
        probe.run(args.seconds, walk=True, walk_timeout=args.walk_timeout)
        r = latencies(probe, run.decision_log)
    finally:
        probe.close()
        rclpy.shutdown()
        run.stop()
    w, cap_to_world = r['worlds'], r['cap_to_world']
    frames = [x[3] for x in w]
    duration = r['duration']
    third = max(1, len(cap_to_world) // 3)
    ids = run.ids
    print(f'\n=== {args.scenario}: {len(ids)} robots, camera {args.fps:g} fps, 1280x720, {args.seconds:.0f} s ===')
    print(f'  frames processed: {len(w)} in {duration:.1f} s = {len(w) / duration:.1f} /s '
          f'(frame numbers {frames[0]}..{frames[-1]}: {frames[-1] - frames[0] + 1} captured)')
    print(f'  backlog check: capture->world median first third {pct(cap_to_world[:third], 50) * 1000:.1f} ms, '
          f'last third {pct(cap_to_world[-third:], 50) * 1000:.1f} ms')
    for key, label in (('capture_to_read_ms', 'capture -> camera has the frame'),
                       ('capture_to_published_ms', 'capture -> camera published'),
                       ('capture_to_image_taken_ms', 'capture -> vision has the image')):
        vals = probe.stage_samples.get(key, [])
        print(f'  {label:<34} (median of {len(vals)} per-second medians) {pct(vals, 50):7.2f} ms')
    print(line('capture -> /smart/world received', cap_to_world))
    print(line('  of which vision processing', r['vision']))
    print(line('CAPTURE -> MOTION COMMAND PUBLISHED', r['cap_to_published']))
    print(line('  capture -> command received here', r['cap_to_rx']))
    print(line('  published -> received here', r['published_to_rx']))
    print(line('decision -> bridge playing', r['to_bridge']))
    print(f'  decided on the newest world received here: {r["on_newest"]} of {len(r["cap_to_published"])} '
          f'(the others: a newer world was already on its way to the supervisor)')
    print(f'  walking commands measured: {r["commands"]} for {len(r["walked"])} of {len(ids)} robots {r["walked"]} '
          f'({probe.repeats} keep-alive repeats of a sequence not counted; {r["unattributed"]} not decided on a world)')
    print(f'  load average at end: {load_average()}')
    sup = [ln for ln in (run.log_dir / 'supervisor.log').read_text().splitlines() if 'decision latency' in ln]
    if sup:
        print('  supervisor\'s own count:', re.sub(r'^.*?decision latency', 'decision latency', sup[-1]))
    return 0


if __name__ == '__main__':
    sys.exit(main())
