"""A helper process for the structural procedure: it imports scipy while the caller starts up.

Importing ``scipy.optimize`` costs a few tenths of a second, as much as the
rest of a ``smart-petri check`` of a large net. ``smart-petri check
--fork-structure`` forks this helper first thing (before it imports numpy and
the engine itself), so that on an idle 2-core machine the import runs beside
the caller's own start-up, reading the file and the first slices of the
searches; the portfolio then hands it the net and polls for the
:class:`.structural.StructuralVerdict`. On a busy machine the two processes
compete for the cores and the helper loses (docs/petri.md), so it is not the
default.

Used by the command line only: forking a process that runs threads (a ROS
node) is not safe, so library callers run the structure in their own process
(the default). If the helper dies or is not there, the portfolio computes the
structure itself.
"""

from __future__ import annotations

import contextlib
import multiprocessing
from multiprocessing.connection import Connection
import os
import threading

#: How much nicer than its caller the helper runs.
NICENESS = 10

#: Seconds the portfolio waits for the helper's answer before it computes the structure itself.
HELPER_PATIENCE = 0.3


def _serve(conn: Connection) -> None:
    """The helper: import scipy.optimize, then answer requests until the pipe closes.

    It runs at a lower priority: on an idle core it is as fast as ever, on a
    busy machine it does not slow the caller, whose searches decide most nets.
    """
    with contextlib.suppress(OSError):
        os.nice(NICENESS)
    import scipy.optimize  # noqa: F401 - the point of the helper

    from .structural import structural_verdict

    while True:
        try:
            net, structure, incidence, start = conn.recv()
        except (EOFError, OSError):
            break
        try:
            conn.send(('ok', structural_verdict(net, structure, incidence, start)))
        except Exception as err:
            conn.send(('error', repr(err)))
    conn.close()


class StructureHelper:
    """A forked process with scipy imported, computing structural verdicts on request."""

    def __init__(self) -> None:
        ctx = multiprocessing.get_context('fork')
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, args=(child,), daemon=True, name='smart-petri-structure')
        self._proc.start()
        child.close()
        self._busy = False

    @classmethod
    def start(cls) -> StructureHelper | None:
        """A helper, or None where forking is not available."""
        if not hasattr(os, 'fork') or threading.active_count() > 1:
            return None  # forking a process with other threads running is not safe
        try:
            return cls()
        except OSError:
            return None

    def submit(self, net, structure, incidence, start) -> bool:
        """Send one request; False if the helper is gone."""
        try:
            self._conn.send((net, structure, incidence, start))
        except (OSError, ValueError):
            return False
        self._busy = True
        return True

    def ready(self) -> bool:
        """The answer (or the helper's death) can be read without waiting."""
        try:
            return self._conn.poll(0) or not self._proc.is_alive()
        except (OSError, ValueError):
            return True

    def result(self):
        """The verdict, or None if the helper failed (the caller then computes it itself)."""
        self._busy = False
        try:
            kind, value = self._conn.recv()
        except (EOFError, OSError):
            return None
        return value if kind == 'ok' else None

    def close(self) -> None:
        """Stop the helper now (SIGTERM: it may still be importing scipy, which is of no use any more)."""
        try:
            self._conn.close()
        finally:
            if self._proc.is_alive():
                self._proc.terminate()
            self._proc.join(timeout=1.0)
