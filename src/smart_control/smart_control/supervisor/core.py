"""The supervisor: requests → task cases, world and link events → firings, the collision monitor.

Single-threaded by design: the node calls every method from its executor
thread. Nothing here blocks; the planner is reached through
``ports.request_plan(robot_id, goal, callback)``, whose callback the node
calls when the answer arrives (``call_async`` done callback).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
import itertools
import math
from pathlib import Path
import time
from types import MappingProxyType
from typing import Protocol

from smart_common.arena import ArenaConfig
from smart_common.reasons import Reason
from smart_common.text import shown

from . import geometry
from .builtin_nets import BUILTINS, BuiltinNet, default_nets_dir, load_builtin_nets
from .config import RobotSpec, SupervisorConfig
from .context import WalkView
from .model import LinkState, Motion, NetListing, PlanResult, Primitive, TaskStateData, World
from .monitors import CollisionMonitor, KeepAlives, LatencyStats
from .net_tasks import NetTask, SystemTask, driven_roles
from .plan_language import PlanError, PlanNet, bind_parameters, check_plan, parse_assignments
from .tasks import PRIMITIVE_DIRECTIONS, SystemEvents

#: The built-in tasks by net name (their roles and the transition names their nets promise).
TASK_CLASSES: dict[str, BuiltinNet] = BUILTINS

#: Tasks /smart/run_task may start (the rest start through their own service or by the supervisor).
RUNNABLE = tuple(sorted(name for name, b in BUILTINS.items() if b.runnable))

__all__ = ['RUNNABLE', 'TASK_CLASSES', 'Ports', 'Reply', 'Supervisor', 'default_examples_dir', 'default_nets_dir',
           'load_nets', 'load_plans']


def load_nets(nets_dir: Path | str) -> dict[str, PlanNet]:
    """Load and check the built-in task nets (refusing any missing, unsound or mislabelled one)."""
    return load_builtin_nets(nets_dir)


def default_examples_dir() -> Path:
    """The shipped example task nets users can copy (``nets/examples``)."""
    return default_nets_dir() / 'examples'


def load_plans(dirs: list[Path | str]) -> tuple[dict[str, PlanNet], list[str]]:
    """Check every ``*.pnml`` of the task folders: (nets by name, one verdict line per refused file).

    A later folder's net replaces an earlier one of the same name; a name of a
    built-in task (``TASK_CLASSES``) is refused.
    """
    plans: dict[str, PlanNet] = {}
    refused: list[str] = []
    for folder in dirs:
        for path in sorted(Path(folder).glob('*.pnml')):
            try:
                plan = check_plan(path)
            except PlanError as err:
                refused.append(f'{path}: {err}')
                continue
            if plan.name in TASK_CLASSES:
                refused.append(f'{path}: the name {plan.name!r} is a built-in task')
                continue
            plans[plan.name] = plan
    return plans, refused


@dataclass(frozen=True)
class Reply:
    """The answer to a request: accepted or why not (``reason``, a smart_msgs/Reason constant, and a message)."""

    accepted: bool
    message: str
    task_id: str = ''
    reason: Reason = Reason.OK
    name: str = ''  # load_task: the name the net runs under


def _refuse(reason: Reason, message: str) -> Reply:
    return Reply(False, message, reason=reason)


class Ports(Protocol):
    """What the supervisor needs from its shell (the ROS node, or a test)."""

    def publish_motion(self, motion: Motion) -> None: ...
    def publish_path(self, robot_id: int, points: list[tuple[float, float]]) -> None: ...
    def publish_task(self, state: TaskStateData) -> None: ...
    def request_plan(
        self, robot_id: int, goal: tuple[float, float], callback: Callable[[PlanResult], None]
    ) -> None: ...
    def now(self) -> float: ...


class _Context:
    """The :class:`.context.TaskContext` the supervisor gives its tasks: a narrow view, nothing mutable."""

    def __init__(self, sup: Supervisor) -> None:
        self._sup = sup

    @property
    def config(self) -> SupervisorConfig:
        return self._sup.config

    @property
    def world(self) -> World | None:
        return self._sup.world

    @property
    def events(self) -> SystemEvents:
        return self._sup._events

    @property
    def robots(self) -> Mapping[int, RobotSpec]:
        return self._sup.robots

    def now(self) -> float:
        return self._sup.now()

    def link(self, robot_id: int) -> LinkState | None:
        return self._sup._links.get(robot_id)

    def safety_reason(self, robot_id: int) -> str | None:
        return self._sup.safety_reason(robot_id)

    def request_plan(self, robot_id: int, goal: tuple[float, float], callback: Callable[[PlanResult], None]) -> None:
        self._sup._request_plan(robot_id, goal, callback)

    def send_motion(self, task: object, robot_id: int, primitive: Primitive, steps: int, world: World | None) -> int:
        return self._sup.send_motion(task, robot_id, primitive, steps, world)

    def stop_robot(self, robot_id: int) -> None:
        self._sup.stop_robot(robot_id)

    def publish_path(self, robot_id: int, points: list[tuple[float, float]]) -> None:
        self._sup.ports.publish_path(robot_id, points)

    def publish_task(self, state: TaskStateData) -> None:
        self._sup._publish_task(state)

    def hold(self, robot_id: int, task: object) -> None:
        self._sup._holds[robot_id] = task

    def unhold(self, robot_id: int, task: object) -> None:
        if self._sup._holds.get(robot_id) is task:
            del self._sup._holds[robot_id]

    def holder(self, robot_id: int) -> str | None:
        case = self._sup._holds.get(robot_id)
        return case.task_id if case is not None else None

    def walk_of(self, robot_id: int) -> WalkView | None:
        return self._sup._walk_of(robot_id)

    def moving(self, robot_id: int) -> bool:
        drv = self._sup.driver(robot_id)
        return drv is not None and not drv.final and drv.moving(robot_id)

    def driven(self, robot_id: int) -> bool:
        drv = self._sup.driver(robot_id)
        return drv is not None and not drv.final

    def start_child(self, parent: object, net: str, robot_ids: list[int], params: dict[str, object],
                    **options: object) -> NetTask:
        return self._sup._start_child(parent, net, robot_ids, params, options)


class Supervisor:
    """Runs task cases for the robots of the robots YAML.

    Every task is a case of a task net (:class:`.net_tasks.NetTask`): the
    built-in ones (``nets``) and users' (``plans``). The tasks see the
    supervisor only through :attr:`context`; the state here is private, and
    what the shell reads (``world``, ``links``, ``tasks``, ``keepalives``, ...)
    are read-only views.
    """

    def __init__(
        self,
        config: SupervisorConfig,
        robots: dict[int, RobotSpec],
        nets: dict[str, PlanNet],
        ports: Ports,
        arena: tuple[float, float] = ArenaConfig().size,
        monotonic: Callable[[], float] = time.monotonic,
        plans: dict[str, PlanNet] | None = None,
    ) -> None:
        self.config = config
        self._robots = dict(robots)
        self._nets = dict(nets)
        self.plans: dict[str, PlanNet] = dict(plans or {})  # users' task nets by name (checked)
        self._loaded: set[str] = set()  # names of the nets /smart/load_task loaded
        self._listeners: list[Callable[[TaskStateData], None]] = []
        self.ports = ports
        self.arena = arena
        self.mono = monotonic
        self._world: World | None = None
        self._links: dict[int, LinkState] = {}
        self._last_visible: dict[int, float] = {}  # monotonic time each robot was last seen
        self._holds: dict[int, NetTask] = {}  # robot id → the collision case holding it
        self._tasks: dict[str, NetTask] = {}  # live cases by id
        self._finished: dict[str, NetTask] = {}  # the last ended cases by id (bounded)
        self._drivers: dict[int, NetTask] = {}
        self._owners: dict[int, NetTask] = {}
        self._sequence = dict.fromkeys(self._robots, 0)
        self._keepalives = KeepAlives()  # robot id → its walking command still playing
        self._ids = itertools.count(1)
        self._collisions = CollisionMonitor()
        self._running = False
        self._run_now: float | None = None  # the clock during a run (now)
        self._again = False
        self._latency = LatencyStats()
        self._events = SystemEvents()
        self.context = _Context(self)
        self.system = SystemTask(self.context, 'system', self._nets['example1'])
        self._tasks['system'] = self.system
        self.system.case.on_end(lambda _c: self._task_ended(self.system))

    # ------------------------------------------------------------- read-only views
    @property
    def world(self) -> World | None:
        return self._world

    @property
    def robots(self) -> Mapping[int, RobotSpec]:
        return MappingProxyType(self._robots)

    @property
    def nets(self) -> Mapping[str, PlanNet]:
        """The built-in task nets by name."""
        return MappingProxyType(self._nets)

    @property
    def links(self) -> Mapping[int, LinkState]:
        return MappingProxyType(self._links)

    @property
    def tasks(self) -> Mapping[str, NetTask]:
        """The live cases by id."""
        return MappingProxyType(self._tasks)

    @property
    def holds(self) -> Mapping[int, NetTask]:
        return MappingProxyType(self._holds)

    @property
    def keepalives(self) -> Mapping[int, object]:
        """Robot id → its walking command still being republished."""
        return MappingProxyType(self._keepalives)

    # ------------------------------------------------------------- plumbing
    def now(self) -> float:
        # One instant for a whole run: every case reads the clock many times a step (rclpy's
        # Clock.now was a tenth of the supervisor's time at 40 robots).
        return self._run_now if self._run_now is not None else self.ports.now()

    def _new_id(self, kind: str) -> str:
        return f'{kind}-{next(self._ids)}'

    def _publish_task(self, state: TaskStateData) -> None:
        self.ports.publish_task(state)
        for cb in list(self._listeners):
            cb(state)

    def add_case_listener(self, callback: Callable[[TaskStateData], None]) -> None:
        """Call ``callback(state)`` on every change of every case (marking, state, message, reason)."""
        self._listeners.append(callback)

    def remove_case_listener(self, callback: Callable[[TaskStateData], None]) -> None:
        if callback in self._listeners:
            self._listeners.remove(callback)

    def link_connected(self, robot_id: int) -> bool:
        link = self._links.get(robot_id)
        return link is not None and link.connected

    def _request_plan(self, robot_id: int, goal: tuple[float, float], callback: Callable[[PlanResult], None]) -> None:
        self._events.plan_requested += 1

        def done(result: PlanResult) -> None:
            self._events.plan_answered += 1
            callback(result)
            self.run()

        self.ports.request_plan(robot_id, goal, done)

    def driver(self, robot_id: int) -> NetTask | None:
        """The live case allowed to send motion for ``robot_id``, if any."""
        return self._drivers.get(robot_id)

    def _walk_of(self, robot_id: int) -> WalkView | None:
        drv = self._drivers.get(robot_id)
        if drv is None or drv.final:
            return None
        return drv.walker_of(robot_id)

    def send_motion(self, task: object, robot_id: int, primitive: Primitive, steps: int, world: World | None) -> int:
        """Publish a motion for ``robot_id`` on behalf of ``task``; return its sequence (0 if refused)."""
        if robot_id not in self._robots or self._drivers.get(robot_id) is not task:
            return 0
        self._sequence[robot_id] += 1
        seq = self._sequence[robot_id]
        m = Motion(robot_id, Primitive(primitive), int(steps), seq, world.stamp if world else 0.0,
                   world.received if world else 0.0, world.frame_number if world else 0)
        self.ports.publish_motion(m)
        if world is not None and world.received:
            self._latency.add(self.mono() - world.received, self.now() - world.stamp)
        if primitive != Primitive.STOP:
            self._events.motion += 1
        self._keepalives.arm(task, m, self.config.keepalive_period,
                             self._robots[robot_id].cycle_time * m.steps + self.config.step_timeout, self.mono())
        return seq

    def stop_robot(self, robot_id: int) -> None:
        """Publish STOP for a robot of the robots YAML (never for another id)."""
        if robot_id not in self._robots:
            return
        self._keepalives.pop(robot_id, None)
        self._sequence[robot_id] += 1
        self.ports.publish_motion(Motion(robot_id, Primitive.STOP, 0, self._sequence[robot_id]))

    def safety_reason(self, robot_id: int) -> str | None:
        """Why motion for ``robot_id`` must pause now ('world stale', 'robot not visible', 'link down'), or None."""
        w = self._world
        if w is None or w.stale or self.mono() - w.received > self.config.world_timeout:
            return 'world stale'
        r = w.robots.get(robot_id)
        if r is None or not r.visible:
            seen = self._last_visible.get(robot_id)
            if seen is None or self.mono() - seen > self.config.invisible_grace or r is None:
                return 'robot not visible'
        link = self._links.get(robot_id)
        if link is None or not link.connected:
            return 'link down'
        return None

    # ------------------------------------------------------------- events
    def on_world(self, world: World) -> None:
        """A new WorldState (decisions use only the newest)."""
        if self._world is not None and world.stamp < self._world.stamp:
            return  # an older frame overtook: ignore it
        if world.received == 0.0:
            world = World(world.stamp, world.robots, world.obstacles, world.stale, world.arena_length,
                          world.arena_width, world.frame_number, self.mono())
        new_frame = self._world is None or world.frame_number != self._world.frame_number
        self._world = world
        if not world.stale:
            for rid, r in world.robots.items():
                if r.visible:
                    self._last_visible[rid] = world.received
        if new_frame and not world.stale:
            self._events.new_frame()
        self._collision_monitor()
        self.run()

    def on_link(self, link: LinkState) -> None:
        if link.robot_id not in self._robots:
            return
        prev = self._links.get(link.robot_id)
        self._links[link.robot_id] = link
        # Number on above what the bridge last played: after a supervisor restart its latched RobotLink
        # still shows the old supervisor's sequence, and a new command numbered from 1 would look played
        # (free ride ends DONE while the robot walks on) or, within max_silence, like a late keep-alive.
        self._sequence[link.robot_id] = max(self._sequence[link.robot_id], link.sequence)
        self._keepalives.on_link(link)
        if prev is not None and _same_move(prev, link):
            return  # only the bridge's counters changed: nothing a case reads (stepping every case is not free)
        self.run()

    def on_timer(self) -> None:
        """Periodic (10 Hz): timeouts, staleness, keep-alives."""
        self.run()
        self._keepalives.tick(self.mono(), self.config.keepalive_period, self.ports.publish_motion)

    def run(self) -> None:
        """Step every live case until none fires (re-entrant calls are folded in)."""
        if self._running:
            self._again = True
            return
        self._running = True
        self._run_now = self.ports.now()
        try:
            for _ in range(20):
                self._again = False
                fired = 0
                for task in list(self._tasks.values()):
                    if not task.final and task is not self.system:
                        fired += task.step()
                fired += self.system.step()
                if not fired and not self._again:
                    break
        finally:
            self._running = False
            self._run_now = None

    # ------------------------------------------------------------- cases
    def _launch(self, plan: PlanNet, robot_ids: list[int], params: dict[str, object], *, owner: bool = True,
                parent: NetTask | None = None, options: dict | None = None) -> NetTask:
        """Start a case of ``plan`` (roles bound to ``robot_ids`` in order): it drives the robots of the roles
        its own actions walk (the others are driven by its children), and owns all of them unless a child."""
        roles = dict(zip(plan.roles, robot_ids, strict=True))
        kind = plan.name
        task = NetTask(self.context, self._new_id(kind), plan, roles, params, parent=parent, options=options)
        self._tasks[task.task_id] = task
        for role in driven_roles(plan):
            self._drivers[roles[role]] = task
        if owner:
            for rid in robot_ids:
                self._owners[rid] = task
        if parent is not None:
            parent.children.append(task)
        task.case.on_end(lambda _c: self._task_ended(task))
        task.case.publish()
        return task

    def _task_ended(self, task: NetTask) -> None:
        self._tasks.pop(task.task_id, None)
        self._finished[task.task_id] = task
        while len(self._finished) > 200:
            self._finished.pop(next(iter(self._finished)))
        for table in (self._drivers, self._owners):
            for rid in [r for r, t in table.items() if t is task]:
                del table[rid]
        self._keepalives.forget_owner(task)

    def _start_child(self, parent: NetTask, net: str, robot_ids: list[int], params: dict[str, object],
                     options: dict) -> NetTask:
        """A case of a built-in net on behalf of ``parent`` (a net's goto, ride or clear_path; clear_path's walks)."""
        child = self._launch(self._nets[net], robot_ids, params, owner=False, parent=parent, options=options)
        self._again = True
        return child

    def _preempt(self, robot_ids: list[int], reason: str, code: Reason = Reason.PREEMPTED) -> None:
        for rid in robot_ids:
            top = self._owners.get(rid)
            if top is not None and not top.final:
                top.cancel(reason, code)
            drv = self._drivers.get(rid)
            if drv is not None and not drv.final:
                root = drv
                while root.parent is not None:
                    root = root.parent
                root.cancel(reason, code)

    def _check_robot(self, robot_id: int, need_visible: bool = True) -> Reply | None:
        """Why ``robot_id`` cannot take a request now (a refusal), or None."""
        if robot_id not in self._robots:
            return _refuse(Reason.UNKNOWN_ROBOT,
                           f'unknown robot {robot_id} (robots: {", ".join(map(str, sorted(self._robots)))})')
        reason = self.safety_reason(robot_id)
        if reason == 'link down':
            return _refuse(Reason.LINK_DOWN, f'link down: robot {robot_id}')
        if need_visible and reason == 'world stale':
            code = Reason.NOT_READY if self._world is None else Reason.WORLD_STALE
            return _refuse(code, 'robot not visible: world stale' + (' (no world yet)' if self._world is None else ''))
        if need_visible and reason is not None:
            return _refuse(Reason.NOT_VISIBLE, f'{reason}: robot {robot_id}')
        return None

    def _check_goal(self, robot_id: int, x: float, y: float) -> Reply | None:
        """Why the goal is refused for ``robot_id`` (outside the arena, in an obstacle), or None."""
        L, W = self.arena
        if self._world is not None:
            L, W = self._world.arena_length or L, self._world.arena_width or W
        if not (math.isfinite(x) and math.isfinite(y)):
            return _refuse(Reason.BAD_ARGUMENT, f'goal not finite: ({x}, {y})')
        if not geometry.inside_arena((x, y), L, W):
            return _refuse(Reason.OUT_OF_ARENA,
                           f'goal outside the arena: ({shown(x, 3)}, {shown(y, 3)}) '
                           f'not in [0, {L:.2f}] x [0, {W:.2f}] m')
        margin = self.config.goal_obstacle_margin
        if margin < 0.0:
            margin = self._robots[robot_id].footprint_radius
        ob = geometry.obstacle_at((x, y), self._world.obstacles if self._world else (), margin)
        if ob is not None:
            return _refuse(Reason.GOAL_IN_OBSTACLE,
                           f'goal inside an obstacle: ({x:.3f}, {y:.3f}) is within {margin:.2f} m of obstacle '
                           f'{ob.id} at ({ob.x:.2f}, {ob.y:.2f})')
        return None

    # ------------------------------------------------------------- services
    def move_to(self, robot_id: int, x: float, y: float, reply: Callable[[Reply], None]) -> None:
        """Plan, and when there is a path preempt the robot's case and walk it there; ``reply`` once."""
        why = self._check_robot(robot_id) or self._check_goal(robot_id, x, y)
        if why:
            reply(why)
            return

        def planned(result: PlanResult) -> None:
            if not result.success:
                reply(_refuse(Reason.NO_PATH, f'no path: {result.message}') if result.answered else
                      _refuse(Reason.NOT_READY, f'no plan: {result.message}'))
                return
            why = self._check_robot(robot_id)
            if why:
                reply(why)
                return
            self._preempt([robot_id], f'preempted by move_to ({x:.2f}, {y:.2f})')
            # The goto net's first plan() takes this answer instead of asking again.
            task = self._launch(self._nets['goto'], [robot_id], {'goal': (x, y)}, options={'initial_plan': result})
            reply(Reply(True, f'robot {robot_id} to ({x:.2f}, {y:.2f}): path {result.length:.2f} m', task.task_id))

        self._request_plan(robot_id, (x, y), planned)

    def stop(self, robot_id: int) -> Reply:
        """Stop one robot (0 = all) now and cancel its cases (CANCELLED)."""
        if robot_id != 0 and robot_id not in self._robots:
            return _refuse(Reason.UNKNOWN_ROBOT, f'unknown robot {robot_id}')
        ids = sorted(self._robots) if robot_id == 0 else [robot_id]
        self._preempt(ids, 'stopped', Reason.CANCELLED)
        for case in list(self._holds.values()):
            if not case.final and set(case.robot_ids) & set(ids):
                case.cancel('stopped')
        for rid in ids:
            self.stop_robot(rid)
        self.run()
        return Reply(True, f'stopped robot{"s" if len(ids) > 1 else ""} {", ".join(map(str, ids))}')

    def cancel(self, task_id: str, message: str = 'cancelled') -> Reply:
        """Cancel one live case by id (CANCELLED; its children too) and stop the robots it drove."""
        task = self._tasks.get(task_id)
        if task is None or task is self.system:
            return _refuse(Reason.UNKNOWN_TASK, f'no live case {task_id!r}')
        while task.parent is not None:
            task = task.parent
        robots = list(task.robot_ids)
        task.cancel(message, Reason.CANCELLED)
        for rid in robots:
            if rid in self._robots and self._drivers.get(rid) is None:
                self.stop_robot(rid)
        self.run()
        return Reply(True, f'cancelled {task.task_id}', task.task_id)

    def case_state(self, task_id: str) -> TaskStateData | None:
        """The last published state of a live or recently ended case (None if unknown)."""
        task = self._tasks.get(task_id) or self._finished.get(task_id)
        if task is None:
            return None
        c = task.case
        return TaskStateData(c.task_id, c.net.name, list(c.robot_ids), dict(c.marking), c.last_transition, c.state,
                             c.message, self.now(), reason=int(c.reason))

    def free_ride(self, robot_id: int, primitive: int, steps: int) -> Reply:
        """Play one basic move ``steps`` times (preempts the robot's case)."""
        if robot_id not in self._robots:
            return _refuse(Reason.UNKNOWN_ROBOT, f'unknown robot {robot_id}')
        try:
            prim = Primitive(primitive)
        except ValueError:
            return _refuse(Reason.BAD_ARGUMENT, f'parameter out of range: primitive {primitive} (0-4)')
        if prim is Primitive.STOP:
            r = self.stop(robot_id)
            return Reply(r.accepted, r.message, reason=r.reason)
        if not 1 <= steps <= 255:
            return _refuse(Reason.BAD_ARGUMENT, f'parameter out of range: steps {steps} (1-255)')
        if not self.link_connected(robot_id):
            return _refuse(Reason.LINK_DOWN, f'link down: robot {robot_id}')
        self._preempt([robot_id], f'preempted by free_ride {prim.name}')
        task = self._launch(self._nets['free_ride'], [robot_id],
                            {'direction': PRIMITIVE_DIRECTIONS[prim], 'steps': int(steps)})
        self.run()
        return Reply(True, f'robot {robot_id}: {prim.name} x{steps}', task.task_id)

    def task_names(self) -> list[str]:
        """Every task /smart/run_task starts: the runnable built-ins, then the loaded users' nets."""
        return [*RUNNABLE, *sorted(self.plans)]

    def run_task(self, name: str, robot_ids: list[int], x: float, y: float,
                 parameters: list[str] | None = None) -> Reply:
        """Start a task by net name: a built-in (``clear_path`` [A, B] A's goal; ``goto`` [robot] goal) or a
        loaded user's net (roles bound to ``robot_ids`` in order, ``parameters`` as ``name=value``; a
        declared ``goal`` point not given is (x, y)). Both go the same way."""
        if name in self.plans:
            plan = self.plans[name]
        elif name in RUNNABLE:
            plan = self._nets[name]
        else:
            return _refuse(Reason.UNKNOWN_TASK, f'unknown task {shown(name)} (tasks: {", ".join(self.task_names())})')
        return self._run_plan(plan, list(robot_ids), x, y, list(parameters or []))

    def _run_plan(self, plan: PlanNet, robot_ids: list[int], x: float, y: float, parameters: list[str]) -> Reply:
        if len(robot_ids) != len(plan.roles) or len(set(robot_ids)) != len(robot_ids):
            return _refuse(Reason.BAD_ARGUMENT, f'task {plan.name} binds roles {", ".join(plan.roles) or "(none)"}: '
                                                f'needs {len(plan.roles)} different robot ids, got {robot_ids}')
        try:
            given = parse_assignments(parameters)
            if 'goal' in plan.params and 'goal' not in given and plan.params['goal'].type == 'point':
                if not (math.isfinite(x) and math.isfinite(y)):
                    return _refuse(Reason.BAD_ARGUMENT, f'goal not finite: ({x}, {y})')
                given['goal'] = f'{x!r},{y!r}'
            values = bind_parameters(plan, given)
        except PlanError as err:
            return _refuse(Reason.BAD_ARGUMENT, f'task {plan.name}: {err}')
        for rid in robot_ids:
            why = self._check_robot(rid)
            if why:
                return why
        for key, spec in plan.params.items():
            pts = [values[key]] if spec.type == 'point' else list(values[key]) if spec.type == 'points' else []
            for px, py in pts:
                why = self._check_goal(robot_ids[0], px, py) if robot_ids else None
                if why:
                    return why if plan.name in TASK_CLASSES else Reply(False, f'${key}: {why.message}',
                                                                       reason=why.reason)
        self._preempt(robot_ids, f'preempted by task {plan.name}')
        task = self._launch(plan, robot_ids, values)
        self.run()
        binding = ', '.join(f'{r}={rid}' for r, rid in task.roles.items())
        if plan.name in TASK_CLASSES:
            return Reply(True, f'task {plan.name} for robots {", ".join(map(str, robot_ids))}', task.task_id)
        return Reply(True, f'task {plan.name} ({binding or "no roles"})', task.task_id)

    def load_task(self, pnml: str = '', path: str = '') -> Reply:
        """Check a user's task net (PNML text, or a file) and load it under its name; a refused net changes
        nothing. The reply's message is the verdict (element id and reason, the counterexample if unsound)."""
        if bool(pnml) == bool(path):
            return _refuse(Reason.BAD_ARGUMENT, 'give either the PNML text or a path')
        try:
            plan = check_plan(pnml if pnml else Path(path))
        except PlanError as err:
            return _refuse(Reason.INVALID_NET, f'refused: {err}')
        if plan.name in TASK_CLASSES:
            return _refuse(Reason.BAD_ARGUMENT, f'refused: the name {plan.name!r} is a built-in task; rename the net')
        running = [t.task_id for t in self._tasks.values() if t.plan.name == plan.name]
        if running:
            return _refuse(Reason.BUSY, f'refused: task {plan.name} has running cases ({", ".join(running)}); '
                                        'stop them before replacing the net')
        replaced = plan.name in self.plans
        self.plans[plan.name] = plan
        self._loaded.add(plan.name)
        return Reply(True, f'{"replaced" if replaced else "loaded"} {plan.summary}', name=plan.name)

    def net_listing(self) -> list[NetListing]:
        """Every loaded task net (built-in first, then users' by name) with where it came from and its PNML."""
        examples = default_examples_dir().resolve()
        out = [NetListing(name, 'built-in', plan.summary, plan.pnml) for name, plan in self._nets.items()]
        for name in sorted(self.plans):
            plan = self.plans[name]
            if name in self._loaded:
                origin = 'loaded'
            elif plan.path and Path(plan.path).resolve().parent == examples:
                origin = 'example'
            else:
                origin = 'task_dir'
            out.append(NetListing(name, origin, plan.summary, plan.pnml))
        return out

    def shutdown(self) -> None:
        """Stop every robot, cancel the cases and end the system case."""
        self.stop(0)
        self._events.stopping = True
        self.system.step()

    # ------------------------------------------------------------- collisions
    def _collision_monitor(self) -> None:
        w = self._world
        if w is None:
            return

        def closing(a: int, b: int) -> bool:
            walk, other = self._walk_of(a), w.robots[b].pose
            return walk is not None and walk.heading_towards(other.x, other.y)

        for high, low in self._collisions.scan(w, self._robots, self.config.collision_distance,
                                               self.config.release_distance, lambda r: r in self._holds, closing):
            self._launch(self._nets['collision'], [high, low], {}, owner=False)

    # ------------------------------------------------------------- stats
    def latency_stats(self, capture: bool = False) -> tuple[int, float, float]:
        """(count, median, p95) of the decision latencies so far (from capture with ``capture``), seconds."""
        return self._latency.stats(capture)

    @property
    def latencies(self) -> list[float]:
        return list(self._latency.decision)

    @property
    def keepalives_sent(self) -> int:
        return self._keepalives.sent


def _same_move(a: LinkState, b: LinkState) -> bool:
    """Whether two RobotLink states of a robot show the same link and move (their stamps may differ)."""
    return (a.connected, a.sequence, a.primitive, a.steps_done, a.steps_total, a.busy) == (
        b.connected, b.sequence, b.primitive, b.steps_done, b.steps_total, b.busy)
