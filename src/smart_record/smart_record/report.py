"""The report of a recording (no ROS): what happened, as numbers (JSON, text) and pictures (PNG).

:func:`analyse` reads ``/smart/world``, ``/smart/tasks``, the robots'
``path``, ``motion`` and ``link`` topics of a recording; :func:`write_report`
writes beside the recording (``<dir>.report.json``, ``<dir>.report.txt``,
``<dir>.arena.png``, ``<dir>.distance.png``). Times are seconds from the first
message of the recording. Drawing uses OpenCV (already a dependency).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import itertools
import json
import math
from pathlib import Path

import cv2
import numpy as np

from smart_common import topics
from smart_common.enums import FINAL_STATES, Primitive, state_name
from smart_common.records import Obstacle
from smart_record import bag

# Robots closer than this (centre to centre) count as a collision: two footprints of 0.10 m radius.
COLLISION_DISTANCE = 0.20
COLOURS = [(200, 80, 30), (40, 140, 230), (60, 170, 60), (180, 60, 180), (30, 180, 200), (90, 90, 200),
           (160, 120, 40), (40, 80, 160), (120, 160, 90)]  # BGR, one per robot / task


def seconds(stamp) -> float:
    """A ``builtin_interfaces/Time`` as rosbags deserializes it, in seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


@dataclass
class Task:
    task_id: str
    net: str
    robots: list[int]
    start: float
    end: float | None = None
    outcome: str = 'RUNNING'
    message: str = ''
    goal: tuple[float, float] | None = None
    planned_length: float | None = None
    walked_length: float = 0.0
    final_distance: float | None = None
    distance: list[tuple[float, float]] = field(default_factory=list)  # (t, distance to goal)

    def to_dict(self) -> dict:
        return {'task_id': self.task_id, 'net': self.net, 'robots': self.robots, 'outcome': self.outcome,
                'start_s': round(self.start, 3), 'end_s': None if self.end is None else round(self.end, 3),
                'duration_s': None if self.end is None else round(self.end - self.start, 3),
                'goal': None if self.goal is None else [round(v, 4) for v in self.goal],
                'planned_length_m': None if self.planned_length is None else round(self.planned_length, 4),
                'walked_length_m': round(self.walked_length, 4),
                'final_distance_m': None if self.final_distance is None else round(self.final_distance, 4),
                'message': self.message}


@dataclass
class Report:
    path: str
    duration: float = 0.0
    topics: dict[str, int] = field(default_factory=dict)
    arena: tuple[float, float] = (2.0, 1.5)
    trajectories: dict[int, list[tuple[float, float, float, float]]] = field(default_factory=dict)  # t, x, y, th
    obstacles_first: list[Obstacle] = field(default_factory=list)  # of the first world with obstacles
    obstacles_last: list[Obstacle] = field(default_factory=list)  # of the last one (a pushed box moved)
    tasks: list[Task] = field(default_factory=list)
    min_robot_distance: dict | None = None
    collisions: list[dict] = field(default_factory=list)
    link_drops: dict[int, int] = field(default_factory=dict)
    stale_periods: list[tuple[float, float]] = field(default_factory=list)
    commands: dict[int, dict[str, int]] = field(default_factory=dict)
    latencies_ms: list[float] = field(default_factory=list)
    worlds: int = 0

    def summary(self) -> dict:
        lat = np.array(self.latencies_ms) if self.latencies_ms else None
        return {
            'recording': self.path,
            'duration_s': round(self.duration, 3),
            'topics': self.topics,
            'worlds': self.worlds,
            'tasks': [t.to_dict() for t in self.tasks],
            'robots': {
                str(rid): {'path_length_m': round(path_length(traj), 4), 'poses': len(traj),
                           'commands': self.commands.get(rid, {}).get('walk', 0),
                           'stops': self.commands.get(rid, {}).get('stop', 0),
                           'link_drops': self.link_drops.get(rid, 0)}
                for rid, traj in sorted(self.trajectories.items())
            },
            'min_robot_distance': self.min_robot_distance,
            'collisions': self.collisions,
            'link_drops': sum(self.link_drops.values()),
            'stale_periods': [{'start_s': round(a, 3), 'end_s': round(b, 3), 'duration_s': round(b - a, 3)}
                              for a, b in self.stale_periods],
            'capture_to_command_ms': None if lat is None else {
                'count': int(lat.size), **{f'p{q}': round(float(np.percentile(lat, q)), 2) for q in (50, 90, 95, 99)},
                'max': round(float(lat.max()), 2)},
        }


def path_length(points) -> float:
    return float(sum(math.hypot(b[1] - a[1], b[2] - a[2]) for a, b in itertools.pairwise(points)))


def _poly_length(xy: list[tuple[float, float]]) -> float:
    return float(sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in itertools.pairwise(xy)))


class _Reading:
    """What :func:`analyse` gathers while it reads a recording, one method per kind of topic."""

    def __init__(self, rep: Report, store) -> None:
        self.rep = rep
        self.store = store
        self.tasks: dict[str, Task] = {}
        self.paths: dict[int, list[tuple[float, list[tuple[float, float]]]]] = {}  # robot → (t, waypoints)
        self.worlds: list[tuple[float, float, dict[int, tuple[float, float, float]]]] = []  # t, capture s, poses
        self.world_times: list[tuple[int, float]] = []  # (log ns, capture s): for latency attribution
        self.commands: list[tuple[int, int, int, float, int]] = []  # log ns, robot, primitive, decision s, seq
        self.link_up: dict[int, bool] = {}
        self.stale_since: float | None = None

    def message(self, msg: bag.Message, t: float) -> None:
        """Take one message of the recording, ``t`` s after its first."""
        if msg.topic == topics.WORLD:
            self.world(self.store.deserialize_cdr(msg.data, msg.msgtype), msg.log_time_ns, t)
        elif msg.topic == topics.TASKS:
            self.task(self.store.deserialize_cdr(msg.data, msg.msgtype), t)
        else:
            robot, leaf = robot_leaf(msg.topic)
            if leaf == topics.PATH:
                m = self.store.deserialize_cdr(msg.data, msg.msgtype)
                self.paths.setdefault(robot, []).append(
                    (t, [(p.pose.position.x, p.pose.position.y) for p in m.poses]))
            elif leaf == topics.MOTION:
                m = self.store.deserialize_cdr(msg.data, msg.msgtype)
                self.commands.append((msg.log_time_ns, int(m.robot_id), int(m.primitive), seconds(m.header.stamp),
                                      int(m.sequence)))
            elif leaf == topics.LINK:
                self.link(self.store.deserialize_cdr(msg.data, msg.msgtype))

    def world(self, w, log_time_ns: int, t: float) -> None:
        rep = self.rep
        rep.worlds += 1
        rep.arena = (w.arena_length or rep.arena[0], w.arena_width or rep.arena[1])
        poses = {int(r.id): (r.pose.x, r.pose.y, r.pose.theta) for r in w.robots if r.visible}
        capture = seconds(w.header.stamp)
        self.worlds.append((t, capture, poses))
        self.world_times.append((log_time_ns, capture))
        for rid, (x, y, th) in poses.items():
            rep.trajectories.setdefault(rid, []).append((t, x, y, th))
        obstacles = [Obstacle(int(o.id), o.pose.x, o.pose.y, o.pose.theta, o.size_x, o.size_y, float(o.area))
                     for o in w.obstacles]
        if obstacles:
            rep.obstacles_last = obstacles
            rep.obstacles_first = rep.obstacles_first or obstacles
        if w.stale and self.stale_since is None:
            self.stale_since = t
        elif not w.stale and self.stale_since is not None:
            rep.stale_periods.append((self.stale_since, t))
            self.stale_since = None

    def task(self, m, t: float) -> None:
        task = self.tasks.get(m.task_id)
        if task is None:
            task = self.tasks[m.task_id] = Task(m.task_id, m.net, [int(r) for r in m.robot_ids], t)
        task.outcome = state_name(int(m.state))
        task.message = m.message
        if int(m.state) in FINAL_STATES and task.end is None:
            task.end = t

    def link(self, m) -> None:
        rid = int(m.robot_id)
        if self.link_up.get(rid) and not m.connected:
            self.rep.link_drops[rid] = self.rep.link_drops.get(rid, 0) + 1
        self.link_up[rid] = bool(m.connected)

    def finish(self, collision_distance: float) -> Report:
        """Close the open periods and work out what needs the whole recording."""
        rep = self.rep
        if self.stale_since is not None:
            rep.stale_periods.append((self.stale_since, rep.duration))
        for rid in self.link_up:
            rep.link_drops.setdefault(rid, 0)
        _commands(rep, self.commands, self.world_times)
        _robot_distances(rep, self.worlds, collision_distance)
        for task in self.tasks.values():
            _task_goal(task, self.paths, rep.trajectories, rep.duration)
        # the supervisor's own status case ('system') has no robots: no task of the run
        rep.tasks = sorted((t for t in self.tasks.values() if t.robots), key=lambda k: k.start)
        return rep


def robot_leaf(topic: str) -> tuple[int, str]:
    """``/smart/robot_<id>/<leaf>`` → (id, leaf); (0, '') for any other topic."""
    head, _, leaf = topic.rpartition('/')
    prefix = topics.NAMESPACE + '/robot_'
    if not head.startswith(prefix) or not head[len(prefix):].isdigit():
        return 0, ''
    return int(head[len(prefix):]), leaf


def analyse(path: Path | str, store=None, collision_distance: float = COLLISION_DISTANCE) -> Report:
    """Read a recording and work out its tasks, trajectories and events.

    BagError when ``path`` is not a recording or its file is damaged before its end
    (a file cut off by a crash is read up to its last whole record).
    """
    path = Path(path)
    reading = _Reading(Report(str(path)), store if store is not None else bag.smart_typestore())
    t0: int | None = None
    for msg in bag.iter_messages(path):
        t0 = msg.log_time_ns if t0 is None else t0
        t = (msg.log_time_ns - t0) * 1e-9
        reading.rep.topics[msg.topic] = reading.rep.topics.get(msg.topic, 0) + 1
        reading.rep.duration = max(reading.rep.duration, t)
        reading.message(msg, t)
    return reading.finish(collision_distance)


def _commands(rep: Report, commands, world_times) -> None:
    """Commands per robot (a repeat of the same sequence is a keep-alive, no decision), and their latency:
    decision stamp minus the capture stamp of the newest world recorded before the command."""
    seen: set[tuple[int, int]] = set()
    times = [w[0] for w in world_times]
    for log_ns, rid, primitive, decided, seq in commands:
        counts = rep.commands.setdefault(rid, {'walk': 0, 'stop': 0})
        if primitive == Primitive.STOP:
            counts['stop'] += 1
            continue
        if (rid, seq) in seen:
            continue
        seen.add((rid, seq))
        counts['walk'] += 1
        i = int(np.searchsorted(times, log_ns)) - 1
        if i >= 0 and decided > 0:
            latency = (decided - world_times[i][1]) * 1e3
            if 0 <= latency < 5000:
                rep.latencies_ms.append(latency)


def _robot_distances(rep: Report, worlds, collision_distance: float) -> None:
    best: dict | None = None
    touching: dict[tuple[int, int], float] = {}
    for t, _capture, poses in worlds:
        ids = sorted(poses)
        for i, a in enumerate(ids):
            for b in ids[i + 1:]:
                d = math.hypot(poses[a][0] - poses[b][0], poses[a][1] - poses[b][1])
                if best is None or d < best['distance_m']:
                    best = {'distance_m': round(d, 4), 't_s': round(t, 3), 'robots': [a, b]}
                if d < collision_distance and (a, b) not in touching:
                    touching[(a, b)] = t
                    rep.collisions.append({'t_s': round(t, 3), 'robots': [a, b], 'distance_m': round(d, 4),
                                           'x': round((poses[a][0] + poses[b][0]) / 2, 4),
                                           'y': round((poses[a][1] + poses[b][1]) / 2, 4)})
                elif d >= collision_distance:
                    touching.pop((a, b), None)
    rep.min_robot_distance = best


def _task_goal(task: Task, paths, trajectories, duration: float) -> None:
    """The task's robot (its first), goal (end of its last path in the task) and distance to it over time."""
    if not task.robots:
        return
    rid = task.robots[0]
    end = task.end if task.end is not None else duration
    during = [(t, wps) for t, wps in paths.get(rid, []) if task.start - 0.5 <= t <= end and wps]
    if not during:
        return
    task.goal = during[-1][1][-1]
    planned = [wps for _, wps in during if len(wps) >= 2]  # a one-pose path is a stop, not a way to the goal
    task.planned_length = _poly_length(planned[0]) if planned else None
    traj = [p for p in trajectories.get(rid, []) if task.start <= p[0] <= end]
    task.walked_length = path_length(traj)
    task.distance = [(t, math.hypot(x - task.goal[0], y - task.goal[1])) for t, x, y, _ in traj]
    if task.distance:
        task.final_distance = task.distance[-1][1]


# ---------------------------------------------------------------------- text
def summary_text(summary: dict) -> str:
    lines = [f'recording {summary["recording"]}: {summary["duration_s"]:.1f} s, {summary["worlds"]} worlds']
    for t in summary['tasks']:
        dur = '-' if t['duration_s'] is None else f'{t["duration_s"]:.1f} s'
        plan = '-' if t['planned_length_m'] is None else f'{t["planned_length_m"]:.3f} m'
        lines.append(f'task {t["task_id"]} ({t["net"]}, robots {",".join(map(str, t["robots"]))}): '
                     f'{t["outcome"]} after {dur}; walked {t["walked_length_m"]:.3f} m, planned {plan}')
    for rid, r in summary['robots'].items():
        lines.append(f'robot {rid}: walked {r["path_length_m"]:.3f} m, {r["commands"]} commands, '
                     f'{r["stops"]} stops, {r["link_drops"]} link drops')
    mrd = summary['min_robot_distance']
    if mrd:
        lines.append(f'closest robots: {mrd["robots"][0]} and {mrd["robots"][1]} at {mrd["distance_m"]:.3f} m '
                     f'(t = {mrd["t_s"]:.1f} s); collisions: {len(summary["collisions"])}')
    stale = summary['stale_periods']
    lines.append(f'stale periods: {len(stale)}' + (f' ({sum(s["duration_s"] for s in stale):.1f} s)' if stale
                                                     else ''))
    lat = summary['capture_to_command_ms']
    if lat:
        lines.append(f'capture -> command: p50 {lat["p50"]:.1f} ms, p95 {lat["p95"]:.1f} ms, '
                     f'max {lat["max"]:.1f} ms over {lat["count"]} commands')
    return '\n'.join(lines) + '\n'


# ---------------------------------------------------------------------- pictures
SCALE = 400  # px per metre
MARGIN = 40


def _px(x: float, y: float, height_m: float) -> tuple[int, int]:
    return round(MARGIN + x * SCALE), round(MARGIN + (height_m - y) * SCALE)  # y up


def _obstacle_corners(o: Obstacle, height_m: float) -> np.ndarray:
    return np.array([_px(x, y, height_m) for x, y in o.corners()], np.int32)


def draw_arena(rep: Report) -> np.ndarray:
    length, width = rep.arena
    img = np.full((int(width * SCALE) + 2 * MARGIN + 60, int(length * SCALE) + 2 * MARGIN, 3), 255, np.uint8)
    for i in range(int(length * 10) + 1):
        cv2.line(img, _px(i / 10, 0, width), _px(i / 10, width, width), (235, 235, 235), 1)
    for j in range(int(width * 10) + 1):
        cv2.line(img, _px(0, j / 10, width), _px(length, j / 10, width), (235, 235, 235), 1)
    cv2.rectangle(img, _px(0, width, width), _px(length, 0, width), (0, 0, 0), 2)
    for o in rep.obstacles_first:
        cv2.fillPoly(img, [_obstacle_corners(o, width)], (170, 170, 170))
    for o in rep.obstacles_last:  # where the obstacles ended (a pushed box moved)
        cv2.polylines(img, [_obstacle_corners(o, width)], True, (80, 80, 80), 2)
    for k, (rid, traj) in enumerate(sorted(rep.trajectories.items())):
        colour = COLOURS[k % len(COLOURS)]
        pts = np.array([_px(x, y, width) for _, x, y, _ in traj], np.int32)
        if len(pts) > 1:
            cv2.polylines(img, [pts], False, colour, 2, cv2.LINE_AA)
        if len(pts):
            cv2.circle(img, tuple(pts[0]), 7, colour, 2, cv2.LINE_AA)
            _, x, y, th = traj[-1]
            tip = _px(x + 0.06 * math.cos(th), y + 0.06 * math.sin(th), width)
            cv2.circle(img, tuple(pts[-1]), 7, colour, -1, cv2.LINE_AA)
            cv2.arrowedLine(img, tuple(pts[-1]), tip, colour, 2, cv2.LINE_AA, tipLength=0.4)
            cv2.putText(img, f'R{rid}', (int(pts[-1][0]) + 9, int(pts[-1][1]) - 9), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                        colour, 1, cv2.LINE_AA)
    goals: dict[tuple[int, int], list[int]] = {}  # goals 1 cm apart are one goal with all its task numbers
    for k, task in enumerate(rep.tasks):
        if task.goal is not None:
            goals.setdefault((round(task.goal[0] * 100), round(task.goal[1] * 100)), []).append(k)
    for (gx_cm, gy_cm), ks in goals.items():
        gx, gy = _px(gx_cm / 100, gy_cm / 100, width)
        first = rep.tasks[ks[0]]
        colour = COLOURS[sorted(rep.trajectories).index(first.robots[0]) % len(COLOURS)] \
            if first.robots[0] in rep.trajectories else (0, 0, 0)
        cv2.circle(img, (gx, gy), 12, colour, 1, cv2.LINE_AA)
        cv2.drawMarker(img, (gx, gy), colour, cv2.MARKER_CROSS, 30, 1, cv2.LINE_AA)
        label = 'goal of task ' + ', '.join(str(k + 1) for k in ks)
        cv2.putText(img, label, (gx + 14, gy + 20), cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1, cv2.LINE_AA)
    for c in rep.collisions:
        cx, cy = _px(c['x'], c['y'], width)
        cv2.circle(img, (cx, cy), 14, (0, 0, 230), 2, cv2.LINE_AA)
        cv2.drawMarker(img, (cx, cy), (0, 0, 230), cv2.MARKER_TILTED_CROSS, 14, 2)
    y0 = int(width * SCALE) + 2 * MARGIN + 10
    cv2.putText(img, 'ring: start   dot + arrow: end and heading   cross: goal   grey: obstacles at start, '
                'outline: at end   red: robots too close', (MARGIN, y0), cv2.FONT_HERSHEY_SIMPLEX, 0.42,
                (60, 60, 60), 1, cv2.LINE_AA)
    cv2.putText(img, f'{Path(rep.path).name}: {rep.duration:.1f} s, {len(rep.tasks)} tasks, arena '
                f'{length:g} x {width:g} m, grid 0.1 m', (MARGIN, y0 + 22), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                (0, 0, 0), 1, cv2.LINE_AA)
    return img


def nice_step(span: float, ticks: int = 6) -> float:
    """A step of 1, 2 or 5 times a power of ten giving at most ``ticks`` intervals over ``span``."""
    raw = max(span, 1e-9) / ticks
    power = 10 ** math.floor(math.log10(raw))
    return next(m * power for m in (1, 2, 5, 10) if m * power >= raw)


def draw_distance(rep: Report, size: tuple[int, int] = (900, 450)) -> np.ndarray:
    """Distance to goal over time, one line per task with a goal."""
    w, h = size
    series = [(k, t) for k, t in enumerate(rep.tasks) if t.distance]
    left, right, top, bottom = 70, 20, 40 + 18 * len(series), 60  # the legend above the plot
    h += 18 * len(series)
    img = np.full((h, w, 3), 255, np.uint8)
    t_max = max(rep.duration, 1e-3)
    d_max = max([d for _, t in series for _, d in t.distance], default=0.1) * 1.1 or 0.1

    def px(t: float, d: float) -> tuple[int, int]:
        return int(left + t / t_max * (w - left - right)), int(h - bottom - d / d_max * (h - top - bottom))

    cv2.rectangle(img, px(0, d_max), px(t_max, 0), (0, 0, 0), 1)
    d_step, t_step = nice_step(d_max), nice_step(t_max, 10)
    for i in range(int(d_max / d_step) + 1):
        d = i * d_step
        cv2.line(img, px(0, d), px(t_max, d), (230, 230, 230), 1)
        cv2.putText(img, f'{d:.2f}', (8, px(0, d)[1] + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    for i in range(int(t_max / t_step) + 1):
        t = i * t_step
        cv2.line(img, px(t, 0), px(t, d_max), (240, 240, 240), 1)
        cv2.putText(img, f'{t:g}', (px(t, 0)[0] - 8, h - bottom + 18), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0),
                    1, cv2.LINE_AA)
    cv2.putText(img, 'time [s]', (w // 2 - 30, h - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, 'distance to goal [m]', (left, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    for n, (k, task) in enumerate(series):
        colour = COLOURS[k % len(COLOURS)]
        pts = np.array([px(t, d) for t, d in task.distance], np.int32)
        cv2.polylines(img, [pts], False, colour, 2, cv2.LINE_AA)
        label = f'task {k + 1}: {task.task_id} (robot {task.robots[0]}) {task.outcome}'
        cv2.putText(img, label, (left + 200, 20 + 18 * n), cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1, cv2.LINE_AA)
    if not series:
        cv2.putText(img, 'no task with a goal in this recording', (left + 20, h // 2), cv2.FONT_HERSHEY_SIMPLEX,
                    0.6, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def write_report(path: Path | str, out_dir: Path | str | None = None) -> dict[str, Path]:
    """Analyse a recording and write its report files beside it (or into ``out_dir``); return their paths."""
    path = Path(path).resolve()
    rep = analyse(path)
    out = Path(out_dir) if out_dir else path.parent
    out.mkdir(parents=True, exist_ok=True)
    stem = out / path.name
    files = {'json': Path(f'{stem}.report.json'), 'text': Path(f'{stem}.report.txt'),
             'arena': Path(f'{stem}.arena.png'), 'distance': Path(f'{stem}.distance.png')}
    summary = rep.summary()
    files['json'].write_text(json.dumps(summary, indent=2) + '\n', encoding='utf-8')
    files['text'].write_text(summary_text(summary), encoding='utf-8')
    cv2.imwrite(str(files['arena']), draw_arena(rep))
    cv2.imwrite(str(files['distance']), draw_distance(rep))
    return files
