"""The soundness verdict and its evidence: witnesses, violations, certificates, and their checks.

A verdict never claims more than was decided: ``sound`` and every property
is True, False, or None ("not decided"). Every False comes with evidence: a
firing sequence from [i] that is replayed with :meth:`PetriNet.fire` before
it is reported (:func:`replay`), or, for dead transitions, the structural
certificate (an unmarked siphon) or the complete state space; every True
comes with the complete state space or a checked structural certificate
(:class:`.structural.Certificate`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .exceptions import PetriError
from .net import Marking, PetriNet
from .reachability import ReachabilityGraph, co_reachable
from .structural import Certificate
from .workflow import WorkflowStructure

#: The four properties of a verdict, in report order.
PROPERTIES = ('option_to_complete', 'proper_completion', 'no_dead_transitions', 'bounded')


class VerdictError(PetriError):
    """A witness did not replay under the net's firing rule (an engine defect: the verdict is withheld)."""


@dataclass(frozen=True)
class Witness:
    """A reachable marking and a firing sequence (transition ids) reaching it from the initial marking.

    From the breadth-first search the sequence is a shortest one; from a
    depth-first search it need not be.
    """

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
    ``deadlock``, ``undecided``. ``repeat`` (unbounded only) is the firing
    sequence that can be repeated forever from the witness' marking.
    """

    property: str
    message: str
    witness: Witness | None = None
    transition: str | None = None
    repeat: list[str] | None = None

    def to_dict(self) -> dict[str, object]:
        """JSON form."""
        out: dict[str, object] = {'property': self.property, 'message': self.message,
                                  'witness': self.witness.to_dict() if self.witness else None,
                                  'transition': self.transition}
        if self.repeat is not None:
            out['repeat'] = list(self.repeat)
        return out


@dataclass(frozen=True)
class SoundnessResult:
    """Verdict of :func:`smart_petri.check_soundness`.

    ``sound`` is True when proven, False when refuted with evidence, None when
    not decided within the limits (``decided`` is then False and the
    ``undecided`` violation says what was explored). ``option_to_complete``,
    ``proper_completion``, ``no_dead_transitions`` and ``bounded`` follow the
    same rule. ``certificates`` are the structural arguments used,
    ``decided_by`` names the procedure whose answer won, ``explored`` says
    what each procedure covered.
    """

    sound: bool | None
    decided: bool
    structure: WorkflowStructure
    option_to_complete: bool | None
    proper_completion: bool | None
    no_dead_transitions: bool | None
    bounded: bool | None
    reachable_markings: int
    cap_reached: bool
    violations: list[Violation] = field(default_factory=list)
    certificates: list[Certificate] = field(default_factory=list)
    decided_by: str = ''
    explored: dict[str, object] = field(default_factory=dict)
    elapsed: float = 0.0
    state_space_complete: bool = False
    graph: ReachabilityGraph | None = field(default=None, repr=False, compare=False)

    @property
    def is_wf_net(self) -> bool:
        """The net has the WF-net structure."""
        return self.structure.is_wf_net

    @property
    def counterexample(self) -> str:
        """Human-readable reason(s) why the net is not (proven) sound; empty when sound."""
        return '\n'.join(v.message for v in self.violations)

    def __bool__(self) -> bool:
        return self.sound is True

    def to_dict(self) -> dict[str, object]:
        """The verdict's part of ``smart-petri check --json``."""
        return {'sound': self.sound, 'soundness_decided': self.decided,
                **{p: getattr(self, p) for p in PROPERTIES},
                'decided_by': self.decided_by or None, 'elapsed_s': round(self.elapsed, 4),
                'certificates': [c.to_dict() for c in self.certificates], 'explored': dict(self.explored)}


def names(net: PetriNet, nodes: list[str]) -> str:
    """``a (x), b`` for messages."""
    return ', '.join(net.label(n) for n in nodes)


def replay(net: PetriNet, start: Marking, sequence: list[str], expected: Marking) -> None:
    """Fire ``sequence`` from ``start`` with the net's own firing rule; it must end in ``expected``."""
    try:
        end = net.fire_sequence(start, sequence)
    except PetriError as err:
        raise VerdictError(f'a witness does not replay: {err}') from err
    if end != expected:
        raise VerdictError(f'a witness does not replay: it ends in {end}, not {expected}')


# -- violations, with the messages every procedure shares ----------------------------------------


def improper(net: PetriNet, sink: str, w: Witness) -> Violation:
    """Proper completion fails at ``w`` (M ≥ [o], M ≠ [o])."""
    extra = Marking({p: n - (1 if p == sink else 0) for p, n in w.marking.items()})
    return Violation('proper_completion',
                     f'proper completion fails: {w.describe(net)}, which marks the sink place {net.label(sink)} '
                     f'while tokens remain elsewhere ({extra} besides [{sink}])', w)


def deadlock(net: PetriNet, sink: str, w: Witness, more: str = '') -> Violation:
    """Option to complete fails: ``w`` is a dead marking other than [o]."""
    return Violation('option_to_complete',
                     f'option to complete fails: {w.describe(net)}, a deadlock: no transition is enabled and it is '
                     f'not the final marking [{sink}]{more}', w)


def livelock(net: PetriNet, sink: str, w: Witness, more: str = '') -> Violation:
    """Option to complete fails: [o] cannot be reached from ``w``."""
    return Violation('option_to_complete',
                     f'option to complete fails: {w.describe(net)}, from which the final marking [{sink}] can never '
                     f'be reached (every continuation stays in markings without it{more})', w)


def dead(net: PetriNet, source: str, t: str, why: str = '') -> Violation:
    """Transition ``t`` is dead."""
    return Violation('dead_transition', f'transition {net.label(t)} is dead: it is not enabled in any marking '
                     f'reachable from [{source}]{why}', transition=t)


def pump(net: PetriNet, smaller: Marking, larger: Marking, sequence: list[str], repeat: list[str]) -> Violation:
    """Unbounded: ``sequence`` gives ``smaller``, then ``repeat`` gives ``larger`` > smaller."""
    again = ', '.join(net.label(t) for t in repeat)
    growing = [p for p in net.place_ids if larger[p] > smaller[p]]
    if sequence:
        start = f'{Witness(smaller, sequence).describe(net)}; from there, firing'
    else:
        start = f'from the initial marking {smaller}, firing'
    return Violation(
        'unbounded',
        f'the net is unbounded: {start} {again} gives {larger}, which strictly covers {smaller}, '
        f'so that sequence can be repeated forever and {names(net, growing)} grow(s) without bound',
        Witness(larger, sequence + repeat), repeat=list(repeat))


def check_pump(net: PetriNet, start: Marking, smaller: Marking, larger: Marking, sequence: list[str],
               repeat: list[str]) -> None:
    """Replay a pump: ``sequence`` reaches ``smaller``, ``repeat`` then reaches ``larger``, and larger > smaller."""
    replay(net, start, sequence, smaller)
    replay(net, smaller, repeat, larger)
    if not (larger.covers(smaller) and larger != smaller):
        raise VerdictError(f'a pump does not pump: {larger} does not strictly cover {smaller}')


# -- the verdict of a complete (or stopped) breadth-first graph ------------------------------------


def _graph_violations(net: PetriNet, structure: WorkflowStructure, rg: ReachabilityGraph
                      ) -> tuple[list[Violation], dict[str, bool | None]]:
    sink, final = structure.sink, rg.index(structure.final_marking())
    props: dict[str, bool | None] = dict.fromkeys(PROPERTIES, True if rg.complete else None)
    out: list[Violation] = []
    k = rg.places.index(sink)
    totals = rg.states.sum(axis=1, dtype=np.int64)
    bad = np.nonzero((rg.states[:, k] >= 1) & (totals > 1))[0]
    if bad.size:
        props['proper_completion'] = False
        out.append(improper(net, sink, Witness(rg.marking(int(bad[0])), rg.path(int(bad[0])))))
    if rg.pump is not None:
        props['bounded'] = False
        p = rg.pump
        out.append(pump(net, p.smaller, p.larger, p.sequence, p.repeat))
    stuck = [i for i in rg.dead_markings() if i != final]
    if stuck:
        props['option_to_complete'] = False
        more = f' ({len(stuck)} such dead markings)' if len(stuck) > 1 else ''
        out.append(deadlock(net, sink, Witness(rg.marking(stuck[0]), rg.path(stuck[0])), more))
    if rg.complete:
        ok = co_reachable(len(rg), rg.src, rg.dst, [final] if final is not None else [])
        blocked = np.nonzero(~ok)[0]
        if blocked.size and not stuck:
            out.append(livelock(net, sink, Witness(rg.marking(int(blocked[0])), rg.path(int(blocked[0])))))
        props['option_to_complete'] = not blocked.size
        fired = rg.fired()
        never = [t for t in rg.transitions if t not in fired]
        props['no_dead_transitions'] = not never
        out.extend(dead(net, structure.source, t) for t in never)
    return out, props


def from_graph(net: PetriNet, structure: WorkflowStructure, rg: ReachabilityGraph, *,
               procedure: str = 'breadth-first search') -> SoundnessResult:
    """The verdict a breadth-first graph supports: everything when complete, the violations it shows otherwise."""
    violations, props = _graph_violations(net, structure, rg)
    if rg.complete or violations:
        sound: bool | None = not violations
    else:
        sound = None
    explored = {'breadth_first': {'markings': len(rg), 'levels': rg.depth, 'complete': rg.complete,
                                  'cap_reached': rg.cap_reached, 'timed_out': rg.timed_out}}
    return SoundnessResult(sound, sound is not None, structure, props['option_to_complete'],
                           props['proper_completion'], props['no_dead_transitions'], props['bounded'], len(rg),
                           rg.cap_reached, violations, decided_by=procedure if sound is not None else '',
                           explored=explored, state_space_complete=rg.complete, graph=rg)
