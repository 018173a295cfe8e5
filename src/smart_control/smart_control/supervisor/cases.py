"""Task nets and their cases: a case is a token run in a sound WF-net, its transitions bound by name.

A :class:`TaskNet` is a PNML net loaded with the engine
(:mod:`smart_petri`), checked to be a WF-net and sound before it is
used; an unsound net is refused with the engine's counterexample.

A :class:`Case` runs one task in a net: it starts with one token in the
source place; :meth:`Case.step` fires, in the net's order and by handler
priority, every enabled transition whose bound handler's guard holds, runs
the handler's action, and repeats until no transition can fire. A
transition into the sink place ends the case with the handler's outcome
(DONE or FAILED). Cancelling a case (preemption, stop) is a cancellation
region over the whole net, as in YAWL: every token is removed, one is put in
the sink, and the case ends CANCELLED.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

from smart_common.reasons import Reason
from smart_petri.analysis import check_soundness
from smart_petri.exceptions import PetriError
from smart_petri.net import Marking
from smart_petri.pnml import load_pnml
from smart_petri.workflow import check_workflow

from .exceptions import NetLoadError
from .model import FINAL_STATES, CaseState, TaskStateData

Guard = Callable[[str], bool]
Action = Callable[[str], None]


@dataclass(frozen=True)
class Binding:
    """The handler bound to a transition name.

    ``guard(transition_id)`` says whether the enabled transition may fire now
    (None = always); ``action(transition_id)`` runs after it fired;
    ``outcome`` is the case's final state when the transition puts the token
    in the sink; ``priority``: lower is tried first among enabled transitions.
    """

    guard: Guard | None = None
    action: Action | None = None
    outcome: CaseState = CaseState.DONE
    priority: int = 50


class TaskNet:
    """A loaded, checked WF-net: the engine's net plus its source and sink place."""

    def __init__(self, name: str, net, source: str, sink: str, path: str = '') -> None:
        self.name = name
        self.net = net
        self.source = source
        self.sink = sink
        self.path = path

    @property
    def transition_names(self) -> set[str]:
        return {self.name_of(tid) for tid in self.net.transitions}

    def name_of(self, transition_id: str) -> str:
        """The transition's name: its label up to a guard ``[...]`` or outcome ``->`` (its id if none)."""
        t = self.net.transitions[transition_id]
        return label_name(t.name or '') or t.id

    def label(self, place_id: str) -> str:
        return place_id


def label_name(label: str) -> str:
    """The name part of a transition label ``name [guard] -> OUTCOME`` (docs/task_nets.md)."""
    return label.split('[', 1)[0].split('->', 1)[0].strip()


def check_sound(net) -> tuple[bool, str]:
    """The engine's soundness verdict on ``net``: (sound, counterexample naming the offending marking).

    Not decided in the engine's time limit: the reason starts with ``soundness not decided``.
    """
    result = check_soundness(net)
    if result.sound:
        return True, ''
    why = result.counterexample or '; '.join(v.message for v in result.violations)
    return False, why


def load_task_net(path: str | Path, required: set[str] | None = None) -> TaskNet:
    """Load the PNML WF-net at ``path``; refuse it unless it is sound and every name in ``required`` is bound.

    ``required`` is the set of transition names the task's handlers know;
    a transition with a name outside it would never fire, so it is refused.
    """
    path = Path(path)
    try:
        net = load_pnml(path)
    except (OSError, PetriError) as err:
        raise NetLoadError(f'{path}: cannot load the net: {err}') from err
    wf = check_workflow(net)
    if not wf.is_wf_net:
        raise NetLoadError(f'{path}: not a WF-net: {"; ".join(wf.problems)}')
    ok, why = check_sound(net)
    if not ok:
        raise NetLoadError(f'{path}: {"" if why.startswith("soundness not decided") else "the net is not sound: "}'
                           f'{why}')
    task = TaskNet(net.name or path.stem, net, wf.source, wf.sink, str(path))
    if required is not None:
        unbound = sorted(task.transition_names - required)
        if unbound:
            raise NetLoadError(
                f'{path}: transitions with no handler: {", ".join(unbound)} (known: {", ".join(sorted(required))})'
            )
    return task


class Case:
    """One token run of a task in a :class:`TaskNet`."""

    def __init__(
        self,
        task_id: str,
        net: TaskNet,
        robot_ids: list[int],
        bindings: Mapping[str, Binding],
        publish: Callable[[TaskStateData], None],
        now: Callable[[], float],
    ) -> None:
        self.task_id = task_id
        self.net = net
        self.robot_ids = list(robot_ids)
        self.bindings = dict(bindings)
        self._publish = publish
        self._now = now
        self.marking = Marking({net.source: 1})
        self.state = CaseState.RUNNING
        self.message = ''
        self.reason = Reason.OK  # why it ended (OK when DONE; set by fail, cancel and abort)
        self._fail_reason = Reason.TASK_FAILED
        self.last_transition = ''
        self.history: list[str] = []  # names of the transitions fired, in order
        self.started = now()
        self.ended: float | None = None
        self._order = {tid: k for k, tid in enumerate(net.net.transitions)}
        self._listeners: list[Callable[[Case], None]] = []
        self._firing = False
        self._enabled: list[tuple[str, Binding]] = []
        self._enabled_in: Marking | None = None  # the marking _enabled is for

    # ------------------------------------------------------------------ state
    @property
    def final(self) -> bool:
        return self.state in FINAL_STATES

    def on_end(self, callback: Callable[[Case], None]) -> None:
        """Call ``callback(case)`` once the case has ended."""
        self._listeners.append(callback)

    def set_state(self, state: CaseState, message: str = '') -> None:
        """Change RUNNING/PAUSED (and its message) and publish if anything changed."""
        if self.final:
            return
        if state != self.state or message != self.message:
            self.state, self.message = state, message
            if not self._firing:  # a firing publishes once, after its action
                self.publish()

    def publish(self) -> None:
        self._publish(
            TaskStateData(
                task_id=self.task_id,
                net=self.net.name,
                robot_ids=list(self.robot_ids),
                marking=dict(self.marking),
                last_transition=self.last_transition,
                state=self.state,
                message=self.message,
                stamp=self._now(),
                reason=self.reason,
            )
        )

    # ------------------------------------------------------------------ firing
    def enabled(self) -> list[str]:
        """Enabled transition ids, by handler priority then net order."""
        return [tid for tid, _ in self._enabled_now()]

    def _enabled_now(self) -> list[tuple[str, Binding]]:
        """(id, binding) of the enabled transitions in :meth:`enabled`'s order, kept while the marking is the same.

        A marking is immutable and the bindings fixed: most steps fire nothing, and each would
        otherwise test every transition's preset and sort again (a case steps on every world).
        """
        if self._enabled_in is not self.marking:
            ids = self.net.net.enabled_transitions(self.marking)
            pairs = [(t, self._binding(t)) for t in ids]
            pairs.sort(key=lambda e: (e[1].priority, self._order[e[0]]))
            self._enabled, self._enabled_in = pairs, self.marking
        return self._enabled

    def _binding(self, tid: str) -> Binding:
        return self.bindings.get(self.net.name_of(tid), Binding(guard=lambda _t: False))

    def step(self, max_firings: int = 100) -> int:
        """Fire guarded enabled transitions until none can fire; return how many fired."""
        fired = 0
        while not self.final and fired < max_firings:
            for tid, b in self._enabled_now():
                if b.guard is None or b.guard(tid):
                    self._fire(tid, b)
                    fired += 1
                    break
            else:
                break
        return fired

    def fire_named(self, name: str) -> bool:
        """Fire the first enabled transition called ``name`` (no guard); False if none is enabled."""
        for tid in self.enabled():
            if self.net.name_of(tid) == name:
                self._fire(tid, self._binding(tid))
                return True
        return False

    def _fire(self, tid: str, b: Binding) -> None:
        self.marking = self.net.net.fire(self.marking, tid)
        name = self.net.name_of(tid)
        self.last_transition = name
        self.history.append(name)
        if b.action is not None:
            self._firing = True
            try:
                b.action(tid)
            finally:
                self._firing = False
        if self.final:  # the action ended the case (e.g. cancelled it)
            return
        if self.marking.get(self.net.sink, 0) and len(self.marking) == 1:
            self._end(b.outcome, self.message)
        else:
            self.publish()

    def note(self, message: str) -> None:
        """Set the message the case reports (and ends with, when the next transition reaches the sink)."""
        self.message = message

    def fail(self, message: str, reason: Reason = Reason.TASK_FAILED) -> None:
        """Set the message and reason the next transition into the sink ends the case with, if FAILED."""
        self.message = message
        self._fail_reason = reason

    def cancel(self, reason: str, code: Reason = Reason.CANCELLED) -> None:
        """End the case CANCELLED (cancellation region over the whole net); ``code``: CANCELLED or PREEMPTED."""
        self.abort(CaseState.CANCELLED, reason, code)

    def abort(self, state: CaseState, message: str, reason: Reason) -> None:
        """End the case now in ``state`` (FAILED or CANCELLED): every token removed, one put in the sink."""
        if self.final:
            return
        self.marking = Marking({self.net.sink: 1})
        self.last_transition = ''
        self._fail_reason = reason
        self._end(state, message)

    def _end(self, state: CaseState, message: str) -> None:
        self.state, self.message = state, message
        self.reason = Reason.OK if state == CaseState.DONE else self._fail_reason
        self.ended = self._now()
        self.publish()
        for cb in self._listeners:
            cb(self)
