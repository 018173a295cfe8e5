"""Test harness for SMART: real processes on a private ROS domain, and waits with deadlines.

Used through the fixtures of the repository's ``conftest.py``:

- ``graph``: a :class:`ProcessGraph` that starts named executables (the ones on
  PATH after ``source scripts/env.sh``) as real processes, waits until their
  topics/services are visible, and stops them with SIGINT then SIGKILL. Their
  logs are printed when the test fails. The processes themselves are run by
  ``scripts/smart_graph.py``, the module behind ``scripts/run.sh``.
- ``ros``: rclpy initialised for an in-process node test, with a node to use.

Nothing here sleeps a fixed time and then asserts: every wait polls a
condition until a deadline and fails with what it was waiting for.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence
import contextlib
import json
from pathlib import Path
import re
import socket
import sys
import time
from typing import Any
import urllib.request

REPO_ROOT = Path(__file__).resolve().parent.parent
ARTIFACTS = REPO_ROOT / 'artifacts'
if str(REPO_ROOT / 'scripts') not in sys.path:
    sys.path.insert(0, str(REPO_ROOT / 'scripts'))  # the process-graph module run.sh uses

from smart_graph import Graph, GraphError, NotReady, Part, Process, node_part, robot_ids  # noqa: E402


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


class ManagedProcess(Process):
    """One started executable, its log file and its output (a :class:`smart_graph.Process`)."""

    def wait_for_output(self, pattern: str, timeout: float = 30.0) -> re.Match:
        """Wait until a line of the process's output matches ``pattern``; return the match."""
        with _as_test_failure():
            return self.wait_for_line(pattern, timeout)


@contextlib.contextmanager
def _as_test_failure() -> Iterator[None]:
    """The graph module's errors as test failures: a deadline is a :class:`WaitTimeout`."""
    try:
        yield
    except NotReady as err:
        raise WaitTimeout(str(err)) from err
    except GraphError as err:
        raise AssertionError(str(err)) from err


class _TestGraph(Graph):
    """The graph of one test: its processes are :class:`ManagedProcess` (with ``wait_for_output``)."""

    process_class = ManagedProcess


class ProcessGraph:
    """Starts executables as real processes and stops them all at the end of a test.

    A test-facing front of :class:`smart_graph.Graph` (start, readiness, stop,
    logs): processes by name, every process started kept for the logs. Every
    part runs at the test's priority (``nice`` is a run.sh choice).
    """

    def __init__(self, log_dir: Path, env: dict[str, str] | None = None) -> None:
        self.log_dir = log_dir
        self._graph = _TestGraph(log_dir, env, honour_nice=False)
        self.env = self._graph.env
        self.processes: dict[str, ManagedProcess] = {}
        self.history: list[ManagedProcess] = []  # every process started, for the logs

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
        """Start ``argv`` as process ``name``; wait (one deadline) for its topics, services and output line.

        ``argv[0]`` is looked up on PATH (the project's executables are there
        after ``source scripts/env.sh``).
        """
        return self.start_part(Part(name, list(argv), topics=list(topics), services=list(services),
                                    ready_line=ready_output, env=env), timeout)

    def start_part(self, part: Part, timeout: float = 30.0) -> ManagedProcess:
        """Start a :class:`smart_graph.Part` (e.g. from :func:`smart_graph.node_part`) and wait until it is ready."""
        if part.name in self.processes:
            raise ValueError(f'a process named {part.name!r} is already running')
        with _as_test_failure():
            proc = self._graph.start(part)
        self.processes[part.name] = proc
        self.history.append(proc)
        with _as_test_failure():
            self._graph.wait_ready(proc, timeout)
        return proc

    # ------------------------------------------------------------------ graph
    def wait_for_graph(
        self,
        *,
        topics: Iterable[str] = (),
        services: Iterable[str] = (),
        timeout: float = 30.0,
        process: ManagedProcess | None = None,
    ) -> None:
        """Wait until every named topic has a publisher and every service is offered."""
        with _as_test_failure():
            self._graph.wait_for_ros(list(topics), list(services), timeout, process)

    # ------------------------------------------------------------------ stop
    def stop(self, name: str, timeout: float = 10.0) -> int:
        """SIGINT the process (its whole session), then SIGKILL after ``timeout``; return its code."""
        return self._graph.stop(self.processes.pop(name), timeout)

    def kill(self, name: str) -> None:
        """SIGKILL a process at once (a crash, for fault tests)."""
        self._graph.kill(self.processes[name])

    def stop_all(self) -> None:
        """Stop every process still running (SIGINT to all, SIGKILL after 10 s) and the probe node."""
        self._graph.stop_all(10.0)
        self.processes.clear()

    def logs(self) -> str:
        parts = []
        for proc in self.history:
            parts.append(f'----- {proc.name} ({" ".join(proc.argv)}) -----\n{proc.output()}')
        return '\n'.join(parts)


def start_pipeline(graph: ProcessGraph, robots: Path, camera_url: str, calibration_file: Path,
                   supervisor_args: Sequence[str] = ()) -> None:
    """Start vision, camera (15 fps from ``camera_url``), planner, bt_bridge and supervisor with the
    shipped parameter files and ``robots``, each waited for (the readiness checks of run.sh's node
    table); ``supervisor_args``: more ``-p`` for it."""
    robots_param = {'robots_file': str(robots)}
    graph.start_part(node_part('vision', {**robots_param, 'calibration_file': str(calibration_file)}))
    graph.start_part(node_part('camera', {'source': camera_url, 'rate': '15.0'}, shipped_params=False))
    graph.start_part(node_part('planner', robots_param))
    graph.start_part(node_part('bt_bridge', robots_param, robot_ids=robot_ids(robots)))
    graph.start_part(node_part('supervisor', robots_param, extra_args=supervisor_args))
