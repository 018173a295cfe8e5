"""How long the ``smart`` CLI waits for the graph, and what it says when a wait runs out (no ROS here).

A fixed short wait fails on a loaded machine: under a busy loop on each
core, discovery of ``/smart/move_to`` took longer than the 3 s the CLI gave
it while the graph was running and answering others, and the CLI said "is
the SMART graph running?". The graph tells a client how loaded it is by
how long it takes to be discovered: on an idle machine a client sees the
graph's nodes within a few tenths of a second; under load, seconds. So:

- the first wait is ``--timeout`` (T) for *any* node of the graph; when
  none is discovered in it, the message says the graph is not running *or*
  not discoverable that fast (which one cannot be told from here);
- once the graph's nodes were seen after ``d`` s, the service (or action
  server, or topic) gets ``T x factor(d)`` from the start, and the call
  itself, once the service was discovered after ``d2`` s, gets
  ``T x factor(d2)``; ``factor(d) = d / NOMINAL`` kept within ``[1, MAX_FACTOR]``
  (NOMINAL 0.5 s: the discovery time of an unloaded graph);
- the message says which wait ran out (discovery of the graph, of the
  service, or the call), which service and which node serves it, and how
  long each phase took, instead of guessing.

docs/supervisor.md ("The smart CLI's waits") has the same in a user's words.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

#: Seconds an unloaded graph takes to be discovered by a new client (its nodes, then a service).
NOMINAL = 0.5
#: The waits grow at most this many times ``--timeout``.
MAX_FACTOR = 5.0


@dataclass(frozen=True)
class Waits:
    """The CLI's waits for one command: ``timeout`` is ``--timeout`` (the wait on an unloaded graph)."""

    timeout: float

    def factor(self, discovery: float) -> float:
        """How many times slower than an unloaded graph discovery was (1 to MAX_FACTOR)."""
        return min(MAX_FACTOR, max(1.0, discovery / NOMINAL))

    def discovery_wait(self, graph_seen_after: float | None) -> float:
        """Seconds from the start to wait for the service: ``timeout`` until the graph is seen, then scaled."""
        if graph_seen_after is None:
            return self.timeout
        return self.timeout * self.factor(graph_seen_after)

    def call_wait(self, discovered_after: float) -> float:
        """Seconds a call may take once the service was discovered after ``discovered_after`` s."""
        return self.timeout * self.factor(discovered_after)


def not_running(name: str, waited: float) -> str:
    """Nothing of the graph was discovered: not running, or not discoverable in time (not decided which)."""
    return (f'{name} is not available: no node of the SMART graph was discovered within {waited:.1f} s: it is '
            'not running (scripts/run.sh), or discovery takes longer than that on this machine now (a new '
            'client took up to 3 s on an idle one; give --timeout more)')


def not_discovered(name: str, server: str, seen_after: float, waited: float, nodes: Sequence[str]) -> str:
    """The graph is there but the service was not discovered in time (slow, or its node is not running)."""
    where = (f'the {server} node serves it and was discovered' if server in nodes else
             f'the {server} node that serves it was not discovered (nodes: {", ".join(sorted(nodes)[:8])})')
    return (f'{name} is not available: discovery of {name} was not done within {waited:.1f} s although the graph '
            f'is running (its nodes were discovered after {seen_after:.1f} s); {where}. A slow discovery means a '
            f'loaded machine: the wait grows with it up to {MAX_FACTOR:g} x --timeout')


def not_answered(name: str, server: str, discovered_after: float, waited: float, what: str = 'the call') -> str:
    """The service was discovered but did not answer: the call was slow, not the discovery."""
    return (f'{name} did not answer: it was discovered after {discovered_after:.1f} s, but {what} was not answered '
            f'within {waited:.1f} s (the {server} node is busy or stuck; --timeout scales this wait)')
