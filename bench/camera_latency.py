"""Capture → /smart/world latency with the camera and vision nodes in separate processes.

For each DDS setting (the shipped config/fastdds.xml, Fast DDS defaults, and
candidates) this starts ``vision`` and ``camera`` (folder source of synthetic
1280×720 BMP frames of 9 robots and 6 obstacles, at --fps) on a private ROS
domain, and a probe process that subscribes to /smart/world and records
``receive time − header.stamp`` (the camera's capture stamp) per frame.

    source scripts/env.sh && python bench/camera_latency.py [--seconds 10] [--fps 30]

Prints median / p95 latency, the vision step time, and frames received, per setting.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
from pathlib import Path
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'src' / 'smart_vision' / 'test'))

CANDIDATES = {
    # Only shared memory (no UDP): fragments as large as the SHM message size.
    'shm_only': """<?xml version="1.0" encoding="UTF-8"?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors><transport_descriptor><transport_id>shm</transport_id><type>SHM</type>
    <segment_size>33554432</segment_size><maxMessageSize>8388608</maxMessageSize></transport_descriptor>
  </transport_descriptors>
  <participant profile_name="p" is_default_profile="true"><rtps>
    <useBuiltinTransports>false</useBuiltinTransports>
    <userTransports><transport_id>shm</transport_id></userTransports></rtps></participant>
</profiles>
""",
    # UDP only (what large messages fall back to when they do not fit the default 0.5 MB SHM segment).
    'udp_only': """<?xml version="1.0" encoding="UTF-8"?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors><transport_descriptor><transport_id>udp</transport_id><type>UDPv4</type>
    </transport_descriptor></transport_descriptors>
  <participant profile_name="p" is_default_profile="true"><rtps>
    <useBuiltinTransports>false</useBuiltinTransports>
    <userTransports><transport_id>udp</transport_id></userTransports></rtps></participant>
</profiles>
""",
}

ROBOTS_YAML = 'robots:\n' + ''.join(
    f'  - {{id: {i}, kind: robot4l, marker_id: {i}, serial_url: "socket://127.0.0.1:{17000 + i}", baud: 9600, '
    f'protocol: pololu}}\n'
    for i in range(1, 10)
)


def probe(seconds: float, warmup: float) -> None:
    """Child mode: subscribe to /smart/world and print one JSON line of samples."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from smart_common import topics
    from smart_msgs.msg import WorldState

    rclpy.init()
    node = rclpy.create_node('latency_probe')
    lat: list[float] = []
    proc: list[float] = []
    start = [None]

    def callback(msg: WorldState) -> None:
        now = time.time()
        if msg.stale or msg.frame_number == 0:
            return
        if start[0] is None:
            start[0] = now
        if now - start[0] < warmup:
            return
        lat.append(now - (msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9))
        proc.append(msg.processing_time)

    node.create_subscription(WorldState, topics.WORLD, callback, QoSProfile(depth=1,
                             reliability=ReliabilityPolicy.RELIABLE))
    deadline = time.monotonic() + seconds + warmup + 30.0
    while time.monotonic() < deadline and (start[0] is None or time.time() - start[0] < seconds + warmup):
        rclpy.spin_once(node, timeout_sec=0.05)
    print(json.dumps({'latency': lat, 'processing': proc}), flush=True)
    node.destroy_node()
    rclpy.shutdown()


def pct(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, round(q * (len(s) - 1)))] if s else float('nan')


def run_setting(name: str, profile: Path | None, frames: str, robots: Path, tmp: Path, args) -> dict:
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(random.SystemRandom().randint(100, 200))
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)
    if profile is not None:
        env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(profile)
    procs = []
    try:
        for argv in (
            ['vision', '--ros-args', '-p', f'robots_file:={robots}', '-p', f'calibration_file:={tmp / "cal.yaml"}'],
            ['camera', '--ros-args', '-p', f'source:={frames}', '-p', f'rate:={args.fps}'],
        ):
            exe = shutil.which(argv[0])
            if exe is None:
                raise SystemExit(f'{argv[0]} is not on PATH: source scripts/env.sh (and run scripts/setup.sh)')
            procs.append(subprocess.Popen([exe, *argv[1:]], env=env, stdout=subprocess.DEVNULL,
                                          stderr=subprocess.DEVNULL, start_new_session=True))
        out = subprocess.run([sys.executable, __file__, '--probe', '--seconds', str(args.seconds)], env=env,
                             capture_output=True, text=True, timeout=args.seconds + 90)
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGINT)
        for p in procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith('{')]
    data = json.loads(lines[-1]) if lines else {'latency': [], 'processing': []}
    return {'name': name, **data}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--fps', type=float, default=30.0)
    parser.add_argument('--settings', default='shipped,default,shm_only,udp_only')
    parser.add_argument('--source', choices=('folder', 'arena'), default='folder')
    parser.add_argument('--probe', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.probe:
        probe(args.seconds, warmup=2.0)
        return
    import cv2
    from vision_scene import Renderer, nine_robot_scene

    with tempfile.TemporaryDirectory(prefix='smart-latency-') as d:
        tmp = Path(d)
        frames = tmp / 'frames'
        frames.mkdir()
        for k in range(10):
            scene = nine_robot_scene(0.08, 0.12, 0.08, noise=3.0, seed=k)
            for r in scene.robots:
                r.x += 0.003 * k
            cv2.imwrite(str(frames / f'{k:03d}.bmp'), Renderer(scene).render())
        robots = tmp / 'robots9.yaml'
        robots.write_text(ROBOTS_YAML)
        with contextlib.ExitStack() as stack:
            source = str(frames)
            if args.source == 'arena':
                sys.path.insert(0, str(Path(__file__).resolve().parent))
                from vision_arena import SCENARIOS, arena_with_free_ports

                arena, robots = stack.enter_context(arena_with_free_ports(
                    'nine', SCENARIOS / 'robots9.yaml', tmp / 'robots9-arena.yaml', ['--fps', str(args.fps)]))
                source = f'{arena.base}/snapshot.bmp'
            report(args, source, robots, tmp)


def report(args, source: str, robots: Path, tmp: Path) -> None:
    """Run every setting against one source and print a table."""
    print(f'capture -> /smart/world latency, {args.fps:g} fps, 1280x720 bgr8, {args.seconds:g} s per setting, '
          f'source {args.source}')
    print(f'{"setting":<10} {"frames":>6} {"median ms":>10} {"p95 ms":>8} {"vision ms":>10} {"rest ms":>8}')
    for name in args.settings.split(','):
        if name == 'shipped':
            profile = ROOT / 'config' / 'fastdds.xml'
        elif name == 'default':
            profile = None
        else:
            profile = tmp / f'{name}.xml'
            profile.write_text(CANDIDATES[name])
        r = run_setting(name, profile, source, robots, tmp, args)
        lat, proc = r['latency'], r['processing']
        med, p95, vis = pct(lat, 0.5) * 1e3, pct(lat, 0.95) * 1e3, pct(proc, 0.5) * 1e3
        print(f'{name:<10} {len(lat):>6} {med:>10.1f} {p95:>8.1f} {vis:>10.1f} {med - vis:>8.1f}', flush=True)


if __name__ == '__main__':
    main()
