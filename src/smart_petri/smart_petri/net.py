"""Place/transition nets N = (P, T, F, W) and their markings.

The firing rule is the paper's (section 3.3): •t is the set of input places of
transition t and t• its output places, each arc with a weight W(f) ∈ ℕ⁺.
t is enabled in marking M iff M(p) ≥ W(p, t) for every p ∈ •t; firing it gives
M'(p) = M(p) − W(p, t) + W(t, p).

Nodes are identified by their ``id`` (unique in the net, as PNML demands);
``name`` is an optional human label (several nodes may share one). The
supervisor binds transition *names* to handlers; everything else uses ids.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
import math
from numbers import Integral
from typing import Any

from .exceptions import NetError, NotEnabledError

#: The ω of a coverability marking ("arbitrarily many tokens").
OMEGA: float = math.inf


class Marking(Mapping[str, int]):
    """An immutable, hashable marking M: P → ℕ, keyed by place id.

    Places with zero tokens are not stored; ``m['p']`` is 0 for any place
    not marked. Values may be :data:`OMEGA` in coverability markings.
    """

    __slots__ = ('_hash', '_tokens')

    def __init__(self, tokens: Mapping[str, int] | Iterable[tuple[str, int]] | None = None, **kw: int) -> None:
        items = dict(tokens or {})
        items.update(kw)
        clean: dict[str, int] = {}
        for place, count in items.items():
            if count != OMEGA:
                if not isinstance(count, Integral) or isinstance(count, bool):
                    raise NetError(f'marking of place {place!r}: token count must be an integer, got {count!r}')
                count = int(count)
            if count < 0:
                raise NetError(f'marking of place {place!r}: token count must be >= 0, got {count}')
            if count:
                clean[place] = count
        self._tokens = dict(sorted(clean.items()))
        self._hash = hash(frozenset(self._tokens.items()))

    def __getitem__(self, place: str) -> int:
        return self._tokens.get(place, 0)

    def __contains__(self, place: object) -> bool:
        return place in self._tokens

    def __iter__(self) -> Iterator[str]:
        return iter(self._tokens)

    def __len__(self) -> int:
        return len(self._tokens)

    def __hash__(self) -> int:
        return self._hash

    def __eq__(self, other: object) -> bool:
        if isinstance(other, Marking):
            return self._tokens == other._tokens
        if isinstance(other, Mapping):
            return self._tokens == {k: v for k, v in other.items() if v}
        return NotImplemented

    def covers(self, other: Mapping[str, int]) -> bool:
        """True iff self(p) ≥ other(p) for every place p."""
        return all(self[p] >= n for p, n in other.items())

    def total(self) -> float:
        """Number of tokens in the marking (OMEGA if any place is ω)."""
        return sum(self._tokens.values())

    def __repr__(self) -> str:
        return f'Marking({self._tokens!r})'

    def __str__(self) -> str:
        """Multiset notation: ``[i]``, ``[p1, 2·p3]``, ``[ω·p2]``, ``[]``."""
        parts = []
        for place, count in self._tokens.items():
            if count == 1:
                parts.append(place)
            elif count == OMEGA:
                parts.append(f'ω·{place}')
            else:
                parts.append(f'{count}·{place}')
        return '[' + ', '.join(parts) + ']'


@dataclass
class Place:
    """A place (condition). ``initial`` is its token count in the initial marking M⁰."""

    id: str
    name: str | None = None
    initial: int = 0
    page: str | None = None
    #: PNML children kept verbatim for re-export (graphics, toolspecific, unknown labels).
    extras: list[Any] = field(default_factory=list, repr=False)
    #: non-text children of the name / initialMarking labels (their graphics, toolspecific).
    label_extras: dict[str, list[Any]] = field(default_factory=dict, repr=False)

    @property
    def label(self) -> str:
        """The name if it has one, else the id."""
        return self.name if self.name else self.id


@dataclass
class Transition:
    """A transition (task)."""

    id: str
    name: str | None = None
    page: str | None = None
    extras: list[Any] = field(default_factory=list, repr=False)
    label_extras: dict[str, list[Any]] = field(default_factory=dict, repr=False)

    @property
    def label(self) -> str:
        """The name if it has one, else the id."""
        return self.name if self.name else self.id


@dataclass
class Arc:
    """An arc of the flow relation F, from a place to a transition or back, with weight W ∈ ℕ⁺."""

    id: str
    source: str
    target: str
    weight: int = 1
    page: str | None = None
    extras: list[Any] = field(default_factory=list, repr=False)
    label_extras: dict[str, list[Any]] = field(default_factory=dict, repr=False)


@dataclass
class Page:
    """A PNML page: a drawing sheet. Pages do not change the semantics."""

    id: str
    name: str | None = None
    parent: str | None = None
    extras: list[Any] = field(default_factory=list, repr=False)
    label_extras: dict[str, list[Any]] = field(default_factory=dict, repr=False)


class PetriNet:
    """A P/T net with an initial marking.

    Build one with :meth:`add_place`, :meth:`add_transition`, :meth:`add_arc`
    (or load it with :func:`smart_petri.load_pnml`). Places and
    transitions keep their insertion order, which is the order of marking
    vectors (:attr:`place_ids`) and of :meth:`enabled_transitions`.
    """

    def __init__(self, net_id: str = 'net', name: str | None = None) -> None:
        self.id = net_id
        self.name = name
        #: PNML net type URI the net was read with (written back as the P/T type).
        self.type: str | None = None
        self.places: dict[str, Place] = {}
        self.transitions: dict[str, Transition] = {}
        self.arcs: dict[str, Arc] = {}
        self.pages: dict[str, Page] = {}
        #: final markings as PM4Py writes them (``<finalmarkings>``), kept for re-export.
        self.final_markings: list[Marking] = []
        self.extras: list[Any] = []
        self.label_extras: dict[str, list[Any]] = {}
        self._pre: dict[str, dict[str, int]] = {}  # node -> {input node: weight}
        self._post: dict[str, dict[str, int]] = {}  # node -> {output node: weight}
        self._arc_between: dict[tuple[str, str], str] = {}

    # -- building -----------------------------------------------------------------------------

    def _check_new_id(self, node_id: str) -> None:
        if not isinstance(node_id, str) or not node_id:
            raise NetError(f'node id must be a non-empty string, got {node_id!r}')
        if node_id in self.places or node_id in self.transitions or node_id in self.arcs or node_id in self.pages:
            raise NetError(f'id {node_id!r} is used twice')

    def add_page(self, page_id: str, name: str | None = None, parent: str | None = None) -> Page:
        """Add a page (drawing sheet); nodes name it with their ``page`` argument."""
        self._check_new_id(page_id)
        if parent is not None and parent not in self.pages:
            raise NetError(f'page {page_id!r}: parent page {parent!r} does not exist')
        page = Page(page_id, name, parent)
        self.pages[page_id] = page
        return page

    def add_place(self, place_id: str, name: str | None = None, initial: int = 0, page: str | None = None) -> Place:
        """Add a place with ``initial`` tokens in M⁰."""
        self._check_new_id(place_id)
        if not isinstance(initial, int) or isinstance(initial, bool) or initial < 0:
            raise NetError(f'place {place_id!r}: initial marking must be an integer >= 0, got {initial!r}')
        _check_page(self, place_id, page)
        place = Place(place_id, name, initial, page)
        self.places[place_id] = place
        self._pre[place_id] = {}
        self._post[place_id] = {}
        return place

    def add_transition(self, transition_id: str, name: str | None = None, page: str | None = None) -> Transition:
        """Add a transition."""
        self._check_new_id(transition_id)
        _check_page(self, transition_id, page)
        transition = Transition(transition_id, name, page)
        self.transitions[transition_id] = transition
        self._pre[transition_id] = {}
        self._post[transition_id] = {}
        return transition

    def add_arc(self, source: str, target: str, weight: int = 1, arc_id: str | None = None,
                page: str | None = None) -> Arc:
        """Add an arc source → target (place → transition or transition → place) of the given weight."""
        if arc_id is None:
            arc_id = f'a_{source}_{target}'
            n = 1
            while arc_id in self.arcs or arc_id in self.places or arc_id in self.transitions or arc_id in self.pages:
                n += 1
                arc_id = f'a_{source}_{target}_{n}'
        self._check_new_id(arc_id)
        what = f'arc {arc_id!r} ({source} → {target})'
        for end, role in ((source, 'source'), (target, 'target')):
            if end not in self.places and end not in self.transitions:
                raise NetError(f'{what}: {role} {end!r} is not a place or transition of the net')
        if (source in self.places) == (target in self.places):
            kind = 'places' if source in self.places else 'transitions'
            raise NetError(f'{what}: an arc must join a place and a transition, not two {kind}')
        if not isinstance(weight, int) or isinstance(weight, bool) or weight < 1:
            raise NetError(f'{what}: weight must be an integer >= 1, got {weight!r}')
        if (source, target) in self._arc_between:
            # parallel arcs are refused, not merged (docs/petri.md): one arc with the summed weight says the same
            raise NetError(f'{what}: duplicates arc {self._arc_between[(source, target)]!r} (parallel arcs are not '
                           f'merged: give one arc the sum of their weights as its inscription)')
        _check_page(self, arc_id, page)
        arc = Arc(arc_id, source, target, weight, page)
        self.arcs[arc_id] = arc
        self._post[source][target] = weight
        self._pre[target][source] = weight
        self._arc_between[(source, target)] = arc_id
        return arc

    def set_initial(self, marking: Mapping[str, int]) -> None:
        """Replace the initial marking M⁰ (places not named get 0 tokens)."""
        m = Marking(marking)
        for p in m:
            if p not in self.places:
                raise NetError(f'initial marking: {p!r} is not a place of the net')
        for place in self.places.values():
            place.initial = m[place.id]

    # -- structure ----------------------------------------------------------------------------

    @property
    def place_ids(self) -> list[str]:
        """Place ids in net order: the order of marking vectors."""
        return list(self.places)

    @property
    def transition_ids(self) -> list[str]:
        """Transition ids in net order."""
        return list(self.transitions)

    def preset(self, node: str) -> dict[str, int]:
        """•node with arc weights: for a transition its input places, for a place its input transitions."""
        try:
            return dict(self._pre[node])
        except KeyError:
            raise NetError(f'{node!r} is not a place or transition of the net') from None

    def postset(self, node: str) -> dict[str, int]:
        """node• with arc weights: for a transition its output places, for a place its output transitions."""
        try:
            return dict(self._post[node])
        except KeyError:
            raise NetError(f'{node!r} is not a place or transition of the net') from None

    def arc(self, source: str, target: str) -> Arc | None:
        """The arc source → target, or None."""
        arc_id = self._arc_between.get((source, target))
        return self.arcs[arc_id] if arc_id is not None else None

    def transitions_named(self, name: str) -> list[Transition]:
        """Transitions whose name is ``name`` (in net order); may be several or none."""
        return [t for t in self.transitions.values() if t.name == name]

    def label(self, node: str) -> str:
        """Human label of a node: ``name (id)`` when they differ, else the id."""
        obj = self.places.get(node) or self.transitions.get(node)
        if obj is None or not obj.name or obj.name == node:
            return node
        return f'{obj.name} ({node})'

    # -- markings and the firing rule ---------------------------------------------------------

    def initial_marking(self) -> Marking:
        """M⁰ as given by the places' ``initial`` counts."""
        return Marking({p.id: p.initial for p in self.places.values()})

    def _transition(self, transition: str) -> None:
        if transition not in self.transitions:
            raise NetError(f'{transition!r} is not a transition of the net')

    def enabled(self, marking: Mapping[str, int], transition: str) -> bool:
        """True iff M(p) ≥ W(p, t) for every p ∈ •t."""
        self._transition(transition)
        return all(marking.get(p, 0) >= w for p, w in self._pre[transition].items())

    def enabled_transitions(self, marking: Mapping[str, int]) -> list[str]:
        """Ids of the transitions enabled in ``marking``, in net order."""
        return [t for t in self.transitions if all(marking.get(p, 0) >= w for p, w in self._pre[t].items())]

    def fire(self, marking: Mapping[str, int], transition: str) -> Marking:
        """Fire ``transition`` in ``marking``: M' = M − W(•t, t) + W(t, t•).

        Raises:
            NotEnabledError: the transition is not enabled in ``marking``.
        """
        self._transition(transition)
        pre = self._pre[transition]
        missing = {p: (w, marking.get(p, 0)) for p, w in pre.items() if marking.get(p, 0) < w}
        if missing:
            raise NotEnabledError(transition, missing)
        tokens = dict(marking)
        for p, w in pre.items():
            tokens[p] = tokens.get(p, 0) - w
        for p, w in self._post[transition].items():
            tokens[p] = tokens.get(p, 0) + w
        return Marking(tokens)

    def fire_sequence(self, marking: Mapping[str, int], transitions: Iterable[str]) -> Marking:
        """Fire the transitions one after another; raises NotEnabledError at the first one that is not enabled."""
        m = Marking(marking)
        for t in transitions:
            m = self.fire(m, t)
        return m

    def is_dead(self, marking: Mapping[str, int]) -> bool:
        """True iff no transition is enabled in ``marking``."""
        return not self.enabled_transitions(marking)

    # -- vectors ------------------------------------------------------------------------------

    def marking_vector(self, marking: Mapping[str, int]) -> tuple[int, ...]:
        """The marking as a tuple in :attr:`place_ids` order."""
        for p in marking:
            if p not in self.places:
                raise NetError(f'marking names {p!r}, which is not a place of the net')
        return tuple(marking.get(p, 0) for p in self.places)

    def marking_from_vector(self, vector: Iterable[int]) -> Marking:
        """The Marking of a vector in :attr:`place_ids` order."""
        values = list(vector)
        if len(values) != len(self.places):
            raise NetError(f'marking vector has {len(values)} entries, the net has {len(self.places)} places')
        return Marking({p: (OMEGA if v == OMEGA else int(v)) for p, v in zip(self.places, values, strict=True)})

    def copy(self) -> PetriNet:
        """A deep copy of the structure and initial marking (PNML extras are shared, not copied)."""
        other = PetriNet(self.id, self.name)
        other.type = self.type
        other.extras = list(self.extras)
        other.label_extras = dict(self.label_extras)
        other.final_markings = list(self.final_markings)
        for page in self.pages.values():
            other.pages[page.id] = Page(page.id, page.name, page.parent, list(page.extras), dict(page.label_extras))
        for p in self.places.values():
            q = other.add_place(p.id, p.name, p.initial, p.page)
            q.extras, q.label_extras = list(p.extras), dict(p.label_extras)
        for t in self.transitions.values():
            u = other.add_transition(t.id, t.name, t.page)
            u.extras, u.label_extras = list(t.extras), dict(t.label_extras)
        for a in self.arcs.values():
            b = other.add_arc(a.source, a.target, a.weight, a.id, a.page)
            b.extras, b.label_extras = list(a.extras), dict(a.label_extras)
        return other

    def __repr__(self) -> str:
        return (f'PetriNet({self.id!r}, places={len(self.places)}, transitions={len(self.transitions)}, '
                f'arcs={len(self.arcs)})')


def _check_page(net: PetriNet, node_id: str, page: str | None) -> None:
    """A node's page must exist in the net."""
    if page is not None and page not in net.pages:
        raise NetError(f'node {node_id!r}: page {page!r} does not exist')
