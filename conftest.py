"""Repository-wide pytest set-up: source trees on sys.path, a private ROS domain, fixtures.

Fixtures:
- ``graph``: :class:`smart_harness.ProcessGraph` for whole-graph tests; its
  processes are stopped after the test and their logs printed if it failed.
- ``ros``: an initialised rclpy context and a node for in-process node tests.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
import random
import sys

import pytest

ROOT = Path(__file__).resolve().parent
# Cores are tested from the source tree; smart_msgs comes from install/.
for pkg in sorted((ROOT / 'src').iterdir()):
    if (pkg / 'setup.py').exists():
        sys.path.insert(0, str(pkg))
sys.path.insert(0, str(ROOT / 'scripts'))  # smart_graph, the process graph of run.sh and the harness
sys.path.insert(0, str(ROOT / 'test'))

# One fresh DDS domain per test session, discovery on this host only, set
# before anything creates a participant so the test process and every child
# process share it.
# With pytest-xdist every worker is its own session: the workers share one
# random base (from the run's uid) and add their index, so they never meet.
if 'SMART_TEST_DOMAIN_ID' in os.environ:
    os.environ['ROS_DOMAIN_ID'] = os.environ['SMART_TEST_DOMAIN_ID']
elif 'PYTEST_XDIST_WORKER' in os.environ:
    base = 1 + int(hashlib.sha256(os.environ.get('PYTEST_XDIST_TESTRUNUID', '').encode()).hexdigest(), 16) % 180
    os.environ['ROS_DOMAIN_ID'] = str(base + int(os.environ['PYTEST_XDIST_WORKER'].lstrip('gw') or 0))
else:
    os.environ['ROS_DOMAIN_ID'] = str(random.SystemRandom().randint(1, 200))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_LOCALHOST_ONLY', None)

from smart_harness import ARTIFACTS, ProcessGraph  # noqa: E402


@pytest.hookimpl(tryfirst=True, hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    setattr(item, f'rep_{rep.when}', rep)


@pytest.fixture
def graph(request):
    """Start real processes; stop them (SIGINT, then SIGKILL) after the test."""
    safe = ''.join(c if c.isalnum() or c in '-_.' else '_' for c in request.node.name)
    g = ProcessGraph(ARTIFACTS / 'logs' / safe)
    try:
        yield g
    finally:
        failed = getattr(request.node, 'rep_call', None)
        if failed is not None and failed.failed:
            sys.stderr.write(f'\n===== process logs of {request.node.nodeid} =====\n{g.logs()}\n')
        g.stop_all()


class RosFixture:
    """rclpy initialised in its own context, a node, and a bounded spin helper."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.node = rclpy.create_node(f'smart_test_{os.getpid()}', context=self.context)
        self.executor.add_node(self.node)

    def add(self, node) -> None:
        """Spin another node (e.g. the node under test) in this fixture's executor."""
        self.executor.add_node(node)

    def spin_until(self, predicate, timeout: float = 10.0, what: str = 'condition'):
        """Spin in short slices until ``predicate()`` is truthy; fail after ``timeout`` s."""
        import time

        deadline = time.monotonic() + timeout
        while True:
            value = predicate()
            if value:
                return value
            if time.monotonic() >= deadline:
                raise AssertionError(f'timed out after {timeout:.1f} s waiting for {what}')
            self.executor.spin_once(timeout_sec=0.02)

    def close(self) -> None:
        for node in list(self.executor.get_nodes()):
            self.executor.remove_node(node)
            node.destroy_node()
        self.executor.shutdown()
        self.rclpy.try_shutdown(context=self.context)


@pytest.fixture
def ros():
    """In-process rclpy for node tests: ``ros.node``, ``ros.add(node)``, ``ros.spin_until(...)``."""
    fixture = RosFixture()
    try:
        yield fixture
    finally:
        fixture.close()
