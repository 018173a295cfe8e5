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

import numpy as np

from .coverability import coverability_graph
from .net import Marking, PetriNet
from .reachability import (
    DEFAULT_MAX_STATES,
    CompiledNet,
    ReachabilityGraph,
    co_reachable,
    reachability_graph,
    strongly_connected_components,
)
from .stubborn import reduced_deadlock
from .workflow import WorkflowStructure, check_workflow, short_circuit


@dataclass(frozen=True)
class Witness:
    """A reachable marking and a shortest firing sequence (transition ids) reaching it from the initial marking."""

    marking: Marking
    sequence: list[str]

    def describe(self, net: PetriNet) -> str:
        """``t1 (name), t2 → [p3]``; the empty sequence reads ``the initial marking``."""
        if not self.sequence:
            return f'the initial marking {self.marking}'
        seq = ', '.join(net.label(t) for t in self.sequence)
        return f'firing {seq} gives {self.marking}'

    def to_dict(self) -> dict[str, object]:
        """JSON form."""
        return {'marking': dict(self.marking), 'marking_text': str(self.marking), 'sequence': list(self.sequence)}


@dataclass(frozen=True)
class Violation:
    """One broken property.

    ``property`` is one of ``wf_structure``, ``proper_completion``,
    ``unbounded``, ``option_to_complete``, ``dead_transition``, ``not_live``,
    ``deadlock``, ``undecided``.
    """

    property: str
    message: str
    witness: Witness | None = None
    transition: str | None = None

    def to_dict(self) -> dict[str, object]:
        """JSON form."""
        return {'property': self.property, 'message': self.message,
                'witness': self.witness.to_dict() if self.witness else None, 'transition': self.transition}


@dataclass(frozen=True)
class SoundnessResult:
    """Verdict of :func:`check_soundness`.

    ``sound`` is True only when soundness is proven. ``decided`` is False when
    the state cap stopped exploration before any verdict (then ``sound`` is
    False and the counterexample says so). The three conditions are True,
    False, or None when not established.
    """

    sound: bool
    decided: bool
    structure: WorkflowStructure
    option_to_complete: bool | None
    proper_completion: bool | None
    no_dead_transitions: bool | None
    bounded: bool | None
    reachable_markings: int
    cap_reached: bool
    violations: list[Violation] = field(default_factory=list)

    @property
    def is_wf_net(self) -> bool:
        """The net has the WF-net structure."""
        return self.structure.is_wf_net

    @property
    def counterexample(self) -> str:
        """Human-readable reason(s) why the net is not (proven) sound; empty when sound."""
        return '\n'.join(v.message for v in self.violations)

    def __bool__(self) -> bool:
        return self.sound


def _names(net: PetriNet, nodes: list[str]) -> str:
    return ', '.join(net.label(n) for n in nodes)


def _witness(rg: ReachabilityGraph, i: int) -> Witness:
    return Witness(rg.marking(i), rg.path(i))


def _pump_violation(net: PetriNet, rg: ReachabilityGraph) -> Violation:
    pump = rg.pump
    again = ', '.join(net.label(t) for t in pump.repeat)
    if pump.sequence:
        start = f'{Witness(pump.smaller, pump.sequence).describe(net)}; from there, firing'
    else:
        start = f'from the initial marking {pump.smaller}, firing'
    return Violation(
        'unbounded',
        f'the net is unbounded: {start} {again} gives {pump.larger}, which strictly covers {pump.smaller}, '
        f'so that sequence can be repeated forever and {_names(net, pump.growing)} grow(s) without bound',
        Witness(pump.larger, pump.sequence + pump.repeat))


def _soundness(net: PetriNet, structure: WorkflowStructure, rg: ReachabilityGraph) -> SoundnessResult:
    violations: list[Violation] = []
    sink = structure.sink
    final = rg.index(structure.final_marking())
    k = rg.places.index(sink)
    totals = rg.states.sum(axis=1, dtype=np.int64)
    improper = np.nonzero((rg.states[:, k] >= 1) & (totals > 1))[0]
    proper: bool | None = True if rg.complete else None
    if improper.size:
        proper = False
        w = _witness(rg, int(improper[0]))
        extra = Marking({p: n - (1 if p == sink else 0) for p, n in w.marking.items()})
        violations.append(Violation(
            'proper_completion',
            f'proper completion fails: {w.describe(net)}, which marks the sink place {net.label(sink)} '
            f'while tokens remain elsewhere ({extra} besides [{sink}])', w))
    bounded: bool | None = True if rg.complete else None
    if rg.pump is not None:
        bounded = False
        violations.append(_pump_violation(net, rg))
    option: bool | None = None
    dead_free: bool | None = None
    dead = [i for i in rg.dead_markings() if i != final]
    if dead:
        option = False
        w = _witness(rg, dead[0])
        more = f' ({len(dead)} such dead markings)' if len(dead) > 1 else ''
        violations.append(Violation(
            'option_to_complete',
            f'option to complete fails: {w.describe(net)}, a deadlock: no transition is enabled and it is not '
            f'the final marking [{sink}]{more}', w))
    if rg.complete:
        ok = co_reachable(len(rg), rg.src, rg.dst, [final] if final is not None else [])
        stuck = np.nonzero(~ok)[0]
        if stuck.size and not dead:
            w = _witness(rg, int(stuck[0]))
            violations.append(Violation(
                'option_to_complete',
                f'option to complete fails: {w.describe(net)}, from which the final marking [{sink}] can never be '
                f'reached (every continuation stays in markings without it)', w))
        option = not stuck.size
        fired = rg.fired()
        never = [t for t in rg.transitions if t not in fired]
        dead_free = not never
        for t in never:
            violations.append(Violation(
                'dead_transition', f'transition {net.label(t)} is dead: it is not enabled in any marking '
                f'reachable from [{structure.source}]', transition=t))
    decided = rg.complete or bool(violations)
    if not decided:
        # the cap stopped the full search: a stubborn-set reduced search still finds every deadlock
        final_row = list(net.marking_vector(structure.final_marking()))
        found = reduced_deadlock(rg.compiled, rg.states[0].tolist(), final_row, rg.max_states)
        if found is not None:
            row, seq, explored, _ = found
            w = Witness(net.marking_from_vector(row), [rg.transitions[t] for t in seq])
            option = False
            violations.append(Violation(
                'option_to_complete',
                f'option to complete fails: {w.describe(net)}, a deadlock: no transition is enabled and it is not '
                f'the final marking [{sink}] (found by the partial-order reduced search, {explored} markings, '
                f'after the full search reached its cap; the sequence need not be the shortest)', w))
            decided = True
    if not decided:
        violations.append(Violation(
            'undecided',
            f'soundness not decided: the state cap of {rg.max_states} markings was reached before a verdict. '
            f'Explored: every marking within {max(rg.depth - 1, 0)} firings of [{structure.source}] and some at '
            f'{rg.depth}; among them no improper completion, no deadlock, no pump (M < M\' on a path), and the '
            f'partial-order reduced search found no deadlock either; raise max_states'))
    sound = rg.complete and not violations
    return SoundnessResult(sound, decided, structure, option, proper, dead_free, bounded, len(rg),
                           rg.cap_reached, violations)


def check_soundness(net: PetriNet, *, max_states: int = DEFAULT_MAX_STATES) -> SoundnessResult:
    """Van der Aalst soundness of a WF-net, from the marking [i] (the file's own initial marking is not used).

    A net that is not a WF-net is reported unsound with the structural reasons.
    """
    structure = check_workflow(net)
    if not structure.is_wf_net:
        v = Violation('wf_structure', 'not a WF-net: ' + '; '.join(structure.problems))
        return SoundnessResult(False, True, structure, None, None, None, None, 0, False, [v])
    rg = reachability_graph(net, structure.initial_marking(), max_states=max_states)
    return _soundness(net, structure, rg)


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
    """Everything ``smart-petri check`` prints; see :func:`analyze`."""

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
    reachable_markings: int
    cap_reached: bool
    max_states: int
    deadlocks: list[Witness]
    deadlocks_complete: bool
    dead_transitions: list[str] | None
    violations: list[Violation]
    notes: list[str]

    @property
    def sound(self) -> bool:
        """The net is a sound WF-net."""
        return bool(self.soundness and self.soundness.sound)

    @property
    def ok(self) -> bool:
        """The check passes: a sound WF-net, or a net that is not a WF-net but is bounded and live."""
        if self.structure.is_wf_net:
            return self.sound
        return self.bounded is True and self.live is True

    @property
    def counterexample(self) -> str:
        """The reasons the check fails, one per line (empty when it passes)."""
        return '\n'.join(v.message for v in self.violations)

    def to_dict(self) -> dict[str, object]:
        """The JSON document of ``smart-petri check --json``."""
        s = self.soundness
        return {
            'net': self.net.id,
            'name': self.net.name,
            'places': len(self.net.places),
            'transitions': len(self.net.transitions),
            'arcs': len(self.net.arcs),
            'is_wf_net': self.structure.is_wf_net,
            'source': self.structure.source,
            'sink': self.structure.sink,
            'wf_problems': list(self.structure.problems),
            'sound': self.sound,
            'soundness_decided': s.decided if s else None,
            'option_to_complete': s.option_to_complete if s else None,
            'proper_completion': s.proper_completion if s else None,
            'no_dead_transitions': s.no_dead_transitions if s else None,
            'analysed_from': dict(self.analysed_from),
            'bounded': self.bounded,
            'bound': self.bound,
            'unbounded_places': list(self.unbounded_places),
            'safe': self.safe,
            'live': self.live,
            'liveness_of': self.liveness_of,
            'reachable_markings': self.reachable_markings,
            'cap_reached': self.cap_reached,
            'max_states': self.max_states,
            'deadlocks': [w.to_dict() for w in self.deadlocks],
            'deadlocks_complete': self.deadlocks_complete,
            'dead_transitions': self.dead_transitions,
            'counterexample': self.counterexample or None,
            'violations': [v.to_dict() for v in self.violations],
            'notes': list(self.notes),
            'ok': self.ok,
        }


#: Cap of the Karp–Miller graph ``analyze`` builds for an unbounded net (pure Python, ~0.1 ms a node).
MAX_COVERABILITY_NODES = 20_000  # report details only: the verdict and the pump come from the reachability search

#: Deadlocks listed in a report (the count of all of them is in the message).
MAX_LISTED_DEADLOCKS = 10


def analyze(net: PetriNet, *, marking: Mapping[str, int] | None = None,
            max_states: int = DEFAULT_MAX_STATES) -> NetReport:
    """Analyse the net: WF structure and soundness, boundedness, safeness, deadlocks, dead transitions, liveness.

    A WF-net is analysed from [i] (its soundness marking); ``live`` is then the
    liveness of the short-circuited net N̄ (t*: o → i), which together with
    boundedness is equivalent to soundness, and ``deadlocks`` are the dead
    markings other than [o]. Any other net is analysed from ``marking``
    (default: its initial marking M⁰) and ``live`` is its own liveness.
    """
    structure = check_workflow(net)
    notes: list[str] = []
    cn = CompiledNet(net)
    if structure.is_wf_net:
        start = structure.initial_marking()
        if marking is not None and Marking(marking) != start:
            notes.append(f'a WF-net is analysed from [{structure.source}]; the given marking is not used')
        elif net.initial_marking() and net.initial_marking() != start:
            notes.append(f'the initial marking {net.initial_marking()} of the file is not used: '
                         f'a WF-net is analysed from [{structure.source}]')
    else:
        start = net.initial_marking() if marking is None else Marking(marking)
        if not start:
            notes.append('the initial marking is empty')
    rg = reachability_graph(net, start, max_states=max_states, compiled=cn)
    violations: list[Violation] = []
    soundness: SoundnessResult | None
    if structure.is_wf_net:
        soundness = _soundness(net, structure, rg)
    else:
        soundness = None

    bounds: dict[str, float] = dict(rg.place_bounds())
    unbounded: list[str] = []
    dead_transitions: list[str] | None = None
    if rg.complete:
        bounded: bool | None = True
        fired = rg.fired()
        dead_transitions = [t for t in rg.transitions if t not in fired]
    elif rg.pump is not None:
        bounded = False
        cg = coverability_graph(net, start, max_nodes=min(max_states, MAX_COVERABILITY_NODES))
        unbounded = cg.unbounded_places or list(rg.pump.growing)
        if not cg.cap_reached:
            bounds = cg.bounds()
            fired = cg.fired()
            dead_transitions = [t for t in net.transitions if t not in fired]
        else:
            notes.append(f'the coverability graph reached the cap of {min(max_states, MAX_COVERABILITY_NODES)} '
                         f'nodes: the unbounded places listed may be incomplete, dead transitions are not decided')
        for p in unbounded:
            bounds[p] = float('inf')
    else:
        bounded = None
        notes.append(f'state cap of {max_states} markings reached: bounded, live and dead transitions are '
                     f'not decided')
    bound = int(max(bounds.values(), default=0)) if bounded else None
    if bounded is False:
        safe: bool | None = False
    elif bounded:
        safe = bound <= 1
    else:
        safe = False if max(bounds.values(), default=0) > 1 else None

    final = rg.index(structure.final_marking()) if structure.is_wf_net else None
    dead_idx = [i for i in rg.dead_markings() if i != final]
    deadlocks = [_witness(rg, i) for i in dead_idx[:MAX_LISTED_DEADLOCKS]]
    if len(dead_idx) > MAX_LISTED_DEADLOCKS:
        notes.append(f'{len(dead_idx)} deadlocks; the first {MAX_LISTED_DEADLOCKS} are listed')

    if structure.is_wf_net:
        liveness_of = 'the short-circuited net (t*: o → i)'
        if soundness.sound:
            live: bool | None = True  # N sound ⇔ N̄ live and bounded
        else:
            closed = short_circuit(net, structure)
            rg2 = reachability_graph(closed, start, max_states=max_states)
            live, _ = _liveness(closed, rg2)
            if live is None and rg2.pump is not None:
                notes.append('the short-circuited net is unbounded: its liveness is not decided')
        violations.extend(soundness.violations)
    else:
        liveness_of = 'the net'
        if bounded is False and dead_transitions:
            live = False
            violations.append(Violation('not_live', f'not live: {_names(net, dead_transitions)} are dead',
                                        transition=dead_transitions[0]))
        else:
            live, why = _liveness(net, rg)
            if why is not None:
                violations.append(why)
        if rg.pump is not None:
            violations.append(_pump_violation(net, rg))
        if not rg.complete and rg.pump is None:
            violations.append(Violation('undecided', f'state cap of {max_states} markings reached'))
        if dead_transitions:
            for t in dead_transitions:
                violations.append(Violation('dead_transition', f'transition {net.label(t)} is dead', transition=t))
    return NetReport(net, structure, start, soundness, bounded, bound, bounds,
                     unbounded, safe, live, liveness_of, len(rg), rg.cap_reached, max_states, deadlocks,
                     rg.complete, dead_transitions, violations, notes)
