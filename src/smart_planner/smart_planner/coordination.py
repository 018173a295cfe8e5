"""Multi-robot coordination: timed trajectories, a reservation table and prioritized space-time scheduling.

Prioritized planning, first come first served: every robot's latest path is
kept in a :class:`ReservationTable` as a timed :class:`Trajectory`. A new path
for robot A keeps its optimal spatial shape and gets a *timing* along it: a
search over (position along the path, time step) in which A either advances
one step or waits, never closer than the safety distance to any reserved
trajectory at the same time (path–velocity decomposition of space-time
planning). Reserved robots count as static obstacles only where they end
(their goal); their current position is handled by the timing. The result
names every wait: who waits, where, how long, and for which robot.

Why the timing is safe between time steps: both robots move at most one
step ``ds`` per time step, so their distance can dip by at most ``ds`` between
two samples; samples are therefore checked against ``safety + ds``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np


@dataclass
class Trajectory:
    """A robot's timed path: positions ``xy`` (m, 2) at absolute times ``times`` (strictly increasing, s).

    Before the first time the robot is at the first position, after the last
    time at the last one.
    """

    robot_id: int
    times: np.ndarray
    xy: np.ndarray
    radius: float

    @property
    def start_time(self) -> float:
        return float(self.times[0])

    @property
    def end_time(self) -> float:
        return float(self.times[-1])

    @property
    def goal(self) -> tuple[float, float]:
        return float(self.xy[-1, 0]), float(self.xy[-1, 1])

    def positions(self, t: np.ndarray) -> np.ndarray:
        """Positions (len(t), 2) at the absolute times ``t``."""
        t = np.asarray(t, dtype=np.float64)
        if self.times.size == 1:
            return np.repeat(self.xy[:1], t.size, axis=0)
        return np.stack([np.interp(t, self.times, self.xy[:, 0]), np.interp(t, self.times, self.xy[:, 1])], axis=1)


@dataclass(frozen=True)
class Wait:
    """Robot ``robot_id`` stands at (x, y) from ``t_from`` to ``t_to`` (absolute s) to let ``for_robot`` pass."""

    robot_id: int
    x: float
    y: float
    t_from: float
    t_to: float
    for_robot: int

    @property
    def duration(self) -> float:
        return self.t_to - self.t_from

    def describe(self, t0: float) -> str:
        who = f'robot {self.for_robot}' if self.for_robot else 'another robot'
        return (
            f'robot {self.robot_id} waits {self.duration:.1f} s at ({self.x:.2f}, {self.y:.2f}) '
            f'from t+{self.t_from - t0:.1f} s for {who}'
        )


@dataclass
class ReservationTable:
    """The latest timed path of each robot; a path stays reserved until ``hold`` s after its end."""

    hold: float = 5.0
    _plans: dict[int, Trajectory] = field(default_factory=dict)

    def reserve(self, trajectory: Trajectory) -> None:
        self._plans[trajectory.robot_id] = trajectory

    def release(self, robot_id: int) -> None:
        self._plans.pop(robot_id, None)

    def get(self, robot_id: int) -> Trajectory | None:
        return self._plans.get(robot_id)

    def active(self, now: float, exclude: int | None = None) -> list[Trajectory]:
        """Paths still reserved at ``now`` (expired ones are dropped), ordered by robot id."""
        for rid in [r for r, p in self._plans.items() if p.end_time + self.hold < now]:
            del self._plans[rid]
        return [p for rid, p in sorted(self._plans.items()) if rid != exclude]

    def clear(self) -> None:
        self._plans.clear()


@dataclass
class Schedule:
    """Timing of a path: waypoints (m, 2) with absolute times, and the waits in it."""

    xy: np.ndarray
    times: np.ndarray
    waits: list[Wait]


class ScheduleError(Exception):
    """No timing along the path keeps clear of a reserved robot; ``robot_id`` names the first one in the way."""

    def __init__(self, message: str, robot_id: int) -> None:
        super().__init__(message)
        self.robot_id = robot_id


def _resample(polyline: np.ndarray, ds: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Uniform samples along a polyline: (arc lengths of the vertices, sample arc lengths, sample points)."""
    seg = np.hypot(*np.diff(polyline, axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    total = float(arc[-1])
    n = max(2, math.ceil(total / ds - 1e-9) + 1) if total > 0 else 1
    s = np.linspace(0.0, total, n)
    pts = np.stack([np.interp(s, arc, polyline[:, 0]), np.interp(s, arc, polyline[:, 1])], axis=1)
    return arc, s, pts


def schedule(
    robot_id: int,
    polyline: np.ndarray,
    radius: float,
    start_time: float,
    speed: float,
    step: float,
    others: list[Trajectory],
    safety_margin: float,
) -> Schedule:
    """Earliest-arrival timing of ``polyline`` (m, 2) that keeps ``safety_margin`` between footprints.

    The robot starts at ``start_time`` and moves at ``speed`` (m/s) or stands
    still; time advances in steps of ``step / speed`` (the path is resampled at
    about ``step`` metres). Robots of ``others`` follow their trajectories and
    then stay at their goals for ever; the robot stays at its goal once there.
    Waits happen as early as possible (at the start when that is safe).
    Raises :class:`ScheduleError` when no timing exists.
    """
    polyline = np.asarray(polyline, dtype=np.float64)
    keep = np.concatenate([[True], np.hypot(*np.diff(polyline, axis=0).T) > 1e-12])
    polyline = polyline[keep]
    if polyline.shape[0] < 2 or not others:
        return _unscheduled(polyline, start_time, speed)
    arc, s, pts = _resample(polyline, step)
    ds = float(s[1] - s[0])
    tau = ds / speed
    horizon_end = max(o.end_time for o in others)
    k_max = (s.size - 1) + max(0, math.ceil((horizon_end - start_time) / tau)) + 2
    t = start_time + tau * np.arange(k_max + 1)
    unsafe_by = _unsafe_samples(pts, t, radius + safety_margin + ds, others)
    if not unsafe_by:
        return _unscheduled(polyline, start_time, speed)
    reached, arrival = _earliest_arrival(unsafe_by, k_max, s.size)
    if arrival < 0:
        blocker = _first_conflict(unsafe_by, 0, 0, s.size)
        raise ScheduleError(
            f'no timing keeps robot {robot_id} clear of robot {blocker} along its path '
            f'(robot {blocker} is planned to pass too close to where robot {robot_id} has to be)',
            blocker,
        )
    idx = _latest_moves(reached, arrival, s.size)
    return _timed_waypoints(polyline, arc, s, idx, t, _waits(robot_id, idx, pts, t, unsafe_by))


def _unsafe_samples(
    pts: np.ndarray, t: np.ndarray, reach: float, others: list[Trajectory]
) -> list[tuple[int, np.ndarray]]:
    """Per reserved robot that comes near the path: (its id, bool [time step, sample] too close to it).

    ``reach`` is the planning robot's radius plus the safety margin plus one
    step; the other robot's radius is added to it.
    """
    lo = pts.min(axis=0)
    hi = pts.max(axis=0)
    unsafe_by = []
    for other in others:
        q = other.positions(t)
        near = reach + other.radius
        if np.any(q.max(axis=0) < lo - near) or np.any(q.min(axis=0) > hi + near):
            continue  # never near this path
        d2 = (q[:, None, 0] - pts[None, :, 0]) ** 2 + (q[:, None, 1] - pts[None, :, 1]) ** 2
        unsafe_by.append((other.robot_id, d2 < near * near))
    return unsafe_by


def _earliest_arrival(unsafe_by: list[tuple[int, np.ndarray]], k_max: int, n: int) -> tuple[np.ndarray, int]:
    """Breadth first over time layers: (which samples can be reached safely at each step, arrival step or -1).

    At each step the robot advances one sample or waits; it has arrived once
    it is at the last sample and stays safe there for every later step.
    """
    unsafe = np.zeros((k_max + 1, n), dtype=bool)
    for _, u in unsafe_by:
        unsafe |= u
    safe = ~unsafe
    safe[0, 0] = True  # the robot is where it is; only the future can be chosen
    goal_ok_after = np.logical_and.accumulate(safe[::-1, n - 1])[::-1]
    reached = np.zeros((k_max + 1, n), dtype=bool)
    reached[0, 0] = True
    for k in range(1, k_max + 1):
        prev = reached[k - 1]
        row = prev.copy()
        row[1:] |= prev[:-1]
        row &= safe[k]
        reached[k] = row
        if row[n - 1] and goal_ok_after[k]:
            return reached, k
        if not row.any():
            break
    return reached, -1


def _latest_moves(reached: np.ndarray, arrival: int, n: int) -> np.ndarray:
    """Sample index at each step, walking back from the arrival and moving as late as possible.

    Moving late means waiting early: the waits come as early as possible.
    """
    idx = np.empty(arrival + 1, dtype=np.int64)
    i = n - 1
    for k in range(arrival, -1, -1):
        idx[k] = i
        if k > 0 and i > 0 and reached[k - 1, i - 1]:
            i -= 1
    return idx


def _waits(
    robot_id: int, idx: np.ndarray, pts: np.ndarray, t: np.ndarray, unsafe_by: list[tuple[int, np.ndarray]]
) -> list[Wait]:
    """The stretches of steps at one sample, each named with the robot it waits for."""
    n = pts.shape[0]
    waits: list[Wait] = []
    arrival = idx.size - 1
    k = 0
    while k < arrival:
        if idx[k + 1] != idx[k]:
            k += 1
            continue
        k2 = k + 1
        while k2 < arrival and idx[k2 + 1] == idx[k2]:
            k2 += 1
        p = pts[idx[k]]
        blocker = _first_conflict(unsafe_by, int(idx[k]), k, n)
        waits.append(Wait(robot_id, float(p[0]), float(p[1]), float(t[k]), float(t[k2]), blocker))
        k = k2
    return waits


def _first_conflict(unsafe_by: list[tuple[int, np.ndarray]], i: int, k: int, n: int) -> int:
    """Robot that first conflicts with moving on without waiting from sample i at step k (0 if none)."""
    steps = np.arange(n - i)
    ks = np.minimum(k + steps, unsafe_by[0][1].shape[0] - 1)
    best_rid, best = 0, None
    for rid, u in unsafe_by:
        hits = np.nonzero(u[ks, i + steps])[0]
        if hits.size and (best is None or hits[0] < best):
            best_rid, best = rid, hits[0]
    return best_rid


def _unscheduled(polyline: np.ndarray, start_time: float, speed: float) -> Schedule:
    seg = np.hypot(*np.diff(polyline, axis=0).T) if polyline.shape[0] > 1 else np.zeros(0)
    times = start_time + np.concatenate([[0.0], np.cumsum(seg)]) / speed
    return Schedule(polyline, times, [])


def _timed_waypoints(
    polyline: np.ndarray, arc: np.ndarray, s: np.ndarray, idx: np.ndarray, t: np.ndarray, waits: list[Wait]
) -> Schedule:
    """Waypoints = polyline vertices (times interpolated) plus the start and end of every wait."""
    # Breakpoints of the piecewise-linear progress s(t): where moving starts or stops.
    prog = s[idx]
    keep = np.ones(idx.size, dtype=bool)
    if idx.size > 2:
        moving = np.diff(idx) > 0
        keep[1:-1] = moving[1:] != moving[:-1]
    bt = t[: idx.size][keep]
    bs = prog[keep]
    points_t = list(bt)
    points_s = list(bs)
    for sv in arc[1:-1]:
        j = np.searchsorted(bs, sv, side='left')
        if j < bs.size and abs(bs[j] - sv) < 1e-12:
            continue  # a breakpoint already sits on the vertex
        if 0 < j < bs.size and bs[j] > bs[j - 1]:
            points_t.append(bt[j - 1] + (sv - bs[j - 1]) / (bs[j] - bs[j - 1]) * (bt[j] - bt[j - 1]))
            points_s.append(sv)
    order = np.lexsort((np.asarray(points_s), np.asarray(points_t)))
    ts = np.asarray(points_t)[order]
    ss = np.asarray(points_s)[order]
    xy = np.stack([np.interp(ss, arc, polyline[:, 0]), np.interp(ss, arc, polyline[:, 1])], axis=1)
    xy[0] = polyline[0]
    xy[-1] = polyline[-1]
    return Schedule(xy, ts, waits)
