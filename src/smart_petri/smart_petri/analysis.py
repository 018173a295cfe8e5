"""Behavioural analysis: boundedness, safeness, deadlocks, dead transitions, liveness and WF-net soundness.

Soundness is van der Aalst's: a WF-net N with source i and sink o is sound iff
(1) option to complete: from every marking reachable from [i], [o] is reachable;
(2) proper completion: every reachable marking M ≥ [o] is [o];
(3) no dead transitions: every transition fires in some reachable marking.
A sound WF-net is bounded, so a net found unbounded is unsound. Each failed
condition comes with a witness: a shortest firing sequence from [i] to the
marking that breaks it (or the transition that never fires).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
import time

import numpy as np

from .coverability import coverability_graph
from .limits import DEFAULT_TIME_LIMIT
from .net import Marking, PetriNet
from .portfolio import portfolio_soundness
from .reachability import (
    DEFAULT_MAX_STATES,
    CompiledNet,
    ReachabilityGraph,
    reachability_graph,
    strongly_connected_components,
)
from .verdict import SoundnessResult, Violation, Witness, from_graph, names
from .workflow import WorkflowStructure, check_workflow, short_circuit

__all__ = ['DEFAULT_TIME_LIMIT', 'NetReport', 'SoundnessResult', 'Violation', 'Witness', 'analyze',
           'check_soundness']

_names = names


def _witness(rg: ReachabilityGraph, i: int) -> Witness:
    return Witness(rg.marking(i), rg.path(i))


def _pump_violation(net: PetriNet, rg: ReachabilityGraph) -> Violation:
    from .verdict import pump
    p = rg.pump
    return pump(net, p.smaller, p.larger, p.sequence, p.repeat)


def _deadline(time_limit: float | None) -> float | None:
    return None if time_limit is None else time.monotonic() + time_limit


def explored_soundness(net: PetriNet, structure: WorkflowStructure, *, max_states: int = DEFAULT_MAX_STATES,
                       time_limit: float | None = None) -> SoundnessResult:
    """The exact search alone: the whole breadth-first state space (up to the cap and the time limit)."""
    began = time.monotonic()
    rg = reachability_graph(net, structure.initial_marking(), max_states=max_states, deadline=_deadline(time_limit))
    res = from_graph(net, structure, rg)
    if not res.decided:
        why = (f'the state cap of {rg.max_states} markings was reached' if rg.cap_reached
               else f'the time limit of {time_limit:g} s passed')
        res.violations.append(Violation(
            'undecided',
            f'soundness not decided: {why} before a verdict. Explored: every marking within '
            f'{max(rg.depth - 1, 0)} firings of [{structure.source}] and some at {rg.depth}; among them no improper '
            f'completion, no deadlock, no pump (M < M\' on a path)'))
    from dataclasses import replace
    return replace(res, elapsed=time.monotonic() - began)


def check_soundness(net: PetriNet, *, max_states: int = DEFAULT_MAX_STATES,
                    time_limit: float | None = DEFAULT_TIME_LIMIT, explore: bool = False,
                    helper: object = None) -> SoundnessResult:
    """Van der Aalst soundness of a WF-net, from the marking [i] (the file's own initial marking is not used).

    The portfolio of :mod:`.portfolio` decides (the first verdict of the
    structural, depth-first and breadth-first procedures); ``explore`` uses
    the breadth-first search of the whole state space alone (the exact
    reference). Within ``time_limit`` seconds (None: no limit but the state
    cap) the answer is sound (True, with the complete state space or a
    structural certificate), unsound (False, with a replayed witness), or not
    decided (None, with what was explored). A net that is not a WF-net is
    reported unsound with the structural reasons. ``helper``: a
    :class:`.helper.StructureHelper` that computes the structure in another
    process (the command line's; None: in this one).
    """
    structure = check_workflow(net)
    if not structure.is_wf_net:
        v = Violation('wf_structure', 'not a WF-net: ' + '; '.join(structure.problems))
        return SoundnessResult(False, True, structure, None, None, None, None, 0, False, [v], decided_by='structure')
    if explore:
        return explored_soundness(net, structure, max_states=max_states, time_limit=time_limit)
    return portfolio_soundness(net, structure, time_limit=time_limit, max_states=max_states, helper=helper)


# -- liveness -----------------------------------------------------------------------------------


def _liveness(net: PetriNet, rg: ReachabilityGraph) -> tuple[bool | None, Violation | None]:
    """Liveness from the reachability graph: every transition fires again from every reachable marking."""
    dead = rg.dead_markings()
    if dead:
        w = _witness(rg, dead[0])
        return False, Violation('not_live', f'not live: {w.describe(net)}, where no transition is enabled', w)
    if not rg.complete:
        return None, None
    n = len(rg)
    comp = strongly_connected_components(n, rg.src, rg.dst)
    n_comp = int(comp.max()) + 1 if n else 0
    leaves = np.ones(n_comp, dtype=bool)
    cs, cd = comp[rg.src], comp[rg.dst]
    leaves[cs[cs != cd]] = False
    internal = cs == cd
    want = set(range(len(rg.transitions)))
    # transitions firing inside each bottom component
    pairs = np.unique(np.stack([cs[internal], rg.trans[internal]], axis=1), axis=0) if internal.any() \
        else np.zeros((0, 2), dtype=np.int64)
    inside: dict[int, set[int]] = {}
    for c, t in pairs.tolist():
        inside.setdefault(c, set()).add(t)
    for c in np.nonzero(leaves)[0].tolist():
        missing = want - inside.get(c, set())
        if missing:
            first = int(np.nonzero(comp == c)[0][0])
            w = _witness(rg, first)
            names = _names(net, [rg.transitions[t] for t in sorted(missing)])
            return False, Violation(
                'not_live', f'not live: {w.describe(net)}, after which {names} can never fire again', w,
                rg.transitions[min(missing)])
    return True, None


# -- everything -------------------------------------------------------------------------------


@dataclass
class NetReport:
    """Everything ``smart-petri check`` prints; see :func:`analyze`.

    Fields that need the whole state space (``bound``, ``reachable_markings``,
    the full ``deadlocks`` list, ``dead_transitions``) are None when it was not
    explored; ``bounded``, ``safe`` and ``live`` then come from the verdict's
    evidence or are None ("not decided").
    """

    net: PetriNet
    structure: WorkflowStructure
    analysed_from: Marking
    soundness: SoundnessResult | None
    bounded: bool | None
    bound: int | None
    place_bounds: dict[str, float]
    unbounded_places: list[str]
    safe: bool | None
    live: bool | None
    liveness_of: str
    reachable_markings: int | None
    cap_reached: bool
    max_states: int
    deadlocks: list[Witness]
    deadlocks_complete: bool
    dead_transitions: list[str] | None
    violations: list[Violation]
    notes: list[str]
    time_limit: float | None = None
    explored_markings: int = 0

    @property
    def sound(self) -> bool | None:
        """The WF-net's soundness (True, False, None = not decided); False for a net that is not a WF-net."""
        if self.soundness is None:
            return False
        return self.soundness.sound

    @property
    def ok(self) -> bool:
        """The check passes: a sound WF-net, or a net that is not a WF-net but is bounded and live."""
        if self.structure.is_wf_net:
            return self.sound is True
        return self.bounded is True and self.live is True

    @property
    def counterexample(self) -> str:
        """The reasons the check fails, one per line (empty when it passes)."""
        return '\n'.join(v.message for v in self.violations)

    def to_dict(self) -> dict[str, object]:
        """The JSON document of ``smart-petri check --json``."""
        s = self.soundness
        verdict = s.to_dict() if s is not None else {
            'sound': False, 'soundness_decided': True, 'option_to_complete': None, 'proper_completion': None,
            'no_dead_transitions': None, 'decided_by': 'structure', 'certificates': [], 'explored': {}}
        verdict.pop('bounded', None)
        return {
            'net': self.net.id, 'name': self.net.name, 'places': len(self.net.places),
            'transitions': len(self.net.transitions), 'arcs': len(self.net.arcs),
            'is_wf_net': self.structure.is_wf_net, 'source': self.structure.source, 'sink': self.structure.sink,
            'wf_problems': list(self.structure.problems),
            **verdict,
            'analysed_from': dict(self.analysed_from),
            'bounded': self.bounded, 'bound': self.bound, 'unbounded_places': list(self.unbounded_places),
            'safe': self.safe, 'live': self.live, 'liveness_of': self.liveness_of,
            'reachable_markings': self.reachable_markings, 'explored_markings': self.explored_markings,
            'cap_reached': self.cap_reached, 'max_states': self.max_states, 'time_limit_s': self.time_limit,
            'deadlocks': [w.to_dict() for w in self.deadlocks], 'deadlocks_complete': self.deadlocks_complete,
            'dead_transitions': self.dead_transitions,
            'counterexample': self.counterexample or None,
            'violations': [v.to_dict() for v in self.violations],
            'notes': list(self.notes), 'ok': self.ok,
        }


#: Cap of the Karp–Miller graph ``analyze`` builds for an unbounded net (pure Python, ~0.1 ms a node).
MAX_COVERABILITY_NODES = 20_000  # report details only: the verdict and the pump come from the reachability search

#: Deadlocks listed in a report (the count of all of them is in the message).
MAX_LISTED_DEADLOCKS = 10


@dataclass
class _Facts:
    """What ``analyze`` collects before it builds the report."""

    bounded: bool | None = None
    bound: int | None = None
    bounds: dict[str, float] = field(default_factory=dict)
    unbounded: list[str] = field(default_factory=list)
    safe: bool | None = None
    live: bool | None = None
    deadlocks: list[Witness] = field(default_factory=list)
    dead_transitions: list[str] | None = None
    violations: list[Violation] = field(default_factory=list)


def _start(net: PetriNet, structure: WorkflowStructure, marking: Mapping[str, int] | None,
           notes: list[str]) -> Marking:
    if structure.is_wf_net:
        start = structure.initial_marking()
        if marking is not None and Marking(marking) != start:
            notes.append(f'a WF-net is analysed from [{structure.source}]; the given marking is not used')
        elif net.initial_marking() and net.initial_marking() != start:
            notes.append(f'the initial marking {net.initial_marking()} of the file is not used: '
                         f'a WF-net is analysed from [{structure.source}]')
        return start
    start = net.initial_marking() if marking is None else Marking(marking)
    if not start:
        notes.append('the initial marking is empty')
    return start


def _graph_facts(net: PetriNet, rg: ReachabilityGraph, start: Marking, max_states: int,
                 notes: list[str], coverability: bool) -> _Facts:
    """Bounds, boundedness, safeness and dead transitions from a (complete or pumped) graph.

    For an unbounded net the ω places and dead transitions come from a capped
    Karp–Miller graph when ``coverability`` (``--explore``); otherwise the
    pump's growing places are listed.
    """
    f = _Facts(bounds=dict(rg.place_bounds()))
    if rg.complete:
        f.bounded = True
        fired = rg.fired()
        f.dead_transitions = [t for t in rg.transitions if t not in fired]
    elif rg.pump is not None and not coverability:
        if not _small_coverability(net, start, f):
            f.bounded = False
            f.unbounded = list(rg.pump.growing)
            notes.append('unbounded places: those the pump grows (the Karp–Miller graph of --explore lists every '
                         'one)')
        for p in f.unbounded:
            f.bounds[p] = float('inf')
    elif rg.pump is not None:
        f.bounded = False
        cap = min(max_states, MAX_COVERABILITY_NODES)
        cg = coverability_graph(net, start, max_nodes=cap)
        f.unbounded = cg.unbounded_places or list(rg.pump.growing)
        if not cg.cap_reached:
            f.bounds = cg.bounds()
            fired = cg.fired()
            f.dead_transitions = [t for t in net.transitions if t not in fired]
        else:
            notes.append(f'the coverability graph reached the cap of {cap} nodes: the unbounded places listed may '
                         f'be incomplete, dead transitions are not decided')
        for p in f.unbounded:
            f.bounds[p] = float('inf')
    else:
        why = f'state cap of {max_states} markings reached' if rg.cap_reached else 'time limit reached'
        notes.append(f'{why}: bounded, live and dead transitions are not decided')
    f.bound = int(max(f.bounds.values(), default=0)) if f.bounded else None
    if f.bounded is False:
        f.safe = False
    elif f.bounded:
        f.safe = f.bound <= 1
    else:
        f.safe = False if max(f.bounds.values(), default=0) > 1 else None
    return f


#: Without ``explore``, the Karp–Miller graph of an unbounded net is built only up to this many nodes.
QUICK_COVERABILITY_NODES = 2_000


def _small_coverability(net: PetriNet, start: Marking, f: _Facts) -> bool:
    """Fill the ω places and dead transitions from a Karp–Miller graph if a small one is complete."""
    cg = coverability_graph(net, start, max_nodes=QUICK_COVERABILITY_NODES)
    if cg.cap_reached:
        return False
    f.bounded = False
    f.unbounded = cg.unbounded_places
    f.bounds = cg.bounds()
    fired = cg.fired()
    f.dead_transitions = [t for t in net.transitions if t not in fired]
    return True


def _verdict_facts(net: PetriNet, sr: SoundnessResult) -> _Facts:
    """What the verdict's evidence says when the state space was not explored."""
    f = _Facts(bounded=sr.bounded)
    cert = next((c for c in sr.certificates if c.proves == 'bounded'), None)
    if cert is not None and all(b <= 1 for b in cert.data['place_bounds'].values()):
        f.safe = True
    if sr.bounded is False:
        f.safe = False
        pumped = next(v for v in sr.violations if v.property == 'unbounded')
        larger = pumped.witness.marking
        smaller = net.fire_sequence(sr.structure.initial_marking(),
                                    pumped.witness.sequence[:len(pumped.witness.sequence) - len(pumped.repeat)])
        f.unbounded = [p for p in net.place_ids if larger[p] > smaller[p]]
    for v in sr.violations:
        if v.property == 'option_to_complete' and v.witness and net.is_dead(v.witness.marking):
            f.deadlocks.append(v.witness)
    dead = [v.transition for v in sr.violations if v.property == 'dead_transition']
    f.dead_transitions = dead if dead or sr.no_dead_transitions is False else (
        [] if sr.no_dead_transitions else None)
    if sr.sound:
        f.live = True  # N sound ⇔ N̄ live and bounded
    elif any(w.marking[sr.structure.sink] == 0 for w in f.deadlocks):
        f.live = False  # a dead marking without a token on o is dead in N̄ too
    return f


def _wf_liveness(net: PetriNet, structure: WorkflowStructure, sr: SoundnessResult, start: Marking,
                 max_states: int, deadline: float | None, notes: list[str]) -> bool | None:
    if sr.sound:
        return True  # N sound ⇔ N̄ live and bounded
    closed = short_circuit(net, structure)
    rg2 = reachability_graph(closed, start, max_states=max_states, deadline=deadline)
    live, _ = _liveness(closed, rg2)
    if live is None and rg2.pump is not None:
        notes.append('the short-circuited net is unbounded: its liveness is not decided')
    return live


def _other_net(net: PetriNet, rg: ReachabilityGraph, f: _Facts, max_states: int) -> None:
    """Liveness and the violations of a net that is not a WF-net (its own liveness, from its marking)."""
    if f.bounded is False and f.dead_transitions:
        f.live = False
        f.violations.append(Violation('not_live', f'not live: {_names(net, f.dead_transitions)} are dead',
                                      transition=f.dead_transitions[0]))
    else:
        f.live, why = _liveness(net, rg)
        if why is not None:
            f.violations.append(why)
    if rg.pump is not None:
        f.violations.append(_pump_violation(net, rg))
    if not rg.complete and rg.pump is None:
        what = f'state cap of {max_states} markings reached' if rg.cap_reached else 'time limit reached'
        f.violations.append(Violation('undecided', what))
    for t in f.dead_transitions or []:
        f.violations.append(Violation('dead_transition', f'transition {net.label(t)} is dead', transition=t))


#: Without ``explore``, seconds the breadth-first search of a net that is not a WF-net gets (its verdict,
#: "not a WF-net", is immediate; bound and liveness are best effort), and then a depth-first pump search.
QUICK_BFS = 0.3
QUICK_DFS = 0.2


def _explore_other(net: PetriNet, start: Marking, max_states: int, deadline: float | None, explore: bool
                   ) -> tuple[ReachabilityGraph, Violation | None]:
    """A net that is not a WF-net: its breadth-first graph (the whole one with ``explore``, else what
    :data:`QUICK_BFS` seconds give); if unfinished, a depth-first search for a pump (common here: a
    transition that lost its input arc)."""
    cn = CompiledNet(net) if explore else CompiledNet(net, 500, 0.05)  # the pump filter's Farkas, bounded
    if not explore:
        soon = time.monotonic() + QUICK_BFS
        deadline = soon if deadline is None else min(soon, deadline)
    rg = reachability_graph(net, start, max_states=max_states, compiled=cn, deadline=deadline)
    if explore or rg.complete or rg.pump is not None or not cn.pump_possible:
        return rg, None
    from .search import DepthFirst
    from .verdict import check_pump, pump
    dfs = DepthFirst(cn, [int(v) for v in cn.vector(start)], None, list(range(len(cn.transitions))), sink=None,
                     pumps=True, name='depth-first search')
    gen, found = dfs.run(), None
    stop = time.monotonic() + QUICK_DFS
    try:
        while time.monotonic() < stop:
            next(gen)
    except StopIteration as done:
        found = done.value
    if found is not None and found.kind == 'pump':
        seq, rep = [cn.transitions[t] for t in found.sequence], [cn.transitions[t] for t in found.repeat]
        smaller, larger = net.marking_from_vector(found.marking), net.marking_from_vector(found.larger)
        check_pump(net, start, smaller, larger, seq, rep)
        return rg, pump(net, smaller, larger, seq, rep)
    return rg, None


def _pumped_report(net: PetriNet, structure: WorkflowStructure, start: Marking, v: Violation, max_states: int,
                   time_limit: float | None, notes: list[str]) -> NetReport:
    """The report of a net that is not a WF-net, found unbounded by the depth-first search."""
    smaller = net.fire_sequence(start, v.witness.sequence[:len(v.witness.sequence) - len(v.repeat)])
    growing = [p for p in net.place_ids if v.witness.marking[p] > smaller[p]]
    notes.append('unbounded (the depth-first search found the pump): liveness, the bound and dead transitions are '
                 'not decided (--explore builds the Karp–Miller graph)')
    return NetReport(net, structure, start, None, False, None, dict.fromkeys(growing, float('inf')), growing, False,
                     None, 'the net', None, False, max_states, [], False, None, [v], notes, time_limit, 0)


def analyze(net: PetriNet, *, marking: Mapping[str, int] | None = None, max_states: int = DEFAULT_MAX_STATES,
            time_limit: float | None = DEFAULT_TIME_LIMIT, explore: bool = False, helper: object = None) -> NetReport:
    """Analyse the net: WF structure and soundness, boundedness, safeness, deadlocks, dead transitions, liveness.

    A WF-net is analysed from [i] (its soundness marking) by the portfolio
    of :func:`check_soundness`; when its breadth-first search finished (small
    nets), or with ``explore`` (the whole state space, the exact search), the
    report also has the bound, every deadlock and the dead transitions, and
    ``live`` is the liveness of the short-circuited net N̄ (t*: o → i),
    which together with boundedness is equivalent to soundness. Any other
    net is explored from ``marking`` (default: its initial marking M⁰) and
    ``live`` is its own liveness. ``time_limit`` bounds each exploration.
    """
    structure = check_workflow(net)
    notes: list[str] = []
    start = _start(net, structure, marking, notes)
    deadline = _deadline(time_limit)
    sr: SoundnessResult | None = None
    rg: ReachabilityGraph | None = None
    if structure.is_wf_net:
        sr = check_soundness(net, max_states=max_states, time_limit=time_limit, explore=explore, helper=helper)
        rg = sr.graph if (explore or (sr.graph is not None and (sr.graph.complete or sr.graph.pump))) else None
    else:
        rg, pumped = _explore_other(net, start, max_states, deadline, explore)
        if pumped is not None:
            return _pumped_report(net, structure, start, pumped, max_states, time_limit, notes)
    if rg is not None:
        f = _graph_facts(net, rg, start, max_states, notes, explore)
        final = rg.index(structure.final_marking()) if structure.is_wf_net else None
        dead_idx = [i for i in rg.dead_markings() if i != final]
        f.deadlocks = [_witness(rg, i) for i in dead_idx[:MAX_LISTED_DEADLOCKS]]
        if len(dead_idx) > MAX_LISTED_DEADLOCKS:
            notes.append(f'{len(dead_idx)} deadlocks; the first {MAX_LISTED_DEADLOCKS} are listed')
    else:
        f = _verdict_facts(net, sr)
        notes.append('the state space was not explored completely: bound, reachable markings and the full list of '
                     'deadlocks are not given (--explore asks for them)')
    if sr is not None:
        if rg is not None:
            f.live = _wf_liveness(net, structure, sr, start, max_states, deadline, notes)
        f.violations.extend(sr.violations)
        liveness_of = 'the short-circuited net (t*: o → i)'
    else:
        _other_net(net, rg, f, max_states)
        liveness_of = 'the net'
    explored = len(rg) if rg is not None else max((v.get('markings', 0) for v in sr.explored.values()
                                                   if isinstance(v, dict)), default=0)
    reachable = len(rg) if rg is not None and rg.complete else None
    return NetReport(net, structure, start, sr, f.bounded, f.bound, f.bounds, f.unbounded, f.safe, f.live,
                     liveness_of, reachable, (rg is not None and rg.cap_reached) or (sr is not None and sr.cap_reached),
                     max_states, f.deadlocks, bool(rg is not None and rg.complete), f.dead_transitions, f.violations,
                     notes, time_limit, explored)
