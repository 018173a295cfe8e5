"""Two hosts on DDS: the camera host (arena, camera, vision) and the control host (the rest), in two
network namespaces joined by a veth pair (test/two_hosts_net.py; root only, skipped otherwise).

The robots' serial endpoints cross the link too (bt_bridge on the control host connects to the arena's
TCP endpoints on the camera host). One robot walks around example1's box, commanded with ``smart move``
on the control host; ``smart world`` answers on both hosts. Mid-walk the link is cut for 3 s: the
control host's supervisor, which no longer gets a WorldState, stops the robot within 0.5 s; when the
link is back, DDS matches again and the case resumes. The rest of the walk runs over a 20 ms / 1 % loss
link (``tc netem``) and capture -> command published across it is printed (the supervisor's decision
log; both stamps from the one machine's clock). Raw vs JPEG images across such a link: bench/two_hosts.py.
"""

from __future__ import annotations

import contextlib
import json
import math
from pathlib import Path
import statistics
import subprocess
import sys
import time

import pytest
from smart_harness import wait_until
from two_hosts_net import NetemUnavailable, NetnsUnavailable, TwoHosts

pytestmark = pytest.mark.graph
ROOT = Path(__file__).resolve().parent.parent
RUN_SH = ROOT / 'scripts' / 'run.sh'
ARENA_PORT = 8090
SERIAL_PORTS = (7101, 7102)
STOP_BOUND = 0.5  # s from the cut to the STOP, the bound
MOTION_STOP = 0  # MotionCommand.STOP


@pytest.fixture
def hosts():
    try:
        net = TwoHosts()
    except NetnsUnavailable as err:
        pytest.skip(str(err))
    try:
        yield net
    finally:
        net.close()
        assert net.left_over() == [], f'namespaces left: {net.left_over()}'


def robots_file(path: Path, addr: str) -> Path:
    path.write_text('robots:\n' + ''.join(
        f'  - {{id: {rid}, kind: {kind}, marker_id: {rid}, serial_url: "socket://{addr}:{port}", baud: 9600, '
        f'protocol: {proto}}}\n'
        for rid, kind, proto, port in ((1, 'robot4l', 'pololu', SERIAL_PORTS[0]),
                                       (2, 'robot3l', 'mini_ssc', SERIAL_PORTS[1]))))
    return path


class Probe:
    """tests/two_hosts_probe.py's JSON lines, read from its process's output."""

    def __init__(self, proc) -> None:
        self.proc = proc

    def records(self) -> list[dict]:
        out = []
        for line in self.proc.output().splitlines():
            if line.startswith('{'):
                with contextlib.suppress(json.JSONDecodeError):  # a line still being written
                    out.append(json.loads(line))
        return out

    def motions(self, since: float = 0.0) -> list[dict]:
        return [r for r in self.records() if 'motion' in r and r['motion'] >= since]

    def worlds(self, since: float = 0.0) -> list[dict]:
        return [r for r in self.records() if 'world' in r and r['world'] >= since]


def test_two_hosts_walk_link_cut_and_netem(hosts, graph, tmp_path):  # hosts first: removed after the processes stop
    cam, ctl = hosts.camera, hosts.control
    decisions = tmp_path / 'decisions.csv'
    camera_run = graph.start('camera-host', cam.argv(
        [str(RUN_SH), '--role', 'camera-host', '--scenario', 'example1', '--camera-rate', '15',
         '--robots', str(robots_file(tmp_path / 'robots_cam.yaml', cam.addr)), '--arena-host', cam.addr,
         '--arena-port', str(ARENA_PORT), '--peers', ctl.addr, '--log-dir', str(tmp_path / 'cam-logs')]),
        ready_output=r'SMART is up', timeout=180)
    control_run = graph.start('control-host', ctl.argv(
        [str(RUN_SH), '--role', 'control-host', '--robots', str(robots_file(tmp_path / 'robots_ctl.yaml', cam.addr)),
         '--peers', cam.addr, '--log-dir', str(tmp_path / 'ctl-logs'),
         '--param', f'supervisor:decision_log:={decisions}']),
        ready_output=r'SMART is up', timeout=180)
    env_ctl = ctl.dds_env()
    probe = Probe(graph.start('probe', ctl.enter(control_run.pid, [sys.executable, str(ROOT / 'test' /
                                                                                        'two_hosts_probe.py'), '1']),
                              env={**graph.env, **env_ctl}, ready_output=r'"ready"', timeout=60))
    state_url = f'http://{cam.addr}:{ARENA_PORT}'

    def smart(host, run, *args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
        env = {**graph.env, **host.dds_env()}
        return subprocess.run(host.enter(run.pid, ['smart', '--timeout', '10', *args]), capture_output=True,
                              text=True, timeout=timeout, env=env)

    def truth(rid: int) -> dict:
        return next(r for r in cam.http_json(f'{state_url}/state')['robots'] if r['id'] == rid)

    cam.http_json(f'{state_url}/place', {'robot': 1, 'x': 0.68, 'y': 1.00, 'theta': 0.0})

    def visible_on(host, run) -> bool:
        res = smart(host, run, 'world', '--json')
        if res.returncode != 0:
            return False
        world = json.loads(res.stdout)
        return not world['stale'] and any(r['id'] == 1 and r['visible'] for r in world['robots'])

    wait_until(lambda: visible_on(ctl, control_run), 90, '`smart world` on the control host to see robot 1',
               interval=1.0)
    assert visible_on(cam, camera_run), '`smart world` on the camera host'

    # The walk, commanded on the control host; a refusal while the graph settles is retried.
    goal = (1.32, 1.00)
    start = truth(1)
    deadline = time.monotonic() + 60
    while True:
        walk = subprocess.Popen(ctl.enter(control_run.pid, ['smart', '--timeout', '10', 'move', '1', f'{goal[0]}',
                                                            f'{goal[1]}', '--wait', '--wait-timeout', '200']),
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                env={**graph.env, **env_ctl})
        first = walk.stdout.readline()
        if first.startswith('accepted') or time.monotonic() > deadline:
            break
        walk.wait(10)
        time.sleep(1.0)  # a start-up refusal (planner, map): ask again
    assert first.startswith('accepted'), first
    wait_until(lambda: math.hypot(truth(1)['x'] - start['x'], truth(1)['y'] - start['y']) >= 0.04, 60,
               'robot 1 to walk 4 cm', interval=0.5)

    # Cut the link for 3 s.
    cut = time.time()
    cam.link(False)
    try:
        stop = wait_until(lambda: next((m for m in probe.motions(cut) if m['primitive'] == MOTION_STOP), None), 5,
                          'a STOP for robot 1 on the control host after the cut')
        delay = stop['motion'] - cut
        print(f'\n[two hosts] link cut -> STOP on the control host: {delay * 1000:.0f} ms')
        assert delay <= STOP_BOUND, f'STOP {delay * 1000:.0f} ms after the cut (bound {STOP_BOUND * 1000:.0f} ms)'
        # The rest of the 3 s outage: the robot is not sent walking again meanwhile.
        while time.time() < cut + 3.0:
            walking = [m for m in probe.motions(stop['motion']) if m['primitive'] != MOTION_STOP]
            assert not walking, f'walking commands while the link is down: {walking}'
            time.sleep(0.05)
    finally:
        cam.link(True)
    back = time.time()
    # Discovery recovers: worlds again on the control host, then walking commands again.
    wait_until(lambda: any(not w['stale'] for w in probe.worlds(back)), 30, 'fresh worlds after the link is back')
    recovered = wait_until(lambda: next((m for m in probe.motions(back) if m['primitive'] != MOTION_STOP), None),
                           60, 'robot 1 walking again after the link is back')
    print(f'[two hosts] link back -> walking again: {recovered["motion"] - back:.1f} s')

    # The rest over a 20 ms / 1 % loss link, both ways (when the kernel has netem).
    netem_from = time.time()
    netem = ''
    try:
        for host in (cam, ctl):
            host.netem(20, 1)
    except NetemUnavailable as err:
        netem = str(err)
        print(f'[two hosts] no netem run: {netem}')
    out, _ = walk.communicate(timeout=240)
    out = first + out
    assert walk.returncode == 0, out
    assert 'DONE' in out, out
    end = truth(1)
    err = math.hypot(end['x'] - goal[0], end['y'] - goal[1])
    print(f'[two hosts] robot 1 at its goal: error {err * 100:.1f} cm (truth)')
    assert err <= 0.03, f'robot 1 is {err * 100:.1f} cm from its goal (truth)'
    lat = []
    for row in decisions.read_text().splitlines()[1:]:
        _rid, _seq, _prim, _steps, _frame, cap, dec = row.split(',')
        if float(dec) >= netem_from:
            lat.append(float(dec) - float(cap))
    assert lat, 'no command decided on a world after the link came back'
    lat.sort()
    p95 = lat[min(len(lat) - 1, round(0.95 * (len(lat) - 1)))]
    link = 'a plain veth link (no netem here)' if netem else '20 ms / 1 % loss'
    print(f'[two hosts] capture -> command published across {link}: median '
          f'{statistics.median(lat) * 1000:.0f} ms, p95 {p95 * 1000:.0f} ms over {len(lat)} commands '
          '(raw image on the camera host; world across the link)')
    if not netem:
        for host in (cam, ctl):
            host.clear_netem()
        # one-way delay 20 ms on the world's way: at least that much on every command
        assert lat[0] >= 0.020, f'a command {lat[0] * 1000:.0f} ms after its capture across a 20 ms link'
    assert camera_run.alive and control_run.alive
