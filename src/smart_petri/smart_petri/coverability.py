"""Karp–Miller coverability graph, with ω for unbounded places.

Each new marking M' reached from M is compared with the markings on its own
path from the root; if an ancestor M'' ≤ M' with M'' ≠ M', every place where
M' exceeds M'' becomes ω (the sequence M'' → M' can be repeated), and the
comparison is repeated until nothing changes. Markings equal to a known node
are merged (Finkel's coverability graph), so the graph is finite for every
net. A place is unbounded iff it is ω in some node; a transition can fire
somewhere iff it labels some edge.

The graph is built breadth first, one level at a time with numpy, on the
reachability engine's hash table (ω is stored as a large sentinel). Nodes are
numbered in the order a one-node-at-a-time breadth-first construction gives
them. Two exact filters keep the ancestor comparisons cheap: a place covered
by a semi-positive P-invariant never becomes ω, and an ancestor can only be
≤ M' if it agrees with M' on every covered place, so rows are compared only
where the hashes of the covered parts agree.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import cached_property

import numpy as np

from .net import OMEGA, Marking, PetriNet
from .reachability import DEFAULT_MAX_STATES, CompiledNet, _grow, _linear_hash, _rows_equal, _StateSet

#: Sources expanded at once in a level (rows are int64 here: smaller chunks than the reachability engine's).
CHUNK = 1 << 12

#: ω in the integer rows (far above any real count; ω + Δ is put back to ω).
_OMEGA_ROW = 1 << 62


class CoverabilityGraph:
    """Nodes (ω-markings in place order, ω = :data:`OMEGA`), labelled edges, and the cap flag.

    ``nodes`` (tuples) and ``edges`` (``(i, transition id, j)``) are built on first use from the arrays
    ``rows`` (int64, ω = a sentinel), ``src``, ``trans``, ``dst``.
    """

    def __init__(self, net: PetriNet, places: list[str], transitions: list[str], rows: np.ndarray,
                 parent: np.ndarray, src: np.ndarray, trans: np.ndarray, dst: np.ndarray,
                 cap_reached: bool) -> None:
        self.net = net
        self.places = places
        self._transitions = transitions
        self.rows = rows
        self.parent = parent.tolist()
        self.src, self.trans, self.dst = src, trans, dst
        self.cap_reached = cap_reached

    @cached_property
    def nodes(self) -> list[tuple[float, ...]]:
        """The nodes as tuples (ω = :data:`OMEGA`)."""
        return [tuple(OMEGA if v >= _OMEGA_ROW else v for v in row) for row in self.rows.tolist()]

    @cached_property
    def edges(self) -> list[tuple[int, str, int]]:
        """The edges ``(i, transition id, j)``."""
        names = self._transitions
        return [(s, names[t], d) for s, t, d in zip(self.src.tolist(), self.trans.tolist(), self.dst.tolist(),
                                                      strict=True)]

    def __len__(self) -> int:
        return len(self.rows)

    def marking(self, i: int) -> Marking:
        """Node i as a Marking (values may be OMEGA)."""
        return Marking({p: (OMEGA if v >= _OMEGA_ROW else v)
                        for p, v in zip(self.places, self.rows[i].tolist(), strict=True) if v})

    @property
    def unbounded_places(self) -> list[str]:
        """Places that are ω in some node."""
        omega = (self.rows >= _OMEGA_ROW).any(axis=0) if len(self.rows) else np.zeros(len(self.places), bool)
        return [p for p, w in zip(self.places, omega.tolist(), strict=True) if w]

    @property
    def bounded(self) -> bool | None:
        """True if no ω appears (and the graph is complete), False if some ω appears, None if unknown."""
        if self.unbounded_places:
            return False
        return None if self.cap_reached else True

    def fired(self) -> set[str]:
        """Transitions labelling some edge: exactly the transitions that are not dead (when complete)."""
        return {self._transitions[int(t)] for t in np.unique(self.trans)}

    def bounds(self) -> dict[str, float]:
        """Largest value of each place over the nodes (OMEGA when unbounded)."""
        top = self.rows.max(axis=0).tolist() if len(self.rows) else [0] * len(self.places)
        return {p: (OMEGA if v >= _OMEGA_ROW else v) for p, v in zip(self.places, top, strict=True)}


def _accelerate(rows: np.ndarray, start: np.ndarray, nodes: np.ndarray, parent: np.ndarray, key: np.ndarray,
                row_key: np.ndarray) -> None:
    """Karp–Miller acceleration of ``rows`` in place against the tree path starting at node ``start`` of each."""
    todo = np.arange(len(rows))
    while todo.size:
        a = start[todo]
        changed = np.zeros(len(rows), dtype=bool)
        live = np.arange(todo.size)
        while live.size:
            idx = todo[live]
            aa = a[live]
            same = np.nonzero(key[aa] == row_key[idx])[0]
            if same.size:
                r, anc = rows[idx[same]], nodes[aa[same]]
                hit = np.all(anc <= r, axis=1) & np.any(anc < r, axis=1)
                if hit.any():
                    h = idx[same[hit]]
                    grow = (anc[hit] < rows[h]) & (rows[h] < _OMEGA_ROW)
                    if grow.any():
                        rows[h] = np.where(grow, _OMEGA_ROW, rows[h])
                        changed[h[grow.any(axis=1)]] = True
            a[live] = parent[aa]
            live = live[a[live] >= 0]
        todo = np.nonzero(changed)[0]


class _KarpMiller:
    """State of one level-by-level Karp–Miller construction (see :func:`coverability_graph`)."""

    def __init__(self, cn: CompiledNet, root: list[int], max_nodes: int) -> None:
        self.cn = cn
        self.max_nodes = max_nodes
        covered = cn.covered.copy()
        if any(v >= _OMEGA_ROW for v in root):
            covered[:] = False  # an ω given at the start may sit on a covered place: no pruning then
        key_w = [w if c else 0 for w, c in zip(cn.hash_weights, covered.tolist(), strict=True)]
        self.t_key = np.array([_linear_hash(row, key_w) for row in cn.incidence.tolist()], dtype=np.uint64)
        self.store = _StateSet(len(cn.places), np.dtype(np.int64))
        self.store.add_one(cn.hash_of(root), root)
        self.parent = np.full(1024, -1, dtype=np.int64)
        self.key = np.zeros(1024, dtype=np.uint64)
        self.key[0] = _linear_hash([0 if v >= _OMEGA_ROW else v for v in root], key_w)
        self.weights = np.array(cn.hash_weights, dtype=np.uint64)
        self.cap_reached = False

    def successors(self, c0: int, c1: int) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """(source, transition, row) of every firing from nodes c0..c1-1, in (source, transition) order."""
        cn = self.cn
        frontier = self.store.states[c0:c1]
        parts, part_src, part_t = [], [], []
        for j in range(len(cn.transitions)):
            idx = cn.pre_idx[j]
            ok = np.nonzero(np.all(frontier[:, idx] >= cn.pre_w[j], axis=1))[0] if idx.size else np.arange(c1 - c0)
            if not ok.size:
                continue
            rows = frontier[ok].copy()
            cols = cn.delta_idx[j]
            if cols.size:
                sub = rows[:, cols]
                rows[:, cols] = np.where(sub >= _OMEGA_ROW, _OMEGA_ROW, sub + cn.delta_val[j])
            parts.append(rows)
            part_src.append(ok + c0)
            part_t.append(np.full(ok.size, j, dtype=np.int64))
        if not parts:
            return None
        src = np.concatenate(part_src)
        perm = np.argsort(src, kind='stable')
        return src[perm], np.concatenate(part_t)[perm], np.concatenate(parts)[perm]

    def _adopt(self, begin: int, src: np.ndarray, row_key: np.ndarray) -> None:
        """Tree edges and keys of the nodes begin..count-1."""
        end = self.store.count
        self.parent = _grow(self.parent, end, -1)
        self.key = _grow(self.key, end)
        self.parent[begin:end] = src
        self.key[begin:end] = row_key

    def number(self, rows: np.ndarray, src: np.ndarray, row_key: np.ndarray) -> np.ndarray:
        """Node number of each (accelerated) row, new nodes added in order; -1 where the cap dropped one."""
        store = self.store
        h = (rows.astype(np.uint64) * self.weights).sum(axis=1, dtype=np.uint64) if len(self.cn.places) else \
            np.zeros(len(rows), dtype=np.uint64)
        _, first, inverse = np.unique(h, return_index=True, return_inverse=True)
        inverse = inverse.ravel()
        if not _rows_equal(rows, first[inverse]):
            return self._number_exactly(rows, h, src, row_key)
        order = np.argsort(first, kind='stable')
        reps = first[order]
        ids = store.lookup(h[reps], rows[reps])
        new = np.nonzero(ids < 0)[0]
        if new.size > self.max_nodes - store.count:
            self.cap_reached = True
            new = new[: self.max_nodes - store.count]
        begin = store.count
        if new.size:
            store.add(h[reps[new]], rows[reps[new]])
            ids[new] = np.arange(begin, store.count)
            self._adopt(begin, src[reps[new]], row_key[reps[new]])
        rank = np.empty(len(order), dtype=np.int64)
        rank[order] = np.arange(len(order))
        return ids[rank[inverse]]

    def _number_exactly(self, rows: np.ndarray, h: np.ndarray, src: np.ndarray, row_key: np.ndarray) -> np.ndarray:
        """:meth:`number` one row at a time (two different rows share a 64-bit hash)."""
        store = self.store
        found = np.full(len(rows), -1, dtype=np.int64)
        for k in range(len(rows)):
            row = rows[k].tolist()
            j = store.find_one(int(h[k]), row)
            if j < 0:
                if store.count >= self.max_nodes:
                    self.cap_reached = True
                    continue
                j = store.add_one(int(h[k]), row)
                self._adopt(j, src[k:k + 1], row_key[k:k + 1])
            found[k] = j
        return found


def coverability_graph(net: PetriNet, marking: Mapping[str, int] | None = None, *,
                       max_nodes: int = DEFAULT_MAX_STATES) -> CoverabilityGraph:
    """Build the Karp–Miller coverability graph from ``marking`` (default M⁰).

    When ``max_nodes`` is reached the graph is partial (``cap_reached``): the
    nodes found are kept, successors past the cap are dropped.
    """
    cn = CompiledNet(net)
    start = net.initial_marking() if marking is None else Marking(marking)
    root = [_OMEGA_ROW if v == OMEGA else int(v) for v in net.marking_vector(start)]
    km = _KarpMiller(cn, root, max_nodes)
    srcs, trs, dsts = [], [], []
    lo, hi = 0, 1
    while lo < hi and not km.cap_reached:
        for c0 in range(lo, hi, CHUNK):  # sources in order: the numbering of the whole level
            firing = km.successors(c0, min(hi, c0 + CHUNK))
            if firing is None:
                continue
            src, tr, rows = firing
            row_key = km.key[src] + km.t_key[tr]
            _accelerate(rows, src, km.store.states, km.parent, km.key, row_key)
            found = km.number(rows, src, row_key)
            keep = found >= 0
            srcs.append(src[keep])
            trs.append(tr[keep])
            dsts.append(found[keep])
        lo, hi = hi, km.store.count
    n = km.store.count
    return CoverabilityGraph(net, cn.places, cn.transitions, km.store.states[:n], km.parent[:n], _cat(srcs),
                             _cat(trs), _cat(dsts), km.cap_reached)


def _cat(parts: list[np.ndarray]) -> np.ndarray:
    return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)
