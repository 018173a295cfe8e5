#!/usr/bin/env python3
"""The whole graph's CPU budget: per-node CPU, worlds/s and latencies, idle, walking and under a busy core.

For each mode it starts ``scripts/run.sh`` (a private ROS_DOMAIN_ID, free ports)
with ``bench/system_latency.py``'s pieces, then over ``--seconds``:

- samples every process of the graph from ``/proc/<pid>/stat`` (utime + stime
  at the start and end of the window; each part is a session leader, named by
  its executable, and its children count with it), printed in % of one core;
- counts the worlds received (worlds/s) against the frames the camera published
  (its diagnostics), and takes capture → world received
  and capture → motion command published (the supervisor's decision log);
- times OpenCV's ArUco detector alone (``detectMarkers`` on one full 1280×720
  frame from the simulated arena's camera, median of ``--aruco-runs``, same
  CPU time of one OpenCV thread) right after the window, in the same run,
  and prints vision's CPU per processed frame beside it and the ratio; then
  the same with one call every frame period (as vision gets its frames: a
  step of many small calls pays more for caches cooled between frames than
  one detector call does) and that ratio; and a third figure timed *during*
  the window, one call every 0.5 s beside the running graph (``WindowReference``:
  the machine as vision's frames saw it, not a minute later).

Modes (``--modes``, default all three): ``idle`` (``example1``, nothing moves),
``walking`` (``nine``: every robot keeps getting goals near it; with ``--goals lanes`` each robot
shuttles between its start and its goal of the scenario file instead, as the ``forty`` scenario's
lanes are laid out for), ``busy``
(walking with ``--busy`` busy-loop processes taking cores). "product" is every
node but ``arena`` (the simulator) and the runner. The machine's load average
is printed beside each mode: on a shared machine the numbers are noisy.

    source scripts/env.sh && python bench/graph_cpu.py [--modes idle,walking,busy] [--seconds 30]
    python bench/graph_cpu.py --modes walking --scenario forty --goals lanes \
        --robots src/smart_sim/scenarios/robots40.yaml --arena config/arena_large.yaml   # 40 robots

Beside the CPU it prints how many robots walked: the robots that got a walking command in the
window, and the median and minimum over 5 s slices of the robots commanded in the slice.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
import urllib.request

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))

from reference import aruco_times
from system_latency import (
    ROOT,
    LatencyProbe,
    latencies,
    load_average,
    pct,
    private_domain,
    start_graph,
)

NODE_NAMES = ('arena', 'camera', 'vision', 'camera_vision', 'planner', 'supervisor', 'bt_bridge', 'gateway',
              'dashboard')
CAPTURE_THREAD = 'camera-capture'  # the camera's capture thread (smart_camera.camera_node.set_thread_name)
VISION_THREAD = 'vision-direct'  # vision's frame thread in camera_vision
NOT_PRODUCT = ('arena', 'runner')
TICK = os.sysconf('SC_CLK_TCK')
SCENARIOS = ROOT / 'src' / 'smart_sim' / 'scenarios'


class LaneProbe(LatencyProbe):
    """Sends each robot to the far end of its lane segment: its start pose or its goal in the scenario file.

    At most ``IN_FLIGHT`` /smart/move_to requests wait at a time: a service keeps 10 requests (the
    default QoS depth), so 40 sent at once lost 29 of them, and those robots never walked. A request
    unanswered after ``LOST_AFTER`` s is sent again.
    """

    IN_FLIGHT = 4
    LOST_AFTER = 15.0

    def __init__(self, ids: list[int], size: tuple[float, float], scenario: Path) -> None:
        super().__init__(ids, size)
        self._sent: dict[int, float] = {}  # robot -> when its unanswered request went out
        data = yaml.safe_load(scenario.read_text())
        starts = {int(r['id']): (float(r['x']), float(r['y'])) for r in data.get('robots') or []}
        goals = {int(k): (float(v[0]), float(v[1])) for k, v in (data.get('goals') or {}).items()}
        missing = [rid for rid in ids if rid not in starts or rid not in goals]
        if missing:
            raise SystemExit(f'{scenario}: --goals lanes needs a start and a goal for robots {missing}')
        self._ends = {rid: (starts[rid], goals[rid]) for rid in ids}

    def _on_world(self, m) -> None:
        super()._on_world(m)
        now = time.monotonic()
        for rid, t in list(self._sent.items()):
            if now - t > self.LOST_AFTER and self._active.get(rid) == 'pending':
                del self._sent[rid]
                self._active.pop(rid, None)  # asked again at the next check

    def _send(self, rid: int) -> None:
        if len(self._sent) >= self.IN_FLIGHT:
            self._active.pop(rid, None)  # not now: asked again at the next check (once a second)
            return
        a, b = self._ends[rid]
        px, py = self.poses.get(rid, a)
        x, y = max((a, b), key=lambda e: math.hypot(e[0] - px, e[1] - py))
        self._sent[rid] = time.monotonic()
        self._ask(rid, x, y)

    def _answered(self, rid: int) -> None:
        self._sent.pop(rid, None)


def walking_counts(probe: LatencyProbe, t0: float, t1: float, slice_s: float = 5.0) -> tuple[int, float, int]:
    """Robots with a walking command in [t0, t1]; median and minimum of that count over ``slice_s`` slices."""
    cmds = [(m[0], m[2]) for m in probe.motions if t0 <= m[0] <= t1 and m[4] != 0]
    total = len({rid for _, rid in cmds})
    counts = []
    t = t0
    while t + slice_s <= t1:
        counts.append(len({rid for when, rid in cmds if t <= when < t + slice_s}))
        t += slice_s
    return total, (pct(counts, 50) if counts else float('nan')), (min(counts) if counts else 0)


@dataclass(frozen=True)
class Mode:
    name: str
    scenario: str
    robots: Path
    walk: bool
    busy: int = 0
    arena: Path = ROOT / 'config' / 'arena.yaml'


def proc_table() -> dict[int, tuple[int, int, float]]:
    """pid -> (parent pid, session id, CPU seconds used) for every process we can read."""
    table = {}
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            raw = Path(f'/proc/{entry}/stat').read_text()
        except OSError:  # gone meanwhile
            continue
        fields = raw[raw.rindex(')') + 2:].split()  # after "pid (comm) "; comm may hold spaces
        # fields[0] is state (field 3 of stat): ppid is 4, session 6, utime 14, stime 15
        table[int(entry)] = (int(fields[1]), int(fields[3]), (int(fields[11]) + int(fields[12])) / TICK)
    return table


def part_name(pid: int) -> str:
    """The graph part a session leader runs: the first word of its command line that names a node."""
    try:
        words = Path(f'/proc/{pid}/cmdline').read_bytes().split(b'\0')
    except OSError:
        return f'pid {pid}'
    for word in words:
        base = os.path.basename(word.decode(errors='replace'))
        if base in NODE_NAMES:
            return base
    return f'pid {pid}'


def threads_cpu(pid: int) -> dict[str, float]:
    """CPU seconds of the threads of ``pid`` by thread name (/proc/PID/task/TID/stat; threads of one name summed)."""
    total: dict[str, float] = {}
    try:
        tids = os.listdir(f'/proc/{pid}/task')
    except OSError:
        return total
    for tid in tids:
        try:
            raw = Path(f'/proc/{pid}/task/{tid}/stat').read_text()
        except OSError:
            continue
        name = raw[raw.index('(') + 1:raw.rindex(')')]
        fields = raw[raw.rindex(')') + 2:].split()
        total[name] = total.get(name, 0.0) + (int(fields[11]) + int(fields[12])) / TICK
    return total


def graph_cpu(root_pid: int) -> dict[int | str, tuple[str, float]]:
    """pid -> (part name, CPU seconds) for the runner and every descendant of it.

    A ``camera_vision`` process is also split: key ``'capture'`` its camera capture thread
    (``camera``), key ``'direct'`` vision's frame thread; the rest of it (executor, DDS) is vision's.
    """
    table = proc_table()
    children: dict[int, list[int]] = {}
    for pid, (ppid, _sid, _cpu) in table.items():
        children.setdefault(ppid, []).append(pid)
    names: dict[int, str] = {}
    todo = [root_pid]
    while todo:
        pid = todo.pop()
        if pid not in table:
            continue
        sid = table[pid][1]
        if pid == root_pid:
            names[pid] = 'runner'
        elif sid == pid:  # a part: session leader
            names[pid] = part_name(pid)
        else:  # a child of a part
            names[pid] = names.get(table[pid][0], 'runner')
        todo += children.get(pid, [])
    out: dict[int | str, tuple[str, float]] = {pid: (name, table[pid][2]) for pid, name in names.items()}
    for pid, name in names.items():
        if name == 'camera_vision':
            threads = threads_cpu(pid)
            out['capture'] = ('camera', threads.get(CAPTURE_THREAD, 0.0))
            out['direct'] = ('vision thread', threads.get(VISION_THREAD, 0.0))
            for thread, used in threads.items():
                out[f'thread {thread}'] = ('thread', used)
    return out


def snapshot_gray(arena_port: int):
    """One full frame of the simulated camera (``GET /snapshot.bmp``), grey."""
    import cv2
    import numpy as np

    with urllib.request.urlopen(f'http://127.0.0.1:{arena_port}/snapshot.bmp', timeout=10) as resp:
        img = cv2.imdecode(np.frombuffer(resp.read(), np.uint8), cv2.IMREAD_COLOR)
    return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)


def aruco_alone(gray, runs: int, period: float = 0.0) -> tuple[float, float]:
    """Median (CPU s, wall s) of ArUco alone (``reference.aruco_times``) on one full grey frame.

    CPU time, as vision's figure is; ``period`` > 0: one call every ``period`` s.
    """
    cpu, wall = aruco_times([gray], runs, period)
    return pct(cpu, 50), pct(wall, 50)


class WindowReference:
    """ArUco alone during the measurement window: one call every ``period`` s in a thread of this process.

    The same frame (a snapshot of the simulated camera taken when the window opens) each time,
    one OpenCV thread, CPU time of the calling thread (OpenCV releases the GIL in the call).
    Timed while the graph runs, the calls see the same machine as vision's frames do (the other
    processes, the cache and the clock of that moment); the figures after the window see the
    machine a minute later. One call every 0.5 s costs this process ~1 % of a core.
    """

    def __init__(self, arena_port: int, period: float = 0.5) -> None:
        import threading

        self.arena_port = arena_port
        self.period = period
        self.cpu: list[float] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._main, name='aruco-reference', daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> list[float]:
        self._stop.set()
        if self._thread.ident is not None:  # started
            self._thread.join(timeout=10.0)
        return self.cpu

    def _main(self) -> None:
        gray = [snapshot_gray(self.arena_port)]
        while not self._stop.wait(self.period):
            cpu, _ = aruco_times(gray, 1)
            self.cpu.append(cpu[0])


def run_mode(mode: Mode, args: argparse.Namespace) -> bool:
    import rclpy

    print(f'\n##### mode {mode.name}: scenario {mode.scenario}, {"walking" if mode.walk else "idle"}'
          f'{f", {mode.busy} busy-loop processes" if mode.busy else ""}; load average {load_average()}', flush=True)
    extra = ['--separate-camera-vision'] if args.separate_camera_vision else []
    for value in args.param:
        extra += ['--param', value]
    run = start_graph(mode.scenario, mode.robots, args.fps, arena=mode.arena, extra=extra)
    if run is None:
        return False
    busy = [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(mode.busy)]
    rclpy.init()
    size = yaml.safe_load(mode.arena.read_text())['arena']
    dims = (float(size['length']), float(size['width']))
    if args.goals == 'lanes' and mode.walk:
        probe = LaneProbe(run.ids, dims, SCENARIOS / f'{mode.scenario}.yaml')
    else:
        probe = LatencyProbe(run.ids, dims)
    before: dict[int | str, tuple[str, float]] = {}
    load_start = ['']
    during = WindowReference(run.arena_port)
    try:
        def start() -> None:
            before.update(graph_cpu(run.popen.pid))
            load_start[0] = load_average()
            during.start()

        t0 = probe.run(args.seconds, walk=mode.walk, walk_timeout=args.walk_timeout, settle=args.settle,
                       on_start=start)
        after = graph_cpu(run.popen.pid)
        t1 = time.time()
        aruco_during = during.stop()
        window = t1 - t0
        walked = walking_counts(probe, t0, t1)
        load_end = load_average()
        gray = snapshot_gray(run.arena_port)  # one frame for both figures after the window
        aruco, aruco_wall = aruco_alone(gray, args.aruco_runs)
        aruco_paced, _ = aruco_alone(gray, args.aruco_runs, period=1.0 / args.fps)
        r = latencies(probe, run.decision_log)
    finally:
        for p in busy:
            p.kill()
            p.wait()
        probe.close()
        rclpy.try_shutdown()  # a SIGTERM may have shut the context down already
        run.stop()
    cpu: dict[str, float] = {}
    for pid, (name, used) in after.items():
        if pid in before and isinstance(pid, int):  # a process started in the window (a restart) is not counted
            cpu[name] = cpu.get(name, 0.0) + used - before[pid][1]
    if 'camera_vision' in cpu and 'capture' in before:
        # One process: its capture thread is the camera's cost; the rest (vision's thread, the executor
        # of both nodes, DDS) is counted as vision's, which overstates vision a little.
        capture = after['capture'][1] - before['capture'][1]
        combined = cpu.pop('camera_vision')
        cpu['camera'], cpu['vision'] = capture, combined - capture
        direct_thread = after['direct'][1] - before['direct'][1]
    else:
        combined = direct_thread = None
    frames = len(r['worlds'])
    # The camera's own count (its diagnostics, once a second: published, or handed to vision in
    # camera_vision): world frame numbers are vision's.
    pub = probe.camera_published
    camera_rate = (pub[-1][1] - pub[0][1]) / (pub[-1][0] - pub[0][0]) if len(pub) > 1 else float('nan')
    camera_rate = camera_rate or float('nan')
    print(f'=== {mode.name}: {mode.scenario}, {len(run.ids)} robots, camera {args.fps:g} fps, '
          f'window {window:.1f} s; load average {load_start[0]} at start, {load_end} at end ===')
    # Per world too: the rate differs between runs on a loaded machine, and most costs follow it.
    print(f'  {"process":<12} {"CPU % of a core":>16} {"CPU ms per world":>17}')
    for name in sorted(cpu, key=lambda n: -cpu[n]):
        print(f'  {name:<12} {100 * cpu[name] / window:>16.1f} {1e3 * cpu[name] / max(1, frames):>17.2f}')
    product = sum(v for n, v in cpu.items() if n not in NOT_PRODUCT)
    print(f'  {"PRODUCT":<12} {100 * product / window:>16.1f} {1e3 * product / max(1, frames):>17.2f}'
          '   (every node but arena and the runner)')
    if mode.walk:
        print(f'  robots walking: {walked[0]} of {len(run.ids)} got walking commands in the window; per 5 s: '
              f'median {walked[1]:.0f}, minimum {walked[2]}')
    print(f'  worlds/s {frames / window:.1f}  (camera published {camera_rate:.1f} frames/s: '
          f'{100 * max(0.0, 1 - frames / window / camera_rate):.0f} % of them not processed)')
    third = max(1, len(r['cap_to_world']) // 3)
    first, last = pct(r['cap_to_world'][:third], 50), pct(r['cap_to_world'][-third:], 50)
    print(f'  backlog check (queued frames would make it grow): capture -> world median first third '
          f'{first * 1e3:.1f} ms, last third {last * 1e3:.1f} ms')
    for key, label in (('cap_to_world', 'capture -> world received'),
                       ('cap_to_published', 'capture -> command published'),
                       ('vision', 'vision processing (its stamp)')):
        ms = [v * 1e3 for v in r[key]]
        print(f'  {label:<32} n={len(ms):>5}  median {pct(ms, 50):7.1f} ms  p95 {pct(ms, 95):7.1f} ms')
    vision_per_frame = cpu.get('vision', float('nan')) / frames if frames else float('nan')
    print(f'  ArUco alone on one full 1280x720 frame (1 thread, median of {args.aruco_runs}): '
          f'{aruco * 1e3:.2f} ms CPU ({aruco_wall * 1e3:.2f} ms wall)')
    print(f'  vision CPU per frame: {vision_per_frame * 1e3:.2f} ms = {vision_per_frame / aruco:.2f} x ArUco alone')
    print(f'  ArUco alone at the camera\'s pace (one call every {1e3 / args.fps:.0f} ms, median of {args.aruco_runs}): '
          f'{aruco_paced * 1e3:.2f} ms CPU; vision CPU per frame = {vision_per_frame / aruco_paced:.2f} x that')
    if aruco_during:
        aruco_window = pct(aruco_during, 50)
        print(f'  ArUco alone during the window (one call every {during.period:g} s, median of {len(aruco_during)}): '
              f'{aruco_window * 1e3:.2f} ms CPU; vision CPU per frame = {vision_per_frame / aruco_window:.2f} x that')
    if combined is not None:
        print(f'  camera_vision (one process): {1e3 * combined / max(1, frames):.2f} ms per world in all = capture '
              f'thread {1e3 * cpu["camera"] / max(1, frames):.2f} ms (counted as camera) + the rest '
              f'(counted as vision; of it, vision\'s frame thread {1e3 * direct_thread / max(1, frames):.2f} ms)')
        threads = {k[7:]: after[k][1] - before[k][1] for k in after if isinstance(k, str) and k.startswith('thread ')
                   and k in before}
        print('  camera_vision by thread name, ms per world (OpenCV\'s workers take their creator\'s name): '
              + ', '.join(f'{n} {1e3 * v / max(1, frames):.2f}' for n, v in sorted(threads.items(), key=lambda e: -e[1])
                          if v > 0))
    v = probe.vision_values
    if v:  # vision's own counters (its diagnostics at the end of the window): where its CPU goes
        stages = ', '.join(f'{k[4:-3]} {v[k]}' for k in ('cpu_frame_mean_ms', 'cpu_frame_ms', 'cpu_take_ms',
                                                         'cpu_pipeline_ms',
                                                         'cpu_messages_ms', 'cpu_publish_ms') if k in v)
        kinds = ', '.join(f'{k[7:]} {v[k]}' for k in ('frames_tracking', 'frames_scan', 'frames_full',
                                                      'frames_segmented') if k in v)
        print(f'  vision callback CPU ms (its last 300 frames; medians but frame_mean): {stages}; '
              f'outside its callback: {vision_per_frame * 1e3 - float(v.get("cpu_frame_mean_ms", "nan")):.2f} ms '
              f'per frame (take, executor, DDS threads)')
        print(f'  vision frames since start: {kinds}')
    return True


def main() -> int:
    # A SIGTERM (a `kill`, a timeout) ends the run through the finally blocks, which stop the graph:
    # killed outright, the bench left its whole graph running.
    signal.signal(signal.SIGTERM, lambda _sig, _frame: sys.exit(143))
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--modes', default='idle,walking,busy', help='comma-separated: idle, walking, busy')
    ap.add_argument('--seconds', type=float, default=30.0, help='measurement window per mode')
    ap.add_argument('--fps', type=float, default=30.0, help='camera rate')
    ap.add_argument('--busy', type=int, default=1, help='busy-loop processes in the busy mode')
    ap.add_argument('--scenario', default='nine', help='scenario of the walking modes')
    ap.add_argument('--robots', default=str(SCENARIOS / 'robots9.yaml'), help='robots file of the walking modes')
    ap.add_argument('--arena', default=str(ROOT / 'config' / 'arena.yaml'), help='arena file of the walking modes')
    ap.add_argument('--goals', choices=('near', 'lanes'), default='near',
                    help="walking goals: 'near' = random goals 15-30 cm away; 'lanes' = shuttle between each "
                         "robot's start and goal of the scenario file (the forty scenario)")
    ap.add_argument('--walk-timeout', type=float, default=45.0,
                    help='s to wait for every robot to walk before measuring anyway')
    ap.add_argument('--settle', type=float, default=5.0, help='s after start-up before the idle window')
    ap.add_argument('--aruco-runs', type=int, default=30)
    ap.add_argument('--separate-camera-vision', action='store_true',
                    help='camera and vision as two processes (the image through DDS), as before camera_vision')
    ap.add_argument('--param', action='append', default=[], metavar='NODE:NAME:=VALUE',
                    help="a node's parameter, passed to run.sh (e.g. vision:opencv_threads:=1); repeatable")
    args = ap.parse_args()
    modes = {
        'idle': Mode('idle', 'example1', ROOT / 'config' / 'robots.yaml', walk=False),
        'walking': Mode('walking', args.scenario, Path(args.robots), walk=True, arena=Path(args.arena)),
        'busy': Mode('busy', args.scenario, Path(args.robots), walk=True, busy=args.busy, arena=Path(args.arena)),
    }
    wanted = [m.strip() for m in args.modes.split(',') if m.strip()]
    unknown = [m for m in wanted if m not in modes]
    if unknown:
        ap.error(f'unknown modes {unknown}: choose from {", ".join(modes)}')
    print(f'ROS_DOMAIN_ID {private_domain()}; {os.cpu_count()} CPUs; load average {load_average()}', flush=True)
    ok = True
    for name in wanted:
        ok = run_mode(modes[name], args) and ok
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
