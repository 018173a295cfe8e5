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

Part of the graph on each of two hosts (same ROS_DOMAIN_ID; docs/deployment.md)::

    scripts/run.sh --role camera-host --arena-host 0.0.0.0 --peers CONTROL_HOST_ADDR
    scripts/run.sh --role control-host --robots lab_robots.yaml --peers CAMERA_HOST_ADDR
    scripts/run.sh --only camera,vision    or    --except dashboard,gateway
"""

# The command line on top of scripts/smart_graph.py, which owns the node table and the process
# supervisor (test/smart_harness.py uses it too). Not in the docstring: that is the --help text.

from __future__ import annotations

import argparse
import contextlib
import os
from pathlib import Path
import re
import signal
import sys
import threading
import time
from urllib.parse import urlparse

import yaml

if str(Path(__file__).resolve().parent) not in sys.path:
    sys.path.insert(0, str(Path(__file__).resolve().parent))  # smart_graph beside this file, however it is loaded

from smart_graph import (
    BACKGROUND_NICE,
    CONFIG,
    MAX_RESTARTS,
    NODES,
    RESTART_WINDOW,
    ROOT,
    STOP_GRACE,
    Graph,
    GraphError,
    Part,
    Process,
    arena_part,
    load_yaml,
    node_part,
    port_in_use,
    robot_ids,
)

__all__ = ['BACKGROUND_NICE', 'PART_NAMES', 'ROLES', 'RunError', 'build_parts', 'dds_env', 'main', 'parse_args',
           'selected_parts']

RunError = GraphError  # the graph could not be started; the message says why

REMOTE_WORLD_TIMEOUT = 0.3  # s: supervisor's world_timeout when vision runs on another host (= vision's stale_after)
PART_NAMES = ('arena', 'bt_bridge', 'camera', 'vision', 'planner', 'supervisor', 'gateway', 'dashboard')
# What each host of a two-host lab runs (docs/deployment.md): the camera host keeps the raw image on its
# shared memory (camera and vision side by side, the simulated arena with them); only the world, the map and
# the commands cross the link.
ROLES = {
    'all': PART_NAMES,
    'camera-host': ('arena', 'camera', 'vision'),
    'control-host': ('bt_bridge', 'planner', 'supervisor', 'gateway', 'dashboard'),
}


def _names(text: str, option: str) -> set[str]:
    names = {n.strip() for n in text.split(',') if n.strip()}
    unknown = sorted(names - set(PART_NAMES))
    if unknown or not names:
        raise RunError(f'{option} {text!r}: expected a comma-separated list of {",".join(PART_NAMES)}')
    return names


def selected_parts(args: argparse.Namespace) -> set[str]:
    """The names of the parts this host runs: ``--only``, all but ``--except``, or the ``--role``'s."""
    if args.only is not None:
        return _names(args.only, '--only')
    if args.except_ is not None:
        return set(PART_NAMES) - _names(args.except_, '--except')
    return set(ROLES[args.role])


def dds_env(args: argparse.Namespace) -> dict[str, str]:
    """The DDS discovery variables ``--peers`` sets for every part (empty: the caller's environment)."""
    if not args.peers:
        return {}
    peers = [p.strip() for p in args.peers.replace(';', ',').split(',') if p.strip()]
    return {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'ROS_STATIC_PEERS': ';'.join(peers)}


def serial_ports(robots_file: Path) -> list[int]:
    """The local TCP ports of socket:// serial URLs (the simulated arena opens them)."""
    ports = []
    for entry in load_yaml(robots_file, 'robots file')['robots']:
        url = urlparse(str(entry.get('serial_url', '')))
        if url.scheme == 'socket' and url.hostname in ('127.0.0.1', 'localhost') and url.port:
            ports.append(url.port)
    return ports


#: The keys of a lab file (``--hardware``) and of its ``camera`` mapping: anything else is a typo.
LAB_KEYS = ('camera', 'robots_file')
LAB_CAMERA_KEYS = ('source',)


def load_lab(path: str) -> dict:
    """The lab file of ``--hardware``, checked; :class:`RunError` naming the file, the key and the reason.

    ``camera.source`` (text, or a device number) is required; ``robots_file`` (text, relative to
    the lab file) is optional and, when given, is returned resolved. Unknown and duplicate keys
    are refused: PyYAML would keep the last of two, and a misspelt key would silently be ignored.
    """
    from smart_common.exceptions import DuplicateKeyError
    from smart_common.yamlfile import load_strict, yaml_reason

    where = f'hardware file {path}'
    try:
        doc = load_strict(Path(path).read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError) as err:
        raise RunError(f'{where}: cannot read: {getattr(err, "strerror", None) or err}') from err
    except DuplicateKeyError as err:
        raise RunError(f'{where}: {err}') from err
    except yaml.YAMLError as err:
        raise RunError(f'{where}: not valid YAML: {yaml_reason(err)}') from err
    if not isinstance(doc, dict):
        raise RunError(f'{where}: expected a mapping with keys {", ".join(LAB_KEYS)}, got {type(doc).__name__}')
    unknown = sorted(str(k) for k in doc if k not in LAB_KEYS)
    if unknown:
        raise RunError(f'{where}: key "{unknown[0]}": unknown key; expected one of {", ".join(LAB_KEYS)}')
    camera = doc.get('camera')
    if not isinstance(camera, dict):
        raise RunError(f'{where}: key "camera": expected a mapping with "source" (camera URL or device), '
                       f'got {shown(camera)}')
    unknown = sorted(str(k) for k in camera if k not in LAB_CAMERA_KEYS)
    if unknown:
        raise RunError(f'{where}: key "camera.{unknown[0]}": unknown key; expected {", ".join(LAB_CAMERA_KEYS)}')
    source = camera.get('source')
    if isinstance(source, bool) or not isinstance(source, str | int) or source == '':
        raise RunError(f'{where}: key "camera.source": expected a camera URL, device or folder, got {shown(source)}')
    lab = {'camera': {'source': str(source)}}
    if 'robots_file' in doc:
        robots = doc['robots_file']
        if not isinstance(robots, str) or not robots:
            raise RunError(f'{where}: key "robots_file": expected a path (relative to the lab file), got '
                           f'{shown(robots)}')
        lab['robots_file'] = str((Path(path).parent / robots).resolve())
    return lab


def check_robots_file(path: Path) -> None:
    """The robots file every node will read, checked once before anything starts (one line on error)."""
    from smart_common.exceptions import ConfigError
    from smart_common.robot_config import load_robots

    try:
        load_robots(path)
    except ConfigError as err:
        raise RunError(f'robots file {" ".join(str(err).split())}') from err


def shown(value: object) -> str:
    from smart_common.text import shown as compact

    return compact(value)


def build_parts(args: argparse.Namespace) -> tuple[list[Part], dict[str, str]]:
    """The processes to start, and what to tell the user about where things are."""
    robots_file = Path(args.robots).resolve()
    check_robots_file(robots_file)
    arena_file = Path(args.arena).resolve()
    ids = robot_ids(robots_file)
    common = {'robots_file': str(robots_file), 'arena_file': str(arena_file)}
    info: dict[str, str] = {}
    parts: list[Part] = []
    wanted = selected_parts(args)
    if args.hardware:
        camera_source = load_lab(args.hardware)['camera']['source']
        info['camera'] = camera_source
    else:
        # The camera fetches from the arena's address; 0.0.0.0 (listen everywhere) is reached on loopback.
        reach = '127.0.0.1' if args.arena_host in ('0.0.0.0', '') else args.arena_host
        camera_source = f'http://{reach}:{args.arena_port}/snapshot.bmp'
        tail = ['--scenario', args.scenario, '--robots', str(robots_file), '--arena', str(arena_file),
                '--http-port', str(args.arena_port), '--time-scale', str(args.time_scale)]
        if args.arena_host != '127.0.0.1':
            tail += ['--http-host', args.arena_host, '--serial-host', args.arena_host]
        parts.append(arena_part(tail, args.arena_port, reach))
        info['simulated arena'] = f'http://{reach}:{args.arena_port}/state (truth), {camera_source}'
    camera_params = {'source': camera_source, 'rate': str(args.camera_rate)}
    vision_params = dict(common)
    if args.image_transport == 'compressed':
        camera_params['publish_compressed'] = 'true'
        vision_params['image_transport'] = 'compressed'
    parts += [
        node_part('bt_bridge', {'robots_file': common['robots_file']}, robot_ids=ids),  # no arena_file
        node_part('camera', camera_params),
        node_part('vision', vision_params),
        node_part('planner', common),
        node_part('supervisor', common),
        node_part('gateway', {**common, 'port': str(args.gateway_port)}),
        node_part('dashboard', {**common, 'port': str(args.dashboard_port)}),
    ]
    parts = [part for part in parts if part.name in wanted]
    if {'camera', 'vision'} <= wanted and args.image_transport == 'raw' and not args.replay \
            and not args.separate_camera_vision:
        # One host runs both: one process, vision takes each frame from the capture thread (no DDS
        # take of 2.7 MB per frame); the camera still publishes the image for any other reader.
        parts = [p for p in parts if p.name not in ('camera', 'vision')]
        parts.insert(1 if parts and parts[0].name == 'arena' else 0,
                     node_part('camera_vision', {**camera_params, **vision_params}))
    parts = recording_parts(args, parts, info)
    if 'supervisor' in wanted and 'vision' not in wanted:
        # Vision on another host: its stale flag cannot cross a cut link, so the supervisor's own
        # "no WorldState for world_timeout" is what stops the robots; as short as vision's stale_after.
        next(p for p in parts if p.name == 'supervisor').argv += ['-p', f'world_timeout:={REMOTE_WORLD_TIMEOUT}']
    if 'gateway' in wanted:
        info['gateway (legacy 7-byte TCP)'] = f'127.0.0.1:{args.gateway_port}'
    if 'dashboard' in wanted:
        info['dashboard'] = f'http://127.0.0.1:{args.dashboard_port}/'
    if dds_env(args):
        info['DDS peers'] = dds_env(args)['ROS_STATIC_PEERS']
    by_name = {part.name: part for part in parts if '--ros-args' in part.argv}
    if 'camera_vision' in by_name:  # --param camera:... and vision:... go to the one process
        by_name['camera'] = by_name['vision'] = by_name.pop('camera_vision')
    for override in args.param:
        node, _, assignment = override.partition(':')
        name, sep, _value = assignment.partition(':=')
        if node not in NODES or not sep or not re.fullmatch(r'[A-Za-z_][A-Za-z0-9_.]*', name):
            raise RunError(f'--param {override!r}: expected NODE:NAME:=VALUE with NODE one of '
                           f'{" ".join(NODES)}')
        if node in by_name:  # a node another host runs: the same command line serves both hosts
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


# --- recordings (smart_record, docs/recording.md): --record DIR, --replay DIR, --foxglove ---------
def recording_parts(args: argparse.Namespace, parts: list[Part], info: dict[str, str]) -> list[Part]:
    """The graph with a recorder, a replay in place of the arena and camera, a Foxglove server."""
    if args.replay:  # the recorded camera drives vision, planner, supervisor; no simulator, no robots
        parts = [p for p in parts if p.name not in ('arena', 'camera', 'bt_bridge')]
        info.pop('simulated arena', None)
        parts.append(node_part('replay', {'bag': str(Path(args.replay).resolve()),
                                          'topics': '[/smart/camera/image_raw]',
                                          'wait_for_subscribers': '60.0', 'exit_when_done': 'false'}))
        info['replaying'] = str(Path(args.replay).resolve())
    if args.record:
        parts.append(node_part('recorder', {'output': str(Path(args.record).resolve()),
                                            'images': args.record_images}))
        info['recording into'] = f'{Path(args.record).resolve()} (images: {args.record_images})'
    if args.foxglove:
        parts.append(node_part('foxglove', {'port': str(args.foxglove_port)}))
        info['foxglove (WebSocket)'] = f'ws://127.0.0.1:{args.foxglove_port}'
    return parts


def parse_args(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog='scripts/run.sh', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--scenario', default='example1', help='simulated arena scenario (name or YAML path)')
    p.add_argument('--hardware', metavar='LAB.yaml', help='run against real hardware described by this file')
    p.add_argument('--robots', default=None, help='robots YAML (default config/robots.yaml, or the lab file\'s)')
    p.add_argument('--arena', default=str(CONFIG / 'arena.yaml'), help='arena YAML (default config/arena.yaml)')
    p.add_argument('--arena-port', type=int, default=8090)
    p.add_argument('--arena-host', default='127.0.0.1', metavar='ADDR',
                   help='address the simulated arena listens on, HTTP camera and robots\' serial endpoints '
                        '(default 127.0.0.1; 0.0.0.0 or this host\'s address when bt_bridge runs elsewhere)')
    which = p.add_mutually_exclusive_group()
    which.add_argument('--role', choices=sorted(ROLES), default='all',
                       help='the parts of one host: camera-host = arena, camera, vision; control-host = '
                            'bt_bridge, planner, supervisor, gateway, dashboard (default all)')
    which.add_argument('--only', metavar='PART,...', help=f'start only these parts ({",".join(PART_NAMES)})')
    which.add_argument('--except', dest='except_', metavar='PART,...', help='start every part but these')
    p.add_argument('--peers', metavar='ADDR[,ADDR]',
                   help='DDS discovery across hosts: ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET and '
                        'ROS_STATIC_PEERS=these addresses for every part (default: the environment\'s)')
    p.add_argument('--image-transport', choices=('raw', 'compressed'), default='raw',
                   help='raw: bgr8 Image (shared memory on one host); compressed: the camera also publishes '
                        'JPEG and vision reads that (vision on another host than the camera)')
    p.add_argument('--separate-camera-vision', action='store_true',
                   help='camera and vision as two processes, the image through DDS (default: one process '
                        '"camera_vision" when this host runs both with the raw transport; docs/vision.md)')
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
    p.add_argument('--record', metavar='DIR', help='record the run into this rosbag2 folder (MCAP)')
    p.add_argument('--record-images', choices=('none', 'jpeg', 'raw'), default='jpeg',
                   help='camera images in the recording (default jpeg)')
    p.add_argument('--replay', metavar='DIR', help='run on a recording\'s camera images instead of the arena')
    p.add_argument('--foxglove', action='store_true', help='serve the live graph to Foxglove (WebSocket)')
    p.add_argument('--foxglove-port', type=int, default=8765)
    args = p.parse_args(argv)
    if args.robots is None:
        robots = None
        if args.hardware:
            robots = load_lab(args.hardware).get('robots_file')
        args.robots = str(robots or CONFIG / 'robots.yaml')
    return args


def report_exit(dead: Process, restarting: bool, recent: int = 0) -> None:
    """Tell the user that a part exited, and whether it is started again (``recent``: its restarts in the window)."""
    window = f'{RESTART_WINDOW / 60:.0f} min'
    if restarting:
        print(f'{dead.name} exited with code {dead.returncode}; starting it again (restart {dead.restarts + 1}; '
              f'{recent + 1} of {MAX_RESTARTS} within {window}). Its log ({dead.log_path}) ends:\n{dead.tail(10)}',
              file=sys.stderr, flush=True)
    else:
        print(f'{dead.name} exited with code {dead.returncode} after {recent} restarts within {window} '
              f'({dead.restarts} in all); stopping the graph. Its log ({dead.log_path}) ends:\n{dead.tail(10)}',
              file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    try:
        args = parse_args(sys.argv[1:] if argv is None else argv)
        parts, info = build_parts(args)
    except RunError as err:
        print(f'run.sh: {err}', file=sys.stderr)
        return 2
    missing = [p for p in parts if not p.available()]
    parts = [p for p in parts if p.available()]
    busy = [p for p in parts if p.tcp_port and port_in_use(p.tcp_port, p.tcp_host)]
    if not args.hardware and any(p.name == 'arena' for p in parts):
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

    graph = Graph(log_dir, env={**os.environ, **dds_env(args)})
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
            print(f'  {"parts of this host":<28} {" ".join(p.name for p in parts)}')
            print('\nTry:  source scripts/env.sh; smart world; smart move 1 1.5 0.75 --wait; smart stop\n'
                  f'      smart-legacy 127.0.0.1:{args.gateway_port} 7 1 0 0    (WHERE robot 1, legacy protocol)\n'
                  'Ctrl-C stops everything.', flush=True)
        if args.exit_when_ready:
            stopping.set()
        # A part that dies while the graph runs is reported and started again
        # (up to MAX_RESTARTS times within RESTART_WINDOW): one crashed node must
        # not take down the rest, which keep the robots safe meanwhile (bt_bridge
        # stops a robot whose motion stream goes silent).
        def on_exit(dead: Process, again: bool) -> None:
            report_exit(dead, again, graph.recent_restarts(dead.name, RESTART_WINDOW))

        if not graph.watch(stopping, max_restarts=MAX_RESTARTS, on_exit=on_exit, window=RESTART_WINDOW):
            code = 1
    except RunError as err:
        print(f'run.sh: {err}', file=sys.stderr, flush=True)
        code = 1
    finally:
        print('stopping ...', flush=True)
        graph.stop_all(STOP_GRACE, on_kill=lambda proc: print(
            f'{proc.name} did not stop on SIGINT within {STOP_GRACE:.0f} s: killing it', flush=True))
        print('stopped', flush=True)
    return code


if __name__ == '__main__':
    sys.exit(main())
