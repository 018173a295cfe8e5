"""scripts/smart_graph.py, the process graph behind run.sh and the test harness, with tiny fake processes.

Every fake part is ``python -c`` code; the checks look at the real processes
(session, exit codes, /proc) rather than at the module's own bookkeeping.
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import sys
import textwrap
import threading
import time

import pytest
import smart_graph
from smart_graph import Graph, NotReady, Part, PartExited, arena_part, node_part, port_in_use
from smart_harness import free_port, wait_until


def fake(name: str, code: str, **kw) -> Part:
    return Part(name, [sys.executable, '-u', '-c', textwrap.dedent(code)], **kw)


def gone(pid: int) -> bool:
    """The process no longer runs (no /proc entry, or a zombie nobody reaped yet)."""
    try:
        stat = Path(f'/proc/{pid}/stat').read_text()
    except FileNotFoundError:
        return True
    return stat.rsplit(')', 1)[1].split()[0] in ('Z', 'X')


@pytest.fixture
def g(tmp_path):
    graph = Graph(tmp_path / 'logs')
    try:
        yield graph
    finally:
        graph.stop_all(1.0)


# A fake node that starts a child in its own process group (as a node with a helper process would),
# prints both pids, and then runs until signalled. SIGINT handling is chosen by the first line.
WITH_CHILD = '''
import signal, subprocess, sys, time
{sigint}
child = subprocess.Popen([sys.executable, '-c',
                          'import signal, time; signal.signal(signal.SIGINT, signal.{child_sigint}); time.sleep(120)'])
print('pids', child.pid, flush=True)
print('ready', flush=True)
time.sleep(120)
'''


def pids_of(proc) -> list[int]:
    m = proc.wait_for_line(r'pids (\d+)', 10.0)
    return [proc.pid, int(m.group(1))]


def test_a_part_starts_as_session_leader_with_its_env_and_its_log(g, tmp_path):
    proc = g.start(fake('one', '''
        import os, time
        print('warming up')
        time.sleep(0.3)
        print('value', os.environ['SMART_FAKE'], 'ready')
        time.sleep(120)
    ''', ready_line=r'value \S+ ready', env={'SMART_FAKE': 'v42'}))
    g.wait_ready(proc, 10.0)
    assert os.getsid(proc.pid) == proc.pid and os.getpgid(proc.pid) == proc.pid
    assert 'value v42 ready' in proc.output()
    wait_until(lambda: 'value v42 ready' in (tmp_path / 'logs' / 'one.log').read_text(), 5.0, 'the log file')
    assert proc.output().startswith('warming up\n')


def test_readiness_waits_for_the_tcp_port(g):
    port = free_port()
    proc = g.start(fake('server', f'''
        import socket, time
        time.sleep(0.5)
        s = socket.socket(); s.bind(('127.0.0.1', {port})); s.listen()
        print('listening', flush=True)
        time.sleep(120)
    ''', tcp_port=port))
    assert not port_in_use(port)
    g.wait_ready(proc, 10.0)
    assert port_in_use(port)
    # The port is the readiness signal; the line printed after listen() reaches us through a
    # reader thread, so it may come a moment later than the port on a loaded machine.
    proc.wait_for_line('listening', 10.0)


def test_readiness_has_a_deadline_that_names_what_it_waited_for(g):
    proc = g.start(fake('mute', 'import time; time.sleep(120)', ready_line=r'never printed'))
    t0 = time.monotonic()
    with pytest.raises(NotReady, match=r"mute did not come up within 1 s \(waiting for a line matching 'never"):
        g.wait_ready(proc, 1.0)
    assert 1.0 <= time.monotonic() - t0 < 5.0
    assert proc.alive  # a part that is late is not stopped by the wait; the caller decides


def test_a_part_that_exits_before_it_is_ready_is_reported_with_its_code_and_log(g):
    proc = g.start(fake('broken', 'import sys; print("bad parameter x"); sys.exit(3)', ready_line='ready'))
    with pytest.raises(PartExited, match=r'(?s)broken exited with code 3; its log .*bad parameter x'):
        g.wait_ready(proc, 10.0)


def test_ros_readiness_waits_for_the_topic_and_the_service(g, tmp_path):
    go = tmp_path / 'go'
    proc = g.start(fake('ros_fake', f'''
        import pathlib, time
        import rclpy
        from std_msgs.msg import String
        from std_srvs.srv import Trigger
        rclpy.init()
        node = rclpy.create_node('smart_graph_fake')
        print('node up', flush=True)
        while not pathlib.Path({str(go)!r}).exists():
            time.sleep(0.02)
        node.create_publisher(String, '/smart/fake_topic', 1)
        node.create_service(Trigger, '/smart/fake_service', lambda req, res: res)
        rclpy.spin(node)
    ''', topics=['/smart/fake_topic'], services=['/smart/fake_service']))
    proc.wait_for_line('node up', 60.0)
    with pytest.raises(NotReady, match='/smart/fake_topic'):
        g.wait_ready(proc, 2.0)  # the node runs, its topic and service do not exist yet
    go.touch()
    g.wait_ready(proc, 60.0)
    assert g.ros_visible(['/smart/fake_topic'], ['/smart/fake_service'])
    assert not g.ros_visible(['/smart/nobody_publishes_this'], [])


def test_a_crashing_part_is_restarted_at_most_max_restarts_times(g, tmp_path):
    g.start(fake('crasher', 'import sys; print("run", flush=True); sys.exit(1)'))
    reports = []
    stopped_on_request = g.watch(threading.Event(), max_restarts=2, delay=0.05, poll=0.02,
                                 on_exit=lambda proc, again: reports.append((proc.restarts, proc.returncode, again)))
    assert not stopped_on_request
    assert reports == [(0, 1, True), (1, 1, True), (2, 1, False)]
    log = (tmp_path / 'logs' / 'crasher.log').read_text()
    assert log.count('run\n') == 3
    assert '===== restart 1 of crasher =====' in log and '===== restart 2 of crasher =====' in log


def test_the_restart_budget_counts_only_restarts_within_the_window(g, tmp_path):
    # Each run of the part exits at once; restarts are 0.6 s apart, so a window of 0.5 s holds at most
    # one of them and a budget of 2 is never used up, while a lifetime budget of 2 would stop at the third exit.
    count = tmp_path / 'runs'
    g.start(fake('sometimes', f'''
        import pathlib, sys
        runs = pathlib.Path({str(count)!r})
        n = int(runs.read_text()) + 1 if runs.exists() else 1
        tmp = runs.with_suffix('.tmp')
        tmp.write_text(str(n))
        tmp.replace(runs)  # atomic: the test never reads a half-written count
        sys.exit(1)
    '''))
    stopping = threading.Event()
    reports = []
    result = []
    watcher = threading.Thread(target=lambda: result.append(g.watch(
        stopping, max_restarts=2, delay=0.6, poll=0.02, window=0.5,
        on_exit=lambda p, again: reports.append(again))))
    watcher.start()
    try:
        wait_until(lambda: count.exists() and int(count.read_text()) >= 6, 30.0, 'six runs of the part')
    finally:
        stopping.set()
        watcher.join(10.0)
    assert result == [True], 'the graph gave up although restarts older than the window no longer count'
    assert all(reports) and len(reports) >= 5
    assert g.recent_restarts('sometimes', 0.5) <= 1


def test_a_part_that_crashes_once_runs_again_while_the_rest_keeps_running(g, tmp_path):
    marker = tmp_path / 'crashed-once'
    steady = g.start(fake('steady', 'import time; print("up", flush=True); time.sleep(120)'))
    g.start(fake('flaky', f'''
        import pathlib, sys, time
        marker = pathlib.Path({str(marker)!r})
        if not marker.exists():
            marker.touch()
            sys.exit(7)
        print('up again', flush=True)
        time.sleep(120)
    '''))
    stopping = threading.Event()
    reports = []
    result = []
    watcher = threading.Thread(target=lambda: result.append(g.watch(
        stopping, max_restarts=3, delay=0.05, poll=0.02, on_exit=lambda p, again: reports.append((p.name, again)))))
    watcher.start()
    try:
        again = wait_until(lambda: next((p for p in g.running if p.name == 'flaky' and p.restarts == 1), None),
                           10.0, 'flaky to be started again')
        again.wait_for_line('up again', 10.0)
    finally:
        stopping.set()
        watcher.join(10.0)
    assert result == [True]
    assert reports == [('flaky', True)]
    assert steady.alive and steady in g.running


def test_stop_sends_sigint_then_sigkill_after_the_grace_and_leaves_nothing_running(g):
    polite = g.start(fake('polite', WITH_CHILD.format(
        sigint='signal.signal(signal.SIGINT, lambda *a: sys.exit(0))', child_sigint='SIG_DFL')))
    stubborn = g.start(fake('stubborn', WITH_CHILD.format(
        sigint='signal.signal(signal.SIGINT, signal.SIG_IGN)', child_sigint='SIG_IGN')))
    pids = pids_of(polite) + pids_of(stubborn)
    for proc in (polite, stubborn):
        proc.wait_for_line('ready', 10.0)
    assert not any(gone(pid) for pid in pids)
    killed = []
    t0 = time.monotonic()
    g.stop_all(1.5, on_kill=lambda proc: killed.append(proc.name))
    took = time.monotonic() - t0
    assert polite.returncode == 0  # it got SIGINT and exited by itself
    assert stubborn.returncode == -signal.SIGKILL
    assert killed == ['stubborn']
    assert 1.5 <= took < 10.0
    wait_until(lambda: all(gone(pid) for pid in pids), 5.0, f'processes {pids} (parts and their children) to end')
    assert g.running == []


def test_stop_of_one_part_and_kill(g):
    a = g.start(fake('a', 'import time; print("ready", flush=True); time.sleep(120)'))
    b = g.start(fake('b', 'import time; print("ready", flush=True); time.sleep(120)'))
    for proc in (a, b):
        proc.wait_for_line('ready', 10.0)
    assert g.stop(a, 5.0) == -signal.SIGINT  # Python's default: KeyboardInterrupt, then it dies of SIGINT
    assert b.alive and g.running == [b]
    g.kill(b)
    assert b.returncode == -signal.SIGKILL
    assert g.first_exited() is b


def test_the_node_table_builds_argv_and_readiness():
    bridge = node_part('bt_bridge', {'robots_file': '/r.yaml'}, robot_ids=[1, 3], extra_args=['-p', 'x:=1'])
    assert bridge.argv == ['bt_bridge', '--ros-args', '--params-file', str(smart_graph.CONFIG / 'bt_bridge.yaml'),
                           '-p', 'robots_file:=/r.yaml', '-p', 'x:=1']
    assert bridge.topics == ['/smart/robot_1/link', '/smart/robot_3/link'] and bridge.nice == 0
    camera = node_part('camera', {'source': 'http://h/s.bmp'}, shipped_params=False)
    assert camera.argv == ['camera', '--ros-args', '-p', 'source:=http://h/s.bmp']
    gateway = node_part('gateway', {'port': '5600'})
    assert gateway.tcp_port == 5600 and gateway.nice == smart_graph.BACKGROUND_NICE
    assert set(node_part('supervisor').services) >= {'/smart/move_to', '/smart/stop', '/smart/run_task'}
    arena = arena_part(['--scenario', 'empty'], 8123)
    assert arena.argv == ['arena', '--scenario', 'empty'] and arena.tcp_port == 8123 and arena.ready_line
    assert not Part('x', ['x'], module='smart_no_such_module').available() and Part('y', ['y']).available()


def test_a_robots_file_is_read_as_every_loader_reads_it(tmp_path):
    # A key given twice is refused (PyYAML alone keeps the last), naming the file, key and lines.
    twice = tmp_path / 'robots.yaml'
    twice.write_text('robots:\n  - {id: 1}\nrobots: []\n')
    with pytest.raises(smart_graph.GraphError, match=r'robots file .*robots.yaml: robots: duplicate key \(line 3'):
        smart_graph.robot_ids(twice)
    with pytest.raises(smart_graph.GraphError, match=r'robots file .*missing.yaml: -: cannot read'):
        smart_graph.robot_ids(tmp_path / 'missing.yaml')
    twice.write_text('robots:\n  - {id: 2}\n  - {id: 1}\n')
    assert smart_graph.robot_ids(twice) == [2, 1]
