"""The whole system as a user runs it: ``scripts/run.sh`` on the simulated arena, driven by the CLIs.

Every test starts ``scripts/run.sh`` (all parts as separate processes) on free
ports with a temporary robots file, commands it the way a user does (``smart``,
``smart-legacy``) and checks the simulator's ground truth (``GET /state``).
Robots walk in real time (a gait cycle is ~1.9 s for 4-5 cm), so the goals
are short but honest. The same scenarios through the services directly are
in test_supervisor_graph.py.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
from pathlib import Path
import re
import signal
import subprocess
import time

import pytest
from smart_harness import free_port, http_json, wait_until, write_robots

pytestmark = pytest.mark.graph
ROOT = Path(__file__).resolve().parent.parent
RUN_SH = ROOT / 'scripts' / 'run.sh'
TRANSIENT = ('not visible', 'link down', 'world stale', 'planner', 'did not answer', 'no map', 'not available')


class System:
    """One ``scripts/run.sh`` graph and helpers to command and observe it."""

    def __init__(self, graph, tmp_path: Path, scenario: str) -> None:
        self.graph = graph
        self.robots_file = write_robots(tmp_path / 'robots.yaml')
        self.arena_port, self.gateway_port, self.dashboard_port = free_port(), free_port(), free_port()
        self.log_dir = tmp_path / 'run-logs'
        self.proc = graph.start(
            'run.sh',
            [str(RUN_SH), '--scenario', scenario, '--robots', str(self.robots_file),
             '--arena-port', str(self.arena_port), '--gateway-port', str(self.gateway_port),
             '--dashboard-port', str(self.dashboard_port), '--log-dir', str(self.log_dir)],
            ready_output=r'SMART is up', timeout=180,
        )
        self.base = f'http://127.0.0.1:{self.arena_port}'

    # ------------------------------------------------------------- truth
    def state(self) -> dict:
        return http_json(f'{self.base}/state')

    def truth(self, rid: int) -> dict:
        return next(r for r in self.state()['robots'] if r['id'] == rid)

    def place(self, **body) -> None:
        http_json(f'{self.base}/place', body)

    # ------------------------------------------------------------- commands
    def smart(self, *args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
        return subprocess.run(['smart', '--timeout', '10', *args], capture_output=True, text=True, timeout=timeout)

    def smart_bg(self, *args: str) -> subprocess.Popen:
        return subprocess.Popen(['smart', '--timeout', '10', *args], stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True)

    def legacy(self, *args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
        return subprocess.run(['smart-legacy', f'127.0.0.1:{self.gateway_port}', *args], capture_output=True,
                              text=True, timeout=timeout)

    def wait_visible(self, timeout: float = 60.0) -> None:
        """Both robots seen by vision (``smart world --json``) and the planner answering."""
        def ready() -> bool:
            res = self.smart('world', '--json')
            if res.returncode != 0:
                return False
            world = json.loads(res.stdout)
            return not world['stale'] and all(r['visible'] for r in world['robots'])

        wait_until(ready, timeout, 'both robots visible in `smart world`', interval=0.5)

    def move(self, rid: int, x: float, y: float, wait_timeout: float = 150.0) -> subprocess.Popen:
        """``smart move --wait`` in the background; a refusal for a start-up reason is retried."""
        deadline = time.monotonic() + 60
        while True:
            proc = self.smart_bg('move', str(rid), f'{x:.3f}', f'{y:.3f}', '--wait', '--wait-timeout',
                                 str(wait_timeout))
            first = proc.stdout.readline()
            if first.startswith('accepted') or not any(t in first for t in TRANSIENT) \
                    or time.monotonic() > deadline:
                proc.first_line = first
                return proc
            proc.wait(10)
            time.sleep(0.5)  # a start-up refusal: the graph is still coming up; ask again


def finish(proc: subprocess.Popen, timeout: float) -> tuple[int, str]:
    out, _ = proc.communicate(timeout=timeout)
    return proc.returncode, proc.first_line + out


def moved_since(sys_: System, rid: int, start: dict, distance: float) -> bool:
    now = sys_.truth(rid)
    return math.hypot(now['x'] - start['x'], now['y'] - start['y']) >= distance


def test_smart_move_both_kinds_around_the_box_then_legacy_move_and_where(graph, tmp_path):
    s = System(graph, tmp_path, 'example1')
    # example1's box is 0.2 x 0.4 m at (1.0, 0.75): both straight ways graze it, so both walk around it.
    # The first calls right after "SMART is up" are answered (no time-out while DDS matches the new
    # client's reply reader): exit 0 for stop, 1 (refused, not 2) for a robot that is not there.
    first = s.smart('stop')
    assert first.returncode == 0 and first.stdout.startswith('stopped'), first
    first = s.smart('move', '9', '1.0', '1.0', '--json')
    assert first.returncode == 1 and not json.loads(first.stdout)['accepted'], first
    first = s.smart('task', '(none)', '1', '--wait', '--json')
    assert first.returncode == 1 and json.loads(first.stdout.splitlines()[-1])['status'] == 'ABORTED', first
    s.place(robot=1, x=0.68, y=1.00, theta=0.0)
    s.place(robot=2, x=0.68, y=0.50, theta=0.0)
    s.wait_visible()
    before = s.state()['collision_counts']
    goals = {1: (1.32, 1.00), 2: (1.32, 0.50)}
    t0 = time.monotonic()
    procs = {rid: s.move(rid, *goal) for rid, goal in goals.items()}
    results = {rid: finish(p, 200) for rid, p in procs.items()}
    elapsed = time.monotonic() - t0
    state = s.state()
    for rid, (code, out) in results.items():
        assert code == 0, f'smart move {rid}: {out}'
        assert 'SUCCEEDED (DONE' in out
        truth = next(r for r in state['robots'] if r['id'] == rid)
        err = math.hypot(truth['x'] - goals[rid][0], truth['y'] - goals[rid][1])
        print(f'\n[system] smart move robot {rid} ({truth["kind"]}): error {err * 100:.1f} cm; both in {elapsed:.0f} s')
        assert err <= 0.03, f'robot {rid} is {err * 100:.1f} cm from its goal (truth)'
    assert state['collision_counts'] == before, state['collision_events']

    # A legacy GUI client: MOVE_TO robot 1 by 10 cells in y, the accepted reply, the done notification,
    # then WHERE reports the goal cell.
    gx, gy = 132, 110
    res = s.legacy('1', '1', str(gx), str(gy), '--wait-done', '90')
    assert res.returncode == 0, res.stdout + res.stderr
    assert '1 1 , 0 , 0 %' in res.stdout, res.stdout  # accepted
    assert '1 1 , D , 0 %' in res.stdout, res.stdout  # reached
    res = s.legacy('7', '1')
    assert res.returncode == 0, res.stdout + res.stderr
    cell = re.search(r'7 1 , (\d+) , (\d+) %', res.stdout)
    assert cell, res.stdout
    x, y = int(cell.group(1)), int(cell.group(2))
    assert abs(x - gx) <= 3 and abs(y - gy) <= 3, f'WHERE says ({x}, {y}), goal cell ({gx}, {gy})'


def test_faults_link_drop_camera_freeze_and_a_dead_supervisor(graph, ros, tmp_path):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from smart_msgs.msg import MotionCommand, RobotLink, TaskState

    s = System(graph, tmp_path, 'empty')
    s.place(robot=1, x=0.40, y=0.40, theta=0.0)
    s.place(robot=2, x=0.40, y=1.10, theta=0.0)
    tasks: list[TaskState] = []
    # (receive time, robot, primitive, decision stamp): the stamp is the supervisor's wall clock when it
    # decided the command. Under CI load this process's executor may run a queued callback a few hundred
    # ms late (one callback per spin_once, behind task and link messages), so the bound is checked on the
    # decision stamp; the delivery to a separate process is bench/stop_latency.py's measure.
    motions: list[tuple[float, int, int, float]] = []
    links: dict[int, RobotLink] = {}
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    ros.node.create_subscription(TaskState, '/smart/tasks', tasks.append, reliable)
    for rid in (1, 2):
        ros.node.create_subscription(
            MotionCommand, f'/smart/robot_{rid}/motion',
            lambda m: motions.append((time.monotonic(), m.robot_id, m.primitive,
                                      m.header.stamp.sec + m.header.stamp.nanosec * 1e-9)), reliable)
        ros.node.create_subscription(RobotLink, f'/smart/robot_{rid}/link',
                                     lambda m: links.__setitem__(m.robot_id, m), latched)
    s.wait_visible()

    # 1. A Bluetooth drop of 3 s mid-walk: robot 1 is reported unavailable and stopped, its task pauses,
    #    then resumes once the link is back and reaches the goal.
    start = s.truth(1)
    walk = s.move(1, 0.80, 0.40, wait_timeout=120)
    assert walk.first_line.startswith('accepted'), walk.first_line
    task_id = re.search(r'task (\S+)\)', walk.first_line).group(1)
    ros.spin_until(lambda: moved_since(s, 1, start, 0.03), 60, 'robot 1 to start walking')
    http_json(f'{s.base}/faults/link', {'robot': 1, 'seconds': 3})
    ros.spin_until(lambda: 1 in links and not links[1].connected, 10, 'the bridge to report link 1 down')
    # Under load the pause may begin as 'world stale' (a late frame); it must say 'link down' while the link is.
    ros.spin_until(lambda: any(t.task_id == task_id and t.state == TaskState.PAUSED and 'link' in t.message
                               for t in tasks), 10, 'the task to pause for the link')
    ros.spin_until(lambda: links[1].connected, 20, 'link 1 to come back')
    code, out = finish(walk, 150)
    assert code == 0, out
    end = s.truth(1)
    assert math.hypot(end['x'] - 0.80, end['y'] - 0.40) <= 0.03, end

    # 2. The camera freezes: every walking robot gets a STOP within 0.5 s of the last fresh frame,
    #    and both tasks go on once frames come again.
    start1, start2 = s.truth(1), s.truth(2)
    walks = {1: s.move(1, 1.20, 0.40, wait_timeout=150), 2: s.move(2, 0.80, 1.10, wait_timeout=150)}
    for w in walks.values():
        assert w.first_line.startswith('accepted'), w.first_line
    ros.spin_until(lambda: moved_since(s, 1, start1, 0.03) and moved_since(s, 2, start2, 0.03), 60,
                   'both robots to walk')
    frozen_at, frozen_wall = time.monotonic(), time.time()
    http_json(f'{s.base}/faults/camera', {'seconds': 3})
    ros.spin_until(lambda: {m[1] for m in motions if m[3] > frozen_wall and m[2] == MotionCommand.STOP} >= {1, 2},
                   5, 'a STOP for both robots')
    stops = {r: min((m for m in motions if m[1] == r and m[3] > frozen_wall and m[2] == MotionCommand.STOP),
                    key=lambda m: m[3]) for r in (1, 2)}
    delays = {r: m[3] - frozen_wall for r, m in stops.items()}
    shown = ', '.join(f'robot {r}: decided {d * 1000:.0f} ms, received here {(stops[r][0] - frozen_at) * 1000:.0f} ms'
                      for r, d in delays.items())
    print(f'\n[system] camera frozen -> STOP {shown}')
    assert max(delays.values()) <= 0.5, shown
    for rid, w in walks.items():
        code, out = finish(w, 200)
        assert code == 0, f'robot {rid} after the freeze: {out}'

    # 3. The supervisor dies while robot 1 rides forward: the bridge stops it by itself.
    res = s.smart('ride', '1', 'forward', '20')
    assert res.returncode == 0, res.stdout + res.stderr
    start = s.truth(1)
    ros.spin_until(lambda: moved_since(s, 1, start, 0.02), 30, 'robot 1 to ride')
    run_sh_children = subprocess.run(['pgrep', '-f', f'supervisor --ros-args.*{s.robots_file}'],
                                     capture_output=True, text=True).stdout.split()
    assert run_sh_children, 'the supervisor process of this graph'
    for pid in run_sh_children:
        os.kill(int(pid), signal.SIGKILL)
    killed_at = time.monotonic()
    ros.spin_until(lambda: 1 in links and not links[1].busy and links[1].header.stamp.sec > 0
                   and time.monotonic() > killed_at + 0.1, 20, 'the bridge to stop robot 1')
    stopped_after = time.monotonic() - killed_at
    still = s.truth(1)
    ros.spin_until(lambda: time.monotonic() > killed_at + stopped_after + 2.0, 5, 'two more seconds')
    later = s.truth(1)
    assert math.hypot(later['x'] - still['x'], later['y'] - still['y']) < 0.005, (still, later)
    print(f'\n[system] supervisor killed -> robot 1 stopped by the bridge after {stopped_after:.1f} s')
    assert stopped_after < 8.0


def test_ctrl_c_stops_everything_and_a_second_run_starts_at_once(graph, tmp_path):
    s = System(graph, tmp_path, 'empty')
    pids = [int(p) for p in subprocess.run(['pgrep', '-f', str(s.robots_file)], capture_output=True,
                                           text=True).stdout.split()]
    assert len(pids) >= 8, f'the graph has its processes: {pids}'
    # The parts off the image -> command path run at a lower priority; every part gets the
    # malloc settings of scripts/env.sh (docs/latency.md).
    nice = {}
    for pid in pids:
        with contextlib.suppress(OSError):
            argv = Path(f'/proc/{pid}/cmdline').read_bytes().split(b'\0')
            environ = Path(f'/proc/{pid}/environ').read_bytes().split(b'\0')
            fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
            exe = next((Path(a.decode()).name for a in argv if b'/install/lib/' in a), None)
            if exe:
                nice[exe] = int(fields[16])
                assert any(e.startswith(b'MALLOC_MMAP_THRESHOLD_=') for e in environ), exe
    assert nice == {'arena': 0, 'bt_bridge': 0, 'camera_vision': 0, 'supervisor': 0,  # camera and vision: one
                    'planner': 10, 'gateway': 10, 'dashboard': 10}, nice
    code = graph.stop('run.sh', timeout=30)
    assert code == 0, s.proc.output()
    left = subprocess.run(['pgrep', '-f', str(s.robots_file)], capture_output=True, text=True).stdout.split()
    assert not left, f'orphan processes after Ctrl-C: {left}'
    again = graph.start(
        'run.sh-again',
        [str(RUN_SH), '--scenario', 'empty', '--robots', str(s.robots_file), '--arena-port', str(s.arena_port),
         '--gateway-port', str(s.gateway_port), '--dashboard-port', str(s.dashboard_port),
         '--log-dir', str(tmp_path / 'again')],
        ready_output=r'SMART is up', timeout=120,
    )
    assert again.alive
