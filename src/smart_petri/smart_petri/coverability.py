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


def coverability_graph(net: PetriNet, marking: Mapping[str, int] | None = None, *,
                       max_nodes: int = DEFAULT_MAX_STATES) -> CoverabilityGraph:
    """Build the Karp–Miller coverability graph from ``marking`` (default M⁰).

    When ``max_nodes`` is reached the graph is partial (``cap_reached``): the
    nodes found are kept, successors past the cap are dropped.
    """
    cn = CompiledNet(net)
    start = net.initial_marking() if marking is None else Marking(marking)
    root = [_OMEGA_ROW if v == OMEGA else int(v) for v in net.marking_vector(start)]
    covered = cn.covered.copy()
    if any(v >= _OMEGA_ROW for v in root):
        covered[:] = False  # an ω given at the start may sit on a covered place: no pruning then
    key_w = [w if c else 0 for w, c in zip(cn.hash_weights, covered.tolist(), strict=True)]
    t_key = np.array([_linear_hash(row, key_w) for row in cn.incidence.tolist()], dtype=np.uint64)
    store = _StateSet(len(cn.places), np.dtype(np.int64))
    store.add_one(cn.hash_of(root), root)
    parent = np.full(1024, -1, dtype=np.int64)
    key = np.zeros(1024, dtype=np.uint64)
    key[0] = _linear_hash([0 if v >= _OMEGA_ROW else v for v in root], key_w)
    weights = np.array(cn.hash_weights, dtype=np.uint64)
    srcs, trs, dsts = [], [], []
    cap_reached = False
    lo, hi = 0, 1
    while lo < hi and not cap_reached:
        chunk = CHUNK
        for c0 in range(lo, hi, chunk):  # sources in order: the numbering of the whole level
            c1 = min(hi, c0 + chunk)
            frontier = store.states[c0:c1]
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
                continue
            src = np.concatenate(part_src)
            perm = np.argsort(src, kind='stable')
            src = src[perm]
            tr = np.concatenate(part_t)[perm]
            rows = np.concatenate(parts)[perm]
            row_key = key[src] + t_key[tr]
            _accelerate(rows, src, store.states, parent, key, row_key)
            # number the successors in (source, transition) order, merging equal ones
            h = (rows.astype(np.uint64) * weights).sum(axis=1, dtype=np.uint64) if len(cn.places) else \
                np.zeros(len(rows), dtype=np.uint64)
            _, first, inverse = np.unique(h, return_index=True, return_inverse=True)
            inverse = inverse.ravel()
            if _rows_equal(rows, first[inverse]):
                order = np.argsort(first, kind='stable')
                reps = first[order]
                ids = store.lookup(h[reps], rows[reps])
                new = np.nonzero(ids < 0)[0]
                if new.size > max_nodes - store.count:
                    cap_reached = True
                    new = new[: max_nodes - store.count]
                begin = store.count
                if new.size:
                    store.add(h[reps[new]], rows[reps[new]])
                    ids[new] = np.arange(begin, store.count)
                    parent = _grow(parent, store.count, -1)
                    key = _grow(key, store.count)
                    parent[begin:store.count] = src[reps[new]]
                    key[begin:store.count] = row_key[reps[new]]
                rank = np.empty(len(order), dtype=np.int64)
                rank[order] = np.arange(len(order))
                found = ids[rank[inverse]]
            else:  # two different successors with the same 64-bit hash: one at a time, exactly
                found = np.full(len(rows), -1, dtype=np.int64)
                for k in range(len(rows)):
                    row = rows[k].tolist()
                    j = store.find_one(int(h[k]), row)
                    if j < 0:
                        if store.count >= max_nodes:
                            cap_reached = True
                            continue
                        j = store.add_one(int(h[k]), row)
                        parent = _grow(parent, store.count, -1)
                        key = _grow(key, store.count)
                        parent[j] = src[k]
                        key[j] = row_key[k]
                    found[k] = j
            keep = found >= 0
            srcs.append(src[keep])
            trs.append(tr[keep])
            dsts.append(found[keep])
        lo, hi = hi, store.count
    n = store.count
    return CoverabilityGraph(net, cn.places, cn.transitions, store.states[:n], parent[:n], _cat(srcs),
                             _cat(trs), _cat(dsts), cap_reached)


def _cat(parts: list[np.ndarray]) -> np.ndarray:
    return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)
