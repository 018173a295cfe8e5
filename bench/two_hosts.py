#!/usr/bin/env python3
"""Two hosts: what JPEG costs and saves, and what crosses a camera-host / control-host link.

    source scripts/env.sh && python bench/two_hosts.py [--frames 30] [--seconds 20] [--no-hosts]

1. JPEG (no root needed): on simulated-arena frames (1280x720, scenario example2,
   noise 3 + blur 0.7), robots placed anew each frame: per quality, the encoded
   bytes per frame, encoding and decoding time (one core), and vision's position
   error against the arena's ground truth (median, p95) and detection rate, next
   to the raw image. Reference: ArUco detection alone on one full frame.
2. Two hosts (root: two network namespaces joined by a veth pair,
   test/two_hosts_net.py), four layouts, each with robot 1 walking for
   ``--seconds``: (0) the whole graph on one host, the baseline; (a)
   ``--role camera-host`` / ``--role control-host`` (the image stays on the
   camera host, the world crosses); (b) vision on the control host reading
   the raw image across the link; (c) the same with
   ``--image-transport compressed``. For each: capture -> motion command
   published (the supervisor's decision log; one machine, one clock), bytes per
   second on the link each way (the veth counters), and per topic the messages
   and bytes per second one subscriber receives. With ``tc netem`` in the kernel
   every layout runs over a 20 ms / 1 % loss link; without it on a plain link
   (said so).
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
import random
import statistics
import subprocess
import sys
import tempfile
import time

import cv2

ROOT = Path(__file__).resolve().parent.parent
for sub in ('src/smart_vision', 'src/smart_common', 'src/smart_bt_bridge', 'bench', 'test', 'scripts'):
    sys.path.insert(0, str(ROOT / sub))

from reference import aruco_times  # noqa: E402
from vision_arena import SCENARIOS, arena_with_free_ports  # noqa: E402

from smart_common.arena import load_arena  # noqa: E402
from smart_vision.pipeline import VisionPipeline  # noqa: E402
from smart_vision.robots import load_robot_infos  # noqa: E402

QUALITIES = (95, 80, 60, 40)
RUN_SH = ROOT / 'scripts' / 'run.sh'


def pct(values: list[float], q: float) -> float:
    if not values:
        return math.nan
    values = sorted(values)
    return values[min(len(values) - 1, round(q / 100 * (len(values) - 1)))]


# ------------------------------------------------------------------ 1. JPEG
def jpeg_bench(frames: int, tmp: Path) -> None:
    cv2.setNumThreads(1)
    rng = random.Random(3)
    arena_cfg = load_arena(ROOT / 'config' / 'arena.yaml')
    kinds = ['raw', *QUALITIES]
    stats = {k: {'bytes': [], 'enc': [], 'dec': [], 'pos': [], 'seen': 0, 'frames': 0} for k in kinds}
    src = (SCENARIOS / '../../../config/robots.yaml').resolve()
    with arena_with_free_ports('example2', src, tmp / 'robots.yaml', ['--noise', '3', '--blur', '0.7']) as \
            (arena, robots):
        infos = load_robot_infos(robots)
        pipes = {k: VisionPipeline(arena_cfg, infos) for k in kinds}
        home = {r['id']: r for r in arena.state()['robots']}
        first = None
        for n in range(frames):
            if n:
                for rid, r in home.items():
                    arena.post('/place', {'robot': rid, 'x': r['x'] + rng.uniform(-0.05, 0.05),
                                          'y': r['y'] + rng.uniform(-0.05, 0.05),
                                          'theta': rng.uniform(-math.pi, math.pi)})
            image = arena.frame(after=time.time() + 0.04)
            first = image if first is None else first
            truth = {r['id']: r for r in arena.state()['robots']}
            for k in kinds:
                s = stats[k]
                if k == 'raw':
                    img = image
                    s['bytes'].append(image.size)
                else:
                    t0 = time.perf_counter()
                    _ok, buf = cv2.imencode('.jpg', image, (cv2.IMWRITE_JPEG_QUALITY, k))
                    t1 = time.perf_counter()
                    img = cv2.imdecode(buf, cv2.IMREAD_COLOR)
                    t2 = time.perf_counter()
                    s['bytes'].append(len(buf))
                    s['enc'].append(t1 - t0)
                    s['dec'].append(t2 - t1)
                res = pipes[k].process(img, n / 30)
                for obs in res.robots:
                    s['frames'] += 1
                    if obs.visible:
                        s['seen'] += 1
                        t = truth[obs.info.id]
                        s['pos'].append(math.hypot(obs.x - t['x'], obs.y - t['y']))
    _, ref = aruco_times([cv2.cvtColor(first, cv2.COLOR_BGR2GRAY)], 10)  # wall time, as before
    print(f'\n=== 1. JPEG on {frames} arena frames 1280x720 (example2, noise 3, blur 0.7; one core) ===')
    print(f'  reference: ArUco detectMarkers alone on one full frame: {statistics.median(ref) * 1000:.1f} ms')
    print(f'  {"image":<8} {"bytes/frame":>12} {"MB/s at 30 fps":>15} {"encode ms":>10} {"decode ms":>10} '
          f'{"pos med mm":>11} {"pos p95 mm":>11} {"detected %":>11}')
    for k in kinds:
        s = stats[k]
        size = statistics.median(s['bytes'])
        enc = f'{statistics.median(s["enc"]) * 1000:.1f}' if s['enc'] else '-'
        dec = f'{statistics.median(s["dec"]) * 1000:.1f}' if s['dec'] else '-'
        name = 'raw bgr8' if k == 'raw' else f'jpeg q{k}'
        print(f'  {name:<8} {size:>12.0f} {size * 30 / 1e6:>15.2f} {enc:>10} {dec:>10} '
              f'{pct(s["pos"], 50) * 1000:>11.2f} {pct(s["pos"], 95) * 1000:>11.2f} '
              f'{100 * s["seen"] / max(1, s["frames"]):>11.1f}', flush=True)


# ------------------------------------------------------------------ 2. two hosts
LAYOUTS = {
    '0) baseline: every part on the camera host (one host, shared memory)': (['--role', 'all'], None),
    'a) roles: image on the camera host, world across': (['--role', 'camera-host'], ['--role', 'control-host']),
    'b) vision on the control host, raw image across': (['--only', 'arena,camera'], ['--except', 'arena,camera']),
    'c) vision on the control host, JPEG q80 across': (['--only', 'arena,camera', '--image-transport', 'compressed'],
                                                       ['--except', 'arena,camera', '--image-transport',
                                                        'compressed']),
}
CONTROL_TOPICS = ['/smart/world', '/smart/map', '/smart/costmap', '/diagnostics', '/smart/tasks',
                  '/smart/robot_1/motion', '/smart/robot_1/link']
IMAGE_TOPICS = ['/smart/camera/image_raw', '/smart/camera/image_raw/compressed']


def two_hosts_bench(seconds: float, tmp: Path, use_netem: bool, layouts: str) -> None:
    from smart_graph import Graph, Part
    from two_hosts_net import NetemUnavailable, NetnsUnavailable, TwoHosts

    print(f'\n=== 2. two hosts (network namespaces, veth), robot 1 walking, {seconds:.0f} s per layout ===')
    for title, (cam_args, ctl_args) in LAYOUTS.items():
        if title[0] not in layouts:
            continue
        try:
            net = TwoHosts()
        except NetnsUnavailable as err:
            print(f'  skipped: {err}')
            return
        graph = Graph(tmp / f'logs-{title[0]}', env={**os.environ, 'ROS_DOMAIN_ID': str(90 + ord(title[0]) % 10)})
        try:
            print(f'\n  {title}', flush=True)
            one_layout(net, graph, tmp, title[0], cam_args, ctl_args, seconds, use_netem, Part, NetemUnavailable)
        finally:
            graph.stop_all(10.0)
            net.close()


def one_layout(net, graph, tmp, tag, cam_args, ctl_args, seconds, use_netem, Part, NetemUnavailable) -> None:
    cam, ctl = net.camera, net.control
    decisions = tmp / f'decisions-{tag}.csv'
    robots = {}
    for host in (cam, ctl):
        path = tmp / f'robots-{tag}-{host.addr}.yaml'
        path.write_text('robots:\n'
                        f'  - {{id: 1, kind: robot4l, marker_id: 1, serial_url: "socket://{cam.addr}:7101", '
                        'baud: 9600, protocol: pololu}\n'
                        f'  - {{id: 2, kind: robot3l, marker_id: 2, serial_url: "socket://{cam.addr}:7102", '
                        'baud: 9600, protocol: mini_ssc}\n')
        robots[host.addr] = path
    log_param = ['--param', f'supervisor:decision_log:={decisions}']
    single = ctl_args is None  # the baseline: the whole graph on one host
    cam_run = graph.start(Part('camera-host', cam.argv(
        [str(RUN_SH), *cam_args, '--scenario', 'empty', '--robots', str(robots[cam.addr]), '--arena-host', cam.addr,
         '--peers', ctl.addr, '--log-dir', str(tmp / f'cam-{tag}'), *(log_param if single else [])])))
    if not single:
        ctl_run = graph.start(Part('control-host', ctl.argv(
            [str(RUN_SH), *ctl_args, '--robots', str(robots[ctl.addr]), '--peers', cam.addr, '--arena-host',
             cam.addr, '--log-dir', str(tmp / f'ctl-{tag}'), *log_param])))
    cam_run.wait_for_line('SMART is up', 240)
    if single:
        ctl, ctl_run = cam, cam_run  # commands and the control probe on the one host
    else:
        ctl_run.wait_for_line('SMART is up', 240)
    env_ctl = {**graph.env, **ctl.dds_env()}
    probe = [sys.executable, str(ROOT / 'test' / 'two_hosts_probe.py')]
    ctl_probe = graph.start(Part('probe-ctl', ctl.enter(ctl_run.pid, [*probe, '1', '--bytes', *CONTROL_TOPICS]),
                                 env=ctl.dds_env()))
    cam_probe = graph.start(Part('probe-cam', cam.enter(cam_run.pid, [*probe, '--bytes', *IMAGE_TOPICS]),
                                 env=cam.dds_env()))
    state = f'http://{cam.addr}:8090'
    cam.http_json(f'{state}/place', {'robot': 1, 'x': 0.30, 'y': 0.40, 'theta': 0.0})
    netem = ''
    if single:
        netem = 'none (one host)'
    elif use_netem:
        try:
            for host in (cam, ctl):
                host.netem(20, 1)
        except NetemUnavailable as err:
            netem = f'no netem ({err}): plain link'
    else:
        netem = 'plain link (--no-netem)'
    print(f'    link: {netem or "20 ms delay, 1 % loss each way (tc netem)"}', flush=True)
    deadline = time.monotonic() + 120
    while True:  # the walk, once vision, planner and supervisor are all there
        res = subprocess.run(ctl.enter(ctl_run.pid, ['smart', '--timeout', '10', 'move', '1', '1.70', '0.40']),
                             capture_output=True, text=True, env=env_ctl, timeout=60)
        if res.stdout.startswith('accepted') or time.monotonic() > deadline:
            break
        time.sleep(1.0)
    if not res.stdout.startswith('accepted'):
        print(f'    the walk was refused: {res.stdout.strip()} {res.stderr.strip()[-200:]}')
        return
    wait = time.monotonic() + 60
    while not any('"motion"' in ln and '"primitive": 0' not in ln for ln in ctl_probe.output().splitlines()):
        if time.monotonic() > wait:
            print(f'    robot 1 never got a walking command ({res.stdout.strip()}); control host probe:\n'
                  f'{ctl_probe.tail(5)}; supervisor log {tmp / f"ctl-{tag}" / "supervisor.log"}')
            return
        time.sleep(0.2)

    def last_bytes(proc) -> dict:
        rows = [json.loads(ln) for ln in proc.output().splitlines() if ln.startswith('{"bytes"')]
        return rows[-1] if rows else {'bytes': time.time(), 'topics': {}}

    t0 = time.time()
    b0 = {'cam': cam.tx_bytes(), 'ctl': ctl.tx_bytes(), 'p_ctl': last_bytes(ctl_probe), 'p_cam': last_bytes(cam_probe)}
    time.sleep(seconds)  # the measuring window (a benchmark: counters are read at both ends)
    t1 = time.time()
    b1 = {'cam': cam.tx_bytes(), 'ctl': ctl.tx_bytes(), 'p_ctl': last_bytes(ctl_probe), 'p_cam': last_bytes(cam_probe)}
    dt = t1 - t0
    lat = []
    for row in decisions.read_text().splitlines()[1:] if decisions.exists() else []:
        *_, cap, dec = row.split(',')
        if t0 <= float(dec) <= t1:
            lat.append(float(dec) - float(cap))
    print(f'    capture -> command published: median {pct(lat, 50) * 1000:.0f} ms, p95 {pct(lat, 95) * 1000:.0f} ms '
          f'({len(lat)} commands)')
    if not single:
        print(f'    link: camera host -> control host {(b1["cam"] - b0["cam"]) / dt / 1e6:.2f} MB/s, '
              f'control -> camera {(b1["ctl"] - b0["ctl"]) / dt / 1e3:.1f} kB/s')
    for key, where in (('p_cam', 'camera host'), ('p_ctl', 'control host')):
        dtp = b1[key]['bytes'] - b0[key]['bytes']
        for name, (n1, by1) in sorted(b1[key]['topics'].items()):
            n0, by0 = b0[key]['topics'].get(name, (0, 0))
            if n1 - n0 and dtp > 0:
                print(f'    {name:<38} {(n1 - n0) / dtp:6.1f} msg/s {(by1 - by0) / dtp / 1e3:9.1f} kB/s '
                      f'({(by1 - by0) / max(1, n1 - n0) / 1e3:.1f} kB each; one reader on the {where})')
    for host in (net.camera, net.control):
        host.clear_netem()
    for name in ('probe-ctl', 'probe-cam'):
        proc = next(p for p in graph.running if p.name == name)
        graph.stop(proc, 5.0)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--frames', type=int, default=30)
    p.add_argument('--seconds', type=float, default=20.0)
    p.add_argument('--no-hosts', action='store_true', help='only the JPEG part (no root needed)')
    p.add_argument('--no-jpeg', action='store_true', help='only the two-host part')
    p.add_argument('--layouts', default='0abc', help='which layouts to run (default 0abc)')
    p.add_argument('--no-netem', action='store_true', help='plain link even where tc netem exists')
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as d:
        if not args.no_jpeg:
            jpeg_bench(args.frames, Path(d))
        if not args.no_hosts:
            two_hosts_bench(args.seconds, Path(d), not args.no_netem, args.layouts)
    print(f'\n  load average at end: {" ".join(f"{v:.2f}" for v in os.getloadavg())}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
