"""The SMART process graph: which parts there are, and the supervisor that runs them as processes.

One module for the two users that start the graph's parts: ``scripts/smart_run.py``
(the ``scripts/run.sh`` command line) and ``test/smart_harness.py`` (the ``graph``
fixture of the whole-graph tests). It owns

- the node table :data:`NODES`: each part's executable, module, shipped
  parameters file and readiness check, turned into a :class:`Part` by
  :func:`node_part` (and :func:`arena_part` for the simulated arena);
- :class:`Graph`: start each part as its own session leader with its log file,
  wait for its readiness with a deadline, restart a part that dies (at most
  ``max_restarts`` times within ``window`` s), stop everything with SIGINT to every process group
  and SIGKILL after a grace period.

Standard library and PyYAML only; rclpy is imported when a readiness check
first names a topic or a service (a probe node in its own context), so the
module works under any ROS 2 install and in tests without one.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
import contextlib
from dataclasses import dataclass, field
import importlib.util
import os
from pathlib import Path
import re
import shutil
import signal
import socket
import subprocess
import threading
import time
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / 'config'
MAX_RESTARTS = 5  # times a part that died while the graph runs is started again within RESTART_WINDOW
# s: restarts older than this no longer count. A part that crash-loops uses up its budget in well under
# a minute and stops the graph; one killed now and then over an afternoon (a soak) is started again each time.
RESTART_WINDOW = 600.0
RESTART_DELAY = 2.0  # s before it is
STOP_GRACE = 10.0  # s between SIGINT and SIGKILL
POLL = 0.05  # s between two looks at a readiness condition
# Niceness of the parts off the image → command path (planner, gateway, dashboard). They read
# every /smart/world too; at the same priority they wake with the supervisor on each world and
# take its core. Lower priority only orders the CPU: they still get all the idle time.
BACKGROUND_NICE = 10


class GraphError(Exception):
    """The graph or one of its parts could not be started; the message says why."""


class PartExited(GraphError):
    """A part exited while it was being waited for."""


class NotReady(GraphError):
    """A part did not become ready before its deadline."""


# ---------------------------------------------------------------- node table
@dataclass(frozen=True)
class NodeSpec:
    """One ROS node of the graph: how it is started and how to tell it is up."""

    executable: str
    module: str  # python module whose main() the executable runs (to tell a part that is not built)
    topics: tuple[str, ...] = ()  # published when up; ``{id}`` is repeated for every robot id
    services: tuple[str, ...] = ()  # offered when up
    port_param: str | None = None  # the parameter holding the TCP port it listens on when up
    nice: int = 0
    configs: tuple[str, ...] = ()  # the nodes whose shipped parameters files it reads (default: its own)

    @property
    def params_files(self) -> list[Path]:
        return [CONFIG / f'{name}.yaml' for name in (self.configs or (self.executable,))]


NODES: dict[str, NodeSpec] = {spec.executable: spec for spec in (
    NodeSpec('bt_bridge', 'smart_bt_bridge.bridge_node', topics=('/smart/robot_{id}/link',)),
    NodeSpec('camera', 'smart_camera.camera_node', topics=('/smart/camera/image_raw',)),
    NodeSpec('vision', 'smart_vision.vision_node', topics=('/smart/world',), services=('/smart/world_state',)),
    # camera and vision in one process, frames handed over without DDS (docs/vision.md, "camera_vision")
    NodeSpec('camera_vision', 'smart_vision.camera_vision', topics=('/smart/camera/image_raw', '/smart/world'),
             services=('/smart/world_state',), configs=('camera', 'vision')),
    NodeSpec('planner', 'smart_planner.planner_node', services=('/smart/plan_path',), nice=BACKGROUND_NICE),
    NodeSpec('supervisor', 'smart_control.supervisor_node', topics=('/smart/tasks',),
             services=('/smart/move_to', '/smart/stop', '/smart/free_ride', '/smart/run_task',
                       '/smart/navigate/_action/send_goal', '/smart/task/_action/send_goal')),
    NodeSpec('gateway', 'smart_gateway.gateway_node', port_param='port', nice=BACKGROUND_NICE),
    NodeSpec('dashboard', 'smart_dashboard.dashboard_node', port_param='port', nice=BACKGROUND_NICE),
    # optional parts (scripts/run.sh --record, --replay, --foxglove; docs/recording.md)
    NodeSpec('recorder', 'smart_record.recorder_node', services=('/smart/recorder/stop',), nice=BACKGROUND_NICE),
    NodeSpec('replay', 'smart_record.replay_node', topics=('/smart/camera/image_raw',)),
    NodeSpec('foxglove', 'smart_record.foxglove_node', port_param='port', nice=BACKGROUND_NICE),
)}
ARENA_MODULE = 'smart_sim.arena'
ARENA_READY = r'arena ready'


@dataclass
class Part:
    """One process of the graph and its readiness check (every check given must pass)."""

    name: str
    argv: list[str]
    module: str | None = None  # checked by :meth:`available`; None: always available
    topics: list[str] = field(default_factory=list)
    services: list[str] = field(default_factory=list)
    ready_line: str | None = None  # regex a line of its output matches
    tcp_port: int | None = None  # accepts connections on tcp_host
    tcp_host: str = '127.0.0.1'
    nice: int = 0  # added to the process's niceness (0 = the image → command path)
    env: dict[str, str] | None = None  # on top of the graph's environment

    def available(self) -> bool:
        """False when the part's module is not importable (its package is not built)."""
        if self.module is None:
            return True
        try:
            return importlib.util.find_spec(self.module) is not None
        except ModuleNotFoundError:
            return False

    def waiting_for(self) -> str:
        what = [f'a line matching {self.ready_line!r}'] if self.ready_line else []
        what += [f'port {self.tcp_port}'] if self.tcp_port is not None else []
        what += [f'topics {self.topics}'] if self.topics else []
        what += [f'services {self.services}'] if self.services else []
        return ', '.join(what) or 'nothing'


def node_part(name: str, params: Mapping[str, str] = {}, *, robot_ids: Iterable[int] = (),
              shipped_params: bool = True, extra_args: Sequence[str] = ()) -> Part:
    """The :class:`Part` of node ``name`` of :data:`NODES`.

    Its argv is the executable, ``--ros-args``, the shipped ``config/<name>.yaml`` (each of
    its ``configs``; when ``shipped_params`` and it exists), one ``-p`` per entry of ``params``,
    then ``extra_args``; ``{id}`` topics are repeated for each of ``robot_ids``.
    """
    spec = NODES[name]
    argv = [spec.executable, '--ros-args']
    for path in spec.params_files if shipped_params else ():
        if path.exists():
            argv += ['--params-file', str(path)]
    for key, value in params.items():
        argv += ['-p', f'{key}:={value}']
    argv += list(extra_args)
    ids = list(robot_ids)
    topics = [t.format(id=i) for t in spec.topics for i in (ids if '{id}' in t else [None])]
    port = int(params[spec.port_param]) if spec.port_param and spec.port_param in params else None
    return Part(name, argv, module=spec.module, topics=topics, services=list(spec.services), tcp_port=port,
                nice=spec.nice)


def arena_part(argv_tail: Sequence[str], http_port: int, host: str = '127.0.0.1') -> Part:
    """The simulated arena (no ROS): ``arena`` with ``argv_tail``, up when it says so and serves ``host:http_port``."""
    return Part('arena', ['arena', *argv_tail], module=ARENA_MODULE, ready_line=ARENA_READY, tcp_port=http_port,
                tcp_host=host)


# ---------------------------------------------------------------- config files
def load_yaml(path: Path, what: str) -> dict:
    """A YAML mapping read as SMART's loaders read one (a key given twice refused); GraphError naming it."""
    from smart_common.exceptions import ConfigError
    from smart_common.yamlfile import read_yaml

    try:
        data = read_yaml(path)
    except ConfigError as err:  # cannot read, not YAML, a duplicate key: file, field and reason
        raise GraphError(f'{what} {err}') from err
    if not isinstance(data, dict):
        raise GraphError(f'{what} {path} must be a YAML mapping')
    return data


def robot_ids(robots_file: Path) -> list[int]:
    """The robot ids of a robots YAML, in file order."""
    robots = load_yaml(robots_file, 'robots file').get('robots')
    if not isinstance(robots, list) or not robots:
        raise GraphError(f'{robots_file}: field "robots" must be a non-empty list')
    ids = []
    for i, entry in enumerate(robots):
        if not isinstance(entry, dict) or not isinstance(entry.get('id'), int):
            raise GraphError(f'{robots_file}: robots[{i}].id must be a whole number 1-9')
        ids.append(entry['id'])
    return ids


def port_in_use(port: int, host: str = '127.0.0.1') -> bool:
    """True when something accepts TCP connections on ``host:port``."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(0.2)
        return s.connect_ex((host, port)) == 0


# ---------------------------------------------------------------- processes
class Process:
    """One started part: its ``subprocess.Popen``, its log file, and its output so far."""

    def __init__(self, part: Part, popen: subprocess.Popen, log_path: Path, log: Any, restarts: int) -> None:
        self.part = part
        self.popen = popen
        self.log_path = log_path
        self.restarts = restarts  # how many processes of this part ran before this one
        self.lines: list[str] = []
        self._lock = threading.Lock()
        self._pump = threading.Thread(target=self._pump_output, args=(log,), name=f'log-{part.name}', daemon=True)
        self._pump.start()

    def _pump_output(self, log: Any) -> None:
        stdout = self.popen.stdout
        if stdout is None:
            return
        with log:
            for line in stdout:
                log.write(line)
                log.flush()
                with self._lock:
                    self.lines.append(line)

    @property
    def name(self) -> str:
        return self.part.name

    @property
    def argv(self) -> list[str]:
        return self.part.argv

    @property
    def pid(self) -> int:
        return self.popen.pid

    @property
    def alive(self) -> bool:
        return self.popen.poll() is None

    @property
    def returncode(self) -> int | None:
        return self.popen.poll()

    def output(self) -> str:
        with self._lock:
            return ''.join(self.lines)

    def tail(self, n: int) -> str:
        with self._lock:
            return ''.join(self.lines[-n:])

    def find_line(self, rx: re.Pattern) -> re.Match | None:
        with self._lock:
            for line in self.lines:
                m = rx.search(line)
                if m:
                    return m
        return None

    def finish_log(self, timeout: float = 2.0) -> None:
        """Wait (bounded) until the output of an exited process is all read and its log closed."""
        self._pump.join(timeout)

    def exited_error(self) -> PartExited:
        self.finish_log()
        return PartExited(f'{self.name} exited with code {self.popen.returncode}; its log ({self.log_path}) ends:\n'
                          f'{self.tail(15)}')

    def wait_for_line(self, pattern: str, timeout: float) -> re.Match:
        """Wait until a line of the output matches ``pattern``; return the match.

        Raises :class:`PartExited` when the process ends first, :class:`NotReady` after ``timeout`` s.
        """
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout
        while True:
            m = self.find_line(rx)
            if m:
                return m
            if not self.alive:
                self.finish_log()  # its last lines may still be in the pipe
                m = self.find_line(rx)
                if m:
                    return m
                raise self.exited_error()
            if time.monotonic() >= deadline:
                raise NotReady(f'timed out after {timeout:.1f} s waiting for {self.name} to print {pattern!r}; '
                               f'see {self.log_path}')
            time.sleep(POLL)


class Graph:
    """The running parts: start, readiness, restart, stop; one log file per part in ``log_dir``.

    ``env`` is the environment of every process (default: this process's);
    ``honour_nice=False`` starts every part at the caller's priority.
    """

    process_class: type[Process] = Process  # what :meth:`start` returns

    def __init__(self, log_dir: Path, env: Mapping[str, str] | None = None, honour_nice: bool = True) -> None:
        self.log_dir = log_dir
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = dict(os.environ if env is None else env)
        self.honour_nice = honour_nice
        self.running: list[Process] = []
        self._probe = None  # rclpy node that looks at the ROS graph, created on demand
        self._probe_context = None
        self._restarted: dict[str, list[float]] = {}  # part name -> monotonic times of its restarts

    # ------------------------------------------------------------ start
    def start(self, part: Part, restart: int = 0) -> Process:
        """Start ``part`` as the leader of a new session, its output (stdout and stderr) into its log."""
        env = {**self.env, **(part.env or {})}
        exe = shutil.which(part.argv[0], path=env.get('PATH')) or part.argv[0]
        argv = [exe, *part.argv[1:]]
        if part.nice and self.honour_nice:
            argv = ['nice', '-n', str(part.nice), *argv]
        log_path = self.log_dir / f'{part.name}.log'
        log = open(log_path, 'a' if restart else 'w', encoding='utf-8')  # noqa: SIM115 - closed by the pump thread
        if restart:
            log.write(f'\n===== restart {restart} of {part.name} =====\n')
            log.flush()
        try:
            popen = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     env=env, text=True, bufsize=1, start_new_session=True)
        except OSError as err:
            log.close()
            raise GraphError(f'cannot start {part.name} ({argv[0]}): {err.strerror}') from err
        proc = self.process_class(part, popen, log_path, log, restart)
        self.running.append(proc)
        return proc

    # ------------------------------------------------------------ readiness
    def wait_ready(self, proc: Process, timeout: float) -> None:
        """Wait until every readiness check of ``proc``'s part passes, within ``timeout`` s.

        Raises :class:`PartExited` when the process ends first, :class:`NotReady` at the deadline.
        """
        part = proc.part
        rx = re.compile(part.ready_line) if part.ready_line else None
        deadline = time.monotonic() + timeout
        while True:
            if not proc.alive:
                raise proc.exited_error()
            ok = rx is None or proc.find_line(rx) is not None
            if ok and part.tcp_port is not None:
                ok = port_in_use(part.tcp_port, part.tcp_host)
            if ok:
                ok = self.ros_visible(part.topics, part.services)
            if ok:
                return
            if time.monotonic() >= deadline:
                raise NotReady(f'{part.name} did not come up within {timeout:.0f} s (waiting for '
                               f'{part.waiting_for()}); see {proc.log_path}')
            time.sleep(POLL)

    def ros_visible(self, topics: Sequence[str], services: Sequence[str]) -> bool:
        """True when every topic has a publisher and every service is offered (seen from the probe node)."""
        if not topics and not services:
            return True
        node = self._probe_node()
        if not all(node.count_publishers(t) > 0 for t in topics):
            return False
        offered = {name for name, _ in node.get_service_names_and_types()} if services else set()
        return all(s in offered for s in services)

    def wait_for_ros(self, topics: Sequence[str], services: Sequence[str], timeout: float,
                     process: Process | None = None) -> None:
        """Wait until :meth:`ros_visible`; fail early when ``process`` exits."""
        deadline = time.monotonic() + timeout
        while not self.ros_visible(topics, services):
            if process is not None and not process.alive:
                raise process.exited_error()
            if time.monotonic() >= deadline:
                raise NotReady(f'timed out after {timeout:.1f} s waiting for topics {list(topics)} '
                               f'and services {list(services)}')
            time.sleep(POLL)

    def _probe_node(self):
        if self._probe is None:
            import rclpy
            from rclpy.context import Context

            self._probe_context = Context()
            rclpy.init(context=self._probe_context)
            self._probe = rclpy.create_node(f'smart_graph_probe_{os.getpid()}', context=self._probe_context)
        return self._probe

    def close_probe(self) -> None:
        """Remove the probe node from the ROS graph (it is created again when needed)."""
        if self._probe is not None:
            import rclpy

            self._probe.destroy_node()
            rclpy.try_shutdown(context=self._probe_context)
            self._probe = None
            self._probe_context = None

    # ------------------------------------------------------------ restart policy
    def first_exited(self) -> Process | None:
        return next((proc for proc in self.running if not proc.alive), None)

    def restart(self, dead: Process) -> Process:
        """Start a part again in place of its exited process (same log file, appended)."""
        self.running.remove(dead)
        dead.finish_log()
        return self.start(dead.part, restart=dead.restarts + 1)

    def recent_restarts(self, name: str, window: float | None, now: float | None = None) -> int:
        """How many times part ``name`` was restarted in the last ``window`` s (None: ever)."""
        times = self._restarted.get(name, [])
        if window is None:
            return len(times)
        now = time.monotonic() if now is None else now
        return sum(1 for t in times if now - t < window)

    def watch(self, stopping: threading.Event, *, max_restarts: int = MAX_RESTARTS, delay: float = RESTART_DELAY,
              on_exit: Callable[[Process, bool], None] | None = None, poll: float = 0.5,
              window: float | None = RESTART_WINDOW) -> bool:
        """Keep the graph running until ``stopping`` is set.

        A part that exits is reported to ``on_exit(process, restarting)`` and
        started again ``delay`` s later, at most ``max_restarts`` times within
        ``window`` s (None: in the graph's lifetime); the rest keeps running
        meanwhile. Returns True when stopped on request, False when a part
        exited with its restarts used up (the graph is left to stop).
        """
        while not stopping.is_set():
            dead = self.first_exited()
            if dead is not None:
                dead.finish_log()
                now = time.monotonic()
                times = self._restarted.setdefault(dead.name, [])
                if window is not None:
                    times[:] = [t for t in times if now - t < window]  # bounded, however long the graph runs
                again = len(times) < max_restarts  # the restarts within the window (all of them without one)
                if on_exit is not None:
                    on_exit(dead, again)
                if not again:
                    return False
                stopping.wait(delay)
                if not stopping.is_set():
                    times.append(time.monotonic())
                    self.restart(dead)
            stopping.wait(poll)
        return True

    # ------------------------------------------------------------ stop
    def stop(self, proc: Process, grace: float = STOP_GRACE,
             on_kill: Callable[[Process], None] | None = None) -> int:
        """Stop one process (SIGINT to its group, SIGKILL after ``grace`` s); return its exit code."""
        self._stop([proc], grace, on_kill)
        return proc.popen.returncode

    def stop_all(self, grace: float = STOP_GRACE, on_kill: Callable[[Process], None] | None = None) -> None:
        """SIGINT to every process group at once, SIGKILL to those left after ``grace`` s; close the probe."""
        self._stop(list(reversed(self.running)), grace, on_kill)
        self.close_probe()

    def kill(self, proc: Process) -> None:
        """SIGKILL a process's group at once (a crash, for fault tests); it stays in :attr:`running`."""
        _signal_group(proc, signal.SIGKILL)
        proc.popen.wait(5)

    def _stop(self, procs: list[Process], grace: float, on_kill: Callable[[Process], None] | None) -> None:
        for proc in procs:
            if proc.alive:
                _signal_group(proc, signal.SIGINT)
        deadline = time.monotonic() + grace
        for proc in procs:
            try:
                proc.popen.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                if on_kill is not None:
                    on_kill(proc)
                _signal_group(proc, signal.SIGKILL)
                proc.popen.wait(5)
        for proc in procs:
            # The leader is gone; a child it left in its group goes too (the group id cannot be
            # reused while a member lives, and an empty group answers ESRCH).
            _signal_group(proc, signal.SIGKILL)
            proc.finish_log()
            with contextlib.suppress(ValueError):
                self.running.remove(proc)


def _signal_group(proc: Process, signum: int) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.popen.pid, signum)
