"""Test harness for SMART: real processes on a private ROS domain, and waits with deadlines.

Used through the fixtures of the repository's ``conftest.py``:

- ``graph``: a :class:`ProcessGraph` that starts named executables (the ones on
  PATH after ``source scripts/env.sh``) as real processes, waits until their
  topics/services are visible, and stops them with SIGINT then SIGKILL. Their
  logs are printed when the test fails.
- ``ros``: rclpy initialised for an in-process node test, with a node to use.

Nothing here sleeps a fixed time and then asserts: every wait polls a
condition until a deadline and fails with what it was waiting for.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
import contextlib
from dataclasses import dataclass, field
import json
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
import urllib.request

REPO_ROOT = Path(__file__).resolve().parent.parent
ARTIFACTS = REPO_ROOT / 'artifacts'


class WaitTimeout(AssertionError):
    """A condition did not become true before its deadline."""


def wait_until(
    predicate: Callable[[], Any],
    timeout: float,
    what: str,
    interval: float = 0.02,
) -> Any:
    """Poll ``predicate`` until it returns a truthy value; return that value.

    Raises :class:`WaitTimeout` naming ``what`` when ``timeout`` seconds pass.
    """
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() >= deadline:
            raise WaitTimeout(f'timed out after {timeout:.1f} s waiting for {what}')
        time.sleep(interval)


def http_json(url: str, body: dict | None = None) -> dict:
    """GET ``url`` (or POST ``body`` as JSON) and return the decoded JSON answer, e.g. the arena's ``/state``."""
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(url, data=data, headers={'Content-Type': 'application/json'})
    with urllib.request.urlopen(req, timeout=5) as resp:
        return json.loads(resp.read())


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (for processes that need a fixed one)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


# The two robot kinds of the shipped robots YAML, each with the protocol it uses there.
ROBOT_KINDS = {'robot4l': 'pololu', 'robot3l': 'mini_ssc'}


def write_robots(path: Path, ports: Sequence[int] | None = None,
                 kinds: Sequence[str] = ('robot4l', 'robot3l')) -> Path:
    """Write a robots YAML at ``path``: robot ``i`` (from 1) of ``kinds[i-1]``, marker ``i``, 9600 baud,
    its serial link on ``socket://127.0.0.1:<ports[i-1]>`` (default: a free port each)."""
    if ports is None:
        ports = [free_port() for _ in kinds]
    lines = ['robots:']
    for rid, (kind, port) in enumerate(zip(kinds, ports, strict=True), start=1):
        lines.append(f'  - {{id: {rid}, kind: {kind}, marker_id: {rid}, serial_url: "socket://127.0.0.1:{port}", '
                     f'baud: 9600, protocol: {ROBOT_KINDS[kind]}}}')
    path.write_text('\n'.join(lines) + '\n')
    return path


@dataclass
class ManagedProcess:
    """One started executable, its log file and a reader thread that keeps its output."""

    name: str
    argv: list[str]
    popen: subprocess.Popen
    log_path: Path
    lines: list[str] = field(default_factory=list)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def output(self) -> str:
        with self._lock:
            return ''.join(self.lines)

    def wait_for_output(self, pattern: str, timeout: float = 30.0) -> re.Match:
        """Wait until a line of the process's output matches ``pattern``; return the match."""
        rx = re.compile(pattern)

        def find() -> re.Match | None:
            with self._lock:
                for line in self.lines:
                    m = rx.search(line)
                    if m:
                        return m
            if self.popen.poll() is not None:
                raise AssertionError(
                    f'{self.name} exited with {self.popen.returncode} before printing '
                    f'{pattern!r}; its output:\n{self.output()}'
                )
            return None

        return wait_until(find, timeout, f'{self.name} to print {pattern!r}')

    @property
    def alive(self) -> bool:
        return self.popen.poll() is None


class ProcessGraph:
    """Starts executables as real processes and stops them all at the end of a test."""

    def __init__(self, log_dir: Path, env: dict[str, str] | None = None) -> None:
        self.log_dir = log_dir
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = dict(os.environ if env is None else env)
        self.processes: dict[str, ManagedProcess] = {}
        self.history: list[ManagedProcess] = []  # every process started, for the logs
        self._probe = None  # rclpy node used to look at the graph, created on demand
        self._probe_context = None

    # ------------------------------------------------------------------ start
    def start(
        self,
        name: str,
        argv: Sequence[str],
        *,
        env: dict[str, str] | None = None,
        topics: Iterable[str] = (),
        services: Iterable[str] = (),
        ready_output: str | None = None,
        timeout: float = 30.0,
    ) -> ManagedProcess:
        """Start ``argv`` as process ``name``; wait for its topics, services or output line.

        ``argv[0]`` is looked up on PATH (the project's executables are there
        after ``source scripts/env.sh``).
        """
        if name in self.processes:
            raise ValueError(f'a process named {name!r} is already running')
        exe = shutil.which(argv[0]) or argv[0]
        penv = dict(self.env)
        if env:
            penv.update(env)
        log_path = self.log_dir / f'{name}.log'
        popen = subprocess.Popen(
            [exe, *argv[1:]],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=penv,
            text=True,
            bufsize=1,
            start_new_session=True,
        )
        proc = ManagedProcess(name, list(argv), popen, log_path)
        self.processes[name] = proc
        self.history.append(proc)
        threading.Thread(target=self._pump, args=(proc,), daemon=True).start()
        if ready_output:
            proc.wait_for_output(ready_output, timeout)
        self.wait_for_graph(topics=topics, services=services, timeout=timeout, process=proc)
        return proc

    @staticmethod
    def _pump(proc: ManagedProcess) -> None:
        assert proc.popen.stdout is not None
        with open(proc.log_path, 'w', encoding='utf-8') as log:
            for line in proc.popen.stdout:
                log.write(line)
                log.flush()
                with proc._lock:
                    proc.lines.append(line)

    # ------------------------------------------------------------------ graph
    def _probe_node(self):
        if self._probe is None:
            import rclpy
            from rclpy.context import Context

            self._probe_context = Context()
            rclpy.init(context=self._probe_context)
            self._probe = rclpy.create_node(
                f'smart_test_probe_{os.getpid()}', context=self._probe_context
            )
        return self._probe

    def wait_for_graph(
        self,
        *,
        topics: Iterable[str] = (),
        services: Iterable[str] = (),
        timeout: float = 30.0,
        process: ManagedProcess | None = None,
    ) -> None:
        """Wait until every named topic has a publisher and every service is offered."""
        topics, services = list(topics), list(services)
        if not topics and not services:
            return
        node = self._probe_node()

        def visible() -> bool:
            if process is not None and not process.alive:
                raise AssertionError(
                    f'{process.name} exited with {process.popen.returncode}; its output:\n'
                    f'{process.output()}'
                )
            have_topics = {
                t for t in topics if node.count_publishers(t) > 0
            }
            have_services = {s for s, _ in node.get_service_names_and_types()}
            return len(have_topics) == len(topics) and all(s in have_services for s in services)

        wait_until(visible, timeout, f'topics {topics} and services {services}', interval=0.05)

    # ------------------------------------------------------------------ stop
    def stop(self, name: str, timeout: float = 10.0) -> int:
        """SIGINT the process (its whole session), then SIGKILL after ``timeout``; return its code."""
        proc = self.processes.pop(name)
        return self._stop(proc, timeout)

    @staticmethod
    def _stop(proc: ManagedProcess, timeout: float) -> int:
        if proc.popen.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.popen.pid, signal.SIGINT)
            try:
                proc.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.popen.pid, signal.SIGKILL)
                proc.popen.wait(5)
        return proc.popen.returncode

    def kill(self, name: str) -> None:
        """SIGKILL a process at once (a crash, for fault tests)."""
        proc = self.processes[name]
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.popen.pid, signal.SIGKILL)
        proc.popen.wait(5)

    def stop_all(self) -> None:
        for name in list(self.processes)[::-1]:
            proc = self.processes[name]
            self._stop(proc, 10.0)
        if self._probe is not None:
            import rclpy

            self._probe.destroy_node()
            rclpy.try_shutdown(context=self._probe_context)
            self._probe = None

    def logs(self) -> str:
        parts = []
        for proc in self.history:
            parts.append(f'----- {proc.name} ({" ".join(proc.argv)}) -----\n{proc.output()}')
        return '\n'.join(parts)


def start_pipeline(graph: ProcessGraph, robots: Path, camera_url: str, calibration_file: Path,
                   supervisor_args: Sequence[str] = ()) -> None:
    """Start vision, camera (15 fps from ``camera_url``), planner, bt_bridge and supervisor with the
    shipped parameter files and ``robots``, each waited for; ``supervisor_args``: more ``-p`` for it."""
    cfg = REPO_ROOT / 'config'
    graph.start('vision', ['vision', '--ros-args', '--params-file', str(cfg / 'vision.yaml'),
                           '-p', f'robots_file:={robots}', '-p', f'calibration_file:={calibration_file}'],
                topics=['/smart/world'])
    graph.start('camera', ['camera', '--ros-args', '-p', f'source:={camera_url}', '-p', 'rate:=15.0'],
                topics=['/smart/camera/image_raw'])
    graph.start('planner', ['planner', '--ros-args', '--params-file', str(cfg / 'planner.yaml'),
                            '-p', f'robots_file:={robots}'], services=['/smart/plan_path'])
    graph.start('bt_bridge', ['bt_bridge', '--ros-args', '--params-file', str(cfg / 'bt_bridge.yaml'),
                              '-p', f'robots_file:={robots}'], topics=['/smart/robot_1/link'])
    graph.start('supervisor', ['supervisor', '--ros-args', '--params-file', str(cfg / 'supervisor.yaml'),
                               '-p', f'robots_file:={robots}', *supervisor_args],
                services=['/smart/move_to', '/smart/stop', '/smart/run_task'], topics=['/smart/tasks'])
