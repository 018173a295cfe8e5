"""Whole graph on the simulated arena: arena → camera → vision → planner → supervisor → bt_bridge → arena.

Each test starts the real processes on a private ROS domain with a temporary
robots YAML (free ports), places the robots with the arena's POST /place and
checks the outcome against the simulator's ground truth (GET /state). Walking
each robot kind around a box with `smart move` is in test_system_e2e.py. Robots
walk in real time (one gait cycle ≈ 1.9 s, 4–5 cm), so goals are chosen at
short but honest distances. Time to goal and the supervisor's decision
latency are printed (pytest -s shows them).
"""

from __future__ import annotations

import math
from pathlib import Path
import re
import subprocess
import time
from types import SimpleNamespace

import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from smart_harness import http_json, start_pipeline, write_robots

from smart_msgs.msg import TaskState, WorldState
from smart_msgs.srv import MoveTo, PlanPath, RunTask

pytestmark = pytest.mark.graph
ROOT = Path(__file__).resolve().parent.parent
FINAL = (TaskState.DONE, TaskState.FAILED, TaskState.CANCELLED)


class Graph:
    """The started graph: arena base URL, a task-state log and service helpers."""

    def __init__(self, graph, ros, base: str) -> None:
        self.graph, self.ros, self.base = graph, ros, base
        self.tasks: list[TaskState] = []
        ros.node.create_subscription(TaskState, '/smart/tasks', self.tasks.append,
                                     QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE))
        self.worlds: list[WorldState] = []
        ros.node.create_subscription(WorldState, '/smart/world', self._world,
                                     QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE))
        self.move_client = ros.node.create_client(MoveTo, '/smart/move_to')
        self.task_client = ros.node.create_client(RunTask, '/smart/run_task')

    def _world(self, msg: WorldState) -> None:
        self.worlds.append(msg)
        del self.worlds[:-20]

    def settle(self, timeout: float = 30.0) -> None:
        """Wait until vision agrees with the truth (robots where placed, as many obstacles) for 5 frames."""
        truth = self.state()
        want = {r['id']: (r['x'], r['y']) for r in truth['robots']}

        def agrees(w: WorldState) -> bool:
            if w.stale or len(w.obstacles) != len(truth['obstacles']):
                return False
            return all(r.visible and math.hypot(r.pose.x - want[r.id][0], r.pose.y - want[r.id][1]) < 0.02
                       for r in w.robots)

        self.ros.spin_until(lambda: len(self.worlds) >= 5 and all(agrees(w) for w in self.worlds[-5:]), timeout,
                            'vision to agree with the placed robots and obstacles')

    def state(self) -> dict:
        return http_json(f'{self.base}/state')

    def place(self, **body) -> None:
        http_json(f'{self.base}/place', body)

    def truth(self, rid: int) -> dict:
        return next(r for r in self.state()['robots'] if r['id'] == rid)

    def _call(self, client, req, what: str, timeout: float = 30.0):
        self.ros.spin_until(client.service_is_ready, 30, f'{what} service')
        fut = client.call_async(req)
        self.ros.spin_until(fut.done, timeout, f'{what} reply')
        return fut.result()

    def move_to(self, rid: int, x: float, y: float):
        req = MoveTo.Request()
        req.robot_id, req.x, req.y = rid, x, y
        return self._call(self.move_client, req, 'move_to')

    def run_task(self, name: str, rids: list[int], x: float, y: float):
        req = RunTask.Request()
        req.name, req.robot_ids, req.x, req.y = name, rids, x, y
        return self._call(self.task_client, req, 'run_task')

    def accepted(self, call, timeout: float = 30.0):
        """Retry a request refused only because vision, links or the planner are still starting up."""
        deadline = time.monotonic() + timeout
        while True:
            r = call()
            transient = ('not visible', 'link down', 'world stale', 'planner not available', 'did not answer',
                         'no map yet')
            if r.accepted or not any(s in r.message for s in transient) or time.monotonic() > deadline:
                return r
            pause = time.monotonic() + 0.3
            self.ros.spin_until(lambda pause=pause: time.monotonic() > pause, 2, 'a short pause')

    def warm_up_planner(self, timeout: float = 90.0, per_try: float = 15.0) -> None:
        """Wait until the planner answers a plan (its first one compiles its kernels).

        As with the supervisor (:meth:`warm_up_supervisor`), Fast DDS can drop the first reply of a
        service that has not matched the reader yet; a request without an answer after ``per_try`` s
        is therefore sent again (planning has no effect) until ``timeout``.
        """
        client = self.ros.node.create_client(PlanPath, '/smart/plan_path')
        self.ros.spin_until(client.service_is_ready, 30, 'plan_path service')
        deadline = time.monotonic() + timeout
        while True:
            req = PlanPath.Request()
            req.robot_id, req.use_start = 1, True
            req.start.x, req.start.y, req.goal.x, req.goal.y = 0.3, 0.3, 0.5, 0.3
            fut = client.call_async(req)
            try_end = min(deadline, time.monotonic() + per_try)
            self.ros.spin_until(lambda fut=fut, end=try_end: fut.done() or time.monotonic() > end, per_try + 2,
                                'plan_path reply')
            if not fut.done():
                assert time.monotonic() < deadline, f'the planner did not answer within {timeout:.0f} s'
                continue
            resp = fut.result()
            if resp.success or 'no map' not in resp.message:
                return  # it plans (any answer on a map will do)
            assert time.monotonic() < deadline, f'the planner did not plan: {resp.message}'
            pause = time.monotonic() + 0.5
            self.ros.spin_until(lambda pause=pause: time.monotonic() > pause, 2, 'a short pause')

    def warm_up_supervisor(self, timeout: float = 30.0) -> None:
        """Repeat a request the supervisor refuses (unknown robot, unknown task) until its reply arrives.

        Right after the supervisor starts, Fast DDS can drop a reply whose reader it has not
        matched yet ("failed to send response (timeout)" in its log): the call never completes.
        A refusal has no effect, so repeating it until one comes back is safe; the test's own
        requests then find the reply path matched.
        """
        move = MoveTo.Request()
        move.robot_id = 0
        task = RunTask.Request()
        task.name = '(none)'
        for client, req, what in ((self.move_client, move, 'move_to'), (self.task_client, task, 'run_task')):
            deadline = time.monotonic() + timeout
            self.ros.spin_until(client.service_is_ready, timeout, f'{what} service')
            while True:
                fut = client.call_async(req)
                try:
                    resp = self.ros.spin_until(fut.done, 2.0, f'{what} reply') and fut.result()
                except AssertionError:
                    client.remove_pending_request(fut)
                    assert time.monotonic() < deadline, f'{what}: no reply within {timeout:.0f} s'
                    continue
                assert not resp.accepted and 'unknown' in resp.message, resp.message
                break

    def last(self, task_id: str) -> TaskState | None:
        states = [t for t in self.tasks if t.task_id == task_id]
        return states[-1] if states else None

    def wait_final(self, task_ids: list[str], timeout: float, watch=None) -> dict[str, float]:
        """Spin until every case ended; ``watch()`` is called about twice a second.

        Returns each case's time to its end (s): the stamp of its final TaskState minus the stamp of
        its first one (the supervisor's clock, so a slow test process does not count).
        """
        next_watch = 0.0

        def done() -> bool:
            nonlocal next_watch
            for _ in range(200):  # drain the backlog: spin_until runs one callback per slice
                self.ros.executor.spin_once(timeout_sec=0.0)
            if watch is not None and time.monotonic() > next_watch:
                next_watch = time.monotonic() + 0.5
                watch()
            return all((s := self.last(t)) is not None and s.state in FINAL for t in task_ids)

        self.ros.spin_until(done, timeout, f'cases {task_ids} to end')
        ends = {}
        for t in task_ids:
            states = [s for s in self.tasks if s.task_id == t]
            stamp = [s.header.stamp.sec + s.header.stamp.nanosec * 1e-9 for s in states]
            ends[t] = stamp[-1] - stamp[0]
        return ends

    def latency(self) -> tuple[int, float, float, float, float]:
        """Stop the supervisor and read its last 'decision latency' line (n, median ms, p95 ms)."""
        proc = self.graph.processes['supervisor']
        self.graph.stop('supervisor')
        found = re.findall(r'decision latency: n=(\d+) median=([\d.]+) ms p95=([\d.]+) ms '
                           r'\(from image capture: median=([\d.]+) ms p95=([\d.]+) ms\)', proc.output())
        assert found, 'the supervisor logs its decision latency'
        n, med, p95, cmed, cp95 = found[-1]
        return int(n), float(med), float(p95), float(cmed), float(cp95)


def start_graph(graph, ros, tmp_path: Path, scenario: str) -> Graph:
    robots = write_robots(tmp_path / 'robots.yaml')
    arena = graph.start('arena', ['arena', '--scenario', scenario, '--robots', str(robots), '--http-port', '0'],
                        ready_output='arena ready')
    camera_url = arena.wait_for_output(r'camera: (http://\S+)').group(1)
    base = camera_url.rsplit('/', 1)[0]
    start_pipeline(graph, robots, camera_url, tmp_path / 'cal.yaml', supervisor_args=['-p', 'latency_log_every:=10'])
    g = Graph(graph, ros, base)
    g.warm_up_planner()
    g.warm_up_supervisor()
    return g


def smart_task(name: str, robots: list[int], x: float, y: float) -> SimpleNamespace:
    """`smart task NAME ROBOT... --goal X Y` (the CLI): its verdict and task id."""
    res = subprocess.run(['smart', '--timeout', '10', 'task', name, *map(str, robots), '--goal', str(x), str(y)],
                         capture_output=True, text=True, timeout=60)
    out = (res.stdout + res.stderr).strip()
    task = re.search(r'\(task (\S+)\)', out)
    return SimpleNamespace(accepted=res.returncode == 0 and out.startswith('accepted'), message=out,
                           task_id=task.group(1) if task else '')


def report(what: str, **numbers) -> None:
    print(f'\n[supervisor graph] {what}: ' + ', '.join(f'{k}={v}' for k, v in numbers.items()))


def test_crossing_keeps_the_safety_distance(graph, ros, tmp_path):
    g = start_graph(graph, ros, tmp_path, 'crossing')
    # The crossing scenario, shortened: diagonal ways that cross at the arena centre.
    g.place(robot=1, x=0.68, y=0.47, theta=0.7)
    g.place(robot=2, x=0.68, y=1.03, theta=-0.7)
    goals = {1: (1.32, 1.03), 2: (1.32, 0.47)}
    g.settle()
    min_d = [math.inf]

    def watch() -> None:
        s = g.state()
        a, b = s['robots'][0], s['robots'][1]
        min_d[0] = min(min_d[0], math.hypot(a['x'] - b['x'], a['y'] - b['y']))

    replies = {rid: g.accepted(lambda rid=rid: g.move_to(rid, *goals[rid])) for rid in goals}
    for rid, r in replies.items():
        assert r.accepted, f'robot {rid}: {r.message}'
    ends = g.wait_final([r.task_id for r in replies.values()], timeout=170, watch=watch)
    state = g.state()
    for rid, r in replies.items():
        end = g.last(r.task_id)
        assert end.state == TaskState.DONE, f'robot {rid}: {end.message}'
        t = next(x for x in state['robots'] if x['id'] == rid)
        report(f'crossing robot {rid}', time_to_goal_s=round(ends[r.task_id], 1),
               error_cm=round(100 * math.hypot(t['x'] - goals[rid][0], t['y'] - goals[rid][1]), 2))
    collisions = set(re.findall(r'(collision-\d+) \(collision\) DONE', graph.processes['supervisor'].output()))
    safety = 0.30  # config/supervisor.yaml safety_distance
    truth_min = state.get('min_robot_distance_since_reset') or min_d[0]
    report('crossing', min_distance_m=round(min(truth_min, min_d[0]), 3), collision_cases=len(collisions))
    assert min(truth_min, min_d[0]) >= safety
    assert not [e for e in state['collision_events'] if e['kind'] == 'robot-robot']
    n, med, p95, cmed, cp95 = g.latency()
    report('decision latency', n=n, median_ms=med, p95_ms=p95, from_capture_median_ms=cmed, from_capture_p95_ms=cp95)
    assert n > 10 and med < 150.0


def test_example2_helper_clears_the_gap_and_a_reaches_its_goal(graph, ros, tmp_path):
    g = start_graph(graph, ros, tmp_path, 'example2')
    # example2: a wall at x = 1 with one gap, plugged by the movable box (obstacle 3). Robot 2 (A) wants to
    # (1.70, 0.75); robot 1 (B) starts just behind the box so the test stays short.
    g.place(robot=1, x=0.74, y=0.75, theta=0.0)
    g.place(robot=2, x=0.42, y=0.75, theta=0.0)
    g.settle()
    start_box = next(o for o in g.state()['obstacles'] if o['movable'])
    # Started the way a user does: `smart task clear_path BLOCKED HELPER --goal X Y`.
    r = g.accepted(lambda: smart_task('clear_path', [2, 1], 1.70, 0.75))
    assert r.accepted, r.message
    ends = g.wait_final([r.task_id], timeout=280)
    end = g.last(r.task_id)
    fired = [t.last_transition for t in g.tasks if t.task_id == r.task_id]
    said = [t.message for t in g.tasks if t.task_id == r.task_id]
    assert end.state == TaskState.DONE, f'{end.message}; fired {fired}; said {said}'
    for name in ('survey', 'helper_go', 'push', 'pushed', 'back_off', 'backed_off', 'plan', 'arrived'):
        assert name in fired
    state = g.state()
    a = next(x for x in state['robots'] if x['id'] == 2)
    err = math.hypot(a['x'] - 1.70, a['y'] - 0.75)
    box = next(o for o in state['obstacles'] if o['movable'])
    report('example2', time_to_goal_s=round(ends[r.task_id], 1), error_cm=round(err * 100, 2),
           box_moved_m=round(math.hypot(box['x'] - start_box['x'], box['y'] - start_box['y']), 3))
    assert err <= 0.03
    assert box['x'] > 1.2, 'the box left the gap'
