"""The ``main`` of a SMART node: init, make, spin until Ctrl-C or shutdown, clean up, an exit code.

Every node's entry point does the same around its own class::

    def main(args=None) -> int:
        return run_node('planner', PlannerNode, (PlannerError, ParameterError), args=args)

- ``rclpy.init`` through :func:`smart_ros.params_file.init` (a bad ``--params-file``: one
  line, exit 2);
- the node made by ``make()``, its overrides checked against what it declared (a value for a
  parameter it does not have is refused: :func:`smart_ros.params.refuse_unknown_parameters`),
  and started by ``start(node)`` if given; one of ``errors`` (or a
  :class:`~smart_ros.params.ParameterError`) from any of these is a configuration the node cannot
  run with: one FATAL line ``cannot start: <reason>`` and exit code 2 (:data:`EXIT_CONFIG`),
  nothing left behind;
- spun (``rclpy.spin``, or on the executor ``executor()`` makes) until Ctrl-C
  (KeyboardInterrupt), an external shutdown, or a callback raising SystemExit (its code);
- then ``at_exit(node)`` (its return value, when an int, is the exit code), the executor
  shut down, the node destroyed, the context shut down.
"""

from __future__ import annotations

from collections.abc import Callable
import signal
from typing import TypeVar

import rclpy
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from smart_ros import params_file
from smart_ros.params import ParameterError, refuse_unknown_parameters
from smart_ros.params_file import EXIT_CONFIG

__all__ = ['EXIT_CONFIG', 'run_node']

N = TypeVar('N', bound=Node)


def run_node(name: str, make: Callable[[], N], errors: tuple[type[BaseException], ...] = (), *,
             args: list[str] | None = None, start: Callable[[N], None] | None = None,
             executor: Callable[[], Executor] | None = None,
             at_exit: Callable[[N], int | None] | None = None, python_sigint: bool = False) -> int:
    """Run one node as its process's ``main``; return the exit code (0, 2 for ``errors``, or a SystemExit's).

    ``python_sigint``: no rclpy signal handler (it shuts the context down from its own thread,
    racing ``at_exit``), Python's own SIGINT handler instead, installed even when the parent
    shell ignores SIGINT for its background jobs; Ctrl-C then raises KeyboardInterrupt in the
    spin and the context stays valid until ``at_exit`` has run.
    """
    if python_sigint:
        params_file.init(args, name, signal_handler_options=SignalHandlerOptions.NO)
        signal.signal(signal.SIGINT, signal.default_int_handler)
    else:
        params_file.init(args, name)
    log = rclpy.logging.get_logger(name)
    node: N | None = None
    try:
        node = make()
        refuse_unknown_parameters(node)
        if start is not None:
            start(node)
    except (*errors, ParameterError) as err:
        log.fatal(f'cannot start: {err}')
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        return EXIT_CONFIG
    runner = executor() if executor is not None else None
    code = 0
    try:
        if runner is None:
            rclpy.spin(node)
        else:
            runner.add_node(node)
            runner.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SystemExit as err:  # a callback ends the process with this code
        code = err.code if isinstance(err.code, int) else (0 if err.code is None else 1)
    finally:
        if at_exit is not None:
            said = at_exit(node)
            if isinstance(said, int) and not code:
                code = said
        if runner is not None:
            runner.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return code
