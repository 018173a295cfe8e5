"""The supervisor: requests → task cases, world and link events → firings, over the parts it is made of.

The parts, each with one job: :class:`.fleet.Fleet` (the robots as last
seen), :class:`.safety.Safety` (why a robot must not move, refusals, the
collision monitor), :class:`.dispatch.MotionDispatch` (commands out,
sequence numbers, keep-alives), :class:`.casebook.CaseBook` (the live cases
and who drives, owns and holds each robot) and :class:`.catalog.NetCatalog`
(the task nets and their origins). The cases see them only through a
:class:`.context.TaskContext` (:class:`_Context` here).

Single-threaded by design: the node calls every method from its executor
thread. Nothing here blocks; the planner is reached through
``ports.request_path(robot_id, goal, callback)``, whose callback the node
calls when the answer arrives (``call_async`` done callback).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
import time
from typing import Protocol

from smart_common.arena import ArenaConfig
from smart_common.reasons import Reason
from smart_common.records import LinkState, NetListing
from smart_common.text import shown

from .casebook import CaseBook
from .catalog import NetCatalog
from .config import RobotSpec, SupervisorConfig
from .context import WalkView
from .dispatch import MotionDispatch
from .fleet import Fleet
from .model import Motion, PathResult, Primitive, TaskStateData, World
from .net_tasks import NetTask
from .plan_language import PlanError, PlanNet, bind_parameters, parse_assignments
from .replies import Reply, refuse
from .safety import Safety, goal_not_finite
from .tasks import PRIMITIVE_DIRECTIONS, SystemEvents

__all__ = ['Ports', 'Reply', 'Supervisor']


class Ports(Protocol):
    """What the supervisor needs from its shell (the ROS node, or a test)."""

    def publish_motion(self, motion: Motion) -> None: ...
    def publish_path(self, robot_id: int, points: list[tuple[float, float]]) -> None: ...
    def publish_task(self, state: TaskStateData) -> None: ...
    def request_path(
        self, robot_id: int, goal: tuple[float, float], callback: Callable[[PathResult], None]
    ) -> None: ...
    def now(self) -> float: ...


class _Context:
    """The :class:`.context.TaskContext` the cases get: the parts' public readings and commands, nothing else."""

    def __init__(self, config: Callable[[], SupervisorConfig], fleet: Fleet, safety: Safety,
                 dispatch: MotionDispatch, cases: CaseBook, catalog: NetCatalog,
                 publish_path: Callable[[int, list[tuple[float, float]]], None]) -> None:
        self._config = config
        self._fleet = fleet
        self._safety = safety
        self._dispatch = dispatch
        self._cases = cases
        self._catalog = catalog
        self._publish_path = publish_path

    @property
    def config(self) -> SupervisorConfig:
        return self._config()

    @property
    def world(self) -> World | None:
        return self._fleet.world

    @property
    def events(self) -> SystemEvents:
        return self._cases.events

    @property
    def robots(self) -> Mapping[int, RobotSpec]:
        return self._fleet.robots

    def now(self) -> float:
        return self._cases.now()

    def link(self, robot_id: int) -> LinkState | None:
        return self._fleet.link(robot_id)

    def link_up(self, robot_id: int) -> bool:
        return self._fleet.link_up(robot_id)

    def safety_reason(self, robot_id: int) -> str | None:
        return self._safety.reason(robot_id)

    def request_path(self, robot_id: int, goal: tuple[float, float], callback: Callable[[PathResult], None]) -> None:
        self._cases.request_path(robot_id, goal, callback)

    def send_motion(self, task: object, robot_id: int, primitive: Primitive, steps: int, world: World | None) -> int:
        if not self._cases.drives(task, robot_id):
            return 0
        return self._dispatch.send(task, robot_id, primitive, steps, world)

    def stop_robot(self, robot_id: int) -> None:
        self._dispatch.stop(robot_id)

    def publish_path(self, robot_id: int, points: list[tuple[float, float]]) -> None:
        self._publish_path(robot_id, points)

    def publish_task(self, state: TaskStateData) -> None:
        self._cases.publish(state)

    def hold(self, robot_id: int, task: object) -> None:
        self._cases.hold(robot_id, task)

    def unhold(self, robot_id: int, task: object) -> None:
        self._cases.unhold(robot_id, task)

    def holder(self, robot_id: int) -> str | None:
        case = self._cases.holder(robot_id)
        return case.task_id if case is not None else None

    def walk_of(self, robot_id: int) -> WalkView | None:
        return self._cases.walk_of(robot_id)

    def moving(self, robot_id: int) -> bool:
        drv = self._cases.driver(robot_id)
        return drv is not None and drv.moving(robot_id)

    def driven(self, robot_id: int) -> bool:
        return self._cases.driver(robot_id) is not None

    def start_child(self, parent: object, net: str, robot_ids: list[int], params: dict[str, object],
                    **options: object) -> NetTask:
        return self._cases.start_child(parent, self._catalog.builtin[net], robot_ids, params, options)


class Supervisor:
    """Runs task cases for the robots of the robots YAML.

    Every task is a case of a task net (:class:`.net_tasks.NetTask`): the
    built-in ones and users' (``catalog``). The shell reads the parts
    (``fleet``, ``safety``, ``dispatch``, ``cases``, ``catalog``), whose
    tables are read-only views; ``config`` is replaced whole on a parameter
    change and every part reads the current one.
    """

    def __init__(
        self,
        config: SupervisorConfig,
        robots: Mapping[int, RobotSpec],
        catalog: NetCatalog,
        ports: Ports,
        arena: tuple[float, float] = ArenaConfig().size,
        monotonic: Callable[[], float] = time.monotonic,
    ) -> None:
        self.config = config
        self.ports = ports
        self.catalog = catalog
        self.fleet = Fleet(robots, arena, monotonic)
        self.safety = Safety(self.fleet, self._current_config, monotonic)
        self.cases = CaseBook(ports.publish_task, ports.request_path, ports.now, self._case_ended)
        self.dispatch = MotionDispatch(self.fleet.robots, ports.publish_motion, self._current_config, monotonic,
                                       self.cases.now, self._motion_sent)
        self.context = _Context(self._current_config, self.fleet, self.safety, self.dispatch, self.cases, catalog,
                                ports.publish_path)
        self.cases.begin(self.context, catalog.builtin['example1'])

    def _current_config(self) -> SupervisorConfig:
        return self.config

    def _case_ended(self, task: NetTask) -> None:
        self.dispatch.forget(task)

    def _motion_sent(self) -> None:
        self.cases.events.motion += 1

    # ------------------------------------------------------------- what the shell reads
    @property
    def world(self) -> World | None:
        return self.fleet.world

    @property
    def robots(self) -> Mapping[int, RobotSpec]:
        return self.fleet.robots

    @property
    def quiet(self) -> bool:
        """Nothing waits for a timeout: no case runs but the system case and no command is kept alive."""
        return self.cases.quiet and not self.dispatch.keepalives

    # ------------------------------------------------------------- events
    def on_world(self, world: World) -> None:
        """A new WorldState (decisions use only the newest)."""
        taken = self.fleet.take_world(world)
        if taken is None:
            return  # an older frame overtook: ignore it
        if taken[1]:
            self.cases.events.new_frame()
        for high, low in self.safety.collisions(self.cases.walk_of, self.cases.holds.__contains__,
                                                walking=not self.cases.quiet):
            self.cases.launch(self.catalog.builtin['collision'], [high, low], {}, owner=False)
        self.run()

    def on_link(self, link: LinkState) -> None:
        """A RobotLink: the cases are stepped only when the link or the move changed (stepping is not free)."""
        if link.robot_id not in self.fleet.robots:
            return
        changed = self.fleet.take_link(link)
        self.dispatch.on_link(link)
        if changed:
            self.run()

    def on_timer(self) -> None:
        """Periodic while not :attr:`quiet`: timeouts, staleness, keep-alives."""
        self.run()
        self.dispatch.tick()

    def run(self) -> None:
        """Step every live case until none fires."""
        self.cases.run()

    # ------------------------------------------------------------- services
    def move_to(self, robot_id: int, x: float, y: float, reply: Callable[[Reply], None]) -> None:
        """Plan, and when there is a path preempt the robot's case and walk it there; ``reply`` once."""
        why = self.safety.refusal(robot_id) or self.safety.goal_refusal(robot_id, x, y)
        if why:
            reply(why)
            return

        def planned(result: PathResult) -> None:
            if not result.success:
                reply(refuse(Reason.NO_PATH, f'no path: {result.message}') if result.answered else
                      refuse(Reason.NOT_READY, f'no path: {result.message}'))
                return
            why = self.safety.refusal(robot_id)
            if why:
                reply(why)
                return
            self.cases.preempt([robot_id], f'preempted by move_to ({x:.2f}, {y:.2f})')
            # The goto net's first plan() takes this answer instead of asking again.
            task = self.cases.launch(self.catalog.builtin['goto'], [robot_id], {'goal': (x, y)},
                                     options={'initial_path': result})
            reply(Reply(True, f'robot {robot_id} to ({x:.2f}, {y:.2f}): path {result.length:.2f} m', task.task_id))

        self.cases.request_path(robot_id, (x, y), planned)

    def stop(self, robot_id: int) -> Reply:
        """Stop one robot (0 = all) now and cancel its cases (CANCELLED)."""
        robots = self.fleet.robots
        if robot_id != 0 and robot_id not in robots:
            return refuse(Reason.UNKNOWN_ROBOT, f'unknown robot {robot_id}')
        ids = sorted(robots) if robot_id == 0 else [robot_id]
        self.cases.preempt(ids, 'stopped', Reason.CANCELLED)
        self.cases.release(ids, 'stopped')
        for rid in ids:
            self.dispatch.stop(rid)
        self.run()
        return Reply(True, f'stopped robot{"s" if len(ids) > 1 else ""} {", ".join(map(str, ids))}')

    def cancel(self, task_id: str, message: str = 'cancelled') -> Reply:
        """Cancel one live case by id (CANCELLED; its children too) and stop the robots it drove."""
        task = self.cases.tasks.get(task_id)
        if task is None or task is self.cases.system:
            return refuse(Reason.UNKNOWN_TASK, f'no live case {task_id!r}')
        while task.parent is not None:
            task = task.parent
        robots = list(task.robot_ids)
        task.cancel(message, Reason.CANCELLED)
        for rid in robots:
            if self.cases.driver(rid) is None:
                self.dispatch.stop(rid)
        self.run()
        return Reply(True, f'cancelled {task.task_id}', task.task_id)

    def free_ride(self, robot_id: int, primitive: int, steps: int) -> Reply:
        """Play one basic move ``steps`` times (preempts the robot's case)."""
        if robot_id not in self.fleet.robots:
            return refuse(Reason.UNKNOWN_ROBOT, f'unknown robot {robot_id}')
        try:
            prim = Primitive(primitive)
        except ValueError:
            return refuse(Reason.BAD_ARGUMENT, f'parameter out of range: primitive {primitive} (0-4)')
        if prim is Primitive.STOP:
            r = self.stop(robot_id)
            return Reply(r.accepted, r.message, reason=r.reason)
        if not 1 <= steps <= 255:
            return refuse(Reason.BAD_ARGUMENT, f'parameter out of range: steps {steps} (1-255)')
        if not self.fleet.link_up(robot_id):
            return refuse(Reason.LINK_DOWN, f'link down: robot {robot_id}')
        self.cases.preempt([robot_id], f'preempted by free_ride {prim.name}')
        task = self.cases.launch(self.catalog.builtin['free_ride'], [robot_id],
                                 {'direction': PRIMITIVE_DIRECTIONS[prim], 'steps': int(steps)})
        self.run()
        return Reply(True, f'robot {robot_id}: {prim.name} x{steps}', task.task_id)

    def run_task(self, name: str, robot_ids: list[int], x: float, y: float,
                 parameters: list[str] | None = None) -> Reply:
        """Start a task by net name: a built-in (``clear_path`` [A, B] A's goal; ``goto`` [robot] goal) or a
        loaded user's net (roles bound to ``robot_ids`` in order, ``parameters`` as ``name=value``; a
        declared ``goal`` point not given is (x, y)). Both go the same way."""
        plan = self.catalog.runnable(name)
        if plan is None:
            return refuse(Reason.UNKNOWN_TASK,
                          f'unknown task {shown(name)} (tasks: {", ".join(self.catalog.task_names())})')
        return self._run_plan(plan, list(robot_ids), x, y, list(parameters or []))

    def _run_plan(self, plan: PlanNet, robot_ids: list[int], x: float, y: float, parameters: list[str]) -> Reply:
        if len(robot_ids) != len(plan.roles) or len(set(robot_ids)) != len(robot_ids):
            return refuse(Reason.BAD_ARGUMENT, f'task {plan.name} binds roles {", ".join(plan.roles) or "(none)"}: '
                                               f'needs {len(plan.roles)} different robot ids, got {robot_ids}')
        values = self._bind(plan, x, y, parameters)
        if isinstance(values, Reply):
            return values
        why = next(filter(None, (self.safety.refusal(rid) for rid in robot_ids)), None) or \
            self._points_refusal(plan, robot_ids, values)
        if why:
            return why
        self.cases.preempt(robot_ids, f'preempted by task {plan.name}')
        task = self.cases.launch(plan, robot_ids, values)
        self.run()
        if plan.name in self.catalog.builtin:
            return Reply(True, f'task {plan.name} for robots {", ".join(map(str, robot_ids))}', task.task_id)
        binding = ', '.join(f'{r}={rid}' for r, rid in task.roles.items())
        return Reply(True, f'task {plan.name} ({binding or "no roles"})', task.task_id)

    def _bind(self, plan: PlanNet, x: float, y: float, parameters: list[str]) -> dict[str, object] | Reply:
        """The net's parameter values from ``name=value`` texts (a declared goal point not given is (x, y))."""
        try:
            given = parse_assignments(parameters)
            if 'goal' in plan.params and 'goal' not in given and plan.params['goal'].type == 'point':
                why = goal_not_finite(x, y)
                if why:
                    return why
                given['goal'] = f'{x!r},{y!r}'
            return bind_parameters(plan, given)
        except PlanError as err:
            return refuse(Reason.BAD_ARGUMENT, f'task {plan.name}: {err}')

    def _points_refusal(self, plan: PlanNet, robot_ids: list[int], values: dict[str, object]) -> Reply | None:
        """Why a point parameter is refused as a goal (for the first robot), or None."""
        if not robot_ids:
            return None
        for key, spec in plan.params.items():
            pts = [values[key]] if spec.type == 'point' else list(values[key]) if spec.type == 'points' else []
            for px, py in pts:
                why = self.safety.goal_refusal(robot_ids[0], px, py)
                if why:
                    return why if plan.name in self.catalog.builtin else \
                        Reply(False, f'${key}: {why.message}', reason=why.reason)
        return None

    def load_task(self, pnml: str = '', path: str = '') -> Reply:
        """Check a user's task net (PNML text, or a file) and load it under its name; a refused net changes
        nothing. The reply's message is the verdict (element id and reason, the counterexample if unsound)."""
        return self.catalog.load(pnml, path, self.cases.running)

    def net_listing(self) -> list[NetListing]:
        """Every loaded task net (built-in first, then users' by name) with where it came from and its PNML."""
        return self.catalog.listing()

    def shutdown(self) -> None:
        """Stop every robot, cancel the cases and end the system case."""
        self.stop(0)
        self.cases.events.stopping = True
        self.cases.system.step()
