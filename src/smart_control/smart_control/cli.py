"""The `smart` command: thin service clients for users of a running SMART graph.

Each subcommand is one request with a timeout, the equivalent of a
``ros2 service call`` (the README lists both side by side)::

    smart move ID X Y [--wait]        /smart/move_to     (metres, arena frame)
                                      --wait: the /smart/navigate action
    smart stop [ID]                   /smart/stop        (no ID or 0 = all robots)
    smart ride ID DIRECTION STEPS     /smart/free_ride   (forward|backward|left|right)
    smart task NAME ROBOT... [--goal X Y] [--param NAME=VALUE]...  /smart/run_task
                                      (e.g. clear_path BLOCKED HELPER; patrol 1 --param points=0.5,0.5;0.8,0.5)
    smart task check FILE.pnml        check a task net offline (no graph): the verdict
    smart task load FILE.pnml         /smart/load_task: check and load it into the running supervisor
                                      --wait (NAME ROBOT...): the /smart/task action
    smart world [--json]              /smart/world_state
    smart watch                       /smart/tasks, until Ctrl-C
    smart record DIR | replay DIR | report DIR   recordings (smart_record.cli)

Every verb takes ``--json``: one JSON object per line instead of text. With
``--wait`` a feedback line is printed per change of the case, and Ctrl-C
cancels the goal (the robots stop). Output into a closed pipe (``smart world |
head -1``) ends the command quietly.

Exit codes (README.md): 0 accepted/done, 1 refused or the goal did not
succeed, 2 the graph is not running (no such service, topic or action within
the timeout) or bad arguments, 130 a ``--wait`` goal cancelled with Ctrl-C.
For ``task check`` as ``smart-petri check``: 0 the net passes, 1 it is refused (the
verdict names the element and the reason), 2 the file cannot be read or parsed.

Waits scale with the load the graph shows (smart_control.waits): ``--timeout``
(3 s) to discover any node of the graph; once it is seen after d s, the
service and the call get up to --timeout x d / 0.5 s (at most 5 x); a wait that
runs out says which one (discovery of the graph, of the service, or the call)
and which node serves the service.

A request is sent once the service is discovered and its reply path works:
right after the graph started, DDS may drop a reply whose reader the server
has not matched yet, so the client first repeats a harmless probe of the same
service (a request the supervisor refuses without effect, e.g. robot 0) until
one is answered (``Client.call``); requests that are safe to repeat (stop,
world) are simply repeated.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
import json
import math
import os
from pathlib import Path
import signal
import sys
import threading
import time
from typing import Any

from smart_common import topics
from smart_common.enums import PRIMITIVE_ALIASES, Primitive, state_name
from smart_common.robot_config import MAX_ROBOT_ID
from smart_control.waits import Waits, not_answered, not_discovered, not_running

EXIT_OK = 0
EXIT_REFUSED = 1
EXIT_UNAVAILABLE = 2
EXIT_INTERRUPTED = 130

#: Seconds a request (or probe) may go unanswered before a safe one is sent again.
RETRY_SLICE = 1.0

#: The directions of ``smart free-ride`` (the walking primitives; left/right for the turns).
PRIMITIVES = {'forward': Primitive.FORWARD, 'backward': Primitive.BACKWARD} | PRIMITIVE_ALIASES


#: The node that serves each interface the CLI uses (named in a message when it is slow or missing).
SERVERS = {topics.MOVE_TO: 'supervisor', topics.STOP: 'supervisor', topics.FREE_RIDE: 'supervisor',
           topics.RUN_TASK: 'supervisor', topics.LOAD_TASK: 'supervisor', topics.NAVIGATE: 'supervisor',
           topics.TASK: 'supervisor', topics.TASKS: 'supervisor', topics.WORLD_STATE: 'vision'}

#: Seconds between two looks at the graph while discovering.
DISCOVERY_SLICE = 0.02


class GraphUnavailable(Exception):
    """The service or topic a command needs is not there or does not answer (the message says which wait ran out)."""


def _robot_id(text: str) -> int:
    try:
        value = int(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(f'robot id must be a number 1-{MAX_ROBOT_ID}, not {text!r}') from err
    if not 1 <= value <= MAX_ROBOT_ID:
        raise argparse.ArgumentTypeError(f'robot id must be 1-{MAX_ROBOT_ID}, not {value}')
    return value


def _robot_or_all(text: str) -> int:
    return 0 if text in ('0', 'all') else _robot_id(text)


def _steps(text: str) -> int:
    try:
        value = int(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(f'steps must be a whole number, not {text!r}') from err
    if not 1 <= value <= 255:
        raise argparse.ArgumentTypeError(f'steps must be 1-255, not {value}')
    return value


def _metres(text: str) -> float:
    try:
        value = float(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(f'coordinate must be a number in metres, not {text!r}') from err
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f'coordinate must be finite, not {text!r}')
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='smart',
        description='Command the robots of a running SMART graph (see the README for ros2 equivalents).',
    )
    parser.add_argument(
        '--timeout', type=float, default=3.0, help='seconds to wait for the graph to answer (default 3)'
    )
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')
    fmt = argparse.ArgumentParser(add_help=False)
    fmt.add_argument('--json', action='store_true', help='print JSON (one object per line) instead of text')

    p = sub.add_parser('move', parents=[fmt], help='plan a path and walk a robot to X Y (metres, arena frame)')
    p.add_argument('robot', type=_robot_id, help=f'robot id 1-{MAX_ROBOT_ID}')
    p.add_argument('x', type=_metres)
    p.add_argument('y', type=_metres)
    p.add_argument('--wait', action='store_true', help='walk with the /smart/navigate action, print its feedback '
                   'until it ends; exit 0 only if it succeeds; Ctrl-C cancels it')
    p.add_argument('--wait-timeout', type=float, default=300.0, help='seconds to wait with --wait (default 300)')

    p = sub.add_parser('stop', parents=[fmt], help='stop a robot now and cancel its tasks (no id or 0: all robots)')
    p.add_argument('robot', type=_robot_or_all, nargs='?', default=0,
                   help=f'robot id 1-{MAX_ROBOT_ID}, or 0/all (default)')

    p = sub.add_parser('ride', parents=[fmt], help='free ride: repeat one basic move')
    p.add_argument('robot', type=_robot_id)
    p.add_argument('direction', choices=sorted(PRIMITIVES))
    p.add_argument('steps', type=_steps, help='gait cycles, 1-255')

    p = sub.add_parser('task', parents=[fmt],
                       help='start a named (cooperative) task, e.g. clear_path BLOCKED HELPER --goal X Y')
    p.add_argument('name', help='task net name, e.g. clear_path')
    p.add_argument('robots', type=_robot_id, nargs='+', help='robot ids taking part (clear_path: blocked, helper)')
    p.add_argument('--goal', type=_metres, nargs=2, metavar=('X', 'Y'), default=(0.0, 0.0))
    p.add_argument('--param', action='append', default=[], metavar='NAME=VALUE',
                   help="a task net parameter, e.g. points=0.5,0.5;0.8,0.5 (repeatable)")
    p.add_argument('--wait', action='store_true', help='run it with the /smart/task action, print a line per '
                   'marking change until it ends; exit 0 only if it succeeds; Ctrl-C cancels it')
    p.add_argument('--wait-timeout', type=float, default=300.0)

    sub.add_parser('world', parents=[fmt], help='print the latest world state')

    sub.add_parser('watch', parents=[fmt], help='print task state changes until Ctrl-C')
    _add_record_parsers(sub)
    return parser


# ---------------------------------------------------------------------- recordings (smart_record)
def _add_record_parsers(sub) -> None:
    try:
        from smart_record.cli import add_parsers
    except ImportError:  # smart_record not built: the other verbs work without it
        return
    add_parsers(sub)


def _run_record(args: argparse.Namespace, out: Callable[[str], None]) -> int:
    from smart_record.cli import run as record_run

    return record_run(args, out)


# ---------------------------------------------------------------------- ROS side
class Client:
    """One short-lived rclpy node for a CLI command."""

    def __init__(self, timeout: float) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self._rclpy = rclpy
        self.timeout = timeout
        self.waits = Waits(timeout)
        self.call_timeout = timeout  # the wait for an answer, scaled once a service is discovered
        # No rclpy signal handlers: Ctrl-C is a KeyboardInterrupt and the context stays up to send a cancel.
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(f'smart_cli_{int(time.time() * 1000) % 1000000}')
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown()

    def _answer(self, client: Any, request: Any, within: float) -> Any:
        """Send ``request`` once; its response, or None when none came within ``within`` s."""
        future = client.call_async(request)
        self.executor.spin_until_future_complete(future, timeout_sec=within)
        if future.done():
            return future.result()
        client.remove_pending_request(future)
        return None

    def graph_nodes(self) -> list[str]:
        """The names of the other nodes discovered in this ROS domain (the graph, as far as it is seen)."""
        own = self.node.get_name()
        return [n for n in self.node.get_node_names() if n != own and not n.startswith('smart_cli_')]

    def discover(self, name: str, ready: Callable[[], bool]) -> float:
        """Wait until ``ready()`` (the service, action server or publisher ``name`` is discovered); the seconds
        it took. The wait grows with how slowly the graph itself was discovered (:class:`Waits`); when it runs
        out, GraphUnavailable says whether nothing of the graph was seen or only ``name`` was not."""
        start = time.monotonic()
        seen_after: float | None = None
        while True:
            elapsed = time.monotonic() - start
            if ready():
                self.call_timeout = self.waits.call_wait(elapsed)
                return elapsed
            if seen_after is None and self.graph_nodes():
                seen_after = elapsed
            waited = self.waits.discovery_wait(seen_after)
            if elapsed > waited:
                if seen_after is None:
                    raise GraphUnavailable(not_running(name, waited))
                raise GraphUnavailable(not_discovered(name, SERVERS.get(name, '?'), seen_after, waited,
                                                      self.graph_nodes()))
            time.sleep(DISCOVERY_SLICE)  # discovery runs in the middleware's threads

    def call(self, srv_type: Any, name: str, request: Any, *, probe: Any = None, idempotent: bool = False) -> Any:
        """Call a service and return its response (GraphUnavailable if it is not there or never answers).

        Right after the server started, its reply may be dropped before DDS matched our reader. A
        request that is safe to repeat (``idempotent``) is sent again every RETRY_SLICE s; for
        any other one, ``probe`` (a request the server refuses without effect) is repeated until it
        is answered, which proves the reply path, then ``request`` is sent once. The answer may take
        :attr:`call_timeout` (scaled by the discovery time).
        """
        client = self.node.create_client(srv_type, name)
        found = self.discover(name, client.service_is_ready)
        wait = self.call_timeout
        deadline = time.monotonic() + wait
        first = probe if probe is not None else request if idempotent else None
        while first is not None:
            left = deadline - time.monotonic()
            if left <= 0:
                raise GraphUnavailable(not_answered(name, SERVERS.get(name, '?'), found, wait,
                                                    'the request' if first is request else 'a probe request'))
            response = self._answer(client, first, min(RETRY_SLICE, left))
            if response is not None:
                if first is request:
                    return response
                break
        left = max(0.0, deadline - time.monotonic()) if probe is not None else wait
        response = self._answer(client, request, left)
        if response is None:
            raise GraphUnavailable(not_answered(name, SERVERS.get(name, '?'), found, wait, 'the request'))
        return response

    def action_client(self, action_type: Any, name: str, probe: Any) -> Any:
        """An ActionClient whose server is there and answers: ``probe`` (a goal it refuses at once) is
        sent until its goal response arrives (see :meth:`call`)."""
        from rclpy.action import ActionClient

        client = ActionClient(self.node, action_type, name)
        found = self.discover(name, client.server_is_ready)
        wait = self.call_timeout
        deadline = time.monotonic() + wait
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise GraphUnavailable(not_answered(name, SERVERS.get(name, '?'), found, wait, 'a probe goal'))
            future = client.send_goal_async(probe)
            self.executor.spin_until_future_complete(future, timeout_sec=min(RETRY_SLICE, left))
            if future.done():
                return client

    def spin_until(self, future: Any, timeout: float) -> bool:
        self.executor.spin_until_future_complete(future, timeout_sec=timeout)
        return future.done()

    def subscribe_tasks(self, callback: Callable[[Any], None]) -> None:
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        from smart_msgs.msg import TaskState

        qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(TaskState, topics.TASKS, callback, qos)

    def wait_for_publisher(self, topic: str) -> None:
        try:
            self.discover(topic, lambda: self.node.count_publishers(topic) > 0)
        except GraphUnavailable as err:
            raise GraphUnavailable(f'nobody publishes {topic}: {err}') from err

    def spin_once(self, timeout: float) -> None:
        self.executor.spin_once(timeout_sec=timeout)


def format_task(msg: Any) -> str:
    marking = ', '.join(f'{p}:{t}' if t != 1 else p for p, t in zip(msg.places, msg.tokens, strict=False))
    robots = ','.join(str(r) for r in msg.robot_ids)
    line = f'{msg.task_id:<16} {msg.net:<12} robots {robots:<5} {state_name(msg.state):<9} [{marking}]'
    if msg.last_transition:
        line += f' after {msg.last_transition}'
    if msg.message:
        line += f' - {msg.message}'
    return line


def world_to_dict(world: Any) -> dict[str, Any]:
    from smart_ros.records import seconds

    return {
        'stamp': seconds(world.header.stamp),
        'frame_id': world.header.frame_id,
        'frame_number': world.frame_number,
        'stale': world.stale,
        'arena': {'length': world.arena_length, 'width': world.arena_width},
        'robots': [
            {
                'id': r.id,
                'kind': r.kind,
                'marker_id': r.marker_id,
                'visible': r.visible,
                'x': r.pose.x,
                'y': r.pose.y,
                'theta': r.pose.theta,
                'last_seen': seconds(r.last_seen),
            }
            for r in world.robots
        ],
        'obstacles': [
            {
                'id': o.id,
                'x': o.pose.x,
                'y': o.pose.y,
                'theta': o.pose.theta,
                'size_x': o.size_x,
                'size_y': o.size_y,
                'area': o.area,
            }
            for o in world.obstacles
        ],
    }


def format_world(data: dict[str, Any]) -> str:
    lines = [
        f'frame {data["frame_number"]} at {data["stamp"]:.3f} s'
        + ('  (STALE: no fresh camera frames)' if data['stale'] else ''),
        f'{"robot":>5} {"kind":<8} {"visible":<7} {"x [m]":>7} {"y [m]":>7} {"theta [deg]":>11}',
    ]
    for r in data['robots']:
        lines.append(
            f'{r["id"]:>5} {r["kind"]:<8} {"yes" if r["visible"] else "no":<7} '
            f'{r["x"]:>7.3f} {r["y"]:>7.3f} {math.degrees(r["theta"]):>11.1f}'
        )
    lines.append(f'{len(data["obstacles"])} obstacles')
    for o in data['obstacles']:
        lines.append(
            f'{o["id"]:>5} at ({o["x"]:.3f}, {o["y"]:.3f}) size {o["size_x"]:.3f} x {o["size_y"]:.3f} m'
        )
    return '\n'.join(lines)


def task_to_dict(msg: Any) -> dict[str, Any]:
    return {
        'task_id': msg.task_id,
        'net': msg.net,
        'robot_ids': [int(r) for r in msg.robot_ids],
        'state': state_name(msg.state),
        'marking': {p: int(t) for p, t in zip(msg.places, msg.tokens, strict=False)},
        'last_transition': msg.last_transition,
        'message': msg.message,
    }


def reason_label(code: int) -> str:
    """The name of a smart_msgs/Reason constant, e.g. 'no_path'."""
    from smart_common.reasons import Reason

    try:
        return Reason(int(code)).label
    except ValueError:
        return f'reason_{int(code)}'


def verdict(accepted: bool, reason: int, message: str, task_id: str = '') -> dict[str, Any]:
    """A service's answer: accepted, reason constant (and its name), message, task id."""
    return {'accepted': bool(accepted), 'reason': int(reason), 'reason_name': reason_label(reason),
            'message': message, 'task_id': task_id}


def format_verdict(v: dict[str, Any]) -> str:
    head = 'accepted' if v['accepted'] else f'refused ({v["reason_name"]})'
    return f'{head}: {v["message"]}' + (f' (task {v["task_id"]})' if v['task_id'] else '')


def feedback_to_dict(fb: Any) -> dict[str, Any]:
    """A Navigate or RunTask feedback as a dict."""
    d: dict[str, Any] = {'task_id': fb.task_id, 'state': state_name(fb.state)}
    if hasattr(fb, 'distance_remaining'):
        d.update(distance_remaining=fb.distance_remaining, time_remaining=fb.time_remaining, marking=fb.marking,
                 replans=int(fb.replans))
    else:
        d.update(marking={p: int(t) for p, t in zip(fb.places, fb.tokens, strict=False)},
                 last_transition=fb.last_transition)
    return d


def format_feedback(d: dict[str, Any]) -> str:
    if 'distance_remaining' in d:
        left = 'distance unknown' if d['distance_remaining'] < 0 else \
            f'{d["distance_remaining"]:.3f} m left, ~{max(0.0, d["time_remaining"]):.0f} s'
        return f'{d["task_id"]:<16} {d["state"]:<9} {d["marking"]} {left}, replans {d["replans"]}'
    marking = ', '.join(p if t == 1 else f'{p}:{t}' for p, t in d['marking'].items())
    after = f' after {d["last_transition"]}' if d['last_transition'] else ''
    return f'{d["task_id"]:<16} {d["state"]:<9} [{marking}]{after}'




def result_to_dict(status: int, result: Any) -> dict[str, Any]:
    from action_msgs.msg import GoalStatus

    names = {GoalStatus.STATUS_SUCCEEDED: 'SUCCEEDED', GoalStatus.STATUS_CANCELED: 'CANCELED',
             GoalStatus.STATUS_ABORTED: 'ABORTED'}
    d = {'status': names.get(status, str(status)), 'outcome': state_name(result.outcome),
         'reason': int(result.reason), 'reason_name': reason_label(result.reason), 'message': result.message,
         'task_id': result.task_id}
    if hasattr(result, 'final_error'):
        d['final_error'] = result.final_error
    return d


def format_result(d: dict[str, Any]) -> str:
    line = f'{d["status"]} ({d["outcome"]}, {d["reason_name"]}): {d["message"]}'
    if d['task_id']:
        line += f' (task {d["task_id"]})'
    if d.get('final_error', -1.0) >= 0:
        line += f', {d["final_error"]:.3f} m from the goal'
    return line


def run_goal(client: Client, action_client: Any, name: str, goal: Any, args: argparse.Namespace,
             out: Callable[[str], None]) -> int:
    """Send an action goal, print its feedback and result; Ctrl-C cancels it. 0 only if it succeeded."""
    started = []

    def feedback(msg: Any) -> None:
        d = feedback_to_dict(msg.feedback)
        if not args.json and not started:  # the case runs: the same first line as without --wait
            out(f'accepted: {name} goal (task {d["task_id"]})')
        started.append(d['task_id'])
        out(json.dumps(d) if args.json else format_feedback(d))

    # Ctrl-C sets a flag that the waits below check between short spins: a KeyboardInterrupt raised
    # inside rclpy's executor can leave it unable to spin again, and the cancel would never be sent.
    interrupted = threading.Event()
    previous = signal.signal(signal.SIGINT, lambda _signum, _frame: interrupted.set())
    try:
        return _run_goal(client, action_client, name, goal, args, out, feedback, interrupted)
    finally:
        signal.signal(signal.SIGINT, previous)


def _run_goal(client: Client, action_client: Any, name: str, goal: Any, args: argparse.Namespace,
              out: Callable[[str], None], feedback: Callable[[Any], None], interrupted: threading.Event) -> int:
    from action_msgs.msg import GoalStatus

    def wait(future: Any, timeout: float, *, interruptible: bool = True) -> bool:
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            if interruptible and interrupted.is_set():
                raise KeyboardInterrupt
            client.spin_once(0.05)
        return future.done()

    sent = action_client.send_goal_async(goal, feedback_callback=feedback)
    handle = None
    cancel = ''  # why the goal is cancelled: 'interrupt' (Ctrl-C) or 'timeout' (--wait-timeout)
    try:
        if not wait(sent, client.call_timeout):
            raise GraphUnavailable(not_answered(name, SERVERS.get(name, '?'), 0.0, client.call_timeout, 'the goal'))
        handle = sent.result()
        if not handle.accepted:
            out(json.dumps({'status': 'REJECTED'}) if args.json else 'REJECTED by the action server')
            return EXIT_REFUSED
        result = handle.get_result_async()
        if not wait(result, args.wait_timeout):
            cancel = 'timeout'
            out(f'the goal did not end within {args.wait_timeout:g} s: cancelling it')
    except KeyboardInterrupt:
        cancel = 'interrupt'
        if handle is None:  # Ctrl-C while the goal was being sent (its feedback may already be printed)
            if wait(sent, client.call_timeout, interruptible=False):
                handle = sent.result()
            if handle is None or not handle.accepted:
                return EXIT_INTERRUPTED
            result = handle.get_result_async()
    code = EXIT_INTERRUPTED if cancel == 'interrupt' else EXIT_REFUSED
    if cancel:  # cancel, and wait (for the timeout) for the result that says so
        wait(handle.cancel_goal_async(), client.call_timeout, interruptible=False)
        wait(result, client.call_timeout, interruptible=False)
        if not result.done():
            return code
    for _ in range(5):  # feedback (a topic) may still be on its way when the result (a service) is in
        client.spin_once(0.02)
    res = result.result()
    d = result_to_dict(res.status, res.result)
    out(json.dumps(d) if args.json else format_result(d))
    if cancel:
        return code
    return EXIT_OK if res.status == GoalStatus.STATUS_SUCCEEDED else EXIT_REFUSED


def run(args: argparse.Namespace, out: Callable[[str], None]) -> int:
    from smart_msgs.action import Navigate
    from smart_msgs.action import RunTask as RunTaskAction
    from smart_msgs.srv import FreeRide, GetWorldState, MoveTo, RunTask, Stop

    def show(v: dict[str, Any]) -> None:
        out(json.dumps(v) if args.json else format_verdict(v))

    client = Client(args.timeout)
    try:
        if args.command == 'move':
            if args.wait:  # robot 0 is refused at once (unknown robot): a probe without effect
                action = client.action_client(Navigate, topics.NAVIGATE, Navigate.Goal(robot_id=0))
                goal = Navigate.Goal(robot_id=args.robot, x=args.x, y=args.y)
                return run_goal(client, action, topics.NAVIGATE, goal, args, out)
            res = client.call(MoveTo, topics.MOVE_TO, MoveTo.Request(robot_id=args.robot, x=args.x, y=args.y),
                              probe=MoveTo.Request(robot_id=0))
            show(verdict(res.accepted, res.reason, res.message, res.task_id))
            return EXIT_OK if res.accepted else EXIT_REFUSED
        if args.command == 'stop':
            res = client.call(Stop, topics.STOP, Stop.Request(robot_id=args.robot), idempotent=True)
            v = verdict(res.ok, res.reason, res.message)
            out(json.dumps(v) if args.json else f'{"stopped" if res.ok else "refused"}: {res.message}')
            return EXIT_OK if res.ok else EXIT_REFUSED
        if args.command == 'ride':
            req = FreeRide.Request(robot_id=args.robot, primitive=int(PRIMITIVES[args.direction]), steps=args.steps)
            res = client.call(FreeRide, topics.FREE_RIDE, req, probe=FreeRide.Request(robot_id=0, primitive=1,
                                                                                         steps=1))
            show(verdict(res.accepted, res.reason, res.message, res.task_id))
            return EXIT_OK if res.accepted else EXIT_REFUSED
        if args.command == 'task':
            if args.wait:  # a nameless task is refused at once (unknown task): a probe without effect
                action = client.action_client(RunTaskAction, topics.TASK, RunTaskAction.Goal(name=''))
                goal = RunTaskAction.Goal(name=args.name, robot_ids=list(args.robots), x=args.goal[0], y=args.goal[1],
                                          parameters=list(args.param))
                return run_goal(client, action, topics.TASK, goal, args, out)
            req = RunTask.Request(name=args.name, robot_ids=list(args.robots), x=args.goal[0], y=args.goal[1],
                                  parameters=list(args.param))
            res = client.call(RunTask, topics.RUN_TASK, req, probe=RunTask.Request(name=''))
            show(verdict(res.accepted, res.reason, res.message, res.task_id))
            return EXIT_OK if res.accepted else EXIT_REFUSED
        if args.command == 'world':
            res = client.call(GetWorldState, topics.WORLD_STATE, GetWorldState.Request(), idempotent=True)
            if not res.valid:
                out(json.dumps({'valid': False}) if args.json else
                    'no world state yet: the vision node has not processed a frame')
                return EXIT_REFUSED
            data = world_to_dict(res.world)
            out(json.dumps(data) if args.json else format_world(data))
            return EXIT_OK
        if args.command == 'watch':
            client.wait_for_publisher(topics.TASKS)
            client.subscribe_tasks(lambda msg: out(json.dumps(task_to_dict(msg)) if args.json else format_task(msg)))
            while True:
                client.spin_once(0.2)
        raise ValueError(f'unknown command {args.command}')
    finally:
        client.close()


TASK_FILE_VERBS = ('check', 'load')


def build_task_file_parser() -> argparse.ArgumentParser:
    """``smart [--timeout S] task check|load FILE.pnml``."""
    parser = argparse.ArgumentParser(prog='smart task', description='Check a task net, or load it into the graph.')
    parser.add_argument('--timeout', type=float, default=3.0)
    parser.add_argument('task', choices=['task'])
    parser.add_argument('verb', choices=TASK_FILE_VERBS,
                        help='check: offline, no graph; load: /smart/load_task of the running supervisor')
    parser.add_argument('file', help='the PNML file of the task net')
    return parser


def check_task_file(path: str, out: Callable[[str], None]) -> int:
    """The load-time verdict on a task net, offline: 0 passes, 1 refused, 2 unreadable."""
    from smart_control.supervisor.plan_language import PlanError, check_plan

    try:
        plan = check_plan(Path(path))
    except PlanError as err:
        out(f'refused: {path}: {err}')
        return EXIT_UNAVAILABLE if err.unreadable else EXIT_REFUSED
    out(f'ok: {plan.summary}')
    return EXIT_OK


def load_task_file(client: Client, path: str, out: Callable[[str], None]) -> int:
    from smart_msgs.srv import LoadTask

    try:
        text = Path(path).read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as err:
        out(f'refused: {path}: cannot read: {err}')
        return EXIT_UNAVAILABLE
    res = client.call(LoadTask, topics.LOAD_TASK, LoadTask.Request(pnml=text))
    out(f'{"loaded" if res.accepted else "refused"}: {res.message}' + (f' (as {res.name})' if res.name else ''))
    return EXIT_OK if res.accepted else EXIT_REFUSED


def _is_task_file_command(argv: list[str]) -> bool:
    """``task check FILE`` / ``task load FILE`` (a task net cannot be called check or load)."""
    k = argv.index('task') if 'task' in argv else -1
    return k >= 0 and k + 1 < len(argv) and argv[k + 1] in TASK_FILE_VERBS


def main(argv: Sequence[str] | None = None) -> int:
    try:
        from rclpy.utilities import remove_ros_args

        argv = remove_ros_args(list(sys.argv if argv is None else ['smart', *argv]))[1:]
    except ImportError:
        argv = list(sys.argv[1:] if argv is None else argv)

    def out(line: str) -> None:
        print(line, flush=True)

    if _is_task_file_command(argv):
        fargs = build_task_file_parser().parse_args(argv)
        if fargs.verb == 'check':
            return check_task_file(fargs.file, out)
        try:
            client = Client(fargs.timeout)
        except Exception as err:  # rclpy cannot start: no graph to load into
            print(f'smart: {err}', file=sys.stderr)
            return EXIT_UNAVAILABLE
        try:
            return load_task_file(client, fargs.file, out)
        except GraphUnavailable as err:
            print(f'smart: {err}', file=sys.stderr)
            return EXIT_UNAVAILABLE
        finally:
            client.close()
    args = build_parser().parse_args(argv)
    try:
        if args.command in ('record', 'replay', 'report'):
            return _run_record(args, out)
        return run(args, out)
    except GraphUnavailable as err:
        print(f'smart: {err}', file=sys.stderr)
        return EXIT_UNAVAILABLE
    except KeyboardInterrupt:
        return EXIT_OK
    except BrokenPipeError:
        # The reader went away (`smart world | head -1`): what it wanted is printed. Point stdout at
        # /dev/null so that the interpreter's final flush does not raise again.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
