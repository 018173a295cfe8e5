#!/usr/bin/env python3
"""Benchmark of the simulated arena (smart_sim): speed, CPU, camera.

    source scripts/env.sh && python bench/sim_bench.py [--seconds 10] [--baseline-src DIR]

Prints (medians and p95 over the run; the machine is shared, so numbers are noisy):

0. the reference loop (bench/reference.py) at the start and the end, to scale the figures;
1. camera: render / BMP / JPEG encode time per 1280x720 frame with 9 robots (7 walking)
   and 6 obstacles (in-process; the world steps 3 x 10 ms between frames, as at 30 fps):
   the renderer's frame (only what moved redrawn, straight into a BMP) against a full
   redraw, and the encoders;
2. simulated seconds per wall second with 4 robots walking and a client pulling
   /snapshot.bmp at 30 fps: ``--fast`` mode (as fast as the machine allows) and
   real-time mode at ``--time-scale 20`` (does it keep up?);
3. CPU of the arena process (% of one core) at time scale 1 with 9 robots
   walking (bytes paced by keyframe, as the bridge sends them) and the camera
   pulled at 30 fps; and with nobody watching, for comparison; HTTP snapshot
   round trip. With ``--baseline-src DIR`` (a folder holding another version's
   ``smart_sim`` and ``smart_common`` packages, e.g.
   ``git archive main src/smart_sim src/smart_common | tar -x -C /tmp/main``, then
   ``--baseline-src /tmp/main/src``) the same is measured for that code too, alternately
   baseline / this tree / baseline / this tree, and the walking figures are printed side by side.
4. the true camera of the bring-up (issue 26): a frame recorded through a wide lens
   (k1 = -0.25, the remap of the whole frame; with k2, tilt and offset as the issue's
   "done when"), with the ChArUco board shown (still, and moved every frame), the lens
   map's start-up cost, and the world step of walking robots whose servos have +-6 degree
   neutral errors (uneven legs) against the same robots without. With ``--baseline-src``
   the lines another version can run (the k1 lens, the world step) run for it too, in a
   child process (``--src DIR`` imports the packages from DIR), baseline / this tree twice.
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
# --src DIR (section 4's baseline child): import smart_sim and smart_common from DIR instead of this tree
SRC = Path(sys.argv[sys.argv.index('--src') + 1]) if '--src' in sys.argv[:-1] else ROOT / 'src'
for pkg in ('smart_sim', 'smart_common'):
    sys.path.insert(0, str(SRC / pkg))

import cv2  # noqa: E402

from smart_common.robot_config import load_robots  # noqa: E402
from smart_sim.drive import MovePlayer, move_bytes  # noqa: E402
from smart_sim.frames import bmp_buffer, bmp_bytes  # noqa: E402
from smart_sim.runtime import SimConfig, Simulator  # noqa: E402
from smart_sim.scenario import scenarios_dir  # noqa: E402

sys.path.insert(0, str(ROOT / 'bench'))
from reference import reference_loop  # noqa: E402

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
    rfile = robots_file(9, folder)
    sim = Simulator(SimConfig(scenario='nine', robots_file=str(rfile), http_port=0))
    for r in load_robots(rfile).robots:
        if r.id % 4:  # robots 4 and 8 stand still
            for _, b in move_bytes(r, 'turn_left' if r.id % 3 else 'forward', 20):
                sim.world.robots[r.id].receive(b)
    full_renderer = sim.renderer.__class__(sim.arena, sim.config.camera)
    render, full, bmp, cvbmp, jpg, wall, px = [], [], [], [], [], [], []
    clock = time.thread_time  # CPU of this thread: what the frame costs, whatever the machine's load
    for _ in range(60):
        for _ in range(3):
            sim.world.step()
        scene = sim.world.scene()
        w0, c0 = time.perf_counter(), clock()
        _, img = bmp_buffer(1280, 720)
        sim.renderer.render(scene, out=img)  # what the frame source does: the frame and its BMP
        c1, w1 = clock(), time.perf_counter()
        full_renderer._canvas = None  # forget the previous frame: draw everything
        full_renderer.render(scene)
        c2 = clock()
        bmp_bytes(img)
        c3 = clock()
        cv2.imencode('.bmp', img)
        c4 = clock()
        cv2.imencode('.jpg', img, [cv2.IMWRITE_JPEG_QUALITY, 90])
        c5 = clock()
        render.append(c1 - c0)
        wall.append(w1 - w0)
        full.append(c2 - c1)
        bmp.append(c3 - c2)
        cvbmp.append(c4 - c3)
        jpg.append(c5 - c4)
        px.append(sim.renderer.redrawn_px)
    noisy = Simulator(SimConfig(scenario='nine', robots_file=str(rfile), http_port=0,
                                camera=sim.config.camera.__class__(noise=3.0, blur=0.7, lighting=0.3)))
    eff = []
    for _ in range(40):
        for _ in range(3):
            sim.world.step()
        scene = sim.world.scene()
        t0 = clock()
        noisy.renderer.render(scene)
        eff.append(clock() - t0)
    m = statistics.median
    print('1. camera, 1280x720, 9 robots (7 walking) + 6 boxes (ms of thread CPU per frame, median / p95)')
    print(f'   frame into its BMP  {1e3 * m(render):6.2f} / {1e3 * pct(render, 95):6.2f}   '
          f'(wall {1e3 * m(wall):.2f} / {1e3 * pct(wall, 95):.2f}; {m(px) / (1280 * 720):.0%} of the pixels redrawn)')
    print(f'   full redraw         {1e3 * m(full):6.2f} / {1e3 * pct(full, 95):6.2f}   (+ a BMP copy below)')
    print(f'   render + noise, blur, lighting {1e3 * m(eff):6.2f} / {1e3 * pct(eff, 95):6.2f}')
    print(f'   BMP copy (bmp_bytes) {1e3 * m(bmp):6.2f} / {1e3 * pct(bmp, 95):6.2f}')
    print(f'   BMP (cv2.imencode)  {1e3 * m(cvbmp):6.2f} / {1e3 * pct(cvbmp, 95):6.2f}')
    print(f'   JPEG encode (q90)   {1e3 * m(jpg):6.2f} / {1e3 * pct(jpg, 95):6.2f}')
    print(f'   frame at 30 fps = {100 * 30 * m(render):.1f} % of a core '
          f'(full redraw + BMP copy: {100 * 30 * (m(full) + m(bmp)):.1f} %)')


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


# ------------------------------------------------------------ 4. the true camera
def _frames(sim: Simulator, n: int, board: object = None) -> list[float]:
    """Thread CPU per frame (rendered into its BMP) of ``n`` frames, the world stepping 30 ms between."""
    out = []
    for k in range(n):
        for _ in range(3):
            sim.world.step()
        if board is not None:
            sim.world.set_board(board(k))
        scene = sim.world.scene()
        _, img = bmp_buffer(sim.config.camera.width, sim.config.camera.height)
        c0 = time.thread_time()
        sim.renderer.render(scene, out=img)
        out.append(time.thread_time() - c0)
    return out


def _walking(rfile: Path, **kw: object) -> Simulator:
    sim = Simulator(SimConfig(scenario='nine', robots_file=str(rfile), http_port=0, **kw))
    for r in load_robots(rfile).robots:
        if r.id % 4:
            for _, b in move_bytes(r, 'turn_left' if r.id % 3 else 'forward', 20):
                sim.world.robots[r.id].receive(b)
    return sim


def bench_lens(folder: Path) -> None:
    """Section 4 (see the module docstring); the lines an older tree cannot run are left out for it."""
    import smart_sim.camera as camera

    rfile = robots_file(9, folder)
    new = hasattr(camera, 'tilt_rotation')
    m, opts = statistics.median, camera.CameraOptions
    print(f'4. the true camera, 1280x720, 9 robots (7 walking) + 6 boxes ({SRC}); thread CPU, median / p95')
    ideal = _frames(_walking(rfile), 60)
    print(f'   frame, ideal lens                      {1e3 * m(ideal):6.2f} / {1e3 * pct(ideal, 95):6.2f} ms')
    wide = _frames(_walking(rfile, camera=opts(distortion=-0.25)), 60)
    print(f'   frame, k1 = -0.25                      {1e3 * m(wide):6.2f} / {1e3 * pct(wide, 95):6.2f} ms')
    if new:
        from smart_sim.board import BoardPose, BoardSpec, BoardView
        from smart_sim.lens import LensMap

        issue = opts(distortion=(-0.25, 0.05), tilt_x=3.0, tilt_y=2.0, offset=(0.0, 0.0, 0.05))
        sim = _walking(rfile, camera=issue)
        done = _frames(sim, 60)
        print(f'   frame, k1 -0.25 k2 0.05, tilt 3/2, +5 cm {1e3 * m(done):6.2f} / {1e3 * pct(done, 95):6.2f} ms')
        still = BoardView(BoardSpec(), BoardPose(1.0, 0.75, 0.7, 20.0, -10.0, 15.0))
        held = _frames(sim, 60, lambda k: still)
        print(f'   ... and the ChArUco board held still    {1e3 * m(held):6.2f} / {1e3 * pct(held, 95):6.2f} ms')
        moved = _frames(sim, 30, lambda k: BoardView(BoardSpec(), BoardPose(1.0 + 0.003 * k, 0.75, 0.7,
                                                                            20.0 + 0.5 * k, -10.0, 15.0)))
        print(f'   ... the board moved every frame         {1e3 * m(moved):6.2f} / {1e3 * pct(moved, 95):6.2f} ms')
        c0 = time.process_time()
        LensMap.build(1280, 720, sim.renderer.model.K, (-0.25, 0.05, 0.0, 0.0, 0.0))
        c1 = time.process_time()
        LensMap.build(1280, 720, sim.renderer.model.K, (-0.25, 0.05, 0.002, -0.0015, 0.01))
        c2 = time.process_time()
        print(f'   lens map at start-up: radial {1e3 * (c1 - c0):.0f} ms, with p1, p2, k3 {1e3 * (c2 - c1):.0f} ms CPU')
    for label, kw in (('no servo errors', {}), ('+-6 deg servo errors', {'servo_errors': 6.0} if new else None)):
        if kw is None:
            continue
        sim = _walking(rfile, **kw)
        costs = []
        for _ in range(1500):
            c0 = time.thread_time()
            sim.world.step()
            costs.append(time.thread_time() - c0)
        print(f'   world step, 9 robots, {label:21s} {1e6 * m(costs):5.0f} us median, '
              f'{1e6 * pct(costs, 95):5.0f} us p95')


def bench_lens_ab(baseline: Path) -> None:
    """Section 4 for the baseline tree and this one, alternately, each in a child process."""
    for src in (baseline, ROOT / 'src') * 2:
        subprocess.run([sys.executable, str(Path(__file__).resolve()), '--sections', '4', '--src', str(src)],
                       check=True)


# ------------------------------------------------------------- 3. CPU at 1x
def cpu_seconds(pid: int) -> float:
    with open(f'/proc/{pid}/stat') as f:
        parts = f.read().rsplit(')', 1)[1].split()
    return (int(parts[11]) + int(parts[12])) / CLK


def bench_cpu(folder: Path, seconds: float, src: Path = ROOT / 'src', label: str = 'this tree') -> float:
    """Section 3 for the packages under ``src``; returns the walking figure (fraction of a core)."""
    rfile = scenarios_dir() / 'robots9.yaml'
    text = re.sub(r'socket://127\.0\.0\.1:\d+', 'socket://127.0.0.1:0', rfile.read_text())
    rfile = folder / 'robots9_any.yaml'
    rfile.write_text(text)
    cfg = load_robots(rfile)
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([str(src / 'smart_sim'), str(src / 'smart_common'),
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
        print(f'3. arena process CPU, 9 robots, time scale 1 (% of one core): {label} ({src})')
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
    return walking


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--seconds', type=float, default=10.0, help='length of each measured window')
    ap.add_argument('--baseline-src', type=Path, default=None,
                    help="folder with another version's smart_sim and smart_common packages (section 3, see above)")
    ap.add_argument('--sections', default='1,2,3,4', help='comma-separated sections to run')
    ap.add_argument('--src', type=Path, default=None, help='import smart_sim and smart_common from this folder')
    args = ap.parse_args()
    sections = {x.strip() for x in args.sections.split(',')}
    ref0 = reference_loop()
    print(f'load average before the run: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; '
          f'reference loop {1e3 * ref0:.0f} ms')
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        if '1' in sections:
            bench_camera(folder)
        if '2' in sections:
            bench_speed(folder, args.seconds)
        if '3' in sections:
            runs: dict[str, list[float]] = {}
            trees = [('this tree', ROOT / 'src')]
            if args.baseline_src is not None:
                trees = [('baseline', args.baseline_src), *trees] * 2
            for label, src in trees:
                runs.setdefault(label, []).append(bench_cpu(folder, args.seconds, src, label))
            ref1 = reference_loop()
            print(f'   reference loop {1e3 * ref0:.0f} ms at the start, {1e3 * ref1:.0f} ms now; '
                  f'load average {os.getloadavg()[0]:.1f}')
            print('   9 robots walking, camera at 30 fps, arena CPU in % of one core: ' + '; '.join(
                f'{label} ' + ' / '.join(f'{100 * v:.1f}' for v in vals) for label, vals in runs.items()))
        if '4' in sections:
            if args.baseline_src is not None and args.src is None:
                bench_lens_ab(args.baseline_src)
            else:
                bench_lens(folder)
            print(f'   reference loop {1e3 * reference_loop():.0f} ms now; load average {os.getloadavg()[0]:.1f}')


if __name__ == '__main__':
    main()
