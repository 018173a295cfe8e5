#!/usr/bin/env python3
"""Start the whole SMART graph as separate processes, wait until it is up, stop it cleanly.

Called by ``scripts/run.sh`` (which sets up and sources ``scripts/env.sh``
first). Every process writes its log to one folder (``log/run/<time>/``,
``log/run/latest`` points at the newest); Ctrl-C (or SIGTERM) stops every
process with SIGINT, then SIGKILL after a grace period, so no orphans stay.

Simulated arena (default)::

    scripts/run.sh [--scenario example2] [--robots config/robots.yaml]

Real hardware (camera URL and serial ports from a lab file)::

    scripts/run.sh --hardware config/my_lab.yaml
"""

from __future__ import annotations

import argparse
import contextlib
from dataclasses import dataclass, field
import importlib.util
import os
from pathlib import Path
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from urllib.parse import urlparse

import yaml

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / 'config'
MAX_RESTARTS = 5  # times a part that died while the graph runs is started again
RESTART_DELAY = 2.0  # s before it is
# Niceness of the parts off the image → command path (planner, gateway, dashboard). They read
# every /smart/world too; at the same priority they wake with the supervisor on each world and
# take its core. Lower priority only orders the CPU: they still get all the idle time.
BACKGROUND_NICE = 10


class RunError(Exception):
    """The graph could not be started; the message says why."""


@dataclass
class Part:
    """One process of the graph."""

    name: str
    module: str  # python module whose main() the executable runs (to tell a missing part)
    argv: list[str]
    topics: list[str] = field(default_factory=list)
    services: list[str] = field(default_factory=list)
    ready_line: str | None = None
    tcp_port: int | None = None
    tcp_host: str = '127.0.0.1'  # where to look for tcp_port (the part's bind address when it is not loopback)
    nice: int = 0  # added to the process's niceness (0 = the image → command path)


@dataclass
class Running:
    part: Part
    popen: subprocess.Popen
    log_path: Path
    lines: list[str] = field(default_factory=list)
    restarts: int = 0


def port_in_use(port: int, host: str = '127.0.0.1') -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(0.2)
        return s.connect_ex((host, port)) == 0


def load_yaml(path: Path, what: str) -> dict:
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as err:
        raise RunError(f'cannot read {what} {path}: {err.strerror}') from err
    except yaml.YAMLError as err:
        raise RunError(f'{what} {path} is not valid YAML: {err}') from err
    if not isinstance(data, dict):
        raise RunError(f'{what} {path} must be a YAML mapping')
    return data


def robot_ids(robots_file: Path) -> list[int]:
    data = load_yaml(robots_file, 'robots file')
    robots = data.get('robots')
    if not isinstance(robots, list) or not robots:
        raise RunError(f'{robots_file}: field "robots" must be a non-empty list')
    ids = []
    for i, entry in enumerate(robots):
        if not isinstance(entry, dict) or not isinstance(entry.get('id'), int):
            raise RunError(f'{robots_file}: robots[{i}].id must be a whole number 1-9')
        ids.append(entry['id'])
    return ids


def serial_ports(robots_file: Path) -> list[int]:
    """The local TCP ports of socket:// serial URLs (the simulated arena opens them)."""
    ports = []
    for entry in load_yaml(robots_file, 'robots file')['robots']:
        url = urlparse(str(entry.get('serial_url', '')))
        if url.scheme == 'socket' and url.hostname in ('127.0.0.1', 'localhost') and url.port:
            ports.append(url.port)
    return ports


def node_args(name: str, params: dict[str, str], params_file: Path | None = None) -> list[str]:
    args = ['--ros-args']
    pf = params_file or CONFIG / f'{name}.yaml'
    if pf.exists():
        args += ['--params-file', str(pf)]
    for key, value in params.items():
        args += ['-p', f'{key}:={value}']
    return args


def build_parts(args: argparse.Namespace) -> tuple[list[Part], dict[str, str]]:
    """The processes to start, and what to tell the user about where things are."""
    robots_file = Path(args.robots).resolve()
    arena_file = Path(args.arena).resolve()
    ids = robot_ids(robots_file)
    common = {'robots_file': str(robots_file), 'arena_file': str(arena_file)}
    info: dict[str, str] = {}
    parts: list[Part] = []
    if args.hardware:
        lab = load_yaml(Path(args.hardware), 'hardware file')
        source = lab.get('camera', {}).get('source') if isinstance(lab.get('camera'), dict) else None
        if not source:
            raise RunError(f'{args.hardware}: field "camera.source" (camera URL or device) is required')
        camera_source = str(source)
        info['camera'] = camera_source
    else:
        camera_source = f'http://127.0.0.1:{args.arena_port}/snapshot.bmp'
        arena_argv = ['arena', '--scenario', args.scenario, '--robots', str(robots_file), '--arena', str(arena_file),
                      '--http-port', str(args.arena_port), '--time-scale', str(args.time_scale)]
        parts.append(Part('arena', 'smart_sim.arena', arena_argv, ready_line=r'arena ready', tcp_port=args.arena_port))
        info['simulated arena'] = f'http://127.0.0.1:{args.arena_port}/state (truth), {camera_source}'
    parts += [
        Part('bt_bridge', 'smart_bt_bridge.bridge_node',
             ['bt_bridge', *node_args('bt_bridge', {'robots_file': common['robots_file']})],  # no arena_file
             topics=[f'/smart/robot_{i}/link' for i in ids]),
        Part('camera', 'smart_camera.camera_node',
             ['camera', *node_args('camera', {'source': camera_source, 'rate': str(args.camera_rate)})],
             topics=['/smart/camera/image_raw']),
        Part('vision', 'smart_vision.vision_node', ['vision', *node_args('vision', common)],
             topics=['/smart/world'], services=['/smart/world_state']),
        Part('planner', 'smart_planner.planner_node', ['planner', *node_args('planner', common)],
             services=['/smart/plan_path'], nice=BACKGROUND_NICE),
        Part('supervisor', 'smart_control.supervisor_node', ['supervisor', *node_args('supervisor', common)],
             services=['/smart/move_to', '/smart/stop', '/smart/free_ride', '/smart/run_task']),
        Part('gateway', 'smart_gateway.gateway_node',
             ['gateway', *node_args('gateway', {**common, 'port': str(args.gateway_port)})],
             tcp_port=args.gateway_port, nice=BACKGROUND_NICE),
        Part('dashboard', 'smart_dashboard.dashboard_node',
             ['dashboard', *node_args('dashboard', {**common, 'port': str(args.dashboard_port)})],
             tcp_port=args.dashboard_port, nice=BACKGROUND_NICE),
    ]
    info['gateway (legacy 7-byte TCP)'] = f'127.0.0.1:{args.gateway_port}'
    info['dashboard'] = f'http://127.0.0.1:{args.dashboard_port}/'
    by_name = {part.name: part for part in parts if '--ros-args' in part.argv}
    for override in args.param:
        node, _, assignment = override.partition(':')
        name, sep, _value = assignment.partition(':=')
        if node not in by_name or not sep or not re.fullmatch(r'[A-Za-z_][A-Za-z0-9_.]*', name):
            raise RunError(f'--param {override!r}: expected NODE:NAME:=VALUE with NODE one of '
                           f'{" ".join(by_name)}')
        by_name[node].argv += ['-p', assignment]  # after the node's own -p: this one wins
    for name in ('gateway', 'dashboard'):
        if name in by_name:
            by_name[name].tcp_host = reachable_host(param_value(by_name[name].argv, 'bind_address', '127.0.0.1'))
    if 'dashboard' in by_name:
        info['dashboard'] = dashboard_access(by_name['dashboard'], args)
    return parts, info


def param_value(argv: list[str], name: str, default: str) -> str:
    """The value a node will get for ``name``: its last ``-p name:=V``, else its parameters file's, else default."""
    value: object = default
    for i, arg in enumerate(argv[:-1]):
        if arg == '--params-file':
            with contextlib.suppress(OSError, yaml.YAMLError, AttributeError, TypeError):
                doc = yaml.safe_load(Path(argv[i + 1]).read_text())
                node = next(iter(doc.values()))
                value = node['ros__parameters'].get(name, value)
    for i, arg in enumerate(argv[:-1]):
        if arg == '-p' and argv[i + 1].startswith(f'{name}:='):
            value = argv[i + 1].partition(':=')[2]
    return str(value)


def reachable_host(bind: str) -> str:
    return '127.0.0.1' if bind in ('', '0.0.0.0', '::', 'localhost') else bind


def dashboard_access(part: Part, args: argparse.Namespace) -> str:
    """Give the dashboard its token (--token, else a generated one when it is exposed); the URL to tell."""
    from smart_ros.access import generate_token, is_local_bind, token_problem

    bind = param_value(part.argv, 'bind_address', '127.0.0.1')
    token, note = args.token, ''
    if token and token_problem(token):
        raise RunError(f'--token: {token_problem(token)}')
    if not token and not is_local_bind(bind):
        token, note = generate_token(), ' (token generated for this run; --token TOKEN keeps one)'
    host = part.tcp_host if ':' not in part.tcp_host else f'[{part.tcp_host}]'
    url = f'http://{host}:{args.dashboard_port}/'
    if not token:
        return url
    part.argv += ['-p', f'token:={token}']
    where = ' on every interface' if bind in ('', '0.0.0.0', '::') else ''
    return f'{url}?token={token}{where}{note}'


def available(part: Part) -> bool:
    try:
        return importlib.util.find_spec(part.module) is not None
    except ModuleNotFoundError:
        return False


class Graph:
    """The running processes, their logs, and the clean stop."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.running: list[Running] = []
        self._probe = None

    def start(self, part: Part, restart: int = 0) -> Running:
        log_path = self.log_dir / f'{part.name}.log'
        log = open(log_path, 'a' if restart else 'w', encoding='utf-8')  # noqa: SIM115 - closed by the pump thread
        if restart:
            log.write(f'\n===== restart {restart} of {part.name} =====\n')
        argv = ['nice', '-n', str(part.nice), *part.argv] if part.nice else part.argv
        popen = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                 text=True, bufsize=1, start_new_session=True)
        run = Running(part, popen, log_path, restarts=restart)

        def pump() -> None:
            assert popen.stdout is not None
            with log:
                for line in popen.stdout:
                    log.write(line)
                    log.flush()
                    run.lines.append(line)

        threading.Thread(target=pump, daemon=True).start()
        self.running.append(run)
        return run

    def probe(self):
        if self._probe is None:
            import rclpy

            rclpy.init()
            self._probe = rclpy.create_node('smart_run_probe')
        return self._probe

    def wait_ready(self, run: Running, timeout: float) -> None:
        part = run.part
        deadline = time.monotonic() + timeout
        rx = re.compile(part.ready_line) if part.ready_line else None
        while True:
            if run.popen.poll() is not None:
                tail = ''.join(run.lines[-15:])
                raise RunError(f'{part.name} exited with code {run.popen.returncode}; its log ({run.log_path}) ends:\n'
                               f'{tail}')
            ok = True
            if rx is not None:
                ok = any(rx.search(line) for line in list(run.lines))
            if ok and part.tcp_port is not None:
                ok = port_in_use(part.tcp_port, part.tcp_host)
            if ok and (part.topics or part.services):
                node = self.probe()
                ok = all(node.count_publishers(t) > 0 for t in part.topics)
                if ok and part.services:
                    names = {n for n, _ in node.get_service_names_and_types()}
                    ok = all(s in names for s in part.services)
            if ok:
                return
            if time.monotonic() > deadline:
                what = part.ready_line or ', '.join(part.topics + part.services) or f'port {part.tcp_port}'
                raise RunError(f'{part.name} did not come up within {timeout:.0f} s (waiting for {what}); '
                               f'see {run.log_path}')
            time.sleep(0.05)

    def close_probe(self) -> None:
        if self._probe is not None:
            import rclpy

            self._probe.destroy_node()
            rclpy.try_shutdown()
            self._probe = None

    def stop(self, grace: float = 10.0) -> None:
        for run in reversed(self.running):
            if run.popen.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(run.popen.pid, signal.SIGINT)
        deadline = time.monotonic() + grace
        for run in reversed(self.running):
            left = max(0.1, deadline - time.monotonic())
            try:
                run.popen.wait(left)
            except subprocess.TimeoutExpired:
                print(f'{run.part.name} did not stop on SIGINT within {grace:.0f} s: killing it', flush=True)
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(run.popen.pid, signal.SIGKILL)
                run.popen.wait(5)
        self.close_probe()

    def first_exited(self) -> Running | None:
        for run in self.running:
            if run.popen.poll() is not None:
                return run
        return None

    def restart(self, dead: Running) -> Running:
        """Start a part again in place of its exited process (same log file, appended)."""
        self.running.remove(dead)
        return self.start(dead.part, restart=dead.restarts + 1)


def parse_args(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog='scripts/run.sh', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--scenario', default='example1', help='simulated arena scenario (name or YAML path)')
    p.add_argument('--hardware', metavar='LAB.yaml', help='run against real hardware described by this file')
    p.add_argument('--robots', default=None, help='robots YAML (default config/robots.yaml, or the lab file\'s)')
    p.add_argument('--arena', default=str(CONFIG / 'arena.yaml'), help='arena YAML (default config/arena.yaml)')
    p.add_argument('--arena-port', type=int, default=8090)
    p.add_argument('--gateway-port', type=int, default=5555)
    p.add_argument('--dashboard-port', type=int, default=8080)
    p.add_argument('--token', default='', help='access token of the dashboard (needed when it binds anything but '
                                             '127.0.0.1, e.g. --param dashboard:bind_address:=0.0.0.0; generated '
                                             'and printed if not given)')
    p.add_argument('--camera-rate', type=float, default=30.0, help='camera frames per second (default 30)')
    p.add_argument('--time-scale', type=float, default=1.0, help='simulated seconds per wall second')
    p.add_argument('--log-dir', default=None, help='folder for the logs (default log/run/<time>)')
    p.add_argument('--startup-timeout', type=float, default=60.0)
    p.add_argument('--exit-when-ready', action='store_true', help='stop everything once the graph is up (a check)')
    p.add_argument('--param', action='append', default=[], metavar='NODE:NAME:=VALUE',
                   help='override one ROS parameter of one node for this run, e.g. '
                        'supervisor:decision_log:=/tmp/decisions.csv (repeatable)')
    args = p.parse_args(argv)
    if args.robots is None:
        robots = None
        if args.hardware:
            lab = load_yaml(Path(args.hardware), 'hardware file')
            if lab.get('robots_file'):
                robots = (Path(args.hardware).parent / str(lab['robots_file'])).resolve()
        args.robots = str(robots or CONFIG / 'robots.yaml')
    return args


def main(argv: list[str] | None = None) -> int:
    try:
        args = parse_args(sys.argv[1:] if argv is None else argv)
        parts, info = build_parts(args)
    except RunError as err:
        print(f'run.sh: {err}', file=sys.stderr)
        return 2
    missing = [p for p in parts if not available(p)]
    parts = [p for p in parts if available(p)]
    busy = [p for p in parts if p.tcp_port and port_in_use(p.tcp_port, p.tcp_host)]
    if not args.hardware:
        busy_serial = [port for port in serial_ports(Path(args.robots)) if port_in_use(port)]
        if busy_serial:
            print(f'run.sh: serial ports {busy_serial} are in use: is another SMART graph running?', file=sys.stderr)
            return 2
    if busy:
        names = ', '.join(f'{p.name} (port {p.tcp_port})' for p in busy)
        print(f'run.sh: ports already in use: {names}: is another SMART graph running?', file=sys.stderr)
        return 2
    stamp = time.strftime('%Y%m%d-%H%M%S')
    log_dir = Path(args.log_dir) if args.log_dir else ROOT / 'log' / 'run' / stamp
    log_dir.mkdir(parents=True, exist_ok=True)
    if not args.log_dir:
        latest = ROOT / 'log' / 'run' / 'latest'
        if latest.is_symlink() or latest.exists():
            latest.unlink()
        latest.symlink_to(log_dir.name)
    for part in missing:
        print(f'missing: {part.name} ({part.module} is not built yet): not started', flush=True)

    graph = Graph(log_dir)
    stopping = threading.Event()

    def on_signal(signum, frame):
        stopping.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    code = 0
    try:
        t0 = time.monotonic()
        # The arena (the world the nodes look at) first; then every node at
        # once, since each spends its first seconds importing and discovering.
        first = [p for p in parts if p.name == 'arena']
        rest = [p for p in parts if p.name != 'arena']
        for batch in (first, rest):
            started = []
            for part in batch:
                if stopping.is_set():
                    break
                print(f'starting {part.name} ...', flush=True)
                started.append(graph.start(part))
            for run in started:
                if not stopping.is_set():
                    graph.wait_ready(run, args.startup_timeout)
        graph.close_probe()
        if not stopping.is_set():
            print(f'\nSMART is up ({time.monotonic() - t0:.1f} s); logs in {log_dir}', flush=True)
            for key, value in info.items():
                print(f'  {key:<28} {value}')
            print('\nTry:  source scripts/env.sh; smart world; smart move 1 1.5 0.75 --wait; smart stop\n'
                  f'      smart-legacy 127.0.0.1:{args.gateway_port} 7 1 0 0    (WHERE robot 1, legacy protocol)\n'
                  'Ctrl-C stops everything.', flush=True)
        if args.exit_when_ready:
            stopping.set()
        # A part that dies while the graph runs is reported and started again
        # (up to MAX_RESTARTS times): one crashed node must not take down the
        # rest, which keep the robots safe meanwhile (bt_bridge stops a robot
        # whose motion stream goes silent).
        while not stopping.is_set():
            dead = graph.first_exited()
            if dead is not None:
                tail = ''.join(dead.lines[-10:])
                if dead.restarts >= MAX_RESTARTS:
                    print(f'{dead.part.name} exited with code {dead.popen.returncode} after {dead.restarts} '
                          f'restarts; stopping the graph. Its log ({dead.log_path}) ends:\n{tail}',
                          file=sys.stderr, flush=True)
                    code = 1
                    break
                print(f'{dead.part.name} exited with code {dead.popen.returncode}; starting it again '
                      f'(restart {dead.restarts + 1} of {MAX_RESTARTS}). Its log ({dead.log_path}) ends:\n{tail}',
                      file=sys.stderr, flush=True)
                stopping.wait(RESTART_DELAY)
                if not stopping.is_set():
                    graph.restart(dead)
            stopping.wait(0.5)
    except RunError as err:
        print(f'run.sh: {err}', file=sys.stderr, flush=True)
        code = 1
    finally:
        print('stopping ...', flush=True)
        graph.stop()
        print('stopped', flush=True)
    return code


if __name__ == '__main__':
    sys.exit(main())
