"""The Petri-net engine of SMART: P/T nets, WF-nets, PNML, analysis (no ROS).

Stable API (import from ``smart_petri``)
================================================

Model (:mod:`.net`)
-------------------
``PetriNet(net_id='net', name=None)`` — a P/T net N = (P, T, F, W) with an
initial marking M⁰.

- ``add_place(id, name=None, initial=0, page=None) -> Place``
- ``add_transition(id, name=None, page=None) -> Transition``
- ``add_arc(source, target, weight=1, arc_id=None, page=None) -> Arc`` — place → transition or
  transition → place, weight ∈ ℕ⁺; a second arc between the same pair is refused.
- ``places: dict[id, Place]``, ``transitions: dict[id, Transition]``, ``arcs: dict[id, Arc]``
  (insertion order = the order of marking vectors, ``place_ids`` / ``transition_ids``).
- ``Place(id, name, initial, page)``, ``Transition(id, name, page)``, ``Arc(id, source, target, weight, page)``;
  ``.label`` = name if set, else id. ``net.label(node)`` = ``'name (id)'`` for messages.
- Ids are unique across the whole net (PNML's rule) and are what every API takes; names are
  free labels, possibly shared: ``net.transitions_named(name) -> list[Transition]`` (the
  supervisor binds handlers by transition name).
- ``preset(node) -> {node: weight}`` (•t for a transition = its input places; •p for a place = its
  input transitions), ``postset(node)`` (t•, p•), ``arc(source, target) -> Arc | None``.

Markings
--------
``Marking`` — immutable, hashable ``Mapping[place_id, int]``; zero entries are dropped,
``m['p']`` is 0 for an unmarked place; ``str(m)`` is multiset notation ``[i]``, ``[p1, 2·p3]``.
``Marking({'p1': 1})`` or ``Marking(p1=1)``. ``net.initial_marking()``, ``net.set_initial(m)``,
``net.marking_vector(m) -> tuple`` / ``net.marking_from_vector(v)``. ``OMEGA`` (= inf) is ω.

Firing rule (the paper's): t is enabled in M iff M(p) ≥ W(p, t) for all p ∈ •t; firing gives
M' = M − W(•t, t) + W(t, t•).

- ``net.enabled(m, t) -> bool``, ``net.enabled_transitions(m) -> list[id]`` (net order)
- ``net.fire(m, t) -> Marking`` (raises ``NotEnabledError`` naming the short places),
  ``net.fire_sequence(m, [t...])``, ``net.is_dead(m)``

WF-nets (:mod:`.workflow`)
--------------------------
``check_workflow(net) -> WorkflowStructure(is_wf_net, source, sink, problems: list[str])``
(one source place, one sink place, every node on a path from source to sink ⇔ N̄ strongly
connected); ``.initial_marking()`` = [i], ``.final_marking()`` = [o].
``short_circuit(net) -> PetriNet`` adds t* (o → i).

PNML (:mod:`.pnml`)
-------------------
``load_pnml(path_or_text, net_id=None) -> PetriNet`` (a path, or PNML text: a str starting with
``<`` or bytes); ``dump_pnml(net) -> str``; ``save_pnml(net, path)``. Bad input raises
``PnmlError`` (``.element``, ``.line``, ``.reason``, ``.source``); nothing is half-loaded.

Soundness and analysis (:mod:`.analysis`)
-----------------------------------------
``check_soundness(net, *, max_states=2_000_000, time_limit=5.0, explore=False) -> SoundnessResult`` —
van der Aalst soundness from [i], decided by the portfolio of :mod:`.portfolio` (structure and the
rank theorem, depth-first searches, breadth-first search; the first verdict wins), or with
``explore`` by the whole breadth-first state space alone. ``sound``, ``option_to_complete``,
``proper_completion``, ``no_dead_transitions``, ``bounded``: True, False, or None only when not
decided within the limits (``decided`` False; never False for "did not finish"). Every False
comes with a witness replayed by :meth:`PetriNet.fire` (``violations: list[Violation(property,
message, witness, transition, repeat)]``, ``counterexample``) or a certificate; every True with
the complete state space or a checked certificate (``certificates: list[Certificate]``).
``decided_by``, ``elapsed``, ``explored``; ``reachable_markings``, ``cap_reached``.

``analyze(net, *, marking=None, max_states=..., time_limit=5.0, explore=False) -> NetReport`` —
everything ``smart-petri check`` prints (``.to_dict()`` is its JSON, ``.ok`` its exit status).

Lower level: ``reachability_graph(net, marking=None, *, max_states, detect_unbounded=True,
deadline=None)`` (``ReachabilityGraph``: ``states`` rows in BFS order, ``src``/``trans``/``dst``
edges, ``offsets``, ``path(i)``, ``index(m)``, ``depth``, ``cap_reached``, ``timed_out``, ``pump``),
``coverability_graph(net, marking=None, *, max_nodes)`` (Karp–Miller, ω),
``strongly_connected_components(n, src, dst)``; ``smart_petri.search.DepthFirst``,
``smart_petri.structural`` (invariants, rank theorem), ``smart_petri.invariants.covered_places``,
``smart_petri.stubborn.reduced_deadlock``; generated nets in ``smart_petri.examples`` and
``smart_petri.generator.random_wf_net``.

Pictures (:mod:`.dot`)
----------------------
``to_dot(net, marking=None) -> str``; ``render(net, path, marking=None)`` writes .dot, or .svg/.png
through Graphviz ``dot`` (raises ``GraphvizMissingError`` when ``dot`` is not installed).

Errors (:mod:`.exceptions`)
---------------------------
``PetriError`` ⊃ ``NetError`` (bad structure or marking), ``NotEnabledError``, ``PnmlError``,
``GraphvizMissingError``.
"""

from importlib import import_module

#: Where each public name lives; modules are imported on first use (PEP 562), so reading a PNML file or
#: running ``smart-petri`` does not import numpy or scipy before it needs them.
_EXPORTS = {
    'DEFAULT_MAX_STATES': 'limits', 'DEFAULT_TIME_LIMIT': 'limits',
    'NetReport': 'analysis', 'SoundnessResult': 'analysis', 'Violation': 'analysis', 'Witness': 'analysis',
    'analyze': 'analysis', 'check_soundness': 'analysis',
    'CoverabilityGraph': 'coverability', 'coverability_graph': 'coverability',
    'render': 'dot', 'to_dot': 'dot',
    'GraphvizMissingError': 'exceptions', 'NetError': 'exceptions', 'NotEnabledError': 'exceptions',
    'PetriError': 'exceptions', 'PnmlError': 'exceptions',
    'OMEGA': 'net', 'Arc': 'net', 'Marking': 'net', 'Page': 'net', 'PetriNet': 'net', 'Place': 'net',
    'Transition': 'net',
    'dump_pnml': 'pnml', 'load_pnml': 'pnml', 'save_pnml': 'pnml',
    'ReachabilityGraph': 'reachability', 'reachability_graph': 'reachability',
    'strongly_connected_components': 'reachability',
    'Certificate': 'structural',
    'WorkflowStructure': 'workflow', 'check_workflow': 'workflow', 'short_circuit': 'workflow',
}


def __getattr__(name: str) -> object:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
    value = getattr(import_module(f'.{module}', __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])


__all__ = [
    'DEFAULT_MAX_STATES',
    'DEFAULT_TIME_LIMIT',
    'OMEGA',
    'Arc',
    'Certificate',
    'CoverabilityGraph',
    'GraphvizMissingError',
    'Marking',
    'NetError',
    'NetReport',
    'NotEnabledError',
    'Page',
    'PetriError',
    'PetriNet',
    'Place',
    'PnmlError',
    'ReachabilityGraph',
    'SoundnessResult',
    'Transition',
    'Violation',
    'Witness',
    'WorkflowStructure',
    'analyze',
    'check_soundness',
    'check_workflow',
    'coverability_graph',
    'dump_pnml',
    'load_pnml',
    'reachability_graph',
    'render',
    'save_pnml',
    'short_circuit',
    'strongly_connected_components',
    'to_dot',
]
