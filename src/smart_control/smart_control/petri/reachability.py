"""Reachability graph of a P/T net: breadth-first, vectorised per level.

Markings are rows of an integer numpy array in :attr:`PetriNet.place_ids`
order; a dict from the row's bytes to its index deduplicates them. Each BFS
level is expanded one transition at a time with numpy (enabled rows, then
``rows + Δt``), so the Python work per level is proportional to the number of
distinct successors, not to |states| × |T|.

Unboundedness is detected while exploring (``detect_unbounded``): a new
marking M' that strictly covers a marking M on its own BFS-tree path
(M < M') proves the net unbounded (the sequence M → M' can be repeated).
By König's and Dickson's lemmas every unbounded net has such a pair on some
BFS-tree branch, so exploration of an unbounded net always stops.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .exceptions import NetError
from .net import Marking, PetriNet

#: Default limit on the number of reachable markings explored.
DEFAULT_MAX_STATES = 1_000_000


@dataclass(frozen=True)
class Pump:
    """Proof of unboundedness: ``sequence`` leads from M⁰ to ``smaller``, then ``repeat`` to ``larger`` > smaller."""

    smaller: Marking
    larger: Marking
    sequence: list[str]
    repeat: list[str]
    growing: list[str]  # places with larger(p) > smaller(p)


class CompiledNet:
    """The net as arrays: per-transition input places/weights and the change vector Δt = W(t,·) − W(·,t)."""

    def __init__(self, net: PetriNet) -> None:
        self.net = net
        self.places = net.place_ids
        self.transitions = net.transition_ids
        pos = {p: i for i, p in enumerate(self.places)}
        n_p, n_t = len(self.places), len(self.transitions)
        self.pre = np.zeros((n_t, n_p), dtype=np.int64)
        self.post = np.zeros((n_t, n_p), dtype=np.int64)
        for j, t in enumerate(self.transitions):
            for p, w in net.preset(t).items():
                self.pre[j, pos[p]] = w
            for p, w in net.postset(t).items():
                self.post[j, pos[p]] = w
        #: incidence matrix C (|T| × |P|): row t is Δt.
        self.incidence = self.post - self.pre
        self.pre_idx = [np.nonzero(self.pre[j])[0] for j in range(n_t)]
        self.pre_w = [self.pre[j, self.pre_idx[j]] for j in range(n_t)]
        self.pos = pos

    def vector(self, marking: Mapping[str, int]) -> np.ndarray:
        """A marking as an int64 vector."""
        return np.array(self.net.marking_vector(marking), dtype=np.int64)


class ReachabilityGraph:
    """The (possibly partial) reachability graph from M⁰.

    Attributes:
        states: (n × |P|) array, row i = marking i; row 0 = M⁰. Rows are in BFS
            order, so :meth:`path` gives a shortest firing sequence.
        src, trans, dst: edge arrays (marking ``src[k]`` --``transitions[trans[k]]``--> ``dst[k]``).
        expanded: markings ``0 .. expanded-1`` have all their successors in the graph.
        cap_reached: exploration stopped at ``max_states``.
        pump: set when the net was found unbounded (exploration stopped there).
    """

    def __init__(self, compiled: CompiledNet, states: np.ndarray, parent: np.ndarray, parent_t: np.ndarray,
                 src: np.ndarray, trans: np.ndarray, dst: np.ndarray, index: dict[bytes, int], expanded: int,
                 cap_reached: bool, pump_pair: tuple[int, int] | None, max_states: int) -> None:
        self.compiled = compiled
        self.net = compiled.net
        self.places = compiled.places
        self.transitions = compiled.transitions
        self.states = states
        self.parent = parent
        self.parent_t = parent_t
        self.src = src
        self.trans = trans
        self.dst = dst
        self._index = index
        self.expanded = expanded
        self.cap_reached = cap_reached
        self.max_states = max_states
        self._pump_pair = pump_pair
        self.pump = self._make_pump() if pump_pair else None

    @property
    def complete(self) -> bool:
        """True iff the graph holds every reachable marking and every edge."""
        return not self.cap_reached and self.pump is None

    def __len__(self) -> int:
        return len(self.states)

    def marking(self, i: int) -> Marking:
        """Marking number i."""
        row = self.states[i]
        return Marking({p: int(row[k]) for k, p in enumerate(self.places) if row[k]})

    def index(self, marking: Mapping[str, int]) -> int | None:
        """Index of a marking in the graph, or None if it was not reached."""
        vec = np.array(self.net.marking_vector(marking), dtype=self.states.dtype)
        return self._index.get(vec.tobytes())

    def path(self, i: int) -> list[str]:
        """A shortest firing sequence (transition ids) from M⁰ to marking i."""
        seq: list[int] = []
        while i > 0:
            seq.append(int(self.parent_t[i]))
            i = int(self.parent[i])
        return [self.transitions[t] for t in reversed(seq)]

    def dead_markings(self) -> list[int]:
        """Indices of expanded markings with no successor (in BFS order)."""
        out = np.bincount(self.src, minlength=len(self.states))[: self.expanded]
        return [int(i) for i in np.nonzero(out == 0)[0]]

    def fired(self) -> set[str]:
        """Transitions that label some edge."""
        return {self.transitions[int(t)] for t in np.unique(self.trans)}

    def place_bounds(self) -> dict[str, int]:
        """Largest token count of each place over the markings explored."""
        top = self.states.max(axis=0) if len(self.states) else np.zeros(len(self.places), dtype=np.int64)
        return {p: int(top[k]) for k, p in enumerate(self.places)}

    def _make_pump(self) -> Pump:
        lo, hi = self._pump_pair
        hi_path = self.path(hi)
        lo_path = self.path(lo)
        small, large = self.marking(lo), self.marking(hi)
        growing = [p for p in self.places if large[p] > small[p]]
        return Pump(small, large, lo_path, hi_path[len(lo_path):], growing)


def _grow(buf: np.ndarray, need: int) -> np.ndarray:
    if need <= len(buf):
        return buf
    size = max(need, 2 * len(buf))
    new = np.empty((size, *buf.shape[1:]), dtype=buf.dtype)
    new[: len(buf)] = buf
    return new


def _find_pump(states: np.ndarray, parent: np.ndarray, lo: int, hi: int) -> tuple[int, int] | None:
    """First (ancestor, state) with ancestor < state among new states lo..hi-1, walking BFS-tree paths."""
    cur = np.arange(lo, hi)
    rows = states[lo:hi]
    anc = parent[lo:hi].copy()
    while cur.size:
        keep = anc >= 0
        if not keep.all():
            cur, rows, anc = cur[keep], rows[keep], anc[keep]
            if not cur.size:
                break
        arows = states[anc]
        hit = np.all(rows >= arows, axis=1) & np.any(rows > arows, axis=1)
        if hit.any():
            k = int(np.argmax(hit))
            return int(anc[k]), int(cur[k])
        anc = parent[anc]
    return None


def reachability_graph(net: PetriNet, marking: Mapping[str, int] | None = None, *,
                       max_states: int = DEFAULT_MAX_STATES, detect_unbounded: bool = True,
                       compiled: CompiledNet | None = None) -> ReachabilityGraph:
    """Explore the markings reachable from ``marking`` (default M⁰), breadth first.

    Stops when every reachable marking is found, when ``max_states`` markings
    are stored (``cap_reached``), or, with ``detect_unbounded``, when a pump
    proves the net unbounded (``pump``).
    """
    if max_states < 1:
        raise NetError(f'max_states must be >= 1, got {max_states}')
    cn = compiled or CompiledNet(net)
    m0 = cn.vector(net.initial_marking() if marking is None else marking)
    n_p, n_t = len(cn.places), len(cn.transitions)
    top_weight = int(cn.post.max()) if cn.post.size else 0
    small = int(m0.max(initial=0)) + top_weight * max_states < 2**31 - 1
    dtype = np.int32 if small else np.int64
    states = np.empty((1024, n_p), dtype=dtype)
    states[0] = m0
    parent = np.full(1024, -1, dtype=np.int64)
    parent_t = np.full(1024, -1, dtype=np.int64)
    index: dict[bytes, int] = {states[0].tobytes(): 0}
    deltas = cn.incidence.astype(dtype)
    void = np.dtype((np.void, max(1, n_p) * np.dtype(dtype).itemsize))
    srcs: list[np.ndarray] = []
    trans: list[np.ndarray] = []
    dsts: list[np.ndarray] = []
    lo, hi = 0, 1  # current BFS level = states[lo:hi]
    count = 1
    cap_reached = False
    pump: tuple[int, int] | None = None
    expanded = 0
    while lo < hi:
        frontier = states[lo:hi]
        parts, part_src, part_t = [], [], []
        for j in range(n_t):
            idx = cn.pre_idx[j]
            if idx.size:
                ok = np.nonzero(np.all(frontier[:, idx] >= cn.pre_w[j], axis=1))[0]
            else:
                ok = np.arange(hi - lo)
            if ok.size:
                parts.append(frontier[ok] + deltas[j])
                part_src.append(ok + lo)
                part_t.append(np.full(ok.size, j, dtype=np.int64))
        expanded = hi
        if not parts:
            lo = hi
            break
        succ = np.ascontiguousarray(np.concatenate(parts))
        esrc = np.concatenate(part_src)
        etr = np.concatenate(part_t)
        keys = succ.view(void).ravel()
        uniq, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
        # keep first-appearance order so the BFS numbering is deterministic
        order = np.argsort(first, kind='stable')
        ukeys = uniq[order].tolist()
        ufirst = first[order]
        target = np.empty(len(ukeys), dtype=np.int64)
        new_u: list[int] = []
        get = index.get
        ids: list[int] = []
        for u, key in enumerate(ukeys):
            j = get(key)
            if j is None:
                if count >= max_states:
                    cap_reached = True
                    j = -1
                else:
                    j = count
                    index[key] = j
                    count += 1
                    new_u.append(u)
            ids.append(j)
        target[:] = ids
        rank = np.empty(len(uniq), dtype=np.int64)
        rank[order] = np.arange(len(uniq))
        edst = target[rank[inverse.ravel()]]
        keep = edst >= 0
        if not keep.all():
            esrc, etr, edst = esrc[keep], etr[keep], edst[keep]
            expanded = lo  # this level lost successors: only earlier levels are fully expanded
        srcs.append(esrc)
        trans.append(etr)
        dsts.append(edst)
        if new_u:
            pick = ufirst[np.array(new_u, dtype=np.int64)]
            states = _grow(states, count)
            parent = _grow(parent, count)
            parent_t = _grow(parent_t, count)
            states[hi:count] = succ[pick]
            parent[hi:count] = esrc[pick]
            parent_t[hi:count] = etr[pick]
            if detect_unbounded:
                pump = _find_pump(states, parent, hi, count)
        lo, hi = hi, count
        if cap_reached or pump is not None:
            break
    empty = np.zeros(0, dtype=np.int64)
    return ReachabilityGraph(
        cn, states[:count], parent[:count], parent_t[:count],
        np.concatenate(srcs) if srcs else empty, np.concatenate(trans) if trans else empty,
        np.concatenate(dsts) if dsts else empty, index, expanded, cap_reached, pump, max_states)


def strongly_connected_components(n: int, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Component number of each of n nodes (iterative Tarjan; components numbered sinks first)."""
    order = np.argsort(src, kind='stable')
    adj = dst[order].tolist()
    start = np.searchsorted(src[order], np.arange(n + 1)).tolist()
    index = [-1] * n
    low = [0] * n
    on_stack = [False] * n
    comp = [-1] * n
    stack: list[int] = []
    counter = 0
    n_comp = 0
    for root in range(n):
        if index[root] != -1:
            continue
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack[root] = True
        work = [(root, start[root])]
        while work:
            v, i = work[-1]
            end = start[v + 1]
            descended = False
            while i < end:
                w = adj[i]
                i += 1
                if index[w] == -1:
                    work[-1] = (v, i)
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack[w] = True
                    work.append((w, start[w]))
                    descended = True
                    break
                if on_stack[w] and index[w] < low[v]:
                    low[v] = index[w]
            if descended:
                continue
            work.pop()
            if low[v] == index[v]:
                while True:
                    w = stack.pop()
                    on_stack[w] = False
                    comp[w] = n_comp
                    if w == v:
                        break
                n_comp += 1
            if work:
                u = work[-1][0]
                if low[v] < low[u]:
                    low[u] = low[v]
    return np.array(comp, dtype=np.int64)


def co_reachable(n: int, src: np.ndarray, dst: np.ndarray, targets: list[int]) -> np.ndarray:
    """Boolean mask of the nodes from which some target node can be reached."""
    seen = np.zeros(n, dtype=bool)
    if not targets:
        return seen
    order = np.argsort(dst, kind='stable')
    preds = src[order]
    start = np.searchsorted(dst[order], np.arange(n + 1))
    frontier = np.unique(np.array(targets, dtype=np.int64))
    seen[frontier] = True
    while frontier.size:
        lens = start[frontier + 1] - start[frontier]
        total = int(lens.sum())
        if not total:
            break
        # gather all predecessor ranges at once
        offsets = np.repeat(start[frontier] - np.cumsum(lens) + lens, lens) + np.arange(total)
        cand = np.unique(preds[offsets])
        cand = cand[~seen[cand]]
        seen[cand] = True
        frontier = cand
    return seen
