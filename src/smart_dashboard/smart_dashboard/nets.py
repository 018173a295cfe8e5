"""Pictures of the task nets: a layered layout of places and transitions for the page to draw.

A net comes from the supervisor's listing of the nets it has loaded
(``/smart/task_nets``: built-in, shipped examples, task folders, loaded at run
time, each with its PNML), else from its PNML file (``<nets_dir>/<name>.pnml``,
or ``<nets_dir>/examples/<name>.pnml`` for the shipped example task nets),
read with the project's Petri-net engine (:func:`smart_petri.load_pnml`).
When the engine or the PNML is not there, the page still gets a picture: the
places seen in that net's TaskState markings, in a row, without transitions.

Layout: transitions and places are nodes of one directed graph; back edges
(found by a depth-first search from the source places) are ignored, every
node goes into the layer of its longest path from a source, and each layer is
ordered by the mean position of its predecessors. Arcs that point back are
drawn by the page as curves.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
import logging
from pathlib import Path
import threading
from typing import Any

from smart_common.records import NetListing

_LOG = logging.getLogger(__name__)

LAYER_GAP = 90.0  # px between layers
ROW_GAP = 60.0  # px between nodes of a layer
MARGIN = 40.0


@dataclass(frozen=True)
class NetGraph:
    """The structure of a P/T net, independent of the engine's classes."""

    name: str
    places: tuple[tuple[str, str], ...]  # (id, name)
    transitions: tuple[tuple[str, str], ...]  # (id, name)
    arcs: tuple[tuple[str, str, int], ...]  # (source id, target id, weight)


def _items(container: Any) -> list[Any]:
    if container is None:
        return []
    if isinstance(container, dict):
        return list(container.values())
    return list(container)


def _ident(obj: Any) -> tuple[str, str]:
    if isinstance(obj, str):
        return obj, obj
    ident = getattr(obj, 'id', None) or getattr(obj, 'name', None)
    name = getattr(obj, 'name', None) or ident
    return str(ident), str(name)


def graph_from_engine(name: str, net: Any) -> NetGraph:
    """Adapt a net object of the Petri-net engine to a :class:`NetGraph`.

    Reads ``places`` and ``transitions`` (mappings or sequences of objects with
    ``id``/``name``, or plain ids) and the arcs from ``arcs`` (objects with
    ``source``, ``target``, ``weight``) or, failing that, from each
    transition's ``pre``/``post`` (or ``inputs``/``outputs``) mappings.
    """
    places = tuple(_ident(p) for p in _items(getattr(net, 'places', None)))
    transitions = tuple(_ident(t) for t in _items(getattr(net, 'transitions', None)))
    arcs: list[tuple[str, str, int]] = []
    for a in _items(getattr(net, 'arcs', None)):
        src, dst = getattr(a, 'source', None), getattr(a, 'target', None)
        if src is None or dst is None:
            continue
        src_id = _ident(src)[0]
        dst_id = _ident(dst)[0]
        weight = int(getattr(a, 'weight', 1) or 1)
        arcs.append((src_id, dst_id, weight))
    if not arcs:
        for t in _items(getattr(net, 'transitions', None)):
            tid = _ident(t)[0]
            for attr_in, attr_out in (('pre', 'post'), ('inputs', 'outputs')):
                pre, post = getattr(t, attr_in, None), getattr(t, attr_out, None)
                if pre is None and post is None:
                    continue
                for p, w in _weighted(pre):
                    arcs.append((p, tid, w))
                for p, w in _weighted(post):
                    arcs.append((tid, p, w))
                break
    return NetGraph(name, places, transitions, tuple(arcs))


def _weighted(mapping: Any) -> Iterable[tuple[str, int]]:
    if mapping is None:
        return []
    if isinstance(mapping, dict):
        return [(_ident(k)[0], int(v)) for k, v in mapping.items()]
    return [(_ident(k)[0], 1) for k in mapping]


def layout(graph: NetGraph) -> dict:
    """JSON-ready positions of every place and transition, and the arcs."""
    place_ids = [p for p, _ in graph.places]
    trans_ids = [t for t, _ in graph.transitions]
    nodes = place_ids + trans_ids
    succ: dict[str, list[str]] = {n: [] for n in nodes}
    pred: dict[str, list[str]] = {n: [] for n in nodes}
    for s, t, _ in graph.arcs:
        if s in succ and t in succ:
            succ[s].append(t)
            pred[t].append(s)
    sources = [n for n in place_ids if not pred[n]] or (nodes[:1] if nodes else [])
    # Depth-first search from the sources marks back edges (to a node on the stack).
    back: set[tuple[str, str]] = set()
    state: dict[str, int] = {}
    for root in sources + nodes:
        if root in state:
            continue
        stack = [(root, iter(succ[root]))]
        state[root] = 1
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                state[node] = 2
                stack.pop()
            elif state.get(nxt) == 1:
                back.add((node, nxt))
            elif nxt not in state:
                state[nxt] = 1
                stack.append((nxt, iter(succ[nxt])))
    # Longest-path layers over forward edges (Kahn order).
    indeg = {n: sum(1 for p in pred[n] if (p, n) not in back) for n in nodes}
    layer = dict.fromkeys(nodes, 0)
    ready = [n for n in nodes if indeg[n] == 0]
    while ready:
        n = ready.pop(0)
        for m in succ[n]:
            if (n, m) in back:
                continue
            layer[m] = max(layer[m], layer[n] + 1)
            indeg[m] -= 1
            if indeg[m] == 0:
                ready.append(m)
    layers: dict[int, list[str]] = {}
    for n in nodes:
        layers.setdefault(layer[n], []).append(n)
    position: dict[str, float] = {}
    for k in sorted(layers):
        members = layers[k]
        if k > 0:
            def bary(n: str) -> float:
                ps = [position[p] for p in pred[n] if p in position]
                return sum(ps) / len(ps) if ps else 0.0

            members.sort(key=bary)
        for i, n in enumerate(members):
            position[n] = i - (len(members) - 1) / 2.0
    depth = max(layers) if layers else 0
    widest = max((len(v) for v in layers.values()), default=1)

    def xy(n: str) -> tuple[float, float]:
        return (MARGIN + layer[n] * LAYER_GAP, MARGIN + (position[n] + (widest - 1) / 2.0) * ROW_GAP)

    return {
        'name': graph.name,
        'source': 'pnml' if graph.transitions else 'places',
        'places': [{'id': p, 'name': nm, 'x': xy(p)[0], 'y': xy(p)[1]} for p, nm in graph.places],
        'transitions': [{'id': t, 'name': nm, 'x': xy(t)[0], 'y': xy(t)[1]} for t, nm in graph.transitions],
        'arcs': [
            {'source': s, 'target': t, 'weight': w, 'back': (s, t) in back}
            for s, t, w in graph.arcs
            if s in succ and t in succ
        ],
        'width': 2 * MARGIN + depth * LAYER_GAP,
        'height': 2 * MARGIN + (widest - 1) * ROW_GAP,
    }


def places_layout(name: str, places: Iterable[str]) -> dict:
    """The fallback picture: the given places in a row, no transitions."""
    graph = NetGraph(name, tuple((p, p) for p in places), (), ())
    out = layout(graph)
    for i, p in enumerate(out['places']):  # a row, not a column
        p['x'], p['y'] = MARGIN + i * LAYER_GAP, MARGIN
    out['width'] = 2 * MARGIN + max(0, len(out['places']) - 1) * LAYER_GAP
    out['height'] = 2 * MARGIN
    out['source'] = 'places'
    return out


class NetLibrary:
    """Layouts of the task nets by name, from PNML when possible, cached; thread-safe."""

    def __init__(self, nets_dir: Path | None) -> None:
        self._dir = nets_dir
        self._lock = threading.RLock()  # get() loads under it
        self._pnml: dict[str, dict | None] = {}
        self._seen: dict[str, list[str]] = {}
        self._listing: dict[str, NetListing] = {}

    def set_listing(self, entries: Iterable[NetListing]) -> bool:
        """The nets the supervisor has loaded now; True when that changed the listing.

        A net whose PNML changed (replaced at run time) is drawn anew.
        """
        new = {e.name: e for e in entries}
        with self._lock:
            if new == self._listing:
                return False
            for name in set(new) | set(self._listing):
                old = self._listing.get(name)
                if old is None or name not in new or old.pnml != new[name].pnml:
                    self._pnml.pop(name, None)
            self._listing = new
            return True

    def listing(self) -> list[dict]:
        """The loaded nets for the page: name, origin, summary (built-in first, as the supervisor lists them)."""
        with self._lock:
            return [{'name': e.name, 'origin': e.origin, 'summary': e.summary} for e in self._listing.values()]

    def _load_pnml(self, name: str) -> dict | None:
        with self._lock:
            entry = self._listing.get(name)
        source: str | Path | None = entry.pnml if entry is not None and entry.pnml else None
        if source is None and self._dir is not None:
            # The shipped task nets, then the shipped examples of users' task nets (docs/task_nets.md).
            source = next((p for p in (self._dir / f'{name}.pnml', self._dir / 'examples' / f'{name}.pnml')
                           if p.is_file()), None)
        if source is None:
            return None
        try:
            from smart_petri import load_pnml
        except ImportError:
            return None
        try:
            net = load_pnml(source)
        except Exception as err:
            _LOG.warning('cannot draw net %s from %s: %s', name, 'its listing' if entry else source, err)
            return None
        graph = graph_from_engine(name, net)
        if not graph.places:
            return None
        return layout(graph)

    def note_places(self, name: str, places: Iterable[str]) -> bool:
        """Remember places seen marked in ``name``; True when that adds one (the fallback changes)."""
        with self._lock:
            seen = self._seen.setdefault(name, [])
            added = False
            for p in places:
                if p not in seen:
                    seen.append(p)
                    added = True
            return added

    def get(self, name: str) -> dict:
        """The layout of net ``name`` (PNML if loadable, else the places seen so far)."""
        with self._lock:
            if name not in self._pnml:
                self._pnml[name] = self._load_pnml(name)
            cached = self._pnml[name]
            seen = list(self._seen.get(name, []))
        if cached is not None:
            return cached
        return places_layout(name, seen)
