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
"""

from __future__ import annotations

import argparse
import bisect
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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--seconds', type=float, default=60.0, help='measurement time once all robots walk')
    ap.add_argument('--scenario', default='nine')
    ap.add_argument('--fps', type=float, default=30.0, help='camera rate')
    ap.add_argument('--walk-timeout', type=float, default=90.0,
                    help='s to wait for every robot to walk before measuring anyway')
    args = ap.parse_args()

    # A private DDS domain: other graphs on this machine (tests, colleagues' runs on domain 0)
    # must neither see our 2.7 MB images nor feed us their worlds.
    os.environ['ROS_DOMAIN_ID'] = os.environ.get('SMART_BENCH_DOMAIN_ID', str(random.SystemRandom().randint(100, 200)))
    print(f'load average at start: {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f} '
          f'(ROS_DOMAIN_ID {os.environ["ROS_DOMAIN_ID"]})', flush=True)

    from diagnostic_msgs.msg import DiagnosticArray
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from smart_msgs.msg import MotionCommand, RobotLink, TaskState, WorldState
    from smart_msgs.srv import MoveTo

    robots = yaml.safe_load((ROOT / 'src/smart_sim/scenarios/robots9.yaml').read_text())
    for r in robots['robots']:
        r['serial_url'] = f'socket://127.0.0.1:{free_port()}'
    tmp = Path(f'/tmp/smart-bench-{time.time_ns()}')
    tmp.mkdir()
    robots_file = tmp / 'robots9.yaml'
    robots_file.write_text(yaml.safe_dump(robots))
    ids = [r['id'] for r in robots['robots']]
    decision_log = tmp / 'decisions.csv'
    cmd = [str(ROOT / 'scripts/run.sh'), '--scenario', args.scenario, '--robots', str(robots_file),
           '--arena-port', str(free_port()), '--gateway-port', str(free_port()),
           '--dashboard-port', str(free_port()), '--log-dir', str(tmp / 'logs'), '--camera-rate', str(args.fps),
           '--param', f'supervisor:decision_log:={decision_log}']
    print('starting:', ' '.join(cmd), flush=True)
    run = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    out_lines: list[str] = []

    def pump() -> None:
        for ln in run.stdout:
            out_lines.append(ln)

    threading.Thread(target=pump, daemon=True).start()
    deadline = time.monotonic() + 180
    while not any('SMART is up' in ln for ln in out_lines):
        if run.poll() is not None or time.monotonic() > deadline:
            print(''.join(out_lines), file=sys.stderr)
            return 1
        time.sleep(0.2)
    print(''.join(out_lines), flush=True)

    rclpy.init()
    node = rclpy.create_node('smart_latency_bench')
    worlds: list[tuple[float, float, float, int]] = []  # (received, capture stamp, processing, frame)
    motions: list[tuple[float, float, int, int, int]] = []  # (received, decided, robot, seq, primitive)
    link_start: dict[tuple[int, int], float] = {}
    tasks: dict[str, TaskState] = {}
    poses: dict[int, tuple[float, float]] = {}

    def stamp(h) -> float:
        return h.stamp.sec + h.stamp.nanosec * 1e-9

    def on_world(m: WorldState) -> None:
        worlds.append((time.time(), stamp(m.header), m.processing_time, m.frame_number))
        for r in m.robots:
            if r.visible:
                poses[r.id] = (r.pose.x, r.pose.y)

    stage_samples: dict[str, list[float]] = {}  # camera / vision stage medians, one per diagnostics message

    def on_diag(m: DiagnosticArray) -> None:
        if measuring_from is None:
            return
        for st in m.status:
            if st.name in ('smart/camera', 'smart/vision'):
                for kv in st.values:
                    if kv.key.startswith('capture_to_') and kv.value:
                        stage_samples.setdefault(kv.key, []).append(float(kv.value))

    seen_commands: set[tuple[int, int]] = set()
    repeats = [0]

    def on_motion(m: MotionCommand) -> None:
        # The supervisor republishes a playing walking command every keepalive_period (the bridge's
        # keep-alive) with the same sequence: a repeat, not a decision, so only the first one counts.
        key = (m.robot_id, m.sequence)
        if m.sequence and key in seen_commands:
            repeats[0] += 1
            return
        seen_commands.add(key)
        motions.append((time.time(), stamp(m.header), m.robot_id, m.sequence, m.primitive))

    def on_link(m: RobotLink) -> None:
        if m.busy and (m.robot_id, m.sequence) not in link_start:
            link_start[(m.robot_id, m.sequence)] = stamp(m.header)

    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(WorldState, '/smart/world', on_world, reliable)
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 50)
    node.create_subscription(TaskState, '/smart/tasks', lambda m: tasks.__setitem__(m.task_id, m), reliable)
    for rid in ids:
        node.create_subscription(MotionCommand, f'/smart/robot_{rid}/motion', on_motion, reliable)
        node.create_subscription(RobotLink, f'/smart/robot_{rid}/link', on_link,
                                 QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                                            durability=DurabilityPolicy.TRANSIENT_LOCAL))
    client = node.create_client(MoveTo, '/smart/move_to')
    client.wait_for_service(timeout_sec=30)
    rng = random.Random(1)
    measuring_from = None
    active: dict[int, str] = {}

    refused: dict[int, int] = {}

    def send(rid: int) -> None:
        # A goal near the robot (the nine-robot arena is crowded: far goals are often cut off).
        # A refused goal is retried with another direction next second, shorter each time
        # (down to 10 cm), so that every robot walks.
        px, py = poses.get(rid, (1.0, 0.75))
        shrink = 0.8 ** min(refused.get(rid, 0), 5)
        angle, dist = rng.uniform(-3.1416, 3.1416), rng.uniform(0.15, 0.3) * shrink + 0.1 * (1 - shrink)
        x = min(1.8, max(0.2, px + dist * math.cos(angle)))
        y = min(1.3, max(0.2, py + dist * math.sin(angle)))
        fut = client.call_async(MoveTo.Request(robot_id=rid, x=x, y=y))

        def done(f, rid=rid) -> None:
            res = f.result()
            if res is not None and res.accepted:
                active[rid] = res.task_id
                refused[rid] = 0
            else:
                active.pop(rid, None)
                refused[rid] = refused.get(rid, 0) + 1

        fut.add_done_callback(done)

    t_start = time.monotonic()
    next_check = 0.0
    while True:
        rclpy.spin_once(node, timeout_sec=0.01)
        now = time.monotonic()
        if now > next_check:
            next_check = now + 1.0
            for rid in ids:
                tid = active.get(rid)
                if tid is None or (tid in tasks and tasks[tid].state in (2, 3, 4)):
                    active[rid] = 'pending'
                    send(rid)
            walking = {m[2] for m in motions if m[4] != 0 and m[0] > time.time() - 10}
            if measuring_from is None and (len(walking) >= len(ids) or now - t_start > args.walk_timeout):
                measuring_from = time.time()
                print(f'{len(walking)} robots walking; measuring for {args.seconds:.0f} s', flush=True)
        if measuring_from is not None and time.time() - measuring_from > args.seconds:
            break

    t0 = measuring_from
    w = [x for x in worlds if x[0] >= t0]
    ms = [x for x in motions if x[0] >= t0 and x[4] != 0]
    rx_times = [x[0] for x in worlds]
    cap_to_world = [x[0] - x[1] for x in w]
    vision = [x[2] for x in w]
    # (robot, sequence) -> (world frame, capture stamp, decision stamp), from the supervisor
    decided_on: dict[tuple[int, int], tuple[int, float, float]] = {}
    for row in decision_log.read_text().splitlines()[1:]:
        rid_s, seq_s, _prim, _steps, frame_s, cap_s, dec_s = row.split(',')
        decided_on[(int(rid_s), int(seq_s))] = (int(frame_s), float(cap_s), float(dec_s))
    cap_to_published, cap_to_rx, published_to_rx, to_bridge = [], [], [], []
    on_newest, unattributed = 0, 0
    for rx, decided, rid, seq, _prim in ms:
        src = decided_on.get((rid, seq))
        if src is None:  # e.g. a free ride (no world): not a reaction to an image
            unattributed += 1
            continue
        frame, cap, dec = src
        cap_to_published.append(dec - cap)
        cap_to_rx.append(rx - cap)
        published_to_rx.append(rx - decided)
        i = bisect.bisect_right(rx_times, decided) - 1
        if i >= 0 and worlds[i][3] <= frame:
            on_newest += 1  # no newer world had reached this process when the command was decided
        if (rid, seq) in link_start:
            to_bridge.append(link_start[(rid, seq)] - decided)
    walked = sorted({x[2] for x in ms})
    frames = [x[3] for x in w]
    duration = w[-1][0] - w[0][0] if len(w) > 1 else float('nan')
    third = max(1, len(cap_to_world) // 3)

    print(f'\n=== {args.scenario}: {len(ids)} robots, camera {args.fps:g} fps, 1280x720, {args.seconds:.0f} s ===')
    print(f'  frames processed: {len(w)} in {duration:.1f} s = {len(w) / duration:.1f} /s '
          f'(frame numbers {frames[0]}..{frames[-1]}: {frames[-1] - frames[0] + 1} captured)')
    print(f'  backlog check: capture->world median first third {pct(cap_to_world[:third], 50) * 1000:.1f} ms, '
          f'last third {pct(cap_to_world[-third:], 50) * 1000:.1f} ms')
    for key, label in (('capture_to_read_ms', 'capture -> camera has the frame'),
                       ('capture_to_published_ms', 'capture -> camera published'),
                       ('capture_to_image_taken_ms', 'capture -> vision has the image')):
        vals = stage_samples.get(key, [])
        print(f'  {label:<34} (median of {len(vals)} per-second medians) {pct(vals, 50):7.2f} ms')
    print(line('capture -> /smart/world received', cap_to_world))
    print(line('  of which vision processing', vision))
    print(line('CAPTURE -> MOTION COMMAND PUBLISHED', cap_to_published))
    print(line('  capture -> command received here', cap_to_rx))
    print(line('  published -> received here', published_to_rx))
    print(line('decision -> bridge playing', to_bridge))
    print(f'  decided on the newest world received here: {on_newest} of {len(cap_to_published)} '
          f'(the others: a newer world was already on its way to the supervisor)')
    print(f'  walking commands measured: {len(ms)} for {len(walked)} of {len(ids)} robots {walked} '
          f'({repeats[0]} keep-alive repeats of a sequence not counted; {unattributed} not decided on a world)')
    print(f'  load average at end: {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}')
    sup = [ln for ln in (tmp / 'logs' / 'supervisor.log').read_text().splitlines() if 'decision latency' in ln]
    if sup:
        print('  supervisor\'s own count:', re.sub(r'^.*?decision latency', 'decision latency', sup[-1]))

    node.destroy_node()
    rclpy.shutdown()
    run.send_signal(signal.SIGINT)
    try:
        run.wait(30)
    except subprocess.TimeoutExpired:
        run.kill()
    return 0


if __name__ == '__main__':
    sys.exit(main())
