"""Cases of task nets: a case is a token run in a sound WF-net, its transitions bound by name.

A task net is checked (WF-net, sound, labels) by
:func:`.plan_language.check_plan` before a case runs in it; :func:`check_sound`
is the engine's soundness verdict that check uses.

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
from typing import Protocol

from smart_common.reasons import Reason
from smart_petri.analysis import check_soundness
from smart_petri.net import Marking, PetriNet

from .model import FINAL_STATES, CaseState, TaskStateData

Guard = Callable[[str], bool]
Action = Callable[[str], None]


class CaseNet(Protocol):
    """What a case needs of its net (a :class:`.plan_language.PlanNet`): the engine's net, source, sink, names."""

    name: str
    net: PetriNet
    source: str
    sink: str

    def name_of(self, transition_id: str) -> str: ...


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


def check_sound(net) -> tuple[bool, str]:
    """The engine's soundness verdict on ``net``: (sound, counterexample naming the offending marking).

    Not decided in the engine's time limit: the reason starts with ``soundness not decided``.
    """
    result = check_soundness(net)
    if result.sound:
        return True, ''
    why = result.counterexample or '; '.join(v.message for v in result.violations)
    return False, why


class Case:
    """One token run of a task in a checked task net (:class:`CaseNet`).

    A case steps on every world, and a sound net's markings repeat (the system case goes round the
    same five on every frame): the enabled transitions of a marking and the marking a firing leads
    to are remembered per marking (at most ``CACHE`` of each), so a step that fires what it fired
    before costs no preset tests and no new marking.
    """

    CACHE = 512  # markings remembered (a net with more reachable ones starts again from empty)
    HISTORY = 1000  # the last this many transition names are kept in ``history``

    def __init__(
        self,
        task_id: str,
        net: CaseNet,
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
        self.history: list[str] = []  # names of the transitions fired, in order (the last HISTORY or more)
        self.started = now()
        self.ended: float | None = None
        self._order = {tid: k for k, tid in enumerate(net.net.transitions)}
        self._listeners: list[Callable[[Case], None]] = []
        self._firing = False
        self._enabled: dict[Marking, list[tuple[str, Binding]]] = {}
        self._next: dict[tuple[Marking, str], Marking] = {}
        #: Whether a change is published now (None: always); a final state is always published.
        self.publish_when: Callable[[Case], bool] | None = None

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
        if self.publish_when is not None and not self.final and not self.publish_when(self):
            return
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
    def _enabled_now(self) -> list[tuple[str, Binding]]:
        """(id, binding) of the enabled transitions, by handler priority then net order, remembered per marking.

        A marking is immutable and the bindings fixed: most steps fire nothing, and each would
        otherwise test every transition's preset and sort again (a case steps on every world).
        """
        pairs = self._enabled.get(self.marking)
        if pairs is None:
            ids = self.net.net.enabled_transitions(self.marking)
            pairs = [(t, self._binding(t)) for t in ids]
            pairs.sort(key=lambda e: (e[1].priority, self._order[e[0]]))
            if len(self._enabled) >= self.CACHE:
                self._enabled.clear()
            self._enabled[self.marking] = pairs
        return pairs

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

    def _fire(self, tid: str, b: Binding) -> None:
        key = (self.marking, tid)
        after = self._next.get(key)
        if after is None:
            after = self.net.net.fire(self.marking, tid)
            if len(self._next) >= self.CACHE:
                self._next.clear()
            self._next[key] = after
        self.marking = after
        name = self.net.name_of(tid)
        self.last_transition = name
        self.history.append(name)
        if len(self.history) > 2 * self.HISTORY:
            del self.history[:-self.HISTORY]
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
