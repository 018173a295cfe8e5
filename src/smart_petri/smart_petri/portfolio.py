"""The soundness portfolio: exact procedures time-sliced in one process, the first verdict wins.

Procedures (each a generator that does a slice of work between yields):

- ``breadth-first search`` (:mod:`.reachability`): the whole state space;
  on a small net it finishes in the first slice and gives every property
  with shortest witnesses;
- ``depth-first search`` (:mod:`.search`), transitions nearest the sink
  first: improper completions, deadlocks, pumps on the path, livelocks
  (bottom components), and, when it finishes, the whole verdict;
- ``reduced depth-first search``: the same on a stubborn-set reduced state
  space, for deadlocks behind many concurrent branches;
- ``structure`` (:mod:`.structural`): a sub-invariant proving boundedness or
  an LP pump candidate, and for a free-choice WF-net the rank theorem;
- ``candidate-guided depth-first search``: started when the structure
  gives a pump candidate; the candidate's transitions first.

The scheduler runs them round robin, :data:`SLICE` seconds each, until one
returns a verdict or the time limit passes. One process: starting another
Python with numpy costs about as much as the whole budget of a typical net
(see docs/petri.md). When the winner is not the breadth-first search, that
search gets :data:`COMPLETION_BUDGET` more seconds: if it then finishes, its
complete answer (every property, shortest witnesses) is reported instead.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Generator
from dataclasses import dataclass, field, replace
import time

import numpy as np

from .limits import DEFAULT_MAX_STATES, DEFAULT_TIME_LIMIT
from .net import Marking, PetriNet
from .reachability import CompiledNet, explorer
from .search import DepthFirst, Found, priority_order
from .structural import (
    Certificate,
    StructuralVerdict,
    bound_or_candidate,
    dead_certificate_by_flow,
    dead_transition_certificate,
    structural_verdict,
)
from .verdict import (
    SoundnessResult,
    Violation,
    Witness,
    check_pump,
    dead,
    deadlock,
    from_graph,
    improper,
    livelock,
    pump,
    replay,
)
from .workflow import WorkflowStructure

#: Time a procedure runs before the next one gets its turn (seconds).
SLICE = 0.02

#: Extra time the breadth-first search gets to finish after another procedure's verdict (seconds).
COMPLETION_BUDGET = 0.05

#: Rows Farkas' algorithm may build for the pump-search filter (it costs ~0.1 s per 1 000 rows in Python).
PORTFOLIO_FARKAS_ROWS = 500

#: ... and the seconds it may take (past them the pump search is just not pruned).
PORTFOLIO_FARKAS_SECONDS = 0.05

#: ... and only when it has stored fewer markings than this (a larger state space will not finish in time).
COMPLETION_MARKINGS = 20_000

#: Sources per chunk of a wide breadth-first level (smaller than the engine's default: shorter slices).
BFS_CHUNK = 2048

#: The structural procedure starts after the searches had this long (seconds).
STRUCTURE_AFTER = 0.05

#: Transitions no search fired by then get a dead-transition check (seconds after the start).
DEAD_CHECK_AFTER = 0.15

#: Dead-transition checks (one small MILP each) at most.
MAX_DEAD_CHECKS = 40

_BFS = 'breadth-first search'


@dataclass
class _Run:
    """What the procedures share: the net, its compiled form, [i] and [o], what has been found so far."""

    net: PetriNet
    structure: WorkflowStructure
    cn: CompiledNet
    start: list[int]
    final: list[int]
    sink: int
    max_states: int
    structural: StructuralVerdict | None = None
    searches: dict[str, DepthFirst] = field(default_factory=dict)
    spawned: list[tuple[str, Generator]] = field(default_factory=list)
    bfs: object = None
    began: float = field(default_factory=time.monotonic)
    helper: object = None

    @property
    def start_marking(self) -> Marking:
        return self.structure.initial_marking()

    def marking(self, row: tuple[int, ...] | list[int]) -> Marking:
        return self.net.marking_from_vector(row)

    def ids(self, seq: list[int]) -> list[str]:
        return [self.cn.transitions[t] for t in seq]


def _bfs(run: _Run) -> Generator[None, None, SoundnessResult | None]:
    ex = explorer(run.net, run.start_marking, max_states=run.max_states, compiled=run.cn)
    ex.chunk = BFS_CHUNK
    run.bfs = ex
    yield from ex.steps()
    result = from_graph(run.net, run.structure, ex.graph())
    return result if result.decided else None


def _search(run: _Run, name: str, order: list[int], stubborn: bool) -> Generator[None, None, SoundnessResult | None]:
    dfs = DepthFirst(run.cn, run.start, run.final, order, sink=run.sink, pumps=run.cn.pump_possible,
                     stubborn=stubborn, name=name)
    run.searches[name] = dfs
    found = yield from dfs.run()
    return _from_found(run, found)


def _structure(run: _Run) -> Generator[None, None, SoundnessResult | None]:
    # the searches go first: small nets and most unsound ones are decided before scipy is even imported
    wait = run.began + STRUCTURE_AFTER
    while time.monotonic() < wait:
        yield
    sv = yield from _structural_verdict(run)
    run.structural = sv
    if sv.sound:
        return _result(run, True, [], dict.fromkeys(('option_to_complete', 'proper_completion',
                                                     'no_dead_transitions', 'bounded'), True), 'structure', 0)
    siphon = next((c for c in sv.certificates if c.proves == 'dead_transitions'), None)
    if siphon is not None:
        why = f' (they consume from the siphon {{{", ".join(siphon.data["siphon"])}}}, empty at [i] and never filled)'
        violations = [dead(run.net, run.structure.source, t, why) for t in siphon.data['dead_transitions']]
        return _result(run, False, violations, {'no_dead_transitions': False}, 'structure', 0)
    found = yield from _dead_transitions(run, milp=False)  # without scipy first
    if found is not None:
        return found
    if sv.bounded_by is None and sv.candidate is None:
        bound_or_candidate(run.net, run.cn.incidence, run.start, sv)
    if sv.bounded_by is not None:  # bounded: no pump to look for
        for dfs in run.searches.values():
            dfs.check_pumps = False
    if sv.candidate is not None and run.cn.pump_possible:
        order = priority_order(run.cn, run.sink, sv.candidate)
        run.spawned.append(('candidate-guided depth-first search',
                            _search(run, 'candidate-guided depth-first search', order, False)))
    return (yield from _dead_transitions(run, milp=True))


def _structural_verdict(run: _Run) -> Generator[None, None, StructuralVerdict]:
    """From the helper process when there is one (polled between slices), else computed here."""
    args = (run.net, run.structure, run.cn.incidence, run.start)
    helper = run.helper
    if helper is not None and helper.submit(*args):
        from .helper import HELPER_PATIENCE
        give_up = time.monotonic() + HELPER_PATIENCE
        while not helper.ready() and time.monotonic() < give_up:
            yield
        sv = helper.result() if helper.ready() else None
        if sv is not None:
            return sv
    return structural_verdict(*args, bound=False)


def _seen_marked(run: _Run) -> list[bool]:
    """For each place, whether it was marked in some marking the breadth-first search stored."""
    ex = run.bfs
    if ex is None or not ex.store.count:
        return [False] * len(run.cn.places)
    return (ex.store.states[: ex.store.count].max(axis=0) > 0).tolist()


def _fired_so_far(run: _Run) -> set[int]:
    """Transitions some search has fired (so they are not dead)."""
    fired: set[int] = set()
    for dfs in run.searches.values():
        fired |= dfs.fired_transitions()
    if run.bfs is not None and run.bfs.trans:
        fired |= set(np.unique(np.concatenate(run.bfs.trans)).tolist())
    return fired


def _dead_transitions(run: _Run, milp: bool) -> Generator[None, None, SoundnessResult | None]:
    """Once the searches had :data:`DEAD_CHECK_AFTER` s, look for a dead-transition certificate of each
    transition none of them fired: by a flow of weight (:func:`.structural.dead_certificate_by_flow`), and
    with ``milp`` by the MILP (:func:`.structural.dead_transition_certificate`)."""
    wait = run.began + DEAD_CHECK_AFTER
    while time.monotonic() < wait:
        yield
    tried: set[int] = set()
    while True:
        fired, seen = _fired_so_far(run), _seen_marked(run)
        # first the transitions each of whose input places was marked in some marking seen (a synchronisation
        # of places never marked together), more inputs first; the others may just not have been reached yet
        todo = sorted((t for t in range(len(run.cn.transitions)) if t not in fired and t not in tried),
                      key=lambda t: (not all(seen[k] for k, _ in run.cn.py_pre[t]), -len(run.cn.py_pre[t])))
        if not todo or len(tried) >= MAX_DEAD_CHECKS:
            return None
        t = todo[0]
        tried.add(t)
        y = dead_certificate_by_flow(run.net, run.structure.source, run.cn.transitions[t])
        if y is None and milp:
            y = dead_transition_certificate(run.cn.incidence, run.cn.pre[t].tolist(), run.start)
        if y is not None:
            tid = run.cn.transitions[t]
            cert = Certificate('dead_transitions', 'a place vector y ≥ 0 with y·Δu ≤ 0 for every transition u: '
                               'y·M ≤ y·M⁰ in every reachable M, and y·M⁰ < y·•t, so t is never enabled',
                               {'y': dict(zip(run.cn.places, y, strict=True)), 'dead_transitions': [tid]})
            run.structural.certificates.append(cert)
            why = ' (a place sub-invariant y with y·M⁰ < y·•t proves it: see the certificate)'
            return _result(run, False, [dead(run.net, run.structure.source, tid, why)],
                           {'no_dead_transitions': False}, 'structure', 0)
        yield


def _result(run: _Run, sound: bool, violations: list[Violation], props: dict[str, bool | None], by: str,
            markings: int) -> SoundnessResult:
    sv = run.structural
    bounded = props.get('bounded')
    if bounded is None and sv is not None and sv.bounded_by is not None:
        bounded = True
    return SoundnessResult(sound, True, run.structure, props.get('option_to_complete'),
                           props.get('proper_completion'), props.get('no_dead_transitions'), bounded, markings, False,
                           violations, decided_by=by)


def _from_found(run: _Run, found: Found) -> SoundnessResult | None:
    """A search's finding as a verdict, after replaying its witness; None when it decides nothing."""
    net, sink = run.net, run.structure.sink
    seq = run.ids(found.sequence)
    if found.kind in ('improper', 'deadlock', 'livelock'):
        w = Witness(run.marking(found.marking), seq)
        replay(net, run.start_marking, seq, w.marking)
        if found.kind == 'improper':
            return _result(run, False, [improper(net, sink, w)], {'proper_completion': False}, found.procedure,
                           found.explored)
        if found.kind == 'deadlock':
            return _result(run, False, [deadlock(net, sink, w, f' (found by the {found.procedure})')],
                           {'option_to_complete': False}, found.procedure, found.explored)
        _check_livelock(run, found)
        more = f': only {found.component} marking(s) are reachable from it, none of them [{sink}]'
        return _result(run, False, [livelock(net, sink, w, more)], {'option_to_complete': False},
                       found.procedure, found.explored)
    if found.kind == 'pump':
        smaller, larger = run.marking(found.marking), run.marking(found.larger)
        rep = run.ids(found.repeat)
        check_pump(net, run.start_marking, smaller, larger, seq, rep)
        return _result(run, False, [pump(net, smaller, larger, seq, rep)], {'bounded': False}, found.procedure,
                       found.explored)
    if found.kind == 'complete':
        never = [t for k, t in enumerate(run.cn.transitions) if k not in found.fired]
        props = dict.fromkeys(('option_to_complete', 'proper_completion', 'bounded'), True)
        props['no_dead_transitions'] = not never
        res = _result(run, not never, [dead(net, run.structure.source, t) for t in never], props, found.procedure,
                      found.explored)
        return replace(res, state_space_complete=True, reachable_markings=found.explored)
    return None


def _check_livelock(run: _Run, found: Found) -> None:
    """Re-explore from the livelock's marking: exactly ``component`` markings, [o] not among them."""
    from .verdict import VerdictError
    cn = run.cn
    root = tuple(found.marking)
    seen = {root}
    todo = [root]
    final = tuple(run.final)
    while todo:
        row = todo.pop()
        if row == final:
            raise VerdictError('a livelock witness reaches the final marking')
        for t, pre in enumerate(cn.py_pre):
            if all(row[k] >= w for k, w in pre):
                succ = list(row)
                for k, d in cn.py_delta[t]:
                    succ[k] += d
                key = tuple(succ)
                if key not in seen:
                    seen.add(key)
                    todo.append(key)
                    if len(seen) > found.component:
                        raise VerdictError('a livelock witness reaches more markings than its component')


class _Scheduler:
    """Round robin over the procedures until one decides or the deadline passes."""

    def __init__(self, run: _Run, deadline: float | None) -> None:
        self.run = run
        self.deadline = deadline
        self.queue: deque[tuple[str, Generator]] = deque()
        self.finished: list[str] = []

    def add(self, name: str, gen: Generator) -> None:
        self.queue.append((name, gen))

    def _slice_end(self, now: float) -> float:
        end = now + SLICE
        return end if self.deadline is None else min(end, self.deadline)

    def go(self) -> SoundnessResult | None:
        """The first verdict, or None at the deadline (or when every procedure ended without one)."""
        while self.queue:
            now = time.monotonic()
            if self.deadline is not None and now >= self.deadline:
                return None
            name, gen = self.queue.popleft()
            end = self._slice_end(now)
            try:
                while time.monotonic() < end:
                    next(gen)
            except StopIteration as stop:
                self.finished.append(name)
                if stop.value is not None:
                    return stop.value
            else:
                self.queue.append((name, gen))
            while self.run.spawned:
                self.queue.appendleft(self.run.spawned.pop())
        return None

    def finish_bfs(self, budget: float) -> SoundnessResult | None:
        """Let the breadth-first search run ``budget`` more seconds; its verdict if it finishes a complete graph."""
        gen = next((g for n, g in self.queue if n == _BFS), None)
        if gen is None or self.run.bfs is None or self.run.bfs.store.count > COMPLETION_MARKINGS:
            return None
        end = time.monotonic() + budget
        if self.deadline is not None:
            end = min(end, self.deadline)
        try:
            while time.monotonic() < end:
                next(gen)
        except StopIteration as stop:
            res = stop.value
            return res if res is not None and res.state_space_complete else None
        return None


def _explored(run: _Run, sched: _Scheduler) -> dict[str, object]:
    out: dict[str, object] = {}
    ex = run.bfs
    if ex is not None:
        out['breadth_first'] = {'markings': ex.store.count, 'levels': ex.depth, 'cap_reached': ex.cap_reached,
                                'finished': ex.finished}
    for name, dfs in run.searches.items():
        out[name.replace('-', '_').replace(' ', '_')] = {'markings': dfs.explored, 'finished': name in sched.finished}
    sv = run.structural
    if sv is None:
        out['structure'] = {'finished': False}
    else:
        rank = 'not applicable (not free-choice)' if not sv.free_choice else (
            'sound' if sv.sound else f'not sound: {sv.failed_condition}' if sv.sound is False
            else 'no conclusion (the MILP solver could not tell)')
        out['structure'] = {'finished': True, 'free_choice': sv.free_choice, 'rank_theorem': rank,
                            'bounded_by_sub_invariant': sv.bounded_by is not None,
                            'pump_candidate': sv.candidate is not None}
    return out


def _undecided(run: _Run, sched: _Scheduler, time_limit: float | None) -> SoundnessResult:
    explored = _explored(run, sched)
    parts = []
    bfs = explored.get('breadth_first')
    if bfs:
        parts.append(f'breadth first every marking within {max(bfs["levels"] - 1, 0)} firings of '
                     f'[{run.structure.source}] ({bfs["markings"]} markings'
                     + (', state cap reached' if bfs['cap_reached'] else '') + ')')
    for name, dfs in run.searches.items():
        parts.append(f'{name}: {dfs.explored} markings')
    sv = run.structural
    if sv is not None and sv.free_choice and sv.sound is False:
        parts.append(f'the rank theorem says the net is not sound ({sv.failed_condition}), but no firing sequence '
                     f'showing it was found in time')
    elif sv is not None and not sv.free_choice:
        parts.append('the rank theorem does not apply (not a free-choice net)')
    limit = f'the time limit of {time_limit:g} s' if time_limit is not None else 'the limits'
    msg = (f'soundness not decided within {limit}. Explored: {"; ".join(parts) or "nothing"}; among them no improper '
           f'completion, no deadlock, no pump (M < M\' on a path) and no livelock; raise --time-limit')
    bounded = True if sv is not None and sv.bounded_by is not None else None
    cap = bool(bfs and bfs['cap_reached'])
    return SoundnessResult(None, False, run.structure, None, None, None, bounded, int(bfs['markings']) if bfs else 0,
                           cap, [Violation('undecided', msg)], explored=explored)


def portfolio_soundness(net: PetriNet, structure: WorkflowStructure, *, time_limit: float | None = DEFAULT_TIME_LIMIT,
                        max_states: int = DEFAULT_MAX_STATES, helper: object = None) -> SoundnessResult:
    """Soundness of a WF-net by the portfolio; ``time_limit`` None runs until a verdict or the state cap.

    ``helper``: a :class:`.helper.StructureHelper` computing the structure in another process, or None.
    """
    began = time.monotonic()
    deadline = None if time_limit is None else began + time_limit
    cn = CompiledNet(net, PORTFOLIO_FARKAS_ROWS, PORTFOLIO_FARKAS_SECONDS)
    start = [int(v) for v in cn.vector(structure.initial_marking())]
    final = [int(v) for v in cn.vector(structure.final_marking())]
    run = _Run(net, structure, cn, start, final, cn.pos[structure.sink], max_states, helper=helper)
    sched = _Scheduler(run, deadline)
    sched.add(_BFS, _bfs(run))
    sink_first = priority_order(cn, run.sink)
    sched.add('depth-first search', _search(run, 'depth-first search', sink_first, False))
    sched.add('reduced depth-first search', _search(run, 'reduced depth-first search', sink_first, True))
    sched.add('structure', _structure(run))
    result = sched.go()
    if result is not None and result.decided_by != _BFS:
        complete = sched.finish_bfs(COMPLETION_BUDGET)
        if complete is not None:
            result = complete
    if result is None:
        result = _undecided(run, sched, time_limit)
    certs = run.structural.certificates if run.structural is not None else []
    return replace(result, certificates=list(certs), explored=_explored(run, sched),
                   elapsed=time.monotonic() - began, cap_reached=bool(run.bfs and run.bfs.cap_reached))
