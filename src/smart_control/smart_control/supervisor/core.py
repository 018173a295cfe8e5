"""The supervisor: requests → task cases, world and link events → firings, the collision monitor.

Single-threaded by design: the node calls every method from its executor
thread. Nothing here blocks; the planner is reached through
``ports.request_plan(robot_id, goal, callback)``, whose callback the node
calls when the answer arrives (``call_async`` done callback).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import itertools
import math
from pathlib import Path
import time
from typing import Protocol

from smart_common.arena import ArenaConfig
from smart_common.paths import data_dir
from smart_common.reasons import Reason

from . import geometry
from .cases import TaskNet, load_task_net
from .config import RobotSpec, SupervisorConfig
from .exceptions import NetLoadError
from .model import LinkState, Motion, PlanResult, Primitive, TaskStateData, World
from .monitors import CollisionMonitor, KeepAlives, LatencyStats
from .net_tasks import NetTask
from .plan_language import PlanError, PlanNet, bind_parameters, check_plan, parse_assignments
from .tasks import ClearPathTask, CollisionTask, FreeRideTask, GotoTask, SystemTask, Task

#: Task kinds and the net each runs in (net name → class).
TASK_CLASSES: dict[str, type[Task]] = {
    'goto': GotoTask,
    'free_ride': FreeRideTask,
    'collision': CollisionTask,
    'clear_path': ClearPathTask,
    'example1': SystemTask,
}


#: Tasks /smart/run_task may start (the rest start through their own service or by the supervisor).
RUNNABLE = ('clear_path', 'goto')


def default_nets_dir() -> Path:
    """The shipped task nets: smart_control's ``nets/`` data folder (source tree, else share/)."""
    return data_dir('smart_control', 'nets')


def load_nets(nets_dir: Path | str) -> dict[str, TaskNet]:
    """Load and check every task net the supervisor binds (refusing any unsound or unbound one)."""
    nets = {}
    for name, cls in TASK_CLASSES.items():
        path = Path(nets_dir) / f'{name}.pnml'
        if not path.exists():
            raise NetLoadError(f'{path}: task net missing')
        nets[name] = load_task_net(path, cls.handler_names())
    return nets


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


class Supervisor:
    """Runs task cases for the robots of the robots YAML."""

    def __init__(
        self,
        config: SupervisorConfig,
        robots: dict[int, RobotSpec],
        nets: dict[str, TaskNet],
        ports: Ports,
        arena: tuple[float, float] = ArenaConfig().size,
        monotonic: Callable[[], float] = time.monotonic,
        plans: dict[str, PlanNet] | None = None,
    ) -> None:
        self.config = config
        self.robots = dict(robots)
        self.nets = nets
        self.plans: dict[str, PlanNet] = dict(plans or {})  # users' task nets by name (checked)
        self._listeners: list[Callable[[TaskStateData], None]] = []
        self.ports = ports
        self.arena = arena
        self.mono = monotonic
        self.world: World | None = None
        self.links: dict[int, LinkState] = {}
        self.last_visible: dict[int, float] = {}  # monotonic time each robot was last seen
        self.holds: dict[int, CollisionTask] = {}
        self.tasks: dict[str, Task] = {}  # live cases by id
        self.finished: dict[str, Task] = {}  # the last ended cases by id (bounded)
        self._drivers: dict[int, Task] = {}
        self._owners: dict[int, Task] = {}
        self._sequence = dict.fromkeys(self.robots, 0)
        self.keepalives = KeepAlives()  # robot id → its walking command still playing
        self._ids = itertools.count(1)
        self.collisions = CollisionMonitor()
        self._running = False
        self._again = False
        self.latency = LatencyStats()
        self.system = SystemTask(self, 'system')
        self.tasks['system'] = self.system

    # ------------------------------------------------------------- plumbing
    def now(self) -> float:
        return self.ports.now()

    def new_id(self, kind: str) -> str:
        return f'{kind}-{next(self._ids)}'

    def publish_task(self, state: TaskStateData) -> None:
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
        link = self.links.get(robot_id)
        return link is not None and link.connected

    def publish_path(self, robot_id: int, points: list[tuple[float, float]]) -> None:
        self.ports.publish_path(robot_id, points)

    def request_plan(self, robot_id: int, goal: tuple[float, float], callback: Callable[[PlanResult], None]) -> None:
        self.system.plans_requested += 1

        def done(result: PlanResult) -> None:
            self.system.plans_answered += 1
            callback(result)
            self.run()

        self.ports.request_plan(robot_id, goal, done)

    def driver(self, robot_id: int) -> Task | None:
        """The live case allowed to send motion for ``robot_id``, if any."""
        return self._drivers.get(robot_id)

    def send_motion(self, task: Task, robot_id: int, primitive: Primitive, steps: int, world: World | None) -> int:
        """Publish a motion for ``robot_id`` on behalf of ``task``; return its sequence (0 if refused)."""
        if robot_id not in self.robots or self._drivers.get(robot_id) is not task:
            return 0
        self._sequence[robot_id] += 1
        seq = self._sequence[robot_id]
        m = Motion(robot_id, Primitive(primitive), int(steps), seq, world.stamp if world else 0.0,
                   world.received if world else 0.0, world.frame_number if world else 0)
        self.ports.publish_motion(m)
        if world is not None and world.received:
            self.latency.add(self.mono() - world.received, self.now() - world.stamp)
        if primitive != Primitive.STOP:
            self.system.motions += 1
        self.keepalives.arm(task, m, self.config.keepalive_period,
                            self.robots[robot_id].cycle_time * m.steps + self.config.step_timeout, self.mono())
        return seq

    def stop_robot(self, robot_id: int) -> None:
        """Publish STOP for a robot of the robots YAML (never for another id)."""
        if robot_id not in self.robots:
            return
        self.keepalives.pop(robot_id, None)
        self._sequence[robot_id] += 1
        self.ports.publish_motion(Motion(robot_id, Primitive.STOP, 0, self._sequence[robot_id]))

    def hold(self, robot_id: int, case: CollisionTask) -> None:
        self.holds[robot_id] = case

    def unhold(self, robot_id: int, case: CollisionTask) -> None:
        if self.holds.get(robot_id) is case:
            del self.holds[robot_id]

    def safety_reason(self, robot_id: int) -> str | None:
        """Why motion for ``robot_id`` must pause now ('world stale', 'robot not visible', 'link down'), or None."""
        w = self.world
        if w is None or w.stale or self.mono() - w.received > self.config.world_timeout:
            return 'world stale'
        r = w.robots.get(robot_id)
        if r is None or not r.visible:
            seen = self.last_visible.get(robot_id)
            if seen is None or self.mono() - seen > self.config.invisible_grace or r is None:
                return 'robot not visible'
        link = self.links.get(robot_id)
        if link is None or not link.connected:
            return 'link down'
        return None

    # ------------------------------------------------------------- events
    def on_world(self, world: World) -> None:
        """A new WorldState (decisions use only the newest)."""
        if self.world is not None and world.stamp < self.world.stamp:
            return  # an older frame overtook: ignore it
        if world.received == 0.0:
            world = World(world.stamp, world.robots, world.obstacles, world.stale, world.arena_length,
                          world.arena_width, world.frame_number, self.mono())
        new_frame = self.world is None or world.frame_number != self.world.frame_number
        self.world = world
        if not world.stale:
            for rid, r in world.robots.items():
                if r.visible:
                    self.last_visible[rid] = world.received
        if new_frame and not world.stale:
            self.system.frame()
        self._collision_monitor()
        self.run()

    def on_link(self, link: LinkState) -> None:
        if link.robot_id not in self.robots:
            return
        self.links[link.robot_id] = link
        # Number on above what the bridge last played: after a supervisor restart its latched RobotLink
        # still shows the old supervisor's sequence, and a new command numbered from 1 would look played
        # (free ride ends DONE while the robot walks on) or, within max_silence, like a late keep-alive.
        self._sequence[link.robot_id] = max(self._sequence[link.robot_id], link.sequence)
        self.keepalives.on_link(link)
        self.run()

    def on_timer(self) -> None:
        """Periodic (10 Hz): timeouts, staleness, keep-alives."""
        self.run()
        self.keepalives.tick(self.mono(), self.config.keepalive_period, self.ports.publish_motion)

    def run(self) -> None:
        """Step every live case until none fires (re-entrant calls are folded in)."""
        if self._running:
            self._again = True
            return
        self._running = True
        try:
            for _ in range(20):
                self._again = False
                fired = 0
                for task in list(self.tasks.values()):
                    if not task.final and task is not self.system:
                        fired += task.step()
                fired += self.system.step()
                if not fired and not self._again:
                    break
        finally:
            self._running = False

    # ------------------------------------------------------------- cases
    def _register(self, task: Task, drives: list[int], owner: bool = True) -> None:
        self.tasks[task.task_id] = task
        for rid in drives:
            self._drivers[rid] = task
            if owner:
                self._owners[rid] = task

    def task_ended(self, task: Task) -> None:
        self.tasks.pop(task.task_id, None)
        self.finished[task.task_id] = task
        while len(self.finished) > 200:
            self.finished.pop(next(iter(self.finished)))
        for table in (self._drivers, self._owners):
            for rid in [r for r, t in table.items() if t is task]:
                del table[rid]
        self.keepalives.forget_owner(task)

    def start_child(self, parent: Task, robot_id: int, goal: tuple[float, float], **kw) -> GotoTask:
        """Start a goto case for ``robot_id`` on behalf of ``parent`` (clear_path's walks, a net's goto)."""
        return self._adopt(parent, GotoTask(self, self.new_id('goto'), robot_id, goal, parent=parent, **kw),
                           [robot_id])

    def start_free_ride_child(self, parent: Task, robot_id: int, primitive: Primitive, steps: int) -> FreeRideTask:
        """Start a free-ride case for ``robot_id`` on behalf of ``parent`` (a net's ride)."""
        return self._adopt(parent, FreeRideTask(self, self.new_id('free_ride'), robot_id, primitive, steps),
                           [robot_id])

    def start_clear_path_child(self, parent: Task, a: int, b: int, goal: tuple[float, float]) -> ClearPathTask:
        """Start a clear_path case (B clears A's way to ``goal``) on behalf of ``parent`` (a net's clear_path)."""
        return self._adopt(parent, ClearPathTask(self, self.new_id('clear_path'), a, b, goal), [])

    def _adopt(self, parent: Task, child, drives: list[int]):
        child.parent = parent
        parent.children.append(child)
        self._register(child, drives, owner=False)
        child.case.publish()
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
        if robot_id not in self.robots:
            return _refuse(Reason.UNKNOWN_ROBOT,
                           f'unknown robot {robot_id} (robots: {", ".join(map(str, sorted(self.robots)))})')
        reason = self.safety_reason(robot_id)
        if reason == 'link down':
            return _refuse(Reason.LINK_DOWN, f'link down: robot {robot_id}')
        if need_visible and reason == 'world stale':
            code = Reason.NOT_READY if self.world is None else Reason.WORLD_STALE
            return _refuse(code, 'robot not visible: world stale' + (' (no world yet)' if self.world is None else ''))
        if need_visible and reason is not None:
            return _refuse(Reason.NOT_VISIBLE, f'{reason}: robot {robot_id}')
        return None

    def _check_goal(self, robot_id: int, x: float, y: float) -> Reply | None:
        """Why the goal is refused for ``robot_id`` (outside the arena, in an obstacle), or None."""
        L, W = self.arena
        if self.world is not None:
            L, W = self.world.arena_length or L, self.world.arena_width or W
        if not (math.isfinite(x) and math.isfinite(y)):
            return _refuse(Reason.BAD_ARGUMENT, f'goal not finite: ({x}, {y})')
        if not geometry.inside_arena((x, y), L, W):
            return _refuse(Reason.OUT_OF_ARENA,
                           f'goal outside the arena: ({x:.3f}, {y:.3f}) not in [0, {L:.2f}] x [0, {W:.2f}] m')
        margin = self.config.goal_obstacle_margin
        if margin < 0.0:
            margin = self.robots[robot_id].footprint_radius
        ob = geometry.obstacle_at((x, y), self.world.obstacles if self.world else (), margin)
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
            task = GotoTask(self, self.new_id('goto'), robot_id, (x, y), initial_plan=result)
            self._register(task, [robot_id])
            task.case.publish()
            reply(Reply(True, f'robot {robot_id} to ({x:.2f}, {y:.2f}): path {result.length:.2f} m', task.task_id))

        self.request_plan(robot_id, (x, y), planned)

    def stop(self, robot_id: int) -> Reply:
        """Stop one robot (0 = all) now and cancel its cases (CANCELLED)."""
        if robot_id != 0 and robot_id not in self.robots:
            return _refuse(Reason.UNKNOWN_ROBOT, f'unknown robot {robot_id}')
        ids = sorted(self.robots) if robot_id == 0 else [robot_id]
        self._preempt(ids, 'stopped', Reason.CANCELLED)
        for case in list(self.holds.values()):
            if not case.final and (case.high in ids or case.low in ids):
                case.cancel('stopped')
        for rid in ids:
            self.stop_robot(rid)
        self.run()
        return Reply(True, f'stopped robot{"s" if len(ids) > 1 else ""} {", ".join(map(str, ids))}')

    def cancel(self, task_id: str, message: str = 'cancelled') -> Reply:
        """Cancel one live case by id (CANCELLED; its children too) and stop the robots it drove."""
        task = self.tasks.get(task_id)
        if task is None or task is self.system:
            return _refuse(Reason.UNKNOWN_TASK, f'no live case {task_id!r}')
        while task.parent is not None:
            task = task.parent
        robots = list(task.robot_ids)
        task.cancel(message, Reason.CANCELLED)
        for rid in robots:
            if rid in self.robots and self._drivers.get(rid) is None:
                self.stop_robot(rid)
        self.run()
        return Reply(True, f'cancelled {task.task_id}', task.task_id)

    def case_state(self, task_id: str) -> TaskStateData | None:
        """The last published state of a live or recently ended case (None if unknown)."""
        task = self.tasks.get(task_id) or self.finished.get(task_id)
        if task is None:
            return None
        c = task.case
        return TaskStateData(c.task_id, c.net.name, list(c.robot_ids), dict(c.marking), c.last_transition, c.state,
                             c.message, self.now(), reason=int(c.reason))

    def free_ride(self, robot_id: int, primitive: int, steps: int) -> Reply:
        """Play one basic move ``steps`` times (preempts the robot's case)."""
        if robot_id not in self.robots:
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
        task = FreeRideTask(self, self.new_id('free_ride'), robot_id, prim, steps)
        self._register(task, [robot_id])
        task.case.publish()
        self.run()
        return Reply(True, f'robot {robot_id}: {prim.name} x{steps}', task.task_id)

    def task_names(self) -> list[str]:
        """Every task /smart/run_task starts: the runnable built-ins, then the loaded users' nets."""
        return [*RUNNABLE, *sorted(self.plans)]

    def run_task(self, name: str, robot_ids: list[int], x: float, y: float,
                 parameters: list[str] | None = None) -> Reply:
        """Start a task by net name: a built-in (``clear_path`` [A, B] A's goal; ``goto`` [robot] goal) or a
        loaded user's net (roles bound to ``robot_ids`` in order, ``parameters`` as ``name=value``; a
        declared ``goal`` point not given is (x, y))."""
        if name in self.plans:
            return self._run_plan(self.plans[name], list(robot_ids), x, y, list(parameters or []))
        if name not in RUNNABLE:
            return _refuse(Reason.UNKNOWN_TASK, f'unknown task {name!r} (tasks: {", ".join(self.task_names())})')
        need = 2 if name == 'clear_path' else 1
        if len(robot_ids) != need or len(set(robot_ids)) != need:
            return _refuse(Reason.BAD_ARGUMENT, f'task {name} needs {need} different robot ids, got {list(robot_ids)}')
        for rid in robot_ids:
            why = self._check_robot(rid)
            if why:
                return why
        why = self._check_goal(robot_ids[0], x, y)
        if why:
            return why
        self._preempt(list(robot_ids), f'preempted by task {name}')
        if name == 'clear_path':
            task: Task = ClearPathTask(self, self.new_id('clear_path'), robot_ids[0], robot_ids[1], (x, y))
            self._register(task, [], owner=False)
            for rid in robot_ids:
                self._owners[rid] = task
        else:
            task = GotoTask(self, self.new_id('goto'), robot_ids[0], (x, y))
            self._register(task, robot_ids)
        task.case.publish()
        self.run()
        return Reply(True, f'task {name} for robots {", ".join(map(str, robot_ids))}', task.task_id)

    def _run_plan(self, plan: PlanNet, robot_ids: list[int], x: float, y: float, parameters: list[str]) -> Reply:
        if len(robot_ids) != len(plan.roles) or len(set(robot_ids)) != len(robot_ids):
            return _refuse(Reason.BAD_ARGUMENT, f'task {plan.name} binds roles {", ".join(plan.roles) or "(none)"}: '
                                                f'needs {len(plan.roles)} different robot ids, got {robot_ids}')
        try:
            given = parse_assignments(parameters)
            if 'goal' in plan.params and 'goal' not in given and plan.params['goal'].type == 'point':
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
                    return Reply(False, f'${key}: {why.message}', reason=why.reason)
        self._preempt(robot_ids, f'preempted by task {plan.name}')
        roles = dict(zip(plan.roles, robot_ids, strict=True))
        task = NetTask(self, self.new_id(plan.name), plan, roles, values)
        self._register(task, [], owner=False)
        for rid in robot_ids:
            self._owners[rid] = task
        task.case.publish()
        self.run()
        binding = ', '.join(f'{r}={rid}' for r, rid in roles.items())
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
        running = [t.task_id for t in self.tasks.values() if isinstance(t, NetTask) and t.plan.name == plan.name]
        if running:
            return _refuse(Reason.BUSY, f'refused: task {plan.name} has running cases ({", ".join(running)}); '
                                        'stop them before replacing the net')
        replaced = plan.name in self.plans
        self.plans[plan.name] = plan
        return Reply(True, f'{"replaced" if replaced else "loaded"} {plan.summary}', name=plan.name)

    def shutdown(self) -> None:
        """Stop every robot, cancel the cases and end the system case."""
        self.stop(0)
        self.system.stopping = True
        self.system.step()

    # ------------------------------------------------------------- collisions
    def _collision_monitor(self) -> None:
        w = self.world
        if w is None:
            return

        def closing(a: int, b: int) -> bool:
            drv, other = self._drivers.get(a), w.robots[b].pose
            return isinstance(drv, GotoTask) and drv.heading_towards(other.x, other.y)

        for high, low in self.collisions.scan(w, self.robots, self.config.collision_distance,
                                              self.config.release_distance, lambda r: r in self.holds, closing):
            case = CollisionTask(self, self.new_id('collision'), high, low)
            self._register(case, [], owner=False)
            case.case.publish()

    # ------------------------------------------------------------- stats
    def latency_stats(self, capture: bool = False) -> tuple[int, float, float]:
        """(count, median, p95) of the decision latencies so far (from capture with ``capture``), seconds."""
        return self.latency.stats(capture)

    @property
    def latencies(self) -> list[float]:
        return self.latency.decision

    @property
    def keepalives_sent(self) -> int:
        return self.keepalives.sent
