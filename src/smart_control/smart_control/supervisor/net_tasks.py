"""Running task nets: a case of a :class:`.plan_language.PlanNet`, its actions and guards from the library.

Every task is one of these — the built-in ones (goto, free_ride, collision,
clear_path, example1) and users' nets alike. An action place that gets a
token starts its action (an :class:`.tasks.ActionRun`); the action ends DONE
or FAILED. A transition whose preset holds action places is a *completion*
(it fires once those actions ended: ``[done]``, implicit without a guard, or
``[failed]``) or an *interrupt* (any other guard: it fires as soon as the
guard holds, and the still-running actions of its preset are stopped
cleanly). A failed action that no transition takes fails the case. A
transition into the sink ends the case DONE (with the message its input
action ended with), or FAILED with ``-> FAILED`` or a ``failed`` guard (with
the failed action's message and reason). Among the transitions that may
fire, interrupts go first, then the net's document order.
docs/task_nets.md has the language and examples.
"""

from __future__ import annotations

import math

from smart_common.reasons import Reason

from .cases import Binding, Case
from .context import TaskContext
from .model import CaseState, Pose, TaskStateData
from .plan_language import EVENT_GUARDS, And, Call, Expr, Not, Num, Or, Param, PlanNet, Word, positive_atoms
from .tasks import ACTION_RUNS, GUARD_FUNCTIONS, MOTION_ACTIONS, ActionRun, RunState, Survey, Walker


def driven_roles(plan: PlanNet) -> list[str]:
    """The roles whose robots a case of ``plan`` drives itself (its actions send walking commands)."""
    roles = []
    for call in plan.actions.values():
        if call.name in MOTION_ACTIONS:
            for a in call.args[:1]:
                if isinstance(a, Word) and a.name in plan.roles and a.name not in roles:
                    roles.append(a.name)
    return roles


class NetTask:
    """A case of a task net: roles bound to robots, parameters bound to values, the actions running."""

    def __init__(self, ctx: TaskContext, task_id: str, plan: PlanNet, roles: dict[str, int],
                 params: dict[str, object], *, parent: NetTask | None = None,
                 options: dict[str, object] | None = None) -> None:
        self.ctx = ctx
        self.task_id = task_id
        self.plan = plan
        self.roles = dict(roles)
        self.params = dict(params)
        self.options = dict(options or {})  # how a built-in case was started (initial_path, straight, reverse)
        self.parent = parent
        self.children: list[NetTask] = []
        self.robot_ids = [roles[r] for r in plan.roles]
        self.runs: dict[str, ActionRun] = {}
        self.walkers: dict[int, Walker] = {}  # the goto net's walking state per robot
        self.survey: Survey | None = None  # clear_path's survey
        self.marked_since: dict[str, float] = {}
        self._held_since: dict[tuple[str, Call], float] = {}
        self._fired: dict[str, int] = {}
        self.case = _PlanCase(task_id, plan, self.robot_ids, self._bindings(), self._publish, ctx.now)
        self.case.on_end(self._ended)

    def _publish(self, state: TaskStateData) -> None:
        self.ctx.publish_task(state)

    def _bindings(self) -> dict[str, Binding]:
        out = {}
        for tid in self.plan.net.transitions:
            out[tid] = Binding(guard=self._may_fire, action=self._fired_action,
                               outcome=CaseState.FAILED if self.plan.outcome(tid) == 'FAILED' else CaseState.DONE,
                               priority=0 if self.plan.kind(tid) == 'interrupt' else 50)
        return out

    # ---------------------------------------------------------------- as others see it
    @property
    def final(self) -> bool:
        return self.case.final

    @property
    def state(self) -> CaseState:
        return self.case.state

    @property
    def message(self) -> str:
        return self.case.message

    @property
    def reason(self) -> Reason:
        return self.case.reason

    def walker_of(self, robot_id: int) -> Walker | None:
        return self.walkers.get(robot_id)

    def moving(self, robot_id: int) -> bool:
        """A command of this case is being played by the robot."""
        return any(r.robot == robot_id and r.moving for r in self.runs.values() if r.state is RunState.RUNNING)

    def say(self, state: CaseState, message: str) -> None:
        """Report RUNNING/PAUSED and a message (published when it changed)."""
        self.case.set_state(state, message)

    def cancel(self, reason: str, code: Reason = Reason.CANCELLED) -> None:
        """Cancel this case and its running children (``code``: CANCELLED, or PREEMPTED by a newer request)."""
        for child in self.children:
            child.cancel(reason, code)
        self.case.cancel(reason, code)

    # ---------------------------------------------------------------- values
    def value(self, a) -> object:
        if isinstance(a, Num):
            return a.value
        if isinstance(a, Param):
            return self.params[a.name]
        if isinstance(a, Word):
            return self.roles.get(a.name, a.name)
        raise TypeError(a)

    def fired_count(self, name: str) -> int:
        return self._fired.get(name, 0)

    # ---------------------------------------------------------------- running
    def step(self) -> int:
        if self.final:
            return 0
        now = self.ctx.now()
        for p in self.case.marking:
            self.marked_since.setdefault(p, now)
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

    def inputs(self, tid: str) -> list[ActionRun]:
        return [self.runs[p] for p in self.plan.net.preset(tid) if p in self.runs]

    def _may_fire(self, tid: str) -> bool:
        kind = self.plan.kind(tid)
        guard = self.plan.transitions[tid].guard
        if kind == 'completion':
            runs = self.inputs(tid)
            if any(r.state is RunState.RUNNING for r in runs):
                return False
            if guard is None:
                return all(r.state is RunState.DONE for r in runs)
        return guard is None or self._eval(guard, tid)

    def _fired_action(self, tid: str) -> None:
        label = self.plan.transitions[tid]
        name = label.name or tid
        self._fired[name] = self._fired.get(name, 0) + 1
        if label.guard is not None:
            for atom in positive_atoms(label.guard):
                if atom.name in EVENT_GUARDS:
                    self.ctx.events.consume(atom.name)
        now = self.ctx.now()
        ended: list[ActionRun] = []
        for p in self.plan.net.preset(tid):  # the token left: its action ends (stopped if it still runs)
            self.marked_since.pop(p, None)
            run = self.runs.pop(p, None)
            if run is not None:
                if run.state is RunState.RUNNING:
                    run.stop()
                else:
                    ended.append(run)
        if self.case.marking.get(self.plan.sink, 0):
            self._ending(tid, ended)
        for p in self.plan.net.postset(tid):
            self.marked_since[p] = now
            call = self.plan.actions.get(p)
            if call is not None:
                run = ACTION_RUNS[call.name](self, p, call, [self.value(a) for a in call.args])
                self.runs[p] = run
                if run.ANNOUNCE:
                    self.case.message = f'{p}: {self._describe(call)}'
                run.start()
        self._held_since = {k: v for k, v in self._held_since.items() if k[0] != tid}

    def _ending(self, tid: str, ended: list[ActionRun]) -> None:
        """The token reaches the sink: end with what the input actions ended with."""
        failed = [r for r in ended if r.state is RunState.FAILED]
        if self.plan.outcome(tid) == 'FAILED':
            if failed:
                self.case.fail(failed[0].message, failed[0].reason)
        elif ended and ended[-1].message:
            self.case.note(ended[-1].message)

    def _describe(self, call: Call) -> str:
        parts = []
        for a in call.args:
            v = self.value(a)
            parts.append(f'{a.name}={v}' if isinstance(a, Word) and a.name in self.roles else _fmt(v))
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

    def pose(self, rid: int) -> Pose | None:
        w = self.ctx.world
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
        since = self._held_since.setdefault(key, self.ctx.now())
        return self.ctx.now() - since >= seconds

    def _ended(self, case: Case) -> None:
        for run in self.runs.values():
            if run.state is RunState.RUNNING:
                run.stop()
        for child in self.children:
            if not child.final:
                child.cancel(f'parent {self.task_id} ended')
        for rid in self.walkers:
            self.ctx.publish_path(rid, [])
        for rid in self.robot_ids:
            self.ctx.unhold(rid, self)


class SystemTask(NetTask):
    """The paper's Example 1 net as the live system model (one case for the node's lifetime).

    Its guards are the live events (:class:`.tasks.SystemEvents`): a new
    WorldState frame fires T2 (camera took an image, P1) then T1 (image to
    processing, P3) and T3 (processed: scene to the kernel, P4; camera waits
    again, P2) and T4 (kernel decides, P6). A plan request fires T5 (P7:
    planning), its answer T6 (P9) and T7 (back to P6). A motion command
    published fires T8 (P8: order executing); ``order_sent`` and ``no_order``
    hand the kernel back to P5 (ready for the next image). Events the marking
    cannot take (e.g. a frame while a plan is pending) are counted as skipped,
    like the paper's camera that takes no picture while processing. It
    publishes at most every ``system_publish_period`` (and always its end).
    """

    def __init__(self, ctx: TaskContext, task_id: str, plan: PlanNet) -> None:
        self._last_pub = -math.inf
        super().__init__(ctx, task_id, plan, {}, {})
        self.case.publish_when = self._due  # not even built between two publishes (five firings a frame)

    def _due(self, _case: Case) -> bool:
        return self.ctx.now() - self._last_pub >= self.ctx.config.system_publish_period

    def _publish(self, state: TaskStateData) -> None:
        self._last_pub = self.ctx.now()
        ev = self.ctx.events
        self.case.message = f'frames skipped {ev.skipped_frames}; plans pending {ev.plan_requested}'
        state.message = self.case.message
        self.ctx.publish_task(state)


class _PlanCase(Case):
    """A case whose handlers are bound per transition id (a net may reuse a transition name)."""

    def _binding(self, tid: str) -> Binding:
        return self.bindings[tid]


def _fmt(v: object) -> str:
    if isinstance(v, float):
        return f'{v:g}'
    if isinstance(v, tuple):
        return '(' + ', '.join(_fmt(x) for x in v) + ')'
    return str(v)
