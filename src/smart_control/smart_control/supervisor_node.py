"""ROS 2 shell of the supervisor: world, links and requests in; motion, paths and task states out."""

from __future__ import annotations

from dataclasses import dataclass
import math
import os
from pathlib import Path
import time

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path as PathMsg
import rclpy
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.duration import Duration
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future

from smart_common import topics
from smart_common.arena import load_arena
from smart_common.enums import state_name
from smart_common.exceptions import ConfigError as BridgeConfigError
from smart_common.paths import config_file
from smart_common.reasons import Reason
from smart_common.robot_config import load_robots
from smart_control.actions import SupervisorActions
from smart_control.supervisor.builtin_nets import default_nets_dir
from smart_control.supervisor.catalog import load_catalog
from smart_control.supervisor.config import SupervisorConfig, specs_from_robots_config
from smart_control.supervisor.core import Supervisor
from smart_control.supervisor.exceptions import SupervisorError
from smart_control.supervisor.model import Motion, PathResult, TaskStateData, World
from smart_control.supervisor.replies import Reply
from smart_control.world_intake import WorldIntake
from smart_msgs.msg import MotionCommand, RobotLink, TaskNets, TaskState
from smart_msgs.srv import FreeRide, LoadTask, MoveTo, PlanPath, RunTask, Stop
from smart_ros.node_main import run_node
from smart_ros.param_spec import param
from smart_ros.params import ParameterError, declare_config
from smart_ros.records import fill_nets_msg, link_from_msg, seconds

FRAME = 'arena'

# Per-robot topics (9 of each) get no QoS-event handlers: rclpy's default ones (a log line on
# incompatible QoS) are two waitables per publisher or subscription that the executor rebuilds
# its wait set with on every wake-up (supervisor: 60 waitables, spin_once 0.41 -> 0.18 ms).
# DESIGN.md fixes these topics' QoS; a tool that subscribes with an incompatible one (ros2 topic
# echo) still logs the mismatch with its own default handler.


def _quiet_pub() -> PublisherEventCallbacks:
    return PublisherEventCallbacks(use_default_callbacks=False)


def _quiet_sub() -> SubscriptionEventCallbacks:
    return SubscriptionEventCallbacks(use_default_callbacks=False)


@dataclass(frozen=True)
class SupervisorNodeConfig:
    """The node's own parameters, read once at start (the rest are the fields of SupervisorConfig)."""

    robots_file: str = param('', 'robots YAML (ids, kinds); empty = config/robots.yaml of the repository or share/')
    arena_file: str = param('', 'arena YAML (length, width): goals outside are refused; empty = config/arena.yaml')
    nets_dir: str = param('', 'folder of the task nets (*.pnml); empty = share/smart_control/nets')
    task_dirs: str = param('', "folders of users' task nets (*.pnml, the plan language of docs/task_nets.md), "
                                "separated by ':'; loaded after the shipped examples (nets/examples), a later one "
                                'replaces one of the same name')
    timer_period: float = param(0.1, 'time between timeout checks while a case runs, a command is kept alive '
                                     'or a path is awaited (the timer is off otherwise)', unit='s',
                                range=(0.0, None), min_exclusive=True)
    fresh_timeout: float = param(0.35, "time without a fresh world (new frame, not stale) after which the "
                                       "supervisor treats the world as stale by itself, without waiting for "
                                       "vision's stale flag (a safety stop under CPU load); counted from the "
                                       "capture stamp when the clocks agree, at least 0.15 s after the arrival; "
                                       "0 = off", unit='s',
                                 range=(0.0, None))
    latency_log_every: int = param(50, 'log the decision latency median/p95 every this many decisions (0 = only '
                                       'at exit)', range=(0, None))
    follow_linger: float = param(2.0, 'time the world is still followed after everything became quiet (no '
                                      'case but the system case, no command kept alive, no path or goal '
                                      'pending); then it is only sampled', unit='s', range=(0.0, None),
                                 read_only=True)
    decision_log: str = param('', 'CSV file to append a line to per motion command decided on a world (robot, '
                                  'sequence, primitive, steps, world frame, its capture stamp, the decision stamp; '
                                  'docs/latency.md); empty = off')


DECISION_LOG_HEADER = 'robot_id,sequence,primitive,steps,world_frame,capture_stamp,decision_stamp\n'


def _open_decision_log(name: str):
    """The decision log, opened for appending (its header written into a new file); SupervisorError if not."""
    path = Path(name)
    try:
        log = open(path, 'a', buffering=1, encoding='utf-8')  # noqa: SIM115 - closed in shutdown
    except OSError as err:
        raise SupervisorError(f'decision_log {path}: cannot open: {err.strerror}') from err
    if log.tell() == 0:
        log.write(DECISION_LOG_HEADER)
    return log


class SupervisorNode(Node):
    """The supervisor: task cases in workflow Petri nets, closed-loop walking, safety and collisions.

    Parameters: the fields of :class:`SupervisorNodeConfig` (robots_file,
    arena_file, nets_dir, task_dirs, timer_period, fresh_timeout, latency_log_every, decision_log; read
    once) and of :class:`smart_control.supervisor.config.SupervisorConfig`
    (changeable at run time); docs/supervisor.md lists them.

    Subscribes ``/smart/world`` (WorldState, reliable depth 1) and
    ``/smart/robot_<id>/link`` (RobotLink, reliable transient local depth 1)
    for every robot of the robots YAML. Publishes
    ``/smart/robot_<id>/motion`` (MotionCommand, reliable depth 10; header.stamp
    = decision time), ``/smart/robot_<id>/path`` (nav_msgs/Path, transient
    local), ``/smart/tasks`` (TaskState, reliable depth 10) and
    ``/smart/task_nets`` (TaskNets: the loaded nets with their PNML, reliable
    transient local depth 1, again after every net loaded). Serves
    ``/smart/move_to``, ``/smart/stop``, ``/smart/free_ride``,
    ``/smart/run_task`` (built-in tasks and users' task nets, with ``parameters``),
    ``/smart/load_task`` (check and load a task net at run time); every
    response carries a ``reason`` constant. Calls ``/smart/plan_path``
    asynchronously. Offers the actions ``/smart/navigate`` and ``/smart/task``
    (:mod:`smart_control.actions`).
    """

    def __init__(self, **kwargs) -> None:
        super().__init__('supervisor', **kwargs)
        node_config: SupervisorNodeConfig = declare_config(self, SupervisorNodeConfig)
        config: SupervisorConfig = declare_config(self, SupervisorConfig, on_change=self._config_changed)
        robots_file = node_config.robots_file or str(config_file('robots.yaml'))
        arena = load_arena(node_config.arena_file or config_file('arena.yaml'))
        robots = specs_from_robots_config(load_robots(robots_file))
        nets_dir = Path(node_config.nets_dir) if node_config.nets_dir else default_nets_dir()
        catalog, refused = load_catalog(nets_dir, [Path(d) for d in node_config.task_dirs.split(os.pathsep) if d])
        self._latency_every = node_config.latency_log_every
        self._decision_log = _open_decision_log(node_config.decision_log) if node_config.decision_log else None
        self._reentrant = ReentrantCallbackGroup()

        motion_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._motion_pubs = {rid: self.create_publisher(MotionCommand, topics.robot_topic(rid, topics.MOTION),
                                                        motion_qos, event_callbacks=_quiet_pub())
                             for rid in robots}
        self._path_pubs = {rid: self.create_publisher(PathMsg, topics.robot_topic(rid, topics.PATH), latched,
                                                      event_callbacks=_quiet_pub())
                           for rid in robots}
        self._task_pub = self.create_publisher(TaskState, topics.TASKS, QoSProfile(
            depth=10, reliability=ReliabilityPolicy.RELIABLE))
        self._nets_pub = self.create_publisher(TaskNets, topics.TASK_NETS, latched)
        self._path_client = self.create_client(PlanPath, topics.PLAN_PATH, callback_group=self._reentrant)
        self._path_requests: dict[int, tuple[float, object]] = {}  # id → (deadline, callback)
        self._unsent: dict[int, PlanPath.Request] = {}  # waiting for the planner to be discovered
        self._path_ids = 0

        self._actions: SupervisorActions | None = None  # the ports below feed it once it exists
        self._timer = None  # the timeout timer (below): runs only while something waits for a timeout
        self._timer_on = False
        self.sup = Supervisor(config, robots, catalog, self, arena.size)
        self._actions = SupervisorActions(self, self.sup)
        # The world: followed while anything moves or waits, sampled while all is quiet (world_intake.py).
        self._world = WorldIntake(self, self._take_world, lambda: self.sup.world,
                                  fresh_timeout=node_config.fresh_timeout, follow_linger=node_config.follow_linger,
                                  sample_period=config.system_publish_period)
        for rid in robots:
            self.create_subscription(RobotLink, topics.robot_topic(rid, topics.LINK), self._link_callback, latched,
                                     event_callbacks=_quiet_sub())
        self.create_service(MoveTo, topics.MOVE_TO, self._move_to_callback, callback_group=self._reentrant)
        self.create_service(Stop, topics.STOP, self._stop_callback)
        self.create_service(FreeRide, topics.FREE_RIDE, self._free_ride_callback)
        self.create_service(RunTask, topics.RUN_TASK, self._run_task_callback)
        self.create_service(LoadTask, topics.LOAD_TASK, self._load_task_callback)
        # Event-driven: the timeout timer runs only while a case runs, a command is kept alive or a path is
        # awaited (a new case or path request starts it, it stops itself when all is quiet); the freshness
        # timer fires once, at the deadline the last fresh world set (re-armed by every fresh world).
        self._timer = self.create_timer(node_config.timer_period, self._timer_callback, autostart=False)
        self._wake()
        self.get_logger().info(
            f'supervisor ready: robots {sorted(robots)} from {robots_file}; '
            f'nets {", ".join(sorted(catalog.builtin))} '
            f'(all sound); task nets {", ".join(sorted(catalog.users)) or "none"}')
        for line in refused:
            self.get_logger().error(f'task net refused: {line}')
        self._publish_nets()

    # ------------------------------------------------------------ parameters
    def _config_changed(self, new: SupervisorConfig, _names: frozenset[str]) -> None:
        """An accepted run-time change (validated by SupervisorConfig): the supervisor uses it from now on."""
        self.sup.config = new

    # ------------------------------------------------------------ ports
    def now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def publish_motion(self, m: Motion) -> None:
        pub = self._motion_pubs.get(m.robot_id)
        if pub is None:  # never for a robot outside the robots YAML
            return
        msg = MotionCommand()
        decided = self.get_clock().now()
        msg.header.stamp = decided.to_msg()
        msg.header.frame_id = ''
        msg.robot_id = m.robot_id
        msg.primitive = int(m.primitive)
        msg.steps = int(m.steps)
        msg.sequence = int(m.sequence)
        pub.publish(msg)
        if self._decision_log is not None and m.world_stamp:
            self._decision_log.write(f'{m.robot_id},{m.sequence},{int(m.primitive)},{m.steps},{m.world_frame},'
                                     f'{m.world_stamp:.6f},{decided.nanoseconds * 1e-9:.6f}\n')
        if m.world_received:
            n = self.sup.dispatch.decisions + 1  # this one is counted after it is published
            if self._latency_every and n % self._latency_every == 0:
                self._log_latency()

    def publish_path(self, robot_id: int, points: list[tuple[float, float]]) -> None:
        pub = self._path_pubs.get(robot_id)
        if pub is None:
            return
        msg = PathMsg()
        msg.header.frame_id = FRAME
        msg.header.stamp = self.get_clock().now().to_msg()
        for k, (x, y) in enumerate(points):
            ps = PoseStamped()
            ps.header.frame_id = FRAME
            ps.pose.position.x, ps.pose.position.y = float(x), float(y)
            if k + 1 < len(points):
                h = math.atan2(points[k + 1][1] - y, points[k + 1][0] - x)
                ps.pose.orientation.z, ps.pose.orientation.w = math.sin(h / 2), math.cos(h / 2)
            else:
                ps.pose.orientation.w = 1.0
            msg.poses.append(ps)
        pub.publish(msg)
        if self._actions is not None:
            self._actions.on_path(robot_id, points)

    def publish_task(self, s: TaskStateData) -> None:
        if s.task_id != 'system':
            self._wake()  # a case started or changed: its timeouts need the timer
        msg = TaskState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.task_id = s.task_id
        msg.net = s.net
        msg.robot_ids = [int(r) for r in s.robot_ids]
        msg.places = list(s.marking)
        msg.tokens = [int(v) for v in s.marking.values()]
        msg.last_transition = s.last_transition
        msg.state = int(s.state)
        msg.message = s.message
        self._task_pub.publish(msg)
        if self._actions is not None:
            self._actions.on_task(s)
        if s.state >= 2 and s.task_id != 'system':
            self.get_logger().info(f'{s.task_id} ({s.net}) {state_name(s.state)}: '
                                   f'{s.message}')

    def request_path(self, robot_id: int, goal: tuple[float, float], callback) -> None:
        req = PlanPath.Request()
        req.robot_id = robot_id
        req.use_start = False
        req.goal.x, req.goal.y = float(goal[0]), float(goal[1])
        self._path_ids += 1
        pid = self._path_ids
        self._path_requests[pid] = (time.monotonic() + self.sup.config.plan_timeout, callback)
        self._wake()  # the timer times the answer out
        if self._path_client.service_is_ready():
            self._send_path_request(pid, req)
        else:  # the planner is not (yet) discovered: the timer sends it when it is, or times it out
            self._unsent[pid] = req

    def _send_path_request(self, pid: int, req: PlanPath.Request) -> None:
        future = self._path_client.call_async(req)
        future.add_done_callback(lambda f: self._path_done(pid, f))

    def _path_done(self, pid: int, future) -> None:
        entry = self._path_requests.pop(pid, None)
        if entry is None:
            return  # timed out already
        _deadline, callback = entry
        try:
            resp = future.result()
        except Exception as err:  # the service call failed (server gone)
            callback(PathResult(False, f'planner call failed: {err}', answered=False))
            return
        if resp is None:
            callback(PathResult(False, 'planner call failed', answered=False))
            return
        wps = tuple((p.pose.position.x, p.pose.position.y, seconds(p.header.stamp)) for p in resp.path.poses)
        callback(PathResult(bool(resp.success), resp.message, wps, float(resp.length)))

    # ------------------------------------------------------------ callbacks
    def pull_world(self) -> None:
        """The newest world before a request is decided (it is only sampled while all is quiet)."""
        self._world.pull()

    def _take_world(self, world: World) -> None:
        self.sup.on_world(world)
        if self._actions is not None:
            self._actions.on_world(world)

    def _wake(self) -> None:
        """Run the timeout timer and follow the world (from now on, until everything is quiet again)."""
        if self._timer is not None and not self._timer_on:
            self._timer_on = True
            self._timer.reset()
            self._world.follow(True)

    def _link_callback(self, msg: RobotLink) -> None:
        self.sup.on_link(link_from_msg(msg))

    def _timer_callback(self) -> None:
        now = time.monotonic()
        if self._unsent and self._path_client.service_is_ready():
            for pid, req in list(self._unsent.items()):
                del self._unsent[pid]
                self._send_path_request(pid, req)
        for pid, (deadline, callback) in list(self._path_requests.items()):
            if now > deadline:
                del self._path_requests[pid]
                why = 'planner not available (/smart/plan_path)' if self._unsent.pop(pid, None) else \
                    f'planner did not answer within {self.sup.config.plan_timeout:.0f} s'
                callback(PathResult(False, why, answered=False))
        self.sup.on_timer()
        if self.sup.quiet and not self._path_requests and not self._unsent and \
                not (self._actions is not None and self._actions.busy):
            self._timer.cancel()  # nothing waits for a timeout: the next case or path request starts it again
            self._timer_on = False
            self._world.follow(False)  # the world is sampled again after follow_linger

    async def _move_to_callback(self, request: MoveTo.Request, response: MoveTo.Response) -> MoveTo.Response:
        future: Future = Future()
        self.pull_world()
        self.sup.move_to(int(request.robot_id), float(request.x), float(request.y), future.set_result)
        reply: Reply = await future
        response.accepted, response.message, response.task_id = reply.accepted, reply.message, reply.task_id
        response.reason = int(reply.reason)
        self._log_reply('move_to', reply)
        return response

    def _stop_callback(self, request: Stop.Request, response: Stop.Response) -> Stop.Response:
        self.pull_world()
        reply = self.sup.stop(int(request.robot_id))
        response.ok, response.message, response.reason = reply.accepted, reply.message, int(reply.reason)
        return response

    def _free_ride_callback(self, request: FreeRide.Request, response: FreeRide.Response) -> FreeRide.Response:
        self.pull_world()
        reply = self.sup.free_ride(int(request.robot_id), int(request.primitive), int(request.steps))
        response.accepted, response.message, response.task_id = reply.accepted, reply.message, reply.task_id
        response.reason = int(reply.reason)
        self._log_reply('free_ride', reply)
        return response

    def _run_task_callback(self, request: RunTask.Request, response: RunTask.Response) -> RunTask.Response:
        self.pull_world()
        reply = self.sup.run_task(request.name, [int(r) for r in request.robot_ids], float(request.x),
                                  float(request.y), list(request.parameters))
        response.accepted, response.message, response.task_id = reply.accepted, reply.message, reply.task_id
        response.reason = int(reply.reason)
        self._log_reply(f'run_task {request.name}', reply)
        return response

    def _load_task_callback(self, request: LoadTask.Request, response: LoadTask.Response) -> LoadTask.Response:
        too_big = _pnml_too_big(request.pnml, request.path)
        reply = Reply(False, too_big, reason=Reason.BAD_ARGUMENT) if too_big else \
            self.sup.load_task(pnml=request.pnml, path=request.path)
        response.accepted, response.message, response.name = reply.accepted, reply.message, reply.name
        response.reason = int(reply.reason)
        self._log_reply(f'load_task {request.path or "(text)"}', reply)
        if reply.accepted:
            self._publish_nets()
        return response

    def _publish_nets(self) -> None:
        """The loaded task nets, latched on /smart/task_nets (the dashboard lists and draws them)."""
        self._nets_pub.publish(fill_nets_msg(TaskNets(), self.sup.net_listing()))

    def _log_reply(self, what: str, reply: Reply) -> None:
        if reply.accepted:
            self.get_logger().info(f'{what}: {reply.task_id}: {reply.message}')
        else:
            self.get_logger().warning(f'{what} refused: {reply.message}')

    def _log_latency(self) -> None:
        n, med, p95 = self.sup.dispatch.latency_stats()
        if n:
            _n, cmed, cp95 = self.sup.dispatch.latency_stats(capture=True)
            self.get_logger().info(f'decision latency: n={n} median={med * 1000:.2f} ms p95={p95 * 1000:.2f} ms '
                                   f'(from image capture: median={cmed * 1000:.1f} ms p95={cp95 * 1000:.1f} ms)')

    def destroy_node(self) -> None:
        if self._actions is not None:
            self._actions.destroy()
            self._actions = None
        super().destroy_node()

    def shutdown(self) -> None:
        """Stop every robot and end the cases (called before the node is destroyed)."""
        self._log_latency()
        self.sup.shutdown()
        # The STOPs are reliable, but the process ends right after: wait (briefly) until every bridge
        # acknowledged them, or DDS may drop them with the writer.
        deadline = time.monotonic() + 1.0
        for pub in self._motion_pubs.values():
            left = max(0.0, deadline - time.monotonic())
            pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))
        if self._decision_log is not None:
            self._decision_log.close()
            self._decision_log = None


#: Largest PNML /smart/load_task reads. Checking a net runs on the executor's thread, which also carries
#: the safety stop; a task net is a few kB (the shipped ones 2-9 kB), a net of 10^5 nodes about 3 MB
#: and seconds of checking.
MAX_PNML_BYTES = 1 << 20


def _pnml_too_big(pnml: str, path: str) -> str | None:
    """Why a load_task request is refused for its size (the text, or the file it names), or None."""
    size, what = len(pnml.encode()), 'PNML text'
    if not pnml and path:
        try:
            size, what = os.stat(path).st_size, f'PNML file {path}'
        except OSError:
            return None  # the loader says why it cannot read it
    if size > MAX_PNML_BYTES:
        return f'refused: {what} of {size} bytes is larger than {MAX_PNML_BYTES} bytes (a task net is a few kB)'
    return None


def _at_exit(node: SupervisorNode) -> None:
    if rclpy.ok():
        node.shutdown()  # STOP to every robot, acknowledged (at most 1 s)
    else:
        node._log_latency()


def main(args: list[str] | None = None) -> int:
    # python_sigint: no rclpy signal handler; it shut the context down from its own thread on Ctrl-C,
    # racing the shutdown in _at_exit, whose STOPs then failed ("publisher's context is invalid",
    # found by the soak). Errors: each names the file (or parameter), field and reason.
    return run_node('supervisor', SupervisorNode, (SupervisorError, BridgeConfigError, OSError, ParameterError),
                    args=args, at_exit=_at_exit, python_sigint=True)


if __name__ == '__main__':
    raise SystemExit(main())
