"""Karp–Miller coverability graph, with ω for unbounded places.

Each new marking M' reached from M is compared with the markings on its own
path from the root; if an ancestor M'' ≤ M' with M'' ≠ M', every place where
M' exceeds M'' becomes ω (the sequence M'' → M' can be repeated). Markings
equal to a known node are merged (Finkel's coverability graph), so the graph
is finite for every net. A place is unbounded iff it is ω in some node; a
transition can fire somewhere iff it labels some edge.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass

from .net import OMEGA, Marking, PetriNet
from .reachability import DEFAULT_MAX_STATES


@dataclass
class CoverabilityGraph:
    """Nodes (ω-markings as tuples in place order, ω = :data:`OMEGA`), labelled edges, and the cap flag."""

    net: PetriNet
    places: list[str]
    nodes: list[tuple[float, ...]]
    edges: list[tuple[int, str, int]]
    parent: list[int]
    cap_reached: bool

    def marking(self, i: int) -> Marking:
        """Node i as a Marking (values may be OMEGA)."""
        return self.net.marking_from_vector(self.nodes[i])

    @property
    def unbounded_places(self) -> list[str]:
        """Places that are ω in some node."""
        return [p for k, p in enumerate(self.places) if any(node[k] == OMEGA for node in self.nodes)]

    @property
    def bounded(self) -> bool | None:
        """True if no ω appears (and the graph is complete), False if some ω appears, None if unknown."""
        if self.unbounded_places:
            return False
        return None if self.cap_reached else True

    def fired(self) -> set[str]:
        """Transitions labelling some edge: exactly the transitions that are not dead (when complete)."""
        return {t for _, t, _ in self.edges}

    def bounds(self) -> dict[str, float]:
        """Largest value of each place over the nodes (OMEGA when unbounded)."""
        return {p: max((node[k] for node in self.nodes), default=0) for k, p in enumerate(self.places)}


def coverability_graph(net: PetriNet, marking: Mapping[str, int] | None = None, *,
                       max_nodes: int = DEFAULT_MAX_STATES) -> CoverabilityGraph:
    """Build the Karp–Miller coverability graph from ``marking`` (default M⁰)."""
    places = net.place_ids
    pos = {p: i for i, p in enumerate(places)}
    pre = {t: [(pos[p], w) for p, w in net.preset(t).items()] for t in net.transitions}
    delta: dict[str, list[tuple[int, int]]] = {}
    for t in net.transitions:
        change: dict[int, int] = {}
        for p, w in net.preset(t).items():
            change[pos[p]] = change.get(pos[p], 0) - w
        for p, w in net.postset(t).items():
            change[pos[p]] = change.get(pos[p], 0) + w
        delta[t] = [(k, d) for k, d in change.items() if d]
    start = net.initial_marking() if marking is None else Marking(marking)
    root = tuple(float(v) if v == OMEGA else v for v in net.marking_vector(start))
    nodes: list[tuple[float, ...]] = [root]
    parent = [-1]
    index = {root: 0}
    edges: list[tuple[int, str, int]] = []
    todo = deque([0])
    cap_reached = False
    while todo:
        i = todo.popleft()
        m = nodes[i]
        for t in net.transitions:
            if any(m[k] < w for k, w in pre[t]):
                continue
            new = list(m)
            for k, d in delta[t]:
                if new[k] != OMEGA:
                    new[k] += d
            # accelerate against every ancestor on the path (including m itself)
            changed = True
            while changed:
                changed = False
                a = i
                while a >= 0:
                    anc = nodes[a]
                    if all(x >= y for x, y in zip(new, anc, strict=True)) and any(
                            x > y for x, y in zip(new, anc, strict=True)):
                        for k, (x, y) in enumerate(zip(new, anc, strict=True)):
                            if x > y and x != OMEGA:
                                new[k] = OMEGA
                                changed = True
                    a = parent[a]
            key = tuple(new)
            j = index.get(key)
            if j is None:
                if len(nodes) >= max_nodes:
                    cap_reached = True
                    continue
                j = len(nodes)
                nodes.append(key)
                parent.append(i)
                index[key] = j
                todo.append(j)
            edges.append((i, t, j))
        if cap_reached:
            break
    return CoverabilityGraph(net, places, nodes, edges, parent, cap_reached)
