"""Running users' task nets: a case of a :class:`.plan_language.PlanNet`, with the action and guard library.

An action place that gets a token starts its action (an :class:`ActionRun`);
the action ends DONE or FAILED. A transition whose preset holds action places
is a *completion* (it fires once those actions ended: ``[done]``, implicit
without a guard, or ``[failed]``) or an *interrupt* (any other guard: it fires
as soon as the guard holds, and the still-running actions of its preset are
stopped cleanly). A failed action that no transition takes fails the case.
A transition into the sink ends the case DONE, or FAILED with ``-> FAILED``
(or a ``failed`` guard). docs/task_nets.md has the language and examples.
"""

from __future__ import annotations

from collections.abc import Callable
import enum
from typing import TYPE_CHECKING

from smart_common.reasons import Reason

from . import geometry
from .cases import Binding, Case
from .model import CaseState, Primitive
from .plan_language import And, Call, Expr, Not, Num, Or, Param, PlanNet, Word
from .tasks import GotoTask, Task

if TYPE_CHECKING:
    from .core import Supervisor

DIRECTION_PRIMITIVES = {'forward': Primitive.FORWARD, 'backward': Primitive.BACKWARD,
                        'left': Primitive.TURN_LEFT, 'right': Primitive.TURN_RIGHT}


class RunState(enum.Enum):
    RUNNING = 'running'
    DONE = 'done'
    FAILED = 'failed'


class ActionRun:
    """One running action of a case: started when its place is marked, polled, stopped on an interrupt."""

    def __init__(self, task: NetTask, place: str, call: Call, args: list[object]) -> None:
        self.task = task
        self.sup = task.sup
        self.place = place
        self.call = call
        self.args = args
        self.state = RunState.RUNNING
        self.message = ''
        self.reason = Reason.OK
        self.child: Task | None = None

    def start(self) -> None:
        """Begin the action (override)."""

    def poll(self) -> None:
        """Update ``state`` (override); called before the case's guards are evaluated."""
        c = self.child
        if c is not None and c.final:
            st = c.case.state
            self._end(RunState.DONE if st == CaseState.DONE else RunState.FAILED, c.case.message,
                      c.case.reason if st != CaseState.DONE else Reason.OK)

    def stop(self) -> None:
        """End the action early (an interrupt, or the case ended)."""
        if self.child is not None and not self.child.final:
            self.child.cancel(f'{self.call} interrupted')
        self.state = RunState.DONE if self.state is RunState.RUNNING else self.state

    def _end(self, state: RunState, message: str = '', reason: Reason = Reason.OK) -> None:
        if self.state is RunState.RUNNING:
            self.state, self.message = state, message
            self.reason = reason if state is RunState.FAILED and reason != Reason.OK else (
                Reason.TASK_FAILED if state is RunState.FAILED else Reason.OK)


class GotoRun(ActionRun):
    """``goto(R, point | x, y | points)``: plan and walk there (through each point in turn)."""

    def start(self) -> None:
        self.robot = self.args[0]
        rest = self.args[1:]
        if len(rest) == 2:
            self.points = [(float(rest[0]), float(rest[1]))]
        elif isinstance(rest[0], tuple) and rest[0] and isinstance(rest[0][0], tuple):
            self.points = list(rest[0])
        else:
            self.points = [rest[0]]
        self._next()

    def _next(self) -> None:
        goal = self.points.pop(0)
        self.child = self.sup.start_child(self.task, self.robot, goal, purpose=str(self.call))

    def poll(self) -> None:
        c = self.child
        if c is not None and c.final and c.case.state == CaseState.DONE and self.points:
            self._next()
            return
        super().poll()


class RideRun(ActionRun):
    """``ride(R, direction, steps)``: one basic move played ``steps`` times (open loop)."""

    def start(self) -> None:
        rid, direction, steps = self.args
        self.child = self.sup.start_free_ride_child(self.task, rid, DIRECTION_PRIMITIVES[direction], int(steps))


class StopRun(ActionRun):
    """``stop(R)``: stop the robot now."""

    def start(self) -> None:
        self.sup.stop_robot(self.args[0])
        self._end(RunState.DONE, f'robot {self.args[0]} stopped')


class WaitRun(ActionRun):
    """``wait(seconds)``."""

    def start(self) -> None:
        self.until = self.sup.now() + float(self.args[0])

    def poll(self) -> None:
        if self.sup.now() >= self.until:
            self._end(RunState.DONE)


class FollowRun(ActionRun):
    """``follow(B, A, d)``: B walks after A, stopping ``d`` metres short of it; runs until interrupted."""

    SLACK = 0.06  # m beyond d before B sets off again

    def start(self) -> None:
        self.poll()

    def poll(self) -> None:
        b, a, dist = self.args
        w = self.sup.world
        if w is None or b not in w.robots or a not in w.robots:
            return
        pb, pa = w.robots[b].pose, w.robots[a].pose
        d = pb.distance_to(pa.x, pa.y)
        c = self.child
        if c is not None and not c.final:
            return
        if c is not None and c.case.state == CaseState.FAILED and c.case.reason != Reason.NO_PATH:
            self._end(RunState.FAILED, f'following robot {a}: {c.case.message}', c.case.reason)
            return
        if d > dist + self.SLACK:
            f = (d - dist) / d
            goal = (pb.x + (pa.x - pb.x) * f, pb.y + (pa.y - pb.y) * f)
            self.child = self.sup.start_child(self.task, b, goal, purpose=f'follow robot {a}')


class ClearPathRun(ActionRun):
    """``clear_path(A, B, goal)``: the shipped cooperative task as one action (B clears A's way, A goes)."""

    def start(self) -> None:
        a, b, *rest = self.args
        goal = (float(rest[0]), float(rest[1])) if len(rest) == 2 else rest[0]
        self.child = self.sup.start_clear_path_child(self.task, a, b, goal)


ACTION_RUNS: dict[str, type[ActionRun]] = {
    'goto': GotoRun, 'ride': RideRun, 'stop': StopRun, 'wait': WaitRun, 'follow': FollowRun,
    'clear_path': ClearPathRun,
}


class NetTask(Task):
    """A case of a user's task net: roles bound to robots, parameters bound to values."""

    KIND = 'net'

    def __init__(self, sup: Supervisor, task_id: str, plan: PlanNet, roles: dict[str, int],
                 params: dict[str, object]) -> None:
        self.plan = plan
        self.roles = dict(roles)
        self.params = dict(params)
        self.runs: dict[str, ActionRun] = {}
        self._marked_since: dict[str, float] = {}
        self._held_since: dict[tuple[str, Call], float] = {}
        self._fired: dict[str, int] = {}
        self.NET = plan.name
        super().__init__(sup, task_id, [roles[r] for r in plan.roles])

    def _make_case(self, task_id: str, robot_ids: list[int]) -> Case:
        return _PlanCase(task_id, self.plan, robot_ids, self.bindings(), self.sup.publish_task, self.sup.now)

    def bindings(self) -> dict[str, Binding]:
        out = {}
        for tid in self.plan.net.transitions:
            out[tid] = Binding(guard=self._may_fire, action=self._fired_action,
                               outcome=CaseState.FAILED if self.plan.outcome(tid) == 'FAILED' else CaseState.DONE,
                               priority=0 if self.plan.kind(tid) == 'interrupt' else 50)
        return out

    # ---------------------------------------------------------------- values
    def value(self, a) -> object:
        if isinstance(a, Num):
            return a.value
        if isinstance(a, Param):
            return self.params[a.name]
        if isinstance(a, Word):
            return self.roles.get(a.name, a.name)
        raise TypeError(a)

    # ---------------------------------------------------------------- running
    def step(self) -> int:
        if self.final:
            return 0
        now = self.sup.now()
        for p in self.case.marking:
            self._marked_since.setdefault(p, now)
        for run in list(self.runs.values()):
            if run.state is RunState.RUNNING:
                run.poll()
        for place, run in self.runs.items():
            if run.state is RunState.FAILED and self.case.marking.get(place, 0) and \
                    not self.plan.failure_handled(place):
                self._abort(CaseState.FAILED, f'{place} {run.call} failed: {run.message}', run.reason)
                return 1
        return self.case.step()

    def _abort(self, state: CaseState, message: str, reason: Reason) -> None:
        for run in self.runs.values():
            run.stop()
        self.case.abort(state, message, reason)

    def _inputs(self, tid: str) -> list[ActionRun]:
        return [self.runs[p] for p in self.plan.net.preset(tid) if p in self.runs]

    def _may_fire(self, tid: str) -> bool:
        kind = self.plan.kind(tid)
        guard = self.plan.transitions[tid].guard
        if kind == 'completion':
            runs = self._inputs(tid)
            if any(r.state is RunState.RUNNING for r in runs):
                return False
            if guard is None:
                return all(r.state is RunState.DONE for r in runs)
        return guard is None or self._eval(guard, tid)

    def _fired_action(self, tid: str) -> None:
        name = self.plan.transitions[tid].name or tid
        self._fired[name] = self._fired.get(name, 0) + 1
        now = self.sup.now()
        for p in self.plan.net.preset(tid):  # the token left: its action ends (stopped if it still runs)
            self._marked_since.pop(p, None)
            run = self.runs.pop(p, None)
            if run is not None and run.state is RunState.RUNNING:
                run.stop()
        for p in self.plan.net.postset(tid):
            self._marked_since[p] = now
            call = self.plan.actions.get(p)
            if call is not None:
                run = ACTION_RUNS[call.name](self, p, call, [self.value(a) for a in call.args])
                self.runs[p] = run
                self.case.message = f'{p}: {self._describe(call)}'
                run.start()
        self._held_since = {k: v for k, v in self._held_since.items() if k[0] != tid}

    def _describe(self, call: Call) -> str:
        parts = []
        for a in call.args:
            v = self.value(a)
            parts.append(f'{a.name}={v}' if isinstance(a, Word) and a.name in self.roles else
                         _fmt(v))
        return f'{call.name}({", ".join(parts)})'

    # ---------------------------------------------------------------- guards
    def _eval(self, e: Expr, tid: str) -> bool:
        if isinstance(e, Not):
            return not self._eval(e.operand, tid)
        if isinstance(e, And):
            return self._eval(e.left, tid) and self._eval(e.right, tid)
        if isinstance(e, Or):
            return self._eval(e.left, tid) or self._eval(e.right, tid)
        return GUARD_FUNCTIONS[e.name](self, tid, e, [self.value(a) for a in e.args])

    def pose(self, rid: int):
        w = self.sup.world
        if w is None or w.stale:
            return None
        r = w.robots.get(rid)
        return r.pose if r is not None and r.visible else None

    def held_for(self, tid: str, atom: Call, holds: bool, seconds: float) -> bool:
        """``holds`` has been true for ``seconds`` without a break (per transition and atom)."""
        key = (tid, atom)
        if not holds:
            self._held_since.pop(key, None)
            return False
        since = self._held_since.setdefault(key, self.sup.now())
        return self.sup.now() - since >= seconds

    def walking_goal(self, rid: int) -> tuple[float, float] | None:
        drv = self.sup.driver(rid)
        if isinstance(drv, GotoTask) and not drv.final:
            return drv.goal
        return None

    def _ended(self, case: Case) -> None:
        for run in self.runs.values():
            if run.state is RunState.RUNNING:
                run.stop()
        super()._ended(case)


class _PlanCase(Case):
    """A case whose handlers are bound per transition id (a user's net may reuse a transition name)."""

    def _binding(self, tid: str) -> Binding:
        return self.bindings[tid]


def _fmt(v: object) -> str:
    if isinstance(v, float):
        return f'{v:g}'
    if isinstance(v, tuple):
        return '(' + ', '.join(_fmt(x) for x in v) + ')'
    return str(v)


def _point(args: list[object]) -> tuple[tuple[float, float], list[object]]:
    if isinstance(args[0], tuple):
        return args[0], args[1:]
    return (float(args[0]), float(args[1])), args[2:]


def _near(t: NetTask, _tid: str, _c: Call, args: list[object]) -> bool:
    a, b, d = t.pose(args[0]), t.pose(args[1]), float(args[2])
    return a is not None and b is not None and a.distance_to(b.x, b.y) < d


def _far(t: NetTask, _tid: str, _c: Call, args: list[object]) -> bool:
    a, b, d = t.pose(args[0]), t.pose(args[1]), float(args[2])
    return a is not None and b is not None and a.distance_to(b.x, b.y) >= d


def _visible(t: NetTask, _tid: str, _c: Call, args: list[object]) -> bool:
    return t.pose(args[0]) is not None


def _at(t: NetTask, _tid: str, _c: Call, args: list[object]) -> bool:
    pose = t.pose(args[0])
    (x, y), rest = _point(args[1:])
    return pose is not None and pose.distance_to(x, y) <= float(rest[0])


def _blocked(t: NetTask, tid: str, c: Call, args: list[object]) -> bool:
    """The robot's walk cannot go on: an obstacle in its straight corridor to its goal, or it waits for a path."""
    rid = args[0]
    drv = t.sup.driver(rid)
    pose = t.pose(rid)
    holds = False
    if isinstance(drv, GotoTask) and not drv.final and pose is not None:
        if drv.case.message.startswith('waiting to replan'):
            holds = True
        else:
            w = t.sup.world
            half = t.sup.robots[rid].footprint_radius + t.sup.config.clear_path_margin
            holds = geometry.blocking_obstacle((pose.x, pose.y), drv.goal, w.obstacles, half) is not None
    return t.held_for(tid, c, holds, float(args[1]) if len(args) > 1 else 0.0)


def _link_up(t: NetTask, _tid: str, _c: Call, args: list[object]) -> bool:
    return t.sup.link_connected(args[0])


def _after(t: NetTask, tid: str, _c: Call, args: list[object]) -> bool:
    since = max((t._marked_since.get(p, t.sup.now()) for p in t.plan.net.preset(tid)), default=t.sup.now())
    return t.sup.now() - since >= float(args[0])


def _fired_n(t: NetTask, _tid: str, _c: Call, args: list[object]) -> bool:
    return t._fired.get(str(args[0]), 0) >= int(args[1])


def _done(t: NetTask, tid: str, _c: Call, _args: list[object]) -> bool:
    runs = t._inputs(tid)
    return bool(runs) and all(r.state is RunState.DONE for r in runs)


def _failed(t: NetTask, tid: str, _c: Call, _args: list[object]) -> bool:
    return any(r.state is RunState.FAILED for r in t._inputs(tid))


GUARD_FUNCTIONS: dict[str, Callable[[NetTask, str, Call, list[object]], bool]] = {
    'near': _near, 'far': _far, 'visible': _visible, 'at': _at, 'blocked': _blocked, 'link_up': _link_up,
    'after': _after, 'fired': _fired_n, 'done': _done, 'failed': _failed,
}
