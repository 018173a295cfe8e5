"""The `smart` command: thin service clients for users of a running SMART graph.

Each subcommand is one request with a timeout, the equivalent of a
``ros2 service call`` (the README lists both side by side)::

    smart move ID X Y [--wait]        /smart/move_to     (metres, arena frame)
    smart stop [ID]                   /smart/stop        (no ID or 0 = all robots)
    smart ride ID DIRECTION STEPS     /smart/free_ride   (forward|backward|left|right)
    smart task NAME ROBOT... [--goal X Y]  /smart/run_task (e.g. clear_path BLOCKED HELPER)
    smart world [--json]              /smart/world_state
    smart watch                       /smart/tasks, until Ctrl-C

Exit codes: 0 done/accepted, 1 refused or the task failed, 2 the graph is not
running (no such service or topic within the timeout) or bad arguments.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
import json
import math
import sys
import time
from typing import Any

from smart_common.enums import FINAL_STATES, PRIMITIVE_ALIASES, Primitive, state_name
from smart_common.robot_config import MAX_ROBOT_ID

EXIT_OK = 0
EXIT_REFUSED = 1
EXIT_UNAVAILABLE = 2

#: The directions of ``smart free-ride`` (the walking primitives; left/right for the turns).
PRIMITIVES = {'forward': Primitive.FORWARD, 'backward': Primitive.BACKWARD} | PRIMITIVE_ALIASES


class GraphUnavailable(Exception):
    """The service or topic a command needs is not there: the graph is not running."""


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

    p = sub.add_parser('move', help='plan a path and walk a robot to X Y (metres, arena frame)')
    p.add_argument('robot', type=_robot_id, help=f'robot id 1-{MAX_ROBOT_ID}')
    p.add_argument('x', type=_metres)
    p.add_argument('y', type=_metres)
    p.add_argument('--wait', action='store_true', help='wait until the task ends; exit 0 only if it is DONE')
    p.add_argument('--wait-timeout', type=float, default=300.0, help='seconds to wait with --wait (default 300)')

    p = sub.add_parser('stop', help='stop a robot now and cancel its tasks (no id or 0: all robots)')
    p.add_argument('robot', type=_robot_or_all, nargs='?', default=0,
                   help=f'robot id 1-{MAX_ROBOT_ID}, or 0/all (default)')

    p = sub.add_parser('ride', help='free ride: repeat one basic move')
    p.add_argument('robot', type=_robot_id)
    p.add_argument('direction', choices=sorted(PRIMITIVES))
    p.add_argument('steps', type=_steps, help='gait cycles, 1-255')

    p = sub.add_parser('task', help='start a named (cooperative) task, e.g. clear_path BLOCKED HELPER --goal X Y')
    p.add_argument('name', help='task net name, e.g. clear_path')
    p.add_argument('robots', type=_robot_id, nargs='+', help='robot ids taking part (clear_path: blocked, helper)')
    p.add_argument('--goal', type=_metres, nargs=2, metavar=('X', 'Y'), default=(0.0, 0.0))
    p.add_argument('--wait', action='store_true', help='wait until the task ends; exit 0 only if it is DONE')
    p.add_argument('--wait-timeout', type=float, default=300.0)

    p = sub.add_parser('world', help='print the latest world state')
    p.add_argument('--json', action='store_true', help='print JSON instead of a table')

    sub.add_parser('watch', help='print task state changes until Ctrl-C')
    return parser


# ---------------------------------------------------------------------- ROS side
class Client:
    """One short-lived rclpy node for a CLI command."""

    def __init__(self, timeout: float) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self._rclpy = rclpy
        self.timeout = timeout
        rclpy.init()
        self.node = rclpy.create_node(f'smart_cli_{int(time.time() * 1000) % 1000000}')
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown()

    def call(self, srv_type: Any, name: str, request: Any) -> Any:
        client = self.node.create_client(srv_type, name)
        if not client.wait_for_service(timeout_sec=self.timeout):
            raise GraphUnavailable(f'{name} is not available: is the SMART graph running? (scripts/run.sh)')
        future = client.call_async(request)
        self.executor.spin_until_future_complete(future, timeout_sec=self.timeout)
        if not future.done():
            raise GraphUnavailable(f'{name} did not answer within {self.timeout:g} s')
        return future.result()

    def subscribe_tasks(self, callback: Callable[[Any], None]) -> None:
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        from smart_msgs.msg import TaskState

        qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(TaskState, '/smart/tasks', callback, qos)

    def wait_for_publisher(self, topic: str) -> None:
        deadline = time.monotonic() + self.timeout
        while self.node.count_publishers(topic) == 0:
            if time.monotonic() > deadline:
                raise GraphUnavailable(f'nobody publishes {topic}: is the SMART graph running? (scripts/run.sh)')
            self.executor.spin_once(timeout_sec=0.05)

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
    stamp = world.header.stamp.sec + world.header.stamp.nanosec * 1e-9
    return {
        'stamp': stamp,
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
                'last_seen': r.last_seen.sec + r.last_seen.nanosec * 1e-9,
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


class TaskWatcher:
    """Buffers /smart/tasks from before a request is sent, so no state change of its task is missed."""

    def __init__(self, client: Client) -> None:
        self._client = client
        self._seen: list[Any] = []
        client.subscribe_tasks(self._seen.append)

    def wait(self, task_id: str, wait_timeout: float, out: Callable[[str], None]) -> int:
        """Print the task's state changes until it ends; 0 if it is DONE."""
        deadline = time.monotonic() + wait_timeout
        printed = 0
        while True:
            mine = [m for m in self._seen if m.task_id == task_id]
            for msg in mine[printed:]:
                out(format_task(msg))
            printed = len(mine)
            if mine and mine[-1].state in FINAL_STATES:
                return EXIT_OK if mine[-1].state == 2 else EXIT_REFUSED
            if time.monotonic() > deadline:
                out(f'task {task_id} did not end within {wait_timeout:g} s')
                return EXIT_REFUSED
            self._client.spin_once(0.1)


def _verdict(accepted: bool, message: str, task_id: str = '') -> str:
    return f'{"accepted" if accepted else "refused"}: {message}' + (f' (task {task_id})' if task_id else '')


def run(args: argparse.Namespace, out: Callable[[str], None]) -> int:
    from smart_msgs.srv import FreeRide, GetWorldState, MoveTo, RunTask, Stop

    client = Client(args.timeout)
    try:
        if args.command == 'move':
            watcher = TaskWatcher(client) if args.wait else None
            res = client.call(MoveTo, '/smart/move_to', MoveTo.Request(robot_id=args.robot, x=args.x, y=args.y))
            out(_verdict(res.accepted, res.message, res.task_id))
            if not res.accepted:
                return EXIT_REFUSED
            return watcher.wait(res.task_id, args.wait_timeout, out) if watcher else EXIT_OK
        if args.command == 'stop':
            res = client.call(Stop, '/smart/stop', Stop.Request(robot_id=args.robot))
            out(f'{"stopped" if res.ok else "refused"}: {res.message}')
            return EXIT_OK if res.ok else EXIT_REFUSED
        if args.command == 'ride':
            req = FreeRide.Request(robot_id=args.robot, primitive=int(PRIMITIVES[args.direction]), steps=args.steps)
            res = client.call(FreeRide, '/smart/free_ride', req)
            out(f'{"accepted" if res.accepted else "refused"}: {res.message}')
            return EXIT_OK if res.accepted else EXIT_REFUSED
        if args.command == 'task':
            req = RunTask.Request(name=args.name, robot_ids=list(args.robots), x=args.goal[0], y=args.goal[1])
            watcher = TaskWatcher(client) if args.wait else None
            res = client.call(RunTask, '/smart/run_task', req)
            out(_verdict(res.accepted, res.message, res.task_id))
            if not res.accepted:
                return EXIT_REFUSED
            return watcher.wait(res.task_id, args.wait_timeout, out) if watcher else EXIT_OK
        if args.command == 'world':
            res = client.call(GetWorldState, '/smart/world_state', GetWorldState.Request())
            if not res.valid:
                out('no world state yet: the vision node has not processed a frame')
                return EXIT_REFUSED
            data = world_to_dict(res.world)
            out(json.dumps(data, indent=2) if args.json else format_world(data))
            return EXIT_OK
        if args.command == 'watch':
            client.wait_for_publisher('/smart/tasks')
            client.subscribe_tasks(lambda msg: out(format_task(msg)))
            while True:
                client.spin_once(0.2)
        raise ValueError(f'unknown command {args.command}')
    finally:
        client.close()


def main(argv: Sequence[str] | None = None) -> int:
    try:
        from rclpy.utilities import remove_ros_args

        argv = remove_ros_args(list(sys.argv if argv is None else ['smart', *argv]))[1:]
    except ImportError:
        argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)

    def out(line: str) -> None:
        print(line, flush=True)

    try:
        return run(args, out)
    except GraphUnavailable as err:
        print(f'smart: {err}', file=sys.stderr)
        return EXIT_UNAVAILABLE
    except KeyboardInterrupt:
        return EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
