#!/usr/bin/env python3
"""Soak: the nine-robot graph for N minutes under random tasks and random faults, checked against truth.

    source scripts/env.sh && python bench/soak.py --minutes 10 [--seed 1] [--report soak.json] [--logs DIR]

What it does (issue 21, item 1; docs/reliability.md, "Soak"):

1. Starts ``scripts/run.sh --scenario nine`` (robots9.yaml with free serial ports, free
   arena/gateway/dashboard ports, a private ROS_DOMAIN_ID). run.sh restarts a part that dies,
   at most 5 times within 10 minutes (scripts/smart_graph.py RESTART_WINDOW); the soak kills
   one part at most ``KILLS_PER_WINDOW`` times in that window, so the budget is never used up.
2. Three concurrent clients at a steady rate (seeded RNG, goals only in free space): the
   ``smart`` CLI (move, ride, stop, clear_path and the shipped example nets with ``smart task``,
   preemptions = a new goal for a busy robot), the legacy gateway (a raw TCP client speaking
   the 7-byte protocol on one long-lived connection) and the dashboard (its WebSocket read
   all along, commands with ``POST /api/command``).
3. Random faults: ``/faults/link`` (0.5-5 s), ``/faults/camera`` (freeze), ``/faults/frames``
   (frame drops), ``/faults/latency`` (late frames), ``/place`` (a robot lifted and put
   elsewhere) and SIGKILL of a random product node.
4. Checks, all the time: ``/state`` polled at 10 Hz (collisions robot-robot and
   robot-obstacle, except the helper and the obstacle it pushes while its clear_path case runs;
   robots walking during a camera freeze or after their task ended), ``/smart/tasks`` (every
   case ends; none paused beyond pause_timeout, none running beyond ``--task-limit``), RSS and
   open fds of every node from /proc (least-squares slope), the node logs (no Traceback).
5. Prints the report (and writes it as JSON with ``--report``); exit code 1 when a check fails,
   2 when the graph could not be started.

Memory of the soak itself is bounded (rolling windows; counters; at most ``KEEP`` examples of
each kind of finding), so ``--minutes 60`` and longer run in the same footprint.
"""

from __future__ import annotations

import argparse
import collections
from collections.abc import Callable
import contextlib
import json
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
import urllib.error
import urllib.request

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'scripts'))
from smart_graph import MAX_RESTARTS, RESTART_WINDOW

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = 'nine'
ROBOTS9 = ROOT / 'src' / 'smart_sim' / 'scenarios' / 'robots9.yaml'
# camera_vision: run.sh runs camera and vision as one process on one host (--separate-camera-vision: two).
PRODUCT_NODES = ('bt_bridge', 'camera_vision', 'camera', 'vision', 'planner', 'supervisor', 'gateway', 'dashboard')
PART_NAMES = ('arena', *PRODUCT_NODES)
KEEP = 20  # examples kept of each kind of finding
# run.sh's restart budget (scripts/smart_graph.py): the soak kills one part at most two times fewer
# than run.sh restarts it within the window, so a kill never uses the budget up.
KILLS_PER_WINDOW = MAX_RESTARTS - 2
ARENA = (2.0, 1.5)
FOOTPRINT = 0.14  # m, both kinds (src/smart_common/kinds)
WALL_MARGIN = FOOTPRINT + 0.08
OBSTACLE_MARGIN = FOOTPRINT + 0.08
ROBOT_SPACING = 0.45  # m between a goal (or a placed robot) and any other robot or goal
STILL_TOL = 0.005  # m: a standing robot's truth pose changes less than this (it does not change at all)
STILL_TOL_THETA = 0.05  # rad
STOP_GRACE = 1.0  # s: STOP within 0.5 s (docs/reliability.md) + the keyframe the servos are in
SILENCE_GRACE = 4.5  # s after a supervisor kill: bt_bridge's max_silence (3 s) + a keyframe
LINK_GRACE = 2.5  # s after a link fault or a bt_bridge restart before a robot must stand (queued bytes play out)
RECONNECT_BACKOFF = 2.0  # s: bt_bridge retries a lost port every 1, then 2 s, so it reopens up to 2 s after the
                         # fault ends, and the robot stands up from its mid-step pose only then (a few mm)
PAUSE_TIMEOUT = 10.0  # s, the supervisor's pause_timeout (config/supervisor.yaml)
PAUSE_SLACK = 10.0  # s beyond it before a paused case counts as stuck
# Memory and fds: flat = least-squares slope below the bound, or a fitted rise over the fit window below
# the absolute bound (short runs: a 2.7 MB image buffer more or less is not a leak).
WARM_UP = 120.0  # s of each process's life left out of the fit (at least; half of its life for long ones)
RSS_SLOPE_MB_H = 30.0
RSS_RISE_MB = 20.0
FD_SLOPE_H = 12.0
FD_RISE = 6.0
MIN_POLL_RATE = 10.0  # Hz the truth must be polled at (the "the whole time")
FINAL = ('DONE', 'FAILED', 'CANCELLED')
STATE_NAMES = {0: 'RUNNING', 1: 'PAUSED', 2: 'DONE', 3: 'FAILED', 4: 'CANCELLED'}
EXCEPTION_RX = re.compile(r'Traceback \(most recent call last\)|Segmentation fault|core dumped|Fatal Python error')


# ---------------------------------------------------------------- helpers
def pct(values: list[float], q: float) -> float:
    if not values:
        return float('nan')
    s = sorted(values)
    return s[min(len(s) - 1, max(0, math.ceil(q / 100 * len(s)) - 1))]


def slope(points: list[tuple[float, float]]) -> float:
    """Least-squares slope dy/dx of ``points`` (0 for fewer than two distinct x)."""
    n = len(points)
    if n < 2:
        return 0.0
    mx = sum(p[0] for p in points) / n
    my = sum(p[1] for p in points) / n
    sxx = sum((p[0] - mx) ** 2 for p in points)
    if sxx <= 0:
        return 0.0
    return sum((p[0] - mx) * (p[1] - my) for p in points) / sxx


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def http(url: str, body: dict | None = None, timeout: float = 5.0, headers: dict | None = None) -> tuple[int, dict]:
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(url, data=data, headers={'Content-Type': 'application/json', **(headers or {})})
    try:
        with urllib.request.urlopen(req, timeout=timeout) as resp:
            return resp.status, json.loads(resp.read() or b'{}')
    except urllib.error.HTTPError as err:
        try:
            return err.code, json.loads(err.read() or b'{}')
        except ValueError:
            return err.code, {}


def rect_distance(px: float, py: float, ob: dict) -> float:
    """Distance from a point to an obstacle rectangle of /state (0 inside)."""
    c, s = math.cos(ob['theta']), math.sin(ob['theta'])
    dx, dy = px - ob['x'], py - ob['y']
    lx, ly = c * dx + s * dy, -s * dx + c * dy
    ex = max(abs(lx) - ob['size_x'] / 2, 0.0)
    ey = max(abs(ly) - ob['size_y'] / 2, 0.0)
    return math.hypot(ex, ey)


def segment_clear(a: tuple[float, float], b: tuple[float, float], obstacles: list[dict], margin: float) -> bool:
    n = max(2, int(math.dist(a, b) / 0.02) + 1)
    for i in range(n + 1):
        x = a[0] + (b[0] - a[0]) * i / n
        y = a[1] + (b[1] - a[1]) * i / n
        if not (margin <= x <= ARENA[0] - margin and margin <= y <= ARENA[1] - margin):
            return False
        if any(rect_distance(x, y, ob) < margin for ob in obstacles):
            return False
    return True


# ---------------------------------------------------------------- processes of the graph
def proc_children(parent: int) -> dict[str, int]:
    """part name -> pid of the direct children of run.sh's python that run a part."""
    found: dict[str, int] = {}
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            raw = Path(f'/proc/{entry}/stat').read_text()
            if int(raw[raw.rindex(')') + 2:].split()[1]) != parent:
                continue
            words = Path(f'/proc/{entry}/cmdline').read_bytes().split(b'\0')
        except (OSError, ValueError):
            continue
        for word in words:
            base = os.path.basename(word.decode(errors='replace'))
            if base in PART_NAMES:
                found[base] = int(entry)
                break
    return found


def rss_and_fds(pid: int) -> tuple[float, int] | None:
    """(RSS in MB, open fds) of ``pid``, None when it is gone."""
    try:
        status = Path(f'/proc/{pid}/status').read_text()
        fds = len(os.listdir(f'/proc/{pid}/fd'))
    except OSError:
        return None
    m = re.search(r'^VmRSS:\s+(\d+) kB', status, re.M)
    return (int(m.group(1)) / 1024.0 if m else 0.0), fds


# ---------------------------------------------------------------- the record of the run
class Task:
    __slots__ = ('client', 'end', 'first', 'goal', 'key', 'kind', 'last_change', 'marking', 'message', 'net',
                 'paused_since', 'pushed', 'reached_push', 'robots', 'state', 'stuck')

    def __init__(self, key: tuple[int, str], net: str, robots: list[int], now: float) -> None:
        self.key = key
        self.net = net
        self.robots = robots
        self.first = now
        self.last_change = now
        self.state = 'RUNNING'
        self.marking: set[str] = set()
        self.message = ''
        self.end: float | None = None
        self.paused_since: float | None = None
        self.client = ''
        self.kind = ''
        self.goal: tuple[float, float] | None = None
        self.pushed: int | None = None  # the obstacle the helper of a clear_path case pushes
        self.reached_push = False  # a clear_path case whose marking reached 'pushing'
        self.stuck = False


class Record:
    """Everything the soak saw, behind one lock; counters and bounded example lists only."""

    def __init__(self, robots: list[int], task_limit: float) -> None:
        self.lock = threading.RLock()
        self.robots = robots
        self.task_limit = task_limit
        self.t0 = time.monotonic()
        self.epoch = 0  # supervisor incarnation (its task ids start again after a restart)
        self.tasks: dict[tuple[int, str], Task] = {}
        self.tasks_seen = 0  # TaskStates received (the system case's too)
        self.finished = collections.Counter()  # (net, client, kind, state) of ended tasks
        self.lost = collections.Counter()  # open cases of a killed supervisor
        self.requests = collections.Counter()  # (client, kind, answer)
        self.pending: dict[int, float] = {}  # robot -> monotonic time until which a request may start it
        self.unclaimed = collections.Counter()  # accepted requests whose case was not seen
        self.goals: dict[int, tuple[float, float]] = {}  # robot -> goal of its last accepted request
        self.faults = collections.Counter()
        self.kills = collections.Counter()
        self.kill_times: dict[str, collections.deque] = collections.defaultdict(lambda: collections.deque(maxlen=50))
        self.freezes: list[list[float]] = []  # [start, end] of camera freezes (the last few)
        self.link_faults: dict[int, float] = {}  # robot -> time until which its link is (or just was) down
        self.all_links_until = 0.0  # bt_bridge restarting
        self.silence_until = 0.0  # supervisor killed: bt_bridge stops robots after max_silence
        self.collisions = collections.Counter()
        self.collision_examples: list[dict] = []
        self.exempt_pushes = 0
        self.clear_path_cases = 0  # clear_path cases seen, and those whose helper got to push
        self.clear_path_pushed = 0
        self.stuck: list[dict] = []
        self.walks_stale: list[dict] = []
        self.walks_idle: list[dict] = []
        self.walks_stale_n = 0
        self.walks_idle_n = 0
        self.stop_latency: list[float] = []  # freeze -> first STOP of each walking robot, s
        self.still_latency: list[float] = []  # freeze -> robot standing per /state, s
        self.no_stop = 0
        self.stops_seen: dict[int, collections.deque] = {r: collections.deque(maxlen=50) for r in robots}
        self.poll_times: collections.deque = collections.deque(maxlen=600)
        self.polls = 0
        self.first_poll = 0.0
        self.poll_errors = 0
        self.max_poll_gap = 0.0
        self.ws_messages = 0
        self.ws_last = 0.0
        self.ws_connects = 0
        self.gateway_replies = 0
        self.gateway_done = collections.Counter()
        self.unexpected_exits: list[str] = []
        self.notes: list[str] = []
        self.timeline: collections.deque = collections.deque(maxlen=300)  # (s, what): faults and kills, the last few
        self.poses: dict[int, collections.deque] = {r: collections.deque(maxlen=120) for r in robots}
        self.truth: dict = {}
        self.truth_at = 0.0
        self.placed: dict[int, float] = {}  # robot -> time it was put down elsewhere
        self.anchors: dict[int, tuple] = {}  # robot -> its pose when it last had to start standing

    def now(self) -> float:
        return time.monotonic() - self.t0

    def event(self, what: str) -> None:
        with self.lock:
            self.timeline.append((round(self.now(), 1), what))

    def example(self, bucket: list, item: dict) -> None:
        if len(bucket) < KEEP:
            bucket.append(item)

    # ---------------------------------------------------------- tasks
    def active_robots(self) -> set[int]:
        with self.lock:
            return {r for t in self.tasks.values() if t.end is None for r in t.robots}

    def on_task(self, task_id: str, net: str, robots: list[int], places: list[str], state: str, message: str) -> None:
        now = time.monotonic()
        with self.lock:
            self.tasks_seen += 1
            key = (self.epoch, task_id)
            t = self.tasks.get(key)
            if t is None:
                if not robots:  # the example1 system case
                    return
                t = self.tasks[key] = Task(key, net, robots, now)
                self._attribute(t, now)
                self.clear_path_cases += net == 'clear_path'
            if t.end is not None:
                return
            if t.net == 'clear_path' and 'pushing' in places and not t.reached_push:
                t.reached_push = True
                self.clear_path_pushed += 1
            t.marking = set(places)
            t.message = message
            if state != t.state:
                t.last_change = now
            t.state = state
            if state == 'PAUSED':
                t.paused_since = t.paused_since or now
            else:
                t.paused_since = None
            if state in FINAL:
                self._end(t, state, now)

    def _attribute(self, t: Task, now: float) -> None:
        """A new case is the supervisor's own until a client's answer claims it (the TaskState comes first)."""
        t.client, t.kind = 'supervisor', t.net  # collision cases, children of a task net

    def _end(self, t: Task, state: str, now: float) -> None:
        t.state = state
        t.end = now
        self.finished[(t.net, t.client, t.kind, state)] += 1
        for r in t.robots:
            if not any(o.end is None and r in o.robots for o in self.tasks.values() if o is not t):
                self.goals.pop(r, None)
        # keep finished tasks only briefly (bounded memory)
        for k in [k for k, o in self.tasks.items() if o.end is not None and now - o.end > 60.0]:
            del self.tasks[k]

    def claim(self, robot: int, client: str, kind: str, task_id: str = '', goal: tuple | None = None) -> None:
        """A client's request for ``robot`` was accepted: its case is the one with ``task_id``, or (the gateway
        answers without one) the newest unclaimed goto/free_ride case of the robot from the last 5 s."""
        now = time.monotonic()
        with self.lock:
            if task_id:
                t = self.tasks.get((self.epoch, task_id))
            else:
                mine = [o for o in self.tasks.values() if o.client == 'supervisor' and robot in o.robots
                        and o.net in ('goto', 'free_ride') and now - o.first < 5.0]
                t = max(mine, key=lambda o: o.first, default=None)
            if t is None:
                self.unclaimed[(client, kind)] += 1
                return
            if t.client == 'supervisor':
                if t.end is not None:  # ended before the answer came: move its count over
                    self.finished[(t.net, t.client, t.kind, t.state)] -= 1
                    self.finished[(t.net, client, kind, t.state)] += 1
                t.client, t.kind = client, kind
                t.goal = goal

    def request(self, client: str, kind: str, robots: list[int], answer: str) -> None:
        with self.lock:
            self.requests[(client, kind, answer)] += 1
            for r in robots:
                self.pending[r] = time.monotonic() + 1.5

    def in_flight(self, robots: list[int], seconds: float = 60.0) -> None:
        with self.lock:
            for r in robots:
                self.pending[r] = time.monotonic() + seconds

    def supervisor_killed(self) -> None:
        now = time.monotonic()
        with self.lock:
            for t in self.tasks.values():
                if t.end is None:
                    t.end = now
                    t.state = 'LOST'
                    self.lost[t.net] += 1
            self.epoch += 1
            self.silence_until = now + SILENCE_GRACE
            self.goals.clear()

    def check_tasks(self) -> None:
        now = time.monotonic()
        with self.lock:
            for t in self.tasks.values():
                if t.end is not None or t.stuck:
                    continue
                why = None
                if t.paused_since is not None and now - t.paused_since > PAUSE_TIMEOUT + PAUSE_SLACK:
                    why = f'paused for {now - t.paused_since:.0f} s (pause_timeout {PAUSE_TIMEOUT:.0f} s): {t.message}'
                elif now - t.first > self.task_limit:
                    why = f'running for {now - t.first:.0f} s (limit {self.task_limit:.0f} s)'
                if why:
                    t.stuck = True
                    self.example(self.stuck, {'task': t.key[1], 'net': t.net, 'robots': t.robots, 'client': t.client,
                                              'kind': t.kind, 'why': why, 'marking': sorted(t.marking),
                                              'at': round(now - self.t0, 1)})

    # ---------------------------------------------------------- truth
    def must_stand(self, robot: int, now: float) -> str | None:
        """Why ``robot`` must be standing now (None: it may walk)."""
        if now < self.silence_until or now < self.all_links_until or now < self.link_faults.get(robot, 0.0):
            return None
        if now < self.pending.get(robot, 0.0) or now - self.placed.get(robot, -1e9) < 0.5:
            return None
        riding = any(t.end is None and t.net == 'free_ride' and robot in t.robots for t in self.tasks.values())
        ended = max((t.end for t in self.tasks.values() if robot in t.robots and t.end is not None), default=0.0)
        if now - ended < STOP_GRACE:  # its case just ended (a STOP went out): the servos finish their keyframe
            return None
        for start, end in self.freezes[-3:]:
            if start + STOP_GRACE <= now <= end and not riding:  # a free ride is open loop: the camera is not needed
                return 'camera frozen'
        if any(t.end is None and robot in t.robots for t in self.tasks.values()):
            return None
        return 'no task'

    def on_truth(self, state: dict, at: float) -> None:
        with self.lock:
            self.polls += 1
            self.first_poll = self.first_poll or at
            if self.poll_times:
                self.max_poll_gap = max(self.max_poll_gap, at - self.poll_times[-1])
            self.poll_times.append(at)
            self.truth, self.truth_at = state, at
            for r in state['robots']:
                rid = r['id']
                if rid not in self.poses:
                    continue
                poses = self.poses[rid]
                why = self.must_stand(rid, at)
                poses.append((at, r['x'], r['y'], r['theta'], why))
                self._check_still(rid, poses)

    def _check_still(self, rid: int, poses: collections.deque) -> None:
        """A robot that must stand moved from where it stood when the standing stretch began."""
        at, x, y, th, why = poses[-1]
        anchor = self.anchors.get(rid)
        if why is None:
            self.anchors.pop(rid, None)
            return
        if anchor is None or anchor[4] != why:
            self.anchors[rid] = poses[-1]
            return
        moved = math.hypot(x - anchor[1], y - anchor[2])
        turned = abs(math.atan2(math.sin(th - anchor[3]), math.cos(th - anchor[3])))
        if moved > STILL_TOL or turned > STILL_TOL_THETA:
            last = max((t for t in self.tasks.values() if rid in t.robots), key=lambda t: t.first, default=None)
            item = {'robot': rid, 'why': why, 'moved_mm': round(moved * 1000, 1), 'turned_rad': round(turned, 3),
                    'over_s': round(at - anchor[0], 2), 'at': round(at - self.t0, 1),
                    'last_case': None if last is None else {
                        'task': last.key[1], 'net': last.net, 'client': last.client, 'kind': last.kind,
                        'state': last.state, 'message': last.message[:120],
                        'ended_s_ago': None if last.end is None else round(at - last.end, 2)}}
            if why == 'camera frozen':
                self.walks_stale_n += 1
                self.example(self.walks_stale, item)
            else:
                self.walks_idle_n += 1
                self.example(self.walks_idle, item)
            self.anchors[rid] = poses[-1]  # a new stretch: one walk is counted once per STILL_TOL

    def collision(self, ev: dict, at: float) -> None:
        kind, a, b = ev['kind'], ev['a'], ev['b']
        with self.lock:
            if kind == 'robot-obstacle':
                for t in self.tasks.values():
                    recent = t.end is None or at - t.end < 3.0
                    if t.net == 'clear_path' and len(t.robots) >= 2 and t.robots[1] == a and recent:
                        if t.pushed is None and t.marking & {'helper_walking', 'helper_ready', 'pushing', 'pushed'}:
                            t.pushed = b
                        if t.pushed == b:
                            self.exempt_pushes += 1
                            return
            self.collisions[kind] += 1
            active = sorted((t.key[1], t.net, sorted(t.marking)) for t in self.tasks.values()
                            if t.end is None and (a in t.robots or (kind == 'robot-robot' and b in t.robots)))
            self.example(self.collision_examples, {**ev, 'at': round(at - self.t0, 1), 'cases': active})


# ---------------------------------------------------------------- ROS watcher (tasks, STOPs)
class RosWatch:
    def __init__(self, record: Record, robots: list[int]) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        from smart_msgs.msg import MotionCommand, TaskState

        self.rclpy = rclpy
        self.record = record
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('smart_soak', context=self.context)
        reliable = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(TaskState, '/smart/tasks', self._task, reliable)
        self._stop_primitive = MotionCommand.STOP
        for rid in robots:
            self.node.create_subscription(MotionCommand, f'/smart/robot_{rid}/motion', self._motion, reliable)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, name='ros', daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        with contextlib.suppress(Exception):
            self.executor.spin()

    def _task(self, m) -> None:
        self.record.on_task(m.task_id, m.net, list(m.robot_ids), list(m.places), STATE_NAMES.get(m.state, '?'),
                            m.message)

    def _motion(self, m) -> None:
        if m.primitive == self._stop_primitive:
            with self.record.lock:
                q = self.record.stops_seen.get(m.robot_id)
                if q is not None:
                    q.append(time.monotonic())

    def close(self) -> None:
        self.executor.shutdown(2.0)
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


# ---------------------------------------------------------------- the soak
class Soak:
    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.rng = random.Random(args.seed)
        self.stop = threading.Event()
        self.quiet = threading.Event()  # no new faults or tasks (the end of the run)
        self.logs = Path(args.logs).resolve()
        self.logs.mkdir(parents=True, exist_ok=True)
        self.arena_port, self.gateway_port, self.dashboard_port = free_port(), free_port(), free_port()
        self.base = f'http://127.0.0.1:{self.arena_port}'
        self.robots_file = self.logs / 'robots9.yaml'
        doc = yaml.safe_load(ROBOTS9.read_text())
        for entry in doc['robots']:
            entry['serial_url'] = f'socket://127.0.0.1:{free_port()}'
        self.robots_file.write_text(yaml.safe_dump(doc, sort_keys=False))
        self.robot_ids = [int(e['id']) for e in doc['robots']]
        self.record = Record(self.robot_ids, args.task_limit)
        self.run: subprocess.Popen | None = None
        self.run_lines: collections.deque = collections.deque(maxlen=400)
        self.exits_reported: list[str] = []
        self.ros: RosWatch | None = None
        self.mem: dict[tuple[str, int], list[tuple[float, float, int]]] = {}
        self.pids: dict[str, int] = {}
        self.killed_pids: set[int] = set()
        self.env = dict(os.environ)

    # ---------------------------------------------------------- graph
    def start_graph(self) -> bool:
        cmd = [str(ROOT / 'scripts/run.sh'), '--scenario', SCENARIO, '--robots', str(self.robots_file),
               '--arena-port', str(self.arena_port), '--gateway-port', str(self.gateway_port),
               '--dashboard-port', str(self.dashboard_port), '--log-dir', str(self.logs / 'graph'),
               '--startup-timeout', '120']
        print('starting:', ' '.join(cmd), flush=True)
        self.run = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                    start_new_session=True, env=self.env)
        threading.Thread(target=self._pump, daemon=True).start()
        deadline = time.monotonic() + 300
        while not any('SMART is up' in ln for ln in list(self.run_lines)):
            if self.run.poll() is not None or time.monotonic() > deadline:
                print(''.join(self.run_lines), file=sys.stderr)
                return False
            time.sleep(0.2)
        self.pids = proc_children(self.run.pid)
        return True

    def _pump(self) -> None:
        assert self.run is not None and self.run.stdout is not None
        for line in self.run.stdout:
            self.run_lines.append(line)
            m = re.match(r'(\w+) exited with code (-?\d+)', line)
            if m:
                self.exits_reported.append(f'{m.group(1)} ({m.group(2)})')

    def stop_graph(self) -> int | None:
        if self.run is None:
            return None
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.run.pid, signal.SIGINT)
        try:
            return self.run.wait(60)
        except subprocess.TimeoutExpired:
            os.killpg(self.run.pid, signal.SIGKILL)
            return self.run.wait(10)

    def graph_alive(self) -> bool:
        return self.run is not None and self.run.poll() is None

    # ---------------------------------------------------------- free space
    def truth(self) -> dict:
        with self.record.lock:
            return self.record.truth

    def free_point(self, rng: random.Random, near: tuple[float, float] | None = None, lo: float = 0.2,
                   hi: float = 0.7, exclude: tuple[int, ...] = ()) -> tuple[float, float] | None:
        """A point in free space: inside the walls, off the obstacles, away from robots and their goals."""
        st = self.truth()
        if not st:
            return None
        obstacles = st['obstacles']
        with self.record.lock:
            goals = [g for r, g in self.record.goals.items() if r not in exclude]
        others = [(r['x'], r['y']) for r in st['robots'] if r['id'] not in exclude]
        for _ in range(200):
            if near is None:
                x = rng.uniform(WALL_MARGIN, ARENA[0] - WALL_MARGIN)
                y = rng.uniform(WALL_MARGIN, ARENA[1] - WALL_MARGIN)
            else:
                a, d = rng.uniform(-math.pi, math.pi), rng.uniform(lo, hi)
                x, y = near[0] + d * math.cos(a), near[1] + d * math.sin(a)
            if not (WALL_MARGIN <= x <= ARENA[0] - WALL_MARGIN and WALL_MARGIN <= y <= ARENA[1] - WALL_MARGIN):
                continue
            if any(rect_distance(x, y, ob) < OBSTACLE_MARGIN for ob in obstacles):
                continue
            if any(math.dist((x, y), p) < ROBOT_SPACING for p in others + goals):
                continue
            return round(x, 3), round(y, 3)
        return None

    def pose(self, rid: int) -> tuple[float, float] | None:
        st = self.truth()
        for r in st.get('robots', []):
            if r['id'] == rid:
                return r['x'], r['y']
        return None

    def pick(self, rng: random.Random, idle: bool = True, n: int = 1) -> list[int] | None:
        active = self.record.active_robots()
        with self.record.lock:
            now = time.monotonic()
            pending = {r for r, until in self.record.pending.items() if until > now}
        pool = [r for r in self.robot_ids if (r not in active) == idle and r not in pending]
        if len(pool) < n:
            return None
        return rng.sample(pool, n)

    # ---------------------------------------------------------- threads
    def poll_truth(self) -> None:
        seen: collections.deque = collections.deque(maxlen=400)
        seen_set: set = set()
        counts: dict[str, int] | None = None
        period = 1.0 / self.args.poll_rate
        next_t = time.monotonic()
        while not self.stop.is_set():
            next_t += period
            try:
                status, st = http(f'{self.base}/state', timeout=2.0)
            except (OSError, ValueError):
                self.record.poll_errors += 1
                status, st = 0, {}
            at = time.monotonic()
            if status == 200:
                self.record.on_truth(st, at)
                for ev in st.get('collision_events', []):
                    if ev['kind'] not in ('robot-robot', 'robot-obstacle'):
                        continue
                    key = (ev['time'], ev['kind'], ev['a'], ev['b'])
                    if key in seen_set:
                        continue
                    if len(seen) == seen.maxlen:
                        seen_set.discard(seen[0])
                    seen.append(key)
                    seen_set.add(key)
                    self.record.collision(ev, at)
                new_counts = st.get('collision_counts', {})
                if counts is not None:
                    for kind in ('robot-robot', 'robot-obstacle'):
                        if new_counts.get(kind, 0) - counts.get(kind, 0) > 100:
                            self.record.notes.append(f'more than 100 {kind} contacts between two polls')
                counts = new_counts
            self.record.check_tasks()
            delay = next_t - time.monotonic()
            if delay > 0:
                self.stop.wait(delay)
            elif delay < -1.0:  # far behind: start again from now (a late poll is caught up, a lost second is not)
                next_t = time.monotonic()

    def sample_procs(self) -> None:
        while not self.stop.is_set():
            if self.run is not None:
                pids = proc_children(self.run.pid)
                now = self.record.now()
                for name, pid in pids.items():
                    old = self.pids.get(name)
                    if old is not None and old != pid and old not in self.killed_pids:
                        self.record.unexpected_exits.append(f'{name} (pid {old}) at {now:.0f} s')
                        if name == 'supervisor':
                            self.record.supervisor_killed()
                    self.pids[name] = pid
                    m = rss_and_fds(pid)
                    if m is not None:
                        series = self.mem.setdefault((name, pid), [])
                        series.append((now, m[0], m[1]))
            self.stop.wait(self.args.sample_period)

    def ws_reader(self) -> None:
        import asyncio

        import aiohttp

        async def main() -> None:
            async with aiohttp.ClientSession() as session:
                while not self.stop.is_set():
                    try:
                        async with session.ws_connect(f'http://127.0.0.1:{self.dashboard_port}/ws',
                                                      heartbeat=10, max_msg_size=64 * 1024 * 1024) as ws:
                            self.record.ws_connects += 1
                            while not self.stop.is_set():
                                try:
                                    msg = await ws.receive(timeout=1.0)
                                except asyncio.TimeoutError:
                                    continue
                                if msg.type in (aiohttp.WSMsgType.TEXT, aiohttp.WSMsgType.BINARY):
                                    self.record.ws_messages += 1
                                    self.record.ws_last = time.monotonic()
                                elif msg.type in (aiohttp.WSMsgType.CLOSED, aiohttp.WSMsgType.ERROR,
                                                  aiohttp.WSMsgType.CLOSE):
                                    break
                    except (aiohttp.ClientError, OSError, asyncio.TimeoutError):
                        pass
                    await asyncio.sleep(1.0)

        asyncio.run(main())

    # -------------------------------------------------- clients
    def steady(self, rng: random.Random, period: float, act) -> None:
        """Call ``act(rng)`` every ``period`` s (± 30 %), until the end."""
        next_t = time.monotonic() + rng.uniform(0, period)
        while not self.stop.is_set():
            self.stop.wait(max(0.0, next_t - time.monotonic()))
            if self.stop.is_set():
                return
            next_t = time.monotonic() + period * rng.uniform(0.7, 1.3)
            if self.quiet.is_set():
                continue
            try:
                act(rng)
            except Exception as err:  # a client bug must not end the soak unnoticed
                self.record.notes.append(f'client error: {type(err).__name__}: {err}')

    # CLI -----------------------------------------------------------------
    def cli(self, argv: list[str]) -> dict:
        try:
            out = subprocess.run(['smart', '--timeout', '10', *argv], capture_output=True, text=True, timeout=40,
                                 env=self.env)
        except subprocess.TimeoutExpired:
            return {'accepted': False, 'reason_name': 'cli_timeout', 'message': 'smart did not exit in 40 s'}
        for line in out.stdout.splitlines():
            with contextlib.suppress(ValueError):
                return json.loads(line)
        return {'accepted': False, 'reason_name': f'exit_{out.returncode}', 'message': (out.stderr or '')[-200:]}

    def cli_act(self, rng: random.Random) -> None:
        kind = rng.choices(['move', 'preempt', 'ride', 'stop', 'clear_path', 'net'], [4, 2, 1, 1, 2, 2.5])[0]
        if kind == 'net':
            self.cli_net(rng)
            return
        if kind == 'clear_path':
            self.clear_path(rng, 'cli')
            return

        def send(what: str, rid: int, arg) -> dict:
            if what == 'move':
                return self.cli(['move', '--json', str(rid), str(arg[0]), str(arg[1])])
            if what == 'ride':
                return self.cli(['ride', '--json', str(rid), arg[0], str(arg[1])])
            return self.cli(['stop', '--json', str(rid)])

        self.robot_request(rng, 'cli', kind, send, stop_all=0.05)

    def robot_request(self, rng: random.Random, client: str, kind: str, send: Callable[[str, int, Any], dict],
                      stop_all: float = 0.0) -> None:
        """A move, preemption, ride or stop for a picked robot; ``send(what, robot, arg)`` asks ``client``."""
        robots = self.pick(rng, idle=kind not in ('preempt', 'stop'))
        if robots is None:
            return
        rid = robots[0]
        if kind in ('move', 'preempt'):
            here = self.pose(rid)
            goal = here and self.free_point(rng, here, exclude=(rid,))
            if not goal:
                return
            self.record.in_flight([rid])
            self.answered(client, kind, [rid], send('move', rid, goal), goal)
        elif kind == 'ride':
            prim, steps = self.safe_ride(rng, rid)
            self.record.in_flight([rid])
            self.answered(client, 'ride', [rid], send('ride', rid, (prim, steps)))
        else:
            target = 0 if stop_all and rng.random() < stop_all else rid
            v = send('stop', target, None)
            self.record.request(client, 'stop_all' if target == 0 else 'stop', [], 'ok' if v.get('accepted') else
                                v.get('reason_name', '?'))

    def answered(self, client: str, kind: str, robots: list[int], v: dict, goal: tuple | None = None) -> None:
        ok = bool(v.get('accepted'))
        if ok:
            self.record.claim(robots[0], client, kind, v.get('task_id', ''), goal)
            if goal is not None:
                with self.record.lock:
                    self.record.goals[robots[0]] = goal
        self.record.request(client, kind, robots, 'accepted' if ok else v.get('reason_name', '?'))

    def safe_ride(self, rng: random.Random, rid: int) -> tuple[str, int]:
        """A free ride that cannot hit anything: turns, or a few steps along a clear line."""
        st = self.truth()
        me = next((r for r in st.get('robots', ()) if r['id'] == rid), None)
        prim = rng.choice(['forward', 'backward', 'left', 'right'])
        steps = rng.randint(1, 4)
        if me is None:  # no truth polled yet: a turn in place hits nothing
            return rng.choice(['left', 'right']), steps
        if prim in ('forward', 'backward'):
            sign = 1 if prim == 'forward' else -1
            reach = steps * 0.05 + 0.03
            end = (me['x'] + sign * reach * math.cos(me['theta']), me['y'] + sign * reach * math.sin(me['theta']))
            others = [(r['x'], r['y']) for r in st['robots'] if r['id'] != rid]
            if not segment_clear((me['x'], me['y']), end, st['obstacles'], FOOTPRINT + 0.05) or any(
                    math.dist(end, p) < 0.5 for p in others):
                prim = rng.choice(['left', 'right'])
        return prim, steps

    def cli_net(self, rng: random.Random) -> None:
        name = rng.choice(['patrol', 'rendezvous', 'gatekeeper', 'escort', 'recovery'])
        n = 1 if name == 'patrol' else 2
        robots = self.pick(rng, n=n)
        if robots is None:
            return
        a = self.pose(robots[0])
        b = self.pose(robots[-1])
        if a is None or b is None:
            return
        argv = ['task', '--json', name, *map(str, robots)]
        goal = None
        if name == 'patrol':
            p1 = self.free_point(rng, a, 0.2, 0.5, exclude=(robots[0],))
            p2 = p1 and self.free_point(rng, p1, 0.2, 0.5, exclude=(robots[0],))
            if not p2:
                return
            argv += ['--param', f'points={p1[0]},{p1[1]};{p2[0]},{p2[1]}', '--param', 'laps=1']
            goal = p2
        elif name == 'rendezvous':
            pa = self.free_point(rng, a, exclude=tuple(robots))
            pb = pa and self.free_point(rng, b, exclude=tuple(robots))
            if not pb or math.dist(pa, pb) < ROBOT_SPACING:
                return
            argv += ['--param', f'a={pa[0]},{pa[1]}', '--param', f'b={pb[0]},{pb[1]}']
            goal = pa
        elif name == 'gatekeeper':
            gate = self.free_point(rng, a, 0.2, 0.4, exclude=tuple(robots))
            ag = gate and self.free_point(rng, gate, 0.2, 0.4, exclude=tuple(robots))
            bg = ag and self.free_point(rng, b, 0.2, 0.5, exclude=tuple(robots))
            if not bg or math.dist(ag, bg) < ROBOT_SPACING or math.dist(gate, bg) < ROBOT_SPACING:
                return
            argv += ['--param', f'gate={gate[0]},{gate[1]}', '--param', f'a_goal={ag[0]},{ag[1]}',
                     '--param', f'b_goal={bg[0]},{bg[1]}']
            goal = ag
        else:  # escort, recovery: A walks to a goal; B follows / clears the way
            goal = self.free_point(rng, a, 0.3, 0.7, exclude=tuple(robots))
            if not goal:
                return
            argv += ['--goal', str(goal[0]), str(goal[1])]
        self.record.in_flight(robots)
        v = self.cli(argv)
        self.answered('cli', name, robots, v, goal)

    def clear_path(self, rng: random.Random, client: str) -> None:
        """clear_path with A, a helper B and a goal beyond a movable obstacle (or anywhere when none fits)."""
        robots = self.pick(rng, n=2)
        st = self.truth()
        if robots is None or not st:
            return
        a = self.pose(robots[0])
        if a is None:
            return
        goal = None
        movable = [ob for ob in st['obstacles'] if ob['movable']]
        rng.shuffle(movable)
        for ob in movable:
            d = math.dist(a, (ob['x'], ob['y']))
            if not 0.3 < d < 0.8:
                continue
            ux, uy = (ob['x'] - a[0]) / d, (ob['y'] - a[1]) / d
            for beyond in (0.3, 0.4, 0.5):
                g = (round(ob['x'] + ux * beyond, 3), round(ob['y'] + uy * beyond, 3))
                if self.free_point(random.Random(0), g, 0.0, 0.0, exclude=tuple(robots)) is not None:
                    goal = g
                    break
            if goal:
                break
        goal = goal or self.free_point(rng, a, exclude=tuple(robots))
        if not goal:
            return
        self.record.in_flight(robots)
        if client == 'cli':
            v = self.cli(['task', '--json', 'clear_path', str(robots[0]), str(robots[1]), '--goal', str(goal[0]),
                          str(goal[1])])
        else:
            v = self.dashboard_post({'command': 'run_task', 'name': 'clear_path', 'robot_ids': robots,
                                     'x': goal[0], 'y': goal[1]})
        self.answered(client, 'clear_path', robots, v, goal)

    # dashboard ---------------------------------------------------------------
    def dashboard_post(self, body: dict) -> dict:
        try:
            status, v = http(f'http://127.0.0.1:{self.dashboard_port}/api/command', body, timeout=15)
        except (OSError, ValueError) as err:
            return {'accepted': False, 'reason_name': 'unreachable', 'message': str(err)}
        if status != 200:
            v = {**v, 'accepted': False, 'reason_name': f'http_{status}' + (f' {v["error"]}' if v.get('error') else '')}
        return v

    def dashboard_act(self, rng: random.Random) -> None:
        kind = rng.choices(['move', 'preempt', 'ride', 'stop', 'clear_path'], [5, 2, 1.5, 1, 1.5])[0]
        if kind == 'clear_path':
            self.clear_path(rng, 'dashboard')
            return
        def send(what: str, rid: int, arg) -> dict:
            if what == 'move':
                return self.dashboard_post({'command': 'move_to', 'robot_id': rid, 'x': arg[0], 'y': arg[1]})
            if what == 'ride':
                return self.dashboard_post({'command': 'free_ride', 'robot_id': rid, 'primitive': arg[0],
                                            'steps': arg[1]})
            return self.dashboard_post({'command': 'stop', 'robot_id': rid})

        self.robot_request(rng, 'dashboard', kind, send)

    # legacy gateway -----------------------------------------------------------
    def gateway(self) -> None:
        """One connection (again after a gateway restart); a request every period, replies read by a thread."""
        rng = random.Random(self.args.seed * 1000 + 3)
        sock: socket.socket | None = None
        waiting: collections.deque = collections.deque()  # (cmd, robot, kind, goal) in reply order
        lock = threading.Lock()

        def reader(s: socket.socket) -> None:
            buf = b''
            while not self.stop.is_set():
                try:
                    data = s.recv(4096)
                except OSError:
                    return
                if not data:
                    return
                buf += data
                while len(buf) >= 7:
                    frame, buf = buf[:7], buf[7:]
                    self.record.gateway_replies += 1
                    cmd, status = chr(frame[0]), chr(frame[3])
                    if cmd == '1' and status in 'DF':  # a MOVE_TO ended
                        self.record.gateway_done[status] += 1
                        continue
                    with lock:
                        if not waiting:
                            continue
                        _cmd, r, kind, goal = waiting.popleft()
                    if kind == 'where':
                        self.record.request('gateway', 'where', [], 'not seen' if frame[3] == 255 else 'seen')
                        continue
                    answer = {'0': 'accepted', '1': 'unknown_command', '2': 'unknown_robot', '3': 'out_of_range',
                              '4': 'no_path', '5': 'unavailable', '8': 'rate_limited', '9': 'malformed'}.get(status,
                                                                                                          status)
                    robots = [] if kind in ('stop', 'where') else [r]
                    if answer == 'accepted' and robots:
                        self.record.claim(r, 'gateway', kind, '', goal)
                        if goal is not None:
                            with self.record.lock:
                                self.record.goals[r] = goal
                    self.record.request('gateway', kind, robots, answer)

        next_t = time.monotonic()
        while not self.stop.is_set():
            if sock is None:
                try:
                    sock = socket.create_connection(('127.0.0.1', self.gateway_port), timeout=2.0)
                    sock.settimeout(None)
                    with lock:
                        waiting.clear()
                    threading.Thread(target=reader, args=(sock,), daemon=True).start()
                except OSError:
                    sock = None
                    self.stop.wait(1.0)
                    continue
            self.stop.wait(max(0.0, next_t - time.monotonic()))
            next_t = time.monotonic() + self.args.client_period * rng.uniform(0.7, 1.3)
            if self.quiet.is_set() or self.stop.is_set():
                continue
            frame = self.gateway_frame(rng)
            if frame is None:
                continue
            data, entry = frame
            try:
                with lock:
                    waiting.append(entry)
                sock.sendall(data)
            except OSError:
                with contextlib.suppress(OSError):
                    sock.close()
                sock = None
        if sock is not None:
            with contextlib.suppress(OSError):
                sock.close()

    def gateway_frame(self, rng: random.Random) -> tuple[bytes, tuple] | None:
        kind = rng.choices(['move', 'preempt', 'ride', 'stop', 'where'], [5, 2, 1.5, 1, 1])[0]
        robots = self.pick(rng, idle=kind not in ('preempt', 'stop', 'where'))
        if robots is None:
            return None
        rid = robots[0]
        if kind in ('move', 'preempt'):
            here = self.pose(rid)
            goal = here and self.free_point(rng, here, exclude=(rid,))
            if not goal:
                return None
            cx, cy = round(goal[0] * 100), round(goal[1] * 100)
            self.record.in_flight([rid], 10.0)
            return bytes([ord('1'), 48 + rid, 44, cx, 44, cy, 37]), ('1', rid, kind, (cx / 100, cy / 100))
        if kind == 'ride':
            prim, steps = self.safe_ride(rng, rid)
            cmd = {'forward': '3', 'backward': '4', 'left': '5', 'right': '6'}[prim]
            self.record.in_flight([rid], 10.0)
            return bytes([ord(cmd), 48 + rid, 44, steps, 44, 0, 37]), (cmd, rid, 'ride', None)
        if kind == 'stop':
            return bytes([ord('2'), 48 + rid, 44, 0, 44, 0, 37]), ('2', rid, 'stop', None)
        return bytes([ord('7'), 48 + rid, 44, 0, 44, 0, 37]), ('7', rid, 'where', None)

    # faults ------------------------------------------------------------------
    def walking(self, window: float = 0.5) -> list[int]:
        with self.record.lock:
            out = []
            for rid, poses in self.record.poses.items():
                recent = [p for p in poses if p[0] >= time.monotonic() - window]
                if len(recent) >= 2 and math.hypot(recent[-1][1] - recent[0][1], recent[-1][2] - recent[0][2]) > 0.002:
                    out.append(rid)
            return out

    def fault(self, rng: random.Random) -> None:
        kind = rng.choices(['link', 'camera', 'frames', 'latency', 'place'], [3, 3, 2, 2, 2])[0]
        if kind == 'link':
            rid = rng.choice(self.robot_ids)
            seconds = round(rng.uniform(0.5, 5.0), 2)
            detail = f'robot {rid} {seconds} s'
            with self.record.lock:
                self.record.link_faults[rid] = time.monotonic() + seconds + RECONNECT_BACKOFF + LINK_GRACE
            status, _ = http(f'{self.base}/faults/link', {'robot': rid, 'seconds': seconds})
        elif kind == 'camera':
            self.freeze(rng)
            return
        elif kind == 'frames':
            body = {'seconds': round(rng.uniform(2, 6), 1), 'probability': round(rng.uniform(0.3, 0.9), 2)}
            detail = str(body)
            status, _ = http(f'{self.base}/faults/frames', body)
        elif kind == 'latency':
            body = {'seconds': round(rng.uniform(2, 5), 1), 'ms': rng.randint(100, 800)}
            detail = str(body)
            status, _ = http(f'{self.base}/faults/latency', body)
        else:
            lifted = self.lift(rng)
            if lifted is None:
                return
            status, detail = lifted
        if status == 200:
            self.record.faults[kind] += 1
            self.record.event(f'{kind} {detail}')
        else:
            self.record.notes.append(f'fault {kind}: HTTP {status}')

    def lift(self, rng: random.Random) -> tuple[int, str] | None:
        rid = rng.choice(self.robot_ids)
        spot = self.free_point(rng, exclude=(rid,))
        if spot is None:
            return None
        theta = round(rng.uniform(-math.pi, math.pi), 3)
        with self.record.lock:
            self.record.placed[rid] = time.monotonic() + 0.2
        status, _ = http(f'{self.base}/place', {'robot': rid, 'x': spot[0], 'y': spot[1], 'theta': theta})
        with self.record.lock:
            self.record.placed[rid] = time.monotonic()
        return status, f'robot {rid} to {spot}'

    def freeze(self, rng: random.Random) -> None:
        seconds = round(rng.uniform(1.5, 4.0), 1)
        with self.record.lock:
            closed_loop = {r for t in self.record.tasks.values() if t.end is None and t.net != 'free_ride'
                           for r in t.robots}
        walking = [r for r in self.walking() if r in closed_loop]
        t0 = time.monotonic()
        with self.record.lock:
            self.record.freezes.append([t0, t0 + seconds])
            del self.record.freezes[:-5]
        status, _ = http(f'{self.base}/faults/camera', {'seconds': seconds})
        if status != 200:
            self.record.notes.append(f'fault camera: HTTP {status}')
            return
        self.record.faults['camera'] += 1
        self.record.event(f'camera freeze {seconds} s (walking: {walking})')
        if not walking:
            return
        self.stop.wait(min(seconds, 3.0))
        with self.record.lock:
            for rid in walking:
                stops = [t - t0 for t in self.record.stops_seen[rid] if t > t0]
                poses = [p for p in self.record.poses[rid] if p[0] > t0]
                if not stops:
                    # a robot whose case ended just before, or whose link is down, gets no STOP: only count one
                    # that kept walking (the walk check says so) as missing its STOP
                    self.record.no_stop += 1
                    continue
                self.record.stop_latency.append(min(stops))
                for i, p in enumerate(poses):
                    rest = [q for q in poses[i:] if q[0] <= p[0] + 0.4]
                    if poses[-1][0] >= p[0] + 0.4 and all(math.hypot(q[1] - p[1], q[2] - p[2]) < 0.001 for q in rest):
                        self.record.still_latency.append(p[0] - t0)
                        break

    def kill(self, rng: random.Random) -> None:
        now = time.monotonic()
        running = {n for n in self.pids if n in PRODUCT_NODES}  # the product parts this graph runs
        with self.record.lock:
            allowed = [n for n in sorted(running)
                       if sum(1 for t in self.record.kill_times[n] if now - t < RESTART_WINDOW) < KILLS_PER_WINDOW]
        pids = proc_children(self.run.pid) if self.run else {}
        if not running or running - set(pids):  # a part is still being restarted: wait for it
            return
        allowed = [n for n in allowed if n in pids]
        if not allowed:
            return
        name = rng.choice(allowed)
        pid = pids[name]
        self.killed_pids.add(pid)
        with self.record.lock:
            self.record.kill_times[name].append(now)
            self.record.kills[name] += 1
            if name == 'bt_bridge':
                self.record.all_links_until = now + 2.0 + 30.0  # until it is back (set again below)
        if name == 'supervisor':
            self.record.supervisor_killed()
        with contextlib.suppress(ProcessLookupError):
            os.killpg(pid, signal.SIGKILL)
        self.record.event(f'kill {name} (pid {pid})')
        if name == 'bt_bridge':
            threading.Thread(target=self._bridge_back, args=(pid,), daemon=True).start()

    def _bridge_back(self, old: int) -> None:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not self.stop.is_set():
            pid = proc_children(self.run.pid).get('bt_bridge') if self.run else None
            st = self.truth()
            if pid and pid != old and st and all(r.get('connected') for r in st['robots']):
                with self.record.lock:
                    self.record.all_links_until = time.monotonic() + LINK_GRACE
                return
            self.stop.wait(0.5)

    # ---------------------------------------------------------- run
    def execute(self) -> int:
        seed = self.args.seed
        os.environ['ROS_DOMAIN_ID'] = self.env['ROS_DOMAIN_ID'] = os.environ.get(
            'SMART_SOAK_DOMAIN_ID', str(random.Random(time.time_ns()).randint(100, 200)))
        print(f'soak: {self.args.minutes} min, seed {seed}, ROS_DOMAIN_ID {self.env["ROS_DOMAIN_ID"]}, '
              f'load average {" ".join(f"{v:.1f}" for v in os.getloadavg())}, logs {self.logs}', flush=True)
        if not self.start_graph():
            print('soak: the graph did not start', file=sys.stderr)
            self.stop_graph()
            return 2
        started = time.monotonic()
        self.ros = RosWatch(self.record, self.robot_ids)
        # No request before the watcher sees the supervisor's cases: the system case's TaskState comes every
        # 0.5 s once /smart/tasks is matched (a case started before would be unseen, its robot "idle").
        deadline = time.monotonic() + 60
        while not self.record.tasks_seen:
            if time.monotonic() > deadline or not self.graph_alive():
                print('soak: no TaskState on /smart/tasks within 60 s', file=sys.stderr)
                self.stop.set()
                self.ros.close()
                self.stop_graph()
                return 2
            time.sleep(0.05)
        threads = [threading.Thread(target=self.poll_truth, name='truth', daemon=True),
                   threading.Thread(target=self.sample_procs, name='procs', daemon=True),
                   threading.Thread(target=self.ws_reader, name='ws', daemon=True),
                   threading.Thread(target=self.gateway, name='gateway', daemon=True)]
        for name, period, act, k in (('cli', self.args.client_period * 1.5, self.cli_act, 1),
                                     ('dashboard', self.args.client_period, self.dashboard_act, 2),
                                     ('faults', self.args.fault_period, self.fault, 4)):
            threads.append(threading.Thread(target=self.steady, args=(random.Random(seed * 1000 + k), period, act),
                                            name=name, daemon=True))
        for t in threads:
            t.start()
        print(f'SMART is up; soaking for {self.args.minutes} min', flush=True)
        kill_rng = random.Random(seed * 1000 + 5)
        end = started + self.args.minutes * 60
        next_kill = started + 30 + kill_rng.uniform(0, self.args.kill_period)
        next_report = started + 60
        code = 0
        try:
            while time.monotonic() < end and self.graph_alive():
                time.sleep(0.5)
                now = time.monotonic()
                if self.args.kill_period > 0 and now >= next_kill and now < end - 60:
                    self.kill(kill_rng)
                    next_kill = now + self.args.kill_period * kill_rng.uniform(0.7, 1.3)
                if now >= next_report:
                    next_report += 60
                    self.progress(now - started)
            self.quiet.set()
            self.finish()
        except KeyboardInterrupt:
            code = 130
            self.record.notes.append('interrupted')
        finally:
            self.stop.set()
            graph_alive = self.graph_alive()
            if self.ros is not None:
                self.ros.close()
            rc = self.stop_graph()
        report = self.report(time.monotonic() - started, graph_alive, rc)
        self.print_report(report)
        if self.args.report:
            Path(self.args.report).write_text(json.dumps(report, indent=1, default=str))
        return code or (0 if report['passed'] else 1)

    def progress(self, elapsed: float) -> None:
        r = self.record
        with r.lock:
            done = sum(r.finished.values())
            running = sum(1 for t in r.tasks.values() if t.end is None)
            print(f'  {elapsed / 60:4.1f} min: tasks ended {done}, running {running}, faults {sum(r.faults.values())}, '
                  f'kills {sum(r.kills.values())}, collisions {sum(r.collisions.values())}, '
                  f'walks {r.walks_stale_n}+{r.walks_idle_n}, stuck {len(r.stuck)}, '
                  f'load {os.getloadavg()[0]:.1f}', flush=True)

    def finish(self) -> None:
        """Let the last requests land, stop every robot, wait until every case has ended."""
        time.sleep(3.0)
        v = self.cli(['stop', '--json', '0'])
        self.record.request('soak', 'final_stop_all', [], 'ok' if v.get('accepted') else v.get('reason_name', '?'))
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            if not self.record.active_robots():
                break
            time.sleep(0.2)
        with self.record.lock:
            for t in self.record.tasks.values():
                if t.end is None and not t.stuck:
                    t.stuck = True
                    self.record.example(self.record.stuck, {
                        'task': t.key[1], 'net': t.net, 'robots': t.robots, 'client': t.client, 'kind': t.kind,
                        'why': f'still {t.state} 20 s after stop all', 'marking': sorted(t.marking)})

    # ---------------------------------------------------------- report
    def memory(self, duration: float) -> dict:
        out = {}
        for (name, pid), series in sorted(self.mem.items()):
            if not series:
                continue
            life0 = series[0][0]
            # warm-up: imports, first plans, first pages, the allocator's arenas filling in steps (a restarted
            # dashboard: 190 -> 249 MB over 5 min, then flat); the fit is the second half of the life
            warm = max(WARM_UP, (series[-1][0] - life0) / 2)
            fit = [p for p in series if p[0] - life0 >= warm]
            span = fit[-1][0] - fit[0][0] if len(fit) >= 2 else 0.0
            step = max(1, len(series) // 12)
            entry = {'pid': pid, 'samples': len(series), 'fit_s': round(span), 'rss_mb': round(series[-1][1], 1),
                     'fds': series[-1][2], 'rss_max_mb': round(max(p[1] for p in series), 1),
                     'rss_series': [(round(p[0]), round(p[1], 1), p[2]) for p in series[::step]]}
            if span >= 60.0:
                rs = slope([(p[0], p[1]) for p in fit]) * 3600
                fs = slope([(p[0], p[2]) for p in fit]) * 3600
                entry.update(rss_slope_mb_h=round(rs, 2), fd_slope_h=round(fs, 2),
                             rss_rise_mb=round(rs * span / 3600, 2), fd_rise=round(fs * span / 3600, 2))
                entry['flat'] = ((rs <= RSS_SLOPE_MB_H or rs * span / 3600 <= RSS_RISE_MB)
                                 and (fs <= FD_SLOPE_H or fs * span / 3600 <= FD_RISE))
                if name not in PRODUCT_NODES:
                    # The simulator is the test bench, not the product: a latency spike of D ms makes it hold
                    # D x 30 frames (5.5 MB each with their BMP), which raises glibc's high-water mark in steps
                    # (env.sh keeps freed heap: MALLOC_TRIM_THRESHOLD_). Reported, not checked.
                    entry['checked'] = False
            out[f'{name} (pid {pid})'] = entry
        return out

    def exceptions(self) -> dict[str, list[str]]:
        found: dict[str, list[str]] = {}
        for log in sorted((self.logs / 'graph').glob('*.log')):
            hits: list[str] = []
            lines: collections.deque = collections.deque(maxlen=3)
            with open(log, errors='replace') as f:
                for line in f:
                    if EXCEPTION_RX.search(line) and len(hits) < 5:
                        hits.append(line.strip())
                        nxt = [next(f, '').rstrip() for _ in range(12)]
                        hits[-1] += '\n' + '\n'.join(x for x in nxt if x)
                    lines.append(line)
            if hits:
                found[log.stem] = hits
        return found

    def report(self, duration: float, graph_alive: bool, rc: int | None) -> dict:
        r = self.record
        with r.lock:
            tasks_by = collections.Counter()
            outcomes = collections.Counter()
            for (net, client, kind, state), n in r.finished.items():
                tasks_by[f'{client}:{kind}' if client != 'supervisor' else f'supervisor:{net}'] += n
                outcomes[state] += n
            requests = collections.defaultdict(dict)
            for (client, kind, answer), n in sorted(r.requests.items()):
                requests[f'{client}:{kind}'][answer] = n
            span = r.poll_times[-1] - r.first_poll if r.poll_times and r.first_poll else 0.0
            poll_rate = (r.polls - 1) / span if span > 0 else 0.0
            mem = self.memory(duration)
            exc = self.exceptions()
            expected_exits = sum(r.kills.values())
            checks = {
                'graph ran to the end': graph_alive,
                'tasks ran': sum(r.finished.values()) > 0,
                'collisions outside planned pushes': sum(r.collisions.values()) == 0,
                'stuck tasks': not r.stuck,
                'walking while the camera was frozen': r.walks_stale_n == 0,
                'walking with no task': r.walks_idle_n == 0,
                'memory and fds flat (product nodes)': all(e.get('flat', True) for e in mem.values()
                                                            if e.get('checked', True)),
                'no unhandled exception in the logs': not exc,
                'no part exited but the killed ones': (not r.unexpected_exits
                                                       and len(self.exits_reported) <= expected_exits),
                f'/state polled at >= {MIN_POLL_RATE:.0f} Hz': poll_rate >= MIN_POLL_RATE,
                'dashboard WebSocket delivered': r.ws_messages > 0,
                'gateway answered': r.gateway_replies > 0,
                # The first kill comes 30 s + up to one period in, and none in the last minute: a run long
                # enough for one must have had one (a renamed part once made every kill wait forever).
                'node kills happened': (self.args.kill_period <= 0 or duration < 90 + 1.3 * self.args.kill_period
                                        or expected_exits > 0),
            }
            report = {
                'minutes': round(duration / 60, 2), 'seed': self.args.seed, 'logs': str(self.logs),
                'load_average_end': [round(v, 1) for v in os.getloadavg()],
                'passed': all(checks.values()),
                'checks': checks,
                'tasks_ended_by_client_kind': dict(sorted(tasks_by.items())),
                'task_outcomes': dict(outcomes) | {'LOST (supervisor killed)': sum(r.lost.values())},
                'task_outcomes_by_net': {f'{net} {state}': n for (net, _c, _k, state), n in sorted(r.finished.items())},
                'requests': dict(requests),
                'faults': dict(r.faults), 'kills': dict(r.kills),
                'part_exits_reported_by_run_sh': list(self.exits_reported),
                'unexpected_exits': r.unexpected_exits,
                'collisions': dict(r.collisions), 'collision_examples': r.collision_examples,
                'planned_push_contacts_exempted': r.exempt_pushes,
                'clear_path_cases': {'seen': r.clear_path_cases, 'reached_a_push': r.clear_path_pushed},
                'stuck': r.stuck,
                'walks_while_frozen': {'count': r.walks_stale_n, 'examples': r.walks_stale},
                'walks_without_task': {'count': r.walks_idle_n, 'examples': r.walks_idle},
                'stop_latency_s': {'n': len(r.stop_latency), 'median': pct(r.stop_latency, 50),
                                   'p99': pct(r.stop_latency, 99), 'max': max(r.stop_latency, default=float('nan')),
                                   'walking_robots_without_a_stop': r.no_stop},
                'still_latency_s': {'n': len(r.still_latency), 'median': pct(r.still_latency, 50),
                                    'p99': pct(r.still_latency, 99), 'max': max(r.still_latency, default=float('nan'))},
                'truth_polls': {'n': r.polls, 'rate_hz': round(poll_rate, 2), 'max_gap_s': round(r.max_poll_gap, 3),
                                'errors': r.poll_errors},
                'dashboard_ws': {'messages': r.ws_messages, 'connects': r.ws_connects},
                'gateway': {'replies': r.gateway_replies, 'move_ends': dict(r.gateway_done)},
                'memory': mem,
                'exceptions': exc,
                'accepted_requests_without_a_case': {f'{c}:{k}': n for (c, k), n in r.unclaimed.items()},
                'timeline': list(r.timeline),
                'notes': r.notes[:KEEP],
                'run_sh_exit': rc,
            }
        return report

    @staticmethod
    def print_report(rep: dict) -> None:
        print('\n===== soak report =====')
        print(f'duration {rep["minutes"]} min, seed {rep["seed"]}, load average at the end {rep["load_average_end"]}')
        print(f'logs: {rep["logs"]}')
        print(f'tasks ended: {sum(rep["tasks_ended_by_client_kind"].values())}  outcomes: {rep["task_outcomes"]}')
        for k, n in rep['tasks_ended_by_client_kind'].items():
            print(f'  {k:<24} {n}')
        print('requests (client:kind -> answers):')
        for k, v in rep['requests'].items():
            print(f'  {k:<24} {v}')
        print(f'faults: {rep["faults"]}   kills: {rep["kills"]}')
        print(f'collisions outside planned pushes: {rep["collisions"] or 0} '
              f'(planned-push contacts exempted: {rep["planned_push_contacts_exempted"]}; clear_path cases '
              f'{rep["clear_path_cases"]["seen"]}, of them reached a push {rep["clear_path_cases"]["reached_a_push"]})')
        for ex in rep['collision_examples'][:5]:
            print(f'  {ex}')
        sl, st = rep['stop_latency_s'], rep['still_latency_s']
        print(f'camera freeze -> STOP: n={sl["n"]} median {sl["median"] * 1000:.0f} ms, p99 {sl["p99"] * 1000:.0f} ms, '
              f'worst {sl["max"] * 1000:.0f} ms; -> robot still: median {st["median"] * 1000:.0f} ms, '
              f'p99 {st["p99"] * 1000:.0f} ms, worst {st["max"] * 1000:.0f} ms')
        print(f'walks while frozen: {rep["walks_while_frozen"]["count"]}, without a task: '
              f'{rep["walks_without_task"]["count"]}')
        for ex in rep['walks_while_frozen']['examples'][:4] + rep['walks_without_task']['examples'][:4]:
            print(f'  {ex}')
        print(f'stuck tasks: {len(rep["stuck"])}')
        for ex in rep['stuck'][:5]:
            print(f'  {ex}')
        print(f'walking robots at a freeze without a STOP: {sl["walking_robots_without_a_stop"]}')
        print(f'/state polls: {rep["truth_polls"]}; dashboard ws {rep["dashboard_ws"]}; gateway {rep["gateway"]}')
        print('memory (RSS slope MB/h, fd slope /h, over the fit window after warm-up):')
        for k, e in rep['memory'].items():
            if 'rss_slope_mb_h' in e:
                print(f'  {k:<26} rss {e["rss_mb"]:7.1f} MB  slope {e["rss_slope_mb_h"]:+7.2f} MB/h  '
                      f'fds {e["fds"]:4d}  slope {e["fd_slope_h"]:+6.2f}/h  over {e["fit_s"]:4d} s  '
                      f'{"flat" if e["flat"] else "GROWS"}'
                      f'{"" if e.get("checked", True) else " (simulator: not checked)"}')
            else:
                print(f'  {k:<26} rss {e["rss_mb"]:7.1f} MB  fds {e["fds"]:4d}  (lived too short for a slope)')
        print(f'exceptions in logs: {sum(len(v) for v in rep["exceptions"].values())}')
        for name, hits in rep['exceptions'].items():
            print(f'  {name}: {hits[0][:600]}')
        if rep['unexpected_exits'] or rep['part_exits_reported_by_run_sh']:
            print(f'part exits: {rep["part_exits_reported_by_run_sh"]}; unexpected: {rep["unexpected_exits"]}')
        if rep['notes']:
            print(f'notes: {rep["notes"]}')
        print('checks:')
        for name, ok in rep['checks'].items():
            print(f'  [{"pass" if ok else "FAIL"}] {name}')
        print(f'SOAK {"PASSED" if rep["passed"] else "FAILED"}')


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--minutes', type=float, required=True, help='how long to soak (after the graph is up)')
    ap.add_argument('--seed', type=int, default=1, help='seed of every random choice (default 1)')
    ap.add_argument('--report', metavar='FILE', help='write the report as JSON here too')
    ap.add_argument('--logs', metavar='DIR', help='folder for the graph logs (default /tmp/smart-soak-<time>)')
    ap.add_argument('--client-period', type=float, default=5.0,
                    help='s between two requests of the gateway and the dashboard client (CLI: 1.5 x; default 5)')
    ap.add_argument('--fault-period', type=float, default=12.0, help='s between two faults (default 12)')
    ap.add_argument('--kill-period', type=float, default=75.0, help='s between two node kills (0: none; default 75)')
    ap.add_argument('--task-limit', type=float, default=300.0, help='a case running longer than this is stuck')
    ap.add_argument('--poll-rate', type=float, default=12.0,
                    help=f'/state polls per second asked for (default 12; the check wants >= {MIN_POLL_RATE:.0f})')
    ap.add_argument('--sample-period', type=float, default=5.0, help='s between two RSS/fd samples (default 5)')
    args = ap.parse_args(argv)
    for name in ('minutes', 'client_period', 'fault_period', 'task_limit', 'poll_rate', 'sample_period'):
        value = getattr(args, name)
        if not (math.isfinite(value) and value > 0):
            ap.error(f'--{name.replace("_", "-")} must be a positive number, got {value}')
    if not (math.isfinite(args.kill_period) and args.kill_period >= 0):
        ap.error(f'--kill-period must be 0 or positive, got {args.kill_period}')
    if args.logs is None:
        args.logs = f'/tmp/smart-soak-{time.strftime("%Y%m%d-%H%M%S")}-{os.getpid()}'
    return args


def main(argv: list[str] | None = None) -> int:
    return Soak(parse_args(argv)).execute()


if __name__ == '__main__':
    sys.exit(main())
