"""Workflow-net structure (van der Aalst): one source place i, one sink place o,
and strongly connected once a transition t* with •t* = {o}, t*• = {i} is added.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

from .exceptions import NetError
from .net import Marking, PetriNet

#: Id of the short-circuit transition added by :func:`short_circuit`.
SHORT_CIRCUIT_ID = 't*'


@dataclass(frozen=True)
class WorkflowStructure:
    """Result of :func:`check_workflow`.

    ``problems`` lists, in plain words, every reason why the net is not a
    WF-net (empty when ``is_wf_net``).
    """

    is_wf_net: bool
    source: str | None
    sink: str | None
    problems: list[str] = field(default_factory=list)

    def initial_marking(self) -> Marking:
        """[i]: one token in the source place."""
        return Marking({self.source: 1}) if self.source else Marking()

    def final_marking(self) -> Marking:
        """[o]: one token in the sink place."""
        return Marking({self.sink: 1}) if self.sink else Marking()


def _reach(start: str, succ: dict[str, list[str]]) -> set[str]:
    seen = {start}
    todo = deque([start])
    while todo:
        node = todo.popleft()
        for nxt in succ[node]:
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    return seen


def check_workflow(net: PetriNet) -> WorkflowStructure:
    """Check the WF-net structure of ``net`` and name every violation."""
    problems: list[str] = []
    sources = [p for p in net.places if not net.preset(p)]
    sinks = [p for p in net.places if not net.postset(p)]
    if not net.places:
        problems.append('the net has no places')
    if len(sources) != 1:
        problems.append(f'a WF-net has exactly one source place (•p = ∅); this net has {len(sources)}'
                        + (f': {", ".join(net.label(p) for p in sources)}' if sources else ''))
    if len(sinks) != 1:
        problems.append(f'a WF-net has exactly one sink place (p• = ∅); this net has {len(sinks)}'
                        + (f': {", ".join(net.label(p) for p in sinks)}' if sinks else ''))
    source = sources[0] if len(sources) == 1 else None
    sink = sinks[0] if len(sinks) == 1 else None
    if source is not None and sink is not None:
        nodes = [*net.places, *net.transitions]
        forward = {n: list(net.postset(n)) for n in nodes}
        backward = {n: list(net.preset(n)) for n in nodes}
        from_i = _reach(source, forward)
        to_o = _reach(sink, backward)
        for n in nodes:
            kind = 'place' if n in net.places else 'transition'
            if n not in from_i:
                problems.append(f'{kind} {net.label(n)} cannot be reached from the source place {net.label(source)}')
            elif n not in to_o:
                problems.append(f'{kind} {net.label(n)} has no path to the sink place {net.label(sink)}')
    return WorkflowStructure(not problems, source, sink, problems)


def short_circuit(net: PetriNet, structure: WorkflowStructure | None = None) -> PetriNet:
    """N̄: a copy of the WF-net with the transition t* (o → i) added, id :data:`SHORT_CIRCUIT_ID`."""
    structure = structure or check_workflow(net)
    if structure.source is None or structure.sink is None:
        raise NetError('short_circuit needs a net with one source and one sink place')
    closed = net.copy()
    tid = SHORT_CIRCUIT_ID
    while tid in closed.transitions or tid in closed.places or tid in closed.arcs:
        tid += '*'
    closed.add_transition(tid, tid)
    closed.add_arc(structure.sink, tid)
    closed.add_arc(tid, structure.source)
    return closed
