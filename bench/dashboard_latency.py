#!/usr/bin/env python3
"""Dashboard page update rate and latency, measured in a real headless Chromium.

Two pipelines, one run:

- ``sim``: simulated arena → camera → vision → dashboard → page. A robot is
  teleported with the arena's ``POST /place``; latency = the first page draw
  that shows it there (the page's own ``Date.now()``) minus the wall time of
  the POST. The first ``/smart/world`` that shows it (seen by this script)
  splits that into camera+vision and dashboard+browser.
- ``fake``: this script publishes ``/smart/world`` itself (30 Hz) straight to
  the dashboard; latency = page draw minus publish time (the dashboard and
  browser alone).

Also: state messages and camera frames the page got per second, and the
dashboard process's CPU with a page open and with none.

``--mode idle``: the ``sim`` pipeline with nothing moving: the dashboard's CPU
with no page (before any page opened), with one page open, and with the page
closed again (after the world's linger), each over ``--seconds``, beside a bare
``/smart/world`` subscriber process in the same windows (bench/idle_probe.py:
what taking every world costs a node with an empty callback); and the state
messages and camera frames the page got meanwhile (none are due: nothing changed).

    source scripts/env.sh && python bench/dashboard_latency.py [--trials 20] [--mode both|sim|fake|idle]

Needs Chromium at /usr/bin/chromium (apt-get install chromium) and the
playwright Python package; prints medians and p95.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
import random
import signal
import statistics
import sys
import tempfile
import threading
import time
import urllib.request

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'test'))
sys.path.insert(0, str(ROOT / 'bench'))
os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(1, 200)))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

from smart_harness import ProcessGraph, free_port, wait_until  # noqa: E402

CHROMIUM = os.environ.get('SMART_CHROMIUM', '/usr/bin/chromium')
ARGS = ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking',
        '--disable-component-update', '--disable-sync']


def http_json(url: str, body: dict | None = None) -> dict:
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(url, data=data, headers={'Content-Type': 'application/json'})
    with urllib.request.urlopen(req, timeout=5) as r:
        return json.loads(r.read())


def pct(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, max(0, math.ceil(q * len(s)) - 1))]


def summary(name: str, values_s: list[float]) -> str:
    ms = [v * 1000 for v in values_s]
    return (f'{name:<44} median {statistics.median(ms):7.1f} ms   p95 {pct(ms, 0.95):7.1f} ms   '
            f'min {min(ms):6.1f}   max {max(ms):6.1f}   (n={len(ms)})')


def cpu_seconds(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


class Watcher:
    """rclpy in a thread: records when /smart/world first shows robot `rid` near a target."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        from smart_msgs.msg import WorldState

        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('dashboard_bench', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.target: tuple[int, float, float] | None = None
        self.hit: float | None = None
        self.node.create_subscription(WorldState, '/smart/world', self._world,
                                      QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE))
        self.pub = self.node.create_publisher(WorldState, '/smart/world',
                                              QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _world(self, msg) -> None:
        if self.target is None or self.hit is not None:
            return
        rid, x, y = self.target
        for r in msg.robots:
            if r.id == rid and r.visible and math.hypot(r.pose.x - x, r.pose.y - y) < 0.01:
                self.hit = time.time()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.01)

    def world(self, poses: dict[int, tuple[float, float, float]], frame: int):
        from smart_msgs.msg import RobotState, WorldState

        msg = WorldState()
        msg.header.frame_id = 'arena'
        msg.arena_length, msg.arena_width, msg.frame_number = 2.0, 1.5, frame
        for rid, (x, y, th) in sorted(poses.items()):
            r = RobotState(id=rid, kind='robot4l' if rid == 1 else 'robot3l', marker_id=rid, visible=True)
            r.pose.x, r.pose.y, r.pose.theta = x, y, th
            msg.robots.append(r)
        return msg

    def close(self) -> None:
        import rclpy

        self._stop.set()
        self._thread.join(5)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def open_page(context, url: str):
    page = context.new_page()
    page.goto(url)
    page.wait_for_function('window.smartDashboard && window.smartDashboard.state', timeout=30000)
    return page


def arm(page, rid: int, x: float, y: float, tol: float) -> None:
    """Ask the page to note the first draw that shows robot ``rid`` near (x, y)."""
    page.evaluate(f'window.__hit = null; window.smartDashboard.whenRobotNear({rid}, {x}, {y}, {tol})'
                  '.then(t => {{ window.__hit = t; }}); undefined')


def shown_at(page) -> tuple[float, float]:
    """Wall times (s) when that state message arrived in the page and when it was drawn."""
    hit = page.wait_for_function('window.__hit', timeout=15000).json_value()
    return hit['received'] / 1000.0, hit['drawn'] / 1000.0


def rates(page, seconds: float) -> tuple[float, float]:
    a = page.evaluate('window.smartDashboard.stats')
    time.sleep(seconds)
    b = page.evaluate('window.smartDashboard.stats')
    return (b['states'] - a['states']) / seconds, (b['frames'] - a['frames']) / seconds


def measure_cpu(context, url: str, pid: int, seconds: float) -> tuple[float, float]:
    """CPU % of the dashboard process with one page open, then with none."""
    page = open_page(context, url)
    time.sleep(1.0)
    c0, t0 = cpu_seconds(pid), time.monotonic()
    time.sleep(seconds)
    with_page = 100 * (cpu_seconds(pid) - c0) / (time.monotonic() - t0)
    page.close()
    time.sleep(12.0)  # the image subscription goes at once, the world's 10 s after the last page
    c0, t0 = cpu_seconds(pid), time.monotonic()
    time.sleep(seconds)
    without = 100 * (cpu_seconds(pid) - c0) / (time.monotonic() - t0)
    return with_page, without


def start_sim(graph: ProcessGraph, tmp: Path):
    """arena (empty scenario, two robots) → camera (30 fps) → vision → dashboard; (dashboard, its url, the arena's)."""
    robots = tmp / 'robots.yaml'
    robots.write_text(
        'robots:\n'
        f'  - {{id: 1, kind: robot4l, marker_id: 1, serial_url: "socket://127.0.0.1:{free_port()}", baud: 9600, '
        'protocol: pololu}\n'
        f'  - {{id: 2, kind: robot3l, marker_id: 2, serial_url: "socket://127.0.0.1:{free_port()}", baud: 9600, '
        'protocol: mini_ssc}\n')
    arena = graph.start('arena', ['arena', '--scenario', 'empty', '--robots', str(robots), '--http-port', '0'],
                        ready_output='arena ready')
    camera_url = arena.wait_for_output(r'camera: (http://\S+)').group(1)
    base = camera_url.rsplit('/', 1)[0]
    graph.start('vision', ['vision', '--ros-args', '-p', f'robots_file:={robots}',
                           '-p', f'calibration_file:={tmp / "calibration.yaml"}'], topics=['/smart/world'])
    graph.start('camera', ['camera', '--ros-args', '-p', f'source:={camera_url}', '-p', 'rate:=30.0'],
                topics=['/smart/camera/image_raw'])
    dash = graph.start('dashboard', ['dashboard', '--ros-args', '-p', 'port:=0', '-p', f'robots_file:={robots}'],
                       ready_output='dashboard at http://')
    return dash, dash.wait_for_output(r'dashboard at (http://\S+/)').group(1), base


def run_sim(graph: ProcessGraph, context, watcher: Watcher, trials: int, tmp: Path) -> None:
    dash, url, base = start_sim(graph, tmp)
    page = open_page(context, url)
    page.wait_for_function('window.smartDashboard.state.robots.every(r => r.visible)', timeout=60000)
    spots = [(0.7, 0.5), (1.2, 0.6)]
    total, vision_part, dash_part, browser_part = [], [], [], []
    rng = random.Random(1)
    for i in range(trials):
        time.sleep(rng.uniform(0.0, 0.2))  # so the trials do not lock onto the push cadence
        x, y = spots[i % 2]
        arm(page, 1, x, y, 0.01)
        watcher.hit = None
        watcher.target = (1, x, y)
        t0 = time.time()
        http_json(f'{base}/place', {'robot': 1, 'x': x, 'y': y, 'theta': 0.3})
        t_msg, t_page = shown_at(page)
        wait_until(lambda: watcher.hit is not None, 5, 'the world to show the robot')
        total.append(t_page - t0)
        vision_part.append(watcher.hit - t0)
        dash_part.append(t_msg - watcher.hit)
        browser_part.append(t_page - t_msg)
    state_rate, frame_rate = rates(page, 5.0)
    page.close()
    cpu_with, cpu_without = measure_cpu(context, url, dash.popen.pid, 5.0)
    print('== sim: arena POST /place -> camera -> vision -> dashboard -> page draw')
    print(summary('place -> shown in the page', total))
    print(summary('  place -> /smart/world (camera + vision)', vision_part))
    print(summary('  /smart/world -> state message in the page', dash_part))
    print(summary('  state message -> drawn (browser)', browser_part))
    print(f'{"page updates (state messages)":<44} {state_rate:6.1f} /s   (update_rate 20)')
    print(f'{"camera frames in the page":<44} {frame_rate:6.1f} /s   (camera_rate 5)')
    print(f'{"dashboard CPU, one page open":<44} {cpu_with:6.1f} %')
    print(f'{"dashboard CPU, no page":<44} {cpu_without:6.1f} %   (ratio {cpu_with / max(cpu_without, 0.1):.1f}x)')
    for name in ('dashboard', 'camera', 'vision', 'arena'):
        graph.stop(name)


def run_idle(graph: ProcessGraph, context, tmp: Path, seconds: float) -> None:
    """The dashboard with nothing moving: no page, a page, no page again; beside the bare subscriber."""
    from idle_probe import cpu_percent, start_bare_subscriber, stop_process

    dash, url, _base = start_sim(graph, tmp)
    bare = start_bare_subscriber()
    rows = []
    try:
        time.sleep(3.0)  # start-up settles
        rows.append(('no page (none opened yet)', cpu_percent({'d': dash.popen.pid, 'b': bare.pid}, seconds), None))
        page = open_page(context, url)
        page.wait_for_function('window.smartDashboard.state.robots.every(r => r.visible)'
                               ' && window.smartDashboard.stats.frames > 0', timeout=60000)
        time.sleep(3.0)  # the first states and frames of the new page go out; then nothing changes
        a = page.evaluate('window.smartDashboard.stats')
        cpu = cpu_percent({'d': dash.popen.pid, 'b': bare.pid}, seconds)
        b = page.evaluate('window.smartDashboard.stats')
        page_rates = ((b['states'] - a['states']) / seconds, (b['frames'] - a['frames']) / seconds)
        rows.append(('one page open', cpu, page_rates))
        page.close()
        time.sleep(12.0)  # the world lingers 10 s after the last page
        rows.append(('no page (closed again)', cpu_percent({'d': dash.popen.pid, 'b': bare.pid}, seconds), None))
    finally:
        stop_process(bare)
    load = ' '.join(f'{x:.2f}' for x in os.getloadavg())
    print(f'== idle: arena (still) -> camera 30 fps -> vision -> dashboard; {seconds:.0f} s per row; '
          f'load average {load}')
    print(f'{"":<28} {"dashboard %":>12} {"bare subscriber %":>18} {"states/s":>9} {"frames/s":>9}')
    for name, cpu, page_rates in rows:
        states, frames = page_rates if page_rates else (float('nan'), float('nan'))
        print(f'{name:<28} {cpu["d"]:>12.2f} {cpu["b"]:>18.2f} {states:>9.2f} {frames:>9.2f}')
    for name in ('dashboard', 'camera', 'vision', 'arena'):
        graph.stop(name)


def run_fake(graph: ProcessGraph, context, watcher: Watcher, trials: int) -> None:
    dash = graph.start('dashboard-fake', ['dashboard', '--ros-args', '-p', 'port:=0'],
                       ready_output='dashboard at http://')
    url = dash.wait_for_output(r'dashboard at (http://\S+/)').group(1)
    page = open_page(context, url)
    poses = {1: (0.3, 0.3, 0.0), 2: (1.5, 1.0, 0.0)}
    frame = 0
    stop = threading.Event()
    lock = threading.Lock()
    sent: dict[tuple[float, float], float] = {}

    def publisher() -> None:
        nonlocal frame
        while not stop.is_set():
            with lock:
                frame += 1
                msg = watcher.world(poses, frame)
                key = poses[1][:2]
                watcher.pub.publish(msg)
                sent.setdefault(key, time.time())
            time.sleep(1 / 30)

    t = threading.Thread(target=publisher, daemon=True)
    t.start()
    page.wait_for_function('window.smartDashboard.state.world.received', timeout=30000)
    lat, msg_lat = [], []
    rng = random.Random(2)
    for i in range(trials):
        time.sleep(rng.uniform(0.0, 0.2))  # so the trials do not lock onto the push cadence
        x, y = (0.6 + 0.01 * i, 0.5) if i % 2 == 0 else (0.9 + 0.01 * i, 0.55)
        arm(page, 1, x, y, 0.001)
        with lock:
            poses[1] = (x, y, 0.0)
            sent.pop((x, y), None)
        received, shown = shown_at(page)
        lat.append(shown - sent[(x, y)])
        msg_lat.append(received - sent[(x, y)])
    state_rate, _ = rates(page, 5.0)
    stop.set()
    t.join(2)
    print('== fake: /smart/world published by this script (30 Hz) -> dashboard -> page draw')
    print(summary('/smart/world publish -> page draw', lat))
    print(summary('  publish -> state message in the page', msg_lat))
    print(f'{"page updates (state messages)":<44} {state_rate:6.1f} /s   (world at 30 Hz, update_rate 20)')
    page.close()
    graph.stop('dashboard-fake')


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--trials', type=int, default=20)
    p.add_argument('--mode', choices=('both', 'sim', 'fake', 'idle'), default='both')
    p.add_argument('--seconds', type=float, default=15.0, help='window of each row of --mode idle')
    args = p.parse_args()
    if not Path(CHROMIUM).exists():
        print(f'Chromium not found at {CHROMIUM}: apt-get install -y chromium', file=sys.stderr)
        return 2
    from playwright.sync_api import sync_playwright

    def terminate(signum, frame):  # SIGTERM (e.g. timeout): still stop the started processes
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, terminate)

    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        graph = ProcessGraph(tmp / 'logs')
        watcher = Watcher()
        try:
            with sync_playwright() as pw:
                context = pw.chromium.launch_persistent_context(
                    str(tmp / 'profile'), executable_path=CHROMIUM, headless=True, args=ARGS,
                    viewport={'width': 1500, 'height': 950})
                try:
                    if args.mode in ('both', 'fake'):
                        run_fake(graph, context, watcher, args.trials)
                    if args.mode in ('both', 'sim'):
                        run_sim(graph, context, watcher, args.trials, tmp)
                    if args.mode == 'idle':
                        run_idle(graph, context, tmp, args.seconds)
                finally:
                    context.close()
        except Exception:
            sys.stderr.write(graph.logs()[-5000:] + '\n')
            raise
        finally:
            graph.stop_all()
            watcher.close()
    return 0


if __name__ == '__main__':
    sys.exit(main())
