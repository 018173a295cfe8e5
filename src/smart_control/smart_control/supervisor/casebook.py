"""The live cases: who drives, owns and holds each robot; starting, preempting and stepping the cases.

Every task is a case of a task net (:class:`.net_tasks.NetTask`). A case
*drives* the robots its own actions walk (only the driver's commands are
published), a top-level case *owns* all its robots (a new request for one
preempts it), and a collision case *holds* the robots it stopped. The one
system case (example1) follows the live events (:class:`.tasks.SystemEvents`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
import itertools
from types import MappingProxyType

from smart_common.reasons import Reason

from .context import TaskContext, WalkView
from .model import PathResult, TaskStateData
from .net_tasks import NetTask, SystemTask, driven_roles
from .plan_language import PlanNet
from .tasks import SystemEvents

PathPort = Callable[[int, tuple[float, float], Callable[[PathResult], None]], None]


class CaseBook:
    """The live cases by id and the robots' drivers, owners and holds.

    ``publish`` is where every TaskState goes, ``planner`` the planner port (a path request), ``clock``
    the shell's time (ROS seconds); ``ended(task)`` is told of every case that ends (its commands are no
    longer kept alive).
    """

    #: Rounds of stepping in one :meth:`run` (a round fires in every case; a firing may enable more).
    MAX_ROUNDS = 20

    def __init__(self, publish: Callable[[TaskStateData], None], planner: PathPort, clock: Callable[[], float],
                 ended: Callable[[NetTask], None]) -> None:
        self._publish = publish
        self._planner = planner
        self._clock = clock
        self._ended = ended
        self.events = SystemEvents()
        self._tasks: dict[str, NetTask] = {}
        self.tasks: Mapping[str, NetTask] = MappingProxyType(self._tasks)  # the live cases by id
        self._drivers: dict[int, NetTask] = {}
        self._owners: dict[int, NetTask] = {}
        self._holds: dict[int, NetTask] = {}  # robot id → the collision case holding it
        self.holds: Mapping[int, NetTask] = MappingProxyType(self._holds)
        self._ids = itertools.count(1)
        self._context: TaskContext | None = None
        self.system: SystemTask | None = None
        self._running = False
        self._again = False
        self._run_now: float | None = None  # the clock during a run

    def begin(self, context: TaskContext, system_net: PlanNet) -> None:
        """Give the cases their context and start the system case (example1) for the supervisor's lifetime."""
        self._context = context
        self.system = SystemTask(context, 'system', system_net)
        self._tasks['system'] = self.system
        system = self.system
        system.case.on_end(lambda _c: self._task_ended(system))

    # ------------------------------------------------------------- reading
    def now(self) -> float:
        """The clock; one instant for a whole run (every case reads it many times a step: rclpy's Clock.now was
        a tenth of the supervisor's time at 40 robots)."""
        return self._run_now if self._run_now is not None else self._clock()

    def publish(self, state: TaskStateData) -> None:
        self._publish(state)

    def driver(self, robot_id: int) -> NetTask | None:
        """The case allowed to send motion for ``robot_id`` if it is still live, else None."""
        drv = self._drivers.get(robot_id)
        return drv if drv is not None and not drv.final else None

    def drives(self, task: object, robot_id: int) -> bool:
        """Whether ``task`` is the case allowed to command ``robot_id``."""
        return self._drivers.get(robot_id) is task

    def walk_of(self, robot_id: int) -> WalkView | None:
        drv = self.driver(robot_id)
        return drv.walker_of(robot_id) if drv is not None else None

    def holder(self, robot_id: int) -> NetTask | None:
        return self._holds.get(robot_id)

    @property
    def quiet(self) -> bool:
        """No case runs but the system case: nothing waits for a timeout."""
        return len(self._tasks) <= 1

    def running(self, net_name: str) -> list[str]:
        """The ids of the live cases of the net called ``net_name``."""
        return [t.task_id for t in self._tasks.values() if t.plan.name == net_name]

    # ------------------------------------------------------------- holds
    def hold(self, robot_id: int, task: NetTask) -> None:
        self._holds[robot_id] = task

    def unhold(self, robot_id: int, task: object) -> None:
        if self._holds.get(robot_id) is task:
            del self._holds[robot_id]

    # ------------------------------------------------------------- starting and ending
    def launch(self, plan: PlanNet, robot_ids: list[int], params: dict[str, object], *, owner: bool = True,
               parent: NetTask | None = None, options: dict | None = None) -> NetTask:
        """Start a case of ``plan`` (roles bound to ``robot_ids`` in order): it drives the robots of the roles
        its own actions walk (the others are driven by its children), and owns all of them unless a child."""
        roles = dict(zip(plan.roles, robot_ids, strict=True))
        task = NetTask(self._context, f'{plan.name}-{next(self._ids)}', plan, roles, params, parent=parent,
                       options=options)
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

    def start_child(self, parent: NetTask, plan: PlanNet, robot_ids: list[int], params: dict[str, object],
                    options: dict) -> NetTask:
        """A case on behalf of ``parent`` (a net's goto, ride or clear_path; clear_path's walks); stepped in
        the same run."""
        child = self.launch(plan, robot_ids, params, owner=False, parent=parent, options=options)
        self._again = True
        return child

    def _task_ended(self, task: NetTask) -> None:
        self._tasks.pop(task.task_id, None)
        for table in (self._drivers, self._owners):
            for rid in [r for r, t in table.items() if t is task]:
                del table[rid]
        self._ended(task)

    def preempt(self, robot_ids: list[int], reason: str, code: Reason = Reason.PREEMPTED) -> None:
        """Cancel the cases that own or drive the robots (a driving child: its whole family, from the top)."""
        for rid in robot_ids:
            top = self._owners.get(rid)
            if top is not None and not top.final:
                top.cancel(reason, code)
            drv = self.driver(rid)
            if drv is not None:
                root = drv
                while root.parent is not None:
                    root = root.parent
                root.cancel(reason, code)

    def release(self, robot_ids: list[int], reason: str) -> None:
        """Cancel the collision cases holding any of the robots."""
        ids = set(robot_ids)
        for case in list(self._holds.values()):
            if not case.final and set(case.robot_ids) & ids:
                case.cancel(reason)

    # ------------------------------------------------------------- running
    def request_path(self, robot_id: int, goal: tuple[float, float], callback: Callable[[PathResult], None]) -> None:
        """Ask the planner (counted for example1); the cases are stepped once the answer is in."""
        self.events.plan_requested += 1

        def done(result: PathResult) -> None:
            self.events.plan_answered += 1
            callback(result)
            self.run()

        self._planner(robot_id, goal, done)

    def run(self) -> None:
        """Step every live case until none fires (re-entrant calls are folded in)."""
        if self._running:
            self._again = True
            return
        self._running = True
        self._run_now = self._clock()
        try:
            for _ in range(self.MAX_ROUNDS):
                self._again = False
                fired = 0
                for task in list(self._tasks.values()):
                    if not task.final and task is not self.system:
                        fired += task.step()
                if self.system is not None:
                    fired += self.system.step()
                if not fired and not self._again:
                    break
        finally:
            self._running = False
            self._run_now = None
