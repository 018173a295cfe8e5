#!/usr/bin/env python3
"""Benchmark of the simulated arena (smart_sim): speed, CPU, camera.

    source scripts/env.sh && python bench/sim_bench.py [--seconds 10]

Prints (medians and p95 over the run; the machine is shared, so numbers are noisy):

1. camera: render / BMP / JPEG encode time per 1280x720 frame with 9 robots and
   6 obstacles (in-process), and their ratios;
2. simulated seconds per wall second with 4 robots walking and a client pulling
   /snapshot.bmp at 30 fps: ``--fast`` mode (as fast as the machine allows) and
   real-time mode at ``--time-scale 20`` (does it keep up?);
3. CPU of the arena process (% of one core) at time scale 1 with 9 robots
   walking (bytes paced by keyframe, as the bridge sends them) and the camera
   pulled at 30 fps; and with nobody watching, for comparison; HTTP snapshot
   round trip.
"""

from __future__ import annotations

import argparse
import http.client
import os
from pathlib import Path
import re
import statistics
import subprocess
import sys
import tempfile
import threading
import time

ROOT = Path(__file__).resolve().parent.parent
for pkg in ('smart_sim', 'smart_common'):
    sys.path.insert(0, str(ROOT / 'src' / pkg))

import cv2  # noqa: E402

from smart_common.robot_config import load_robots  # noqa: E402
from smart_sim.drive import MovePlayer, move_bytes  # noqa: E402
from smart_sim.frames import bmp_bytes  # noqa: E402
from smart_sim.runtime import SimConfig, Simulator  # noqa: E402
from smart_sim.scenario import scenarios_dir  # noqa: E402

CLK = os.sysconf('SC_CLK_TCK')


def pct(values: list[float], q: float) -> float:
    v = sorted(values)
    return v[min(len(v) - 1, round(q / 100 * (len(v) - 1)))]


def robots_file(n: int, folder: Path) -> Path:
    lines = ['robots:']
    for i in range(1, n + 1):
        kind, proto = ('robot4l', 'pololu') if i % 2 else ('robot3l', 'mini_ssc')
        lines.append(f'  - {{id: {i}, kind: {kind}, marker_id: {i}, serial_url: "socket://127.0.0.1:0", '
                     f'baud: 9600, protocol: {proto}}}')
    p = folder / f'robots{n}.yaml'
    p.write_text('\n'.join(lines) + '\n')
    return p


class Poller(threading.Thread):
    """GET /snapshot.bmp at a fixed rate over one keep-alive connection; records round trips."""

    def __init__(self, port: int, fps: float = 30.0) -> None:
        super().__init__(daemon=True)
        self.port, self.period = port, 1.0 / fps
        self.stop = threading.Event()
        self.rtts: list[float] = []

    def run(self) -> None:
        conn = http.client.HTTPConnection('127.0.0.1', self.port, timeout=5)
        next_t = time.monotonic()
        while not self.stop.is_set():
            t0 = time.perf_counter()
            conn.request('GET', '/snapshot.bmp')
            resp = conn.getresponse()
            resp.read()
            self.rtts.append(time.perf_counter() - t0)
            next_t += self.period
            self.stop.wait(max(0.0, next_t - time.monotonic()))
        conn.close()


# ------------------------------------------------------------------ 1. camera
def bench_camera(folder: Path) -> None:
    sim = Simulator(SimConfig(scenario='nine', robots_file=str(robots_file(9, folder)), http_port=0))
    scene = sim.world.scene()
    render, bmp, cvbmp, jpg, wall = [], [], [], [], []
    clock = time.thread_time  # CPU of this thread: what the frame costs, whatever the machine's load
    for _ in range(60):
        w0, c0 = time.perf_counter(), clock()
        img = sim.renderer.render(scene)
        c1, w1 = clock(), time.perf_counter()
        bmp_bytes(img)
        c2 = clock()
        cv2.imencode('.bmp', img)
        c3 = clock()
        cv2.imencode('.jpg', img, [cv2.IMWRITE_JPEG_QUALITY, 90])
        c4 = clock()
        render.append(c1 - c0)
        wall.append(w1 - w0)
        bmp.append(c2 - c1)
        cvbmp.append(c3 - c2)
        jpg.append(c4 - c3)
    noisy = Simulator(SimConfig(scenario='nine', robots_file=str(robots_file(9, folder)), http_port=0,
                                camera=sim.config.camera.__class__(noise=3.0, blur=0.7, lighting=0.3)))
    eff = []
    for _ in range(40):
        t0 = clock()
        noisy.renderer.render(scene)
        eff.append(clock() - t0)
    m = statistics.median
    print('1. camera, 1280x720, 9 robots + 6 boxes (ms of thread CPU per frame, median / p95)')
    print(f'   render              {1e3 * m(render):6.2f} / {1e3 * pct(render, 95):6.2f}   '
          f'(wall {1e3 * m(wall):.2f} / {1e3 * pct(wall, 95):.2f})')
    print(f'   render + noise, blur, lighting {1e3 * m(eff):6.2f} / {1e3 * pct(eff, 95):6.2f}')
    print(f'   BMP (ours)          {1e3 * m(bmp):6.2f} / {1e3 * pct(bmp, 95):6.2f}')
    print(f'   BMP (cv2.imencode)  {1e3 * m(cvbmp):6.2f} / {1e3 * pct(cvbmp, 95):6.2f}')
    print(f'   JPEG encode (q90)   {1e3 * m(jpg):6.2f} / {1e3 * pct(jpg, 95):6.2f}')
    print(f'   ratios: cv2 BMP/ours {m(cvbmp) / m(bmp):.1f}x, JPEG/BMP {m(jpg) / m(bmp):.1f}x; '
          f'render+BMP at 30 fps = {100 * 30 * (m(render) + m(bmp)):.0f} % of a core')


# ------------------------------------------------------- 2. sim s per wall s
def bench_speed(folder: Path, seconds: float) -> None:
    rfile = robots_file(4, folder)
    cfg = load_robots(rfile)
    print('2. simulated seconds per wall second, 4 robots walking, /snapshot.bmp pulled at 30 fps')
    sim = Simulator(SimConfig(scenario='empty', robots_file=str(rfile), http_port=0))
    for r in cfg.robots:
        for _, b in move_bytes(r, 'turn_left', 20):
            sim.world.robots[r.id].receive(b)
    costs = []
    for _ in range(2000):
        c0 = time.thread_time()
        sim.world.step()
        costs.append(time.thread_time() - c0)
    step = statistics.median(costs)
    print(f'   world step, 4 robots walking: {1e6 * step:.0f} us CPU median, {1e6 * pct(costs, 95):.0f} us p95 '
          f'-> {sim.world.dt / step:.0f} sim s per CPU s (world alone, no camera)')
    for label, kw in (('fast mode', {'fast': True}), ('real time x20', {'time_scale': 20.0})):
        sim = Simulator(SimConfig(scenario='empty', robots_file=str(rfile), http_port=0, **kw))
        sim.start()
        poll = Poller(sim.http_port)
        poll.start()
        players = [MovePlayer(cfg.require(r.id), sim.serial_url(r.id)) for r in cfg.robots]
        cycles = {r.id: max(1, int(seconds * (60 if 'fast' in label else 20) / r.description.gait.cycle_time))
                  for r in cfg.robots}
        sent = {r.id: sum(len(b) for _, b in move_bytes(r, 'turn_left', cycles[r.id])) for r in cfg.robots}
        t_sim0, t0 = sim.world.time, time.monotonic()
        for p, r in zip(players, cfg.robots, strict=True):
            p.play('turn_left', cycles[r.id])
        deadline = t0 + 4 * seconds + 30

        def done(sim: Simulator = sim, sent: dict[int, int] = sent) -> bool:
            return all(sim.world.robots[rid].bytes_processed >= n for rid, n in sent.items())

        # measure a window where every robot is still busy
        time.sleep(min(seconds, 2.0))
        w0, s0, p0 = time.monotonic(), sim.world.time, time.process_time()
        while not done() and time.monotonic() < deadline and time.monotonic() - w0 < seconds:
            time.sleep(0.05)
        w1, s1, p1 = time.monotonic(), sim.world.time, time.process_time()
        poll.stop.set()
        poll.join()
        for p in players:
            p.close()
        frames = sim.frames.stats()['frames_rendered']
        sim.stop()
        print(f'   {label:14s}: {(s1 - s0) / (w1 - w0):6.1f} sim s / wall s, '
              f'{(s1 - s0) / max(p1 - p0, 1e-9):6.1f} sim s / CPU s of the process '
              f'(steps of {sim.world.dt * 1000:.0f} ms; {frames} frames rendered, '
              f'{len(poll.rtts) / (time.monotonic() - t0):.0f} snapshots/s served; started {t_sim0:.1f})')


# ------------------------------------------------------------- 3. CPU at 1x
def cpu_seconds(pid: int) -> float:
    with open(f'/proc/{pid}/stat') as f:
        parts = f.read().rsplit(')', 1)[1].split()
    return (int(parts[11]) + int(parts[12])) / CLK


def bench_cpu(folder: Path, seconds: float) -> None:
    rfile = scenarios_dir() / 'robots9.yaml'
    text = re.sub(r'socket://127\.0\.0\.1:\d+', 'socket://127.0.0.1:0', rfile.read_text())
    rfile = folder / 'robots9_any.yaml'
    rfile.write_text(text)
    cfg = load_robots(rfile)
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([str(ROOT / 'src' / 'smart_sim'), str(ROOT / 'src' / 'smart_common'),
                                         env.get('PYTHONPATH', '')])
    proc = subprocess.Popen([sys.executable, '-m', 'smart_sim.arena', '--scenario', 'nine', '--robots', str(rfile),
                             '--http-port', '0'], stdout=subprocess.PIPE, text=True, env=env)
    ports: dict[int, int] = {}
    http_port = 0
    for line in proc.stdout:
        if m := re.match(r'camera: http://127\.0\.0\.1:(\d+)/', line):
            http_port = int(m.group(1))
        if m := re.match(r'robot (\d) serial: socket://127\.0\.0\.1:(\d+)', line):
            ports[int(m.group(1))] = int(m.group(2))
        if line.strip() == 'arena ready':
            break
    try:
        print('3. arena process CPU, 9 robots, time scale 1 (% of one core)')
        time.sleep(1.0)
        c0, w0 = cpu_seconds(proc.pid), time.monotonic()
        time.sleep(min(seconds, 5.0))
        idle = (cpu_seconds(proc.pid) - c0) / (time.monotonic() - w0)
        print(f'   idle (nobody watching, no bytes)          {100 * idle:5.1f} %')
        poll = Poller(http_port)
        poll.start()
        time.sleep(1.0)
        c0, w0 = cpu_seconds(proc.pid), time.monotonic()
        time.sleep(min(seconds, 5.0))
        cam = (cpu_seconds(proc.pid) - c0) / (time.monotonic() - w0)
        print(f'   camera pulled at 30 fps, robots still     {100 * cam:5.1f} %')
        stop = threading.Event()

        def walk(rid: int) -> None:
            try:
                with MovePlayer(cfg.require(rid), f'socket://127.0.0.1:{ports[rid]}') as p:
                    while not stop.is_set():
                        p.play('turn_left' if rid % 3 else 'forward', 1, pace=1.0)
            except OSError:
                pass  # the arena went away at the end of the run

        threads = [threading.Thread(target=walk, args=(rid,), daemon=True) for rid in ports]
        for t in threads:
            t.start()
        time.sleep(2.0)
        n0 = len(poll.rtts)
        c0, w0 = cpu_seconds(proc.pid), time.monotonic()
        time.sleep(seconds)
        walking = (cpu_seconds(proc.pid) - c0) / (time.monotonic() - w0)
        rtts = poll.rtts[n0:]
        stop.set()
        poll.stop.set()
        poll.join()
        for t in threads:
            t.join(5.0)
        print(f'   camera at 30 fps, 9 robots walking        {100 * walking:5.1f} %')
        print(f'   ratio walking+camera / idle: {walking / max(idle, 1e-3):.0f}x; '
              f'GET /snapshot.bmp round trip {1e3 * statistics.median(rtts):.1f} ms median, '
              f'{1e3 * pct(rtts, 95):.1f} ms p95 ({len(rtts)} requests)')
    finally:
        proc.terminate()
        proc.wait(10)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--seconds', type=float, default=10.0, help='length of each measured window')
    args = ap.parse_args()
    print(f'load average before the run: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores')
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        bench_camera(folder)
        bench_speed(folder, args.seconds)
        bench_cpu(folder, args.seconds)


if __name__ == '__main__':
    main()
